//! The background grey level of a frame: the median of a 256-bin histogram, interpolated inside
//! the median bin.

/// The median grey level of `pixels`, interpolated linearly inside the median bin (bin `v`
/// stands for the levels `[v − ½, v + ½)`), so that a noisy background of mean `b` gives ≈ `b`
/// rather than the nearest integer. The median ignores markers, the tool and anything else that
/// covers less than half the image. `None` for an empty image.
pub(super) fn median_level(pixels: &[u8]) -> Option<f64> {
    // Four interleaved histograms, summed: consecutive equal pixels (a flat background) then
    // do not wait on one counter's previous increment. The counts are the same.
    let mut parts = [[0u32; 256]; 4];
    let mut quads = pixels.chunks_exact(4);
    for q in &mut quads {
        parts[0][usize::from(q[0])] += 1;
        parts[1][usize::from(q[1])] += 1;
        parts[2][usize::from(q[2])] += 1;
        parts[3][usize::from(q[3])] += 1;
    }
    for &p in quads.remainder() {
        parts[0][usize::from(p)] += 1;
    }
    let mut histogram = [0u32; 256];
    for (level, count) in histogram.iter_mut().enumerate() {
        *count = parts[0][level] + parts[1][level] + parts[2][level] + parts[3][level];
    }
    let half = pixels.len() as f64 / 2.0;
    let mut below = 0.0;
    for (level, &count) in histogram.iter().enumerate() {
        let count = f64::from(count);
        if count > 0.0 && below + count >= half {
            return Some(level as f64 - 0.5 + (half - below) / count);
        }
        below += count;
    }
    None
}

/// [`median_level`] found by counting rather than by a histogram, starting from the level
/// `hint` (the last frame's): the median bin is the first level whose cumulative count
/// reaches half, so one pass counting the pixels below and at `hint` settles it when the
/// background has not moved, and each further pass moves one level. After
/// [`HINT_STEPS`] levels it falls back to the histogram. The same value to the bit, as the
/// counts are the same integers.
pub(super) fn median_level_near(pixels: &[u8], hint: u8) -> Option<f64> {
    if pixels.is_empty() {
        return None;
    }
    let half = pixels.len() as f64 / 2.0;
    let (mut level, (mut below, mut at)) = (hint, count_below_and_at(pixels, hint));
    for _ in 0..HINT_STEPS {
        if below as f64 >= half {
            // The median is lower.
            level -= 1;
            at = count_below_and_at(pixels, level).1;
            below -= at;
        } else if ((below + at) as f64) < half {
            // The median is higher (a level below 255, since all pixels are ≤ 255).
            below += at;
            level += 1;
            at = count_below_and_at(pixels, level).1;
        } else {
            return Some(f64::from(level) - 0.5 + (half - below as f64) / at as f64);
        }
    }
    median_level(pixels)
}

/// Levels [`median_level_near`] walks from its hint before it builds the histogram.
const HINT_STEPS: usize = 4;

/// The pixels below `level` and at `level`, counted in blocks of 255 into byte counters (so
/// that the comparison vectorises 16 or 32 pixels an instruction).
fn count_below_and_at(pixels: &[u8], level: u8) -> (u32, u32) {
    let (mut below, mut at) = (0u32, 0u32);
    for block in pixels.chunks(255) {
        let (mut b, mut a) = (0u8, 0u8);
        for &p in block {
            b += u8::from(p < level);
            a += u8::from(p == level);
        }
        below += u32::from(b);
        at += u32::from(a);
    }
    (below, at)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counting_from_a_hint_gives_the_histogram_median_to_the_bit() {
        // A seeded SplitMix64 stream: uniform in [0, 1).
        let mut state = 3u64;
        let mut uniform = move || {
            state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = state;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..200 {
            let n = 1 + (uniform() * 5000.0) as usize;
            let centre = 2.0 + 251.0 * uniform();
            let mut pixels: Vec<u8> = (0..n)
                .map(|_| (centre + 5.0 * uniform() - 2.5).round() as u8)
                .collect();
            // Some dark and bright objects, now and then most of the image.
            let objects = (uniform() * n as f64 * 0.6) as usize;
            for p in pixels.iter_mut().take(objects) {
                *p = if uniform() < 0.5 { 0 } else { 255 };
            }
            let expected = median_level(&pixels).unwrap();
            for hint in [0u8, 1, centre as u8, 128, 254, 255] {
                let got = median_level_near(&pixels, hint).unwrap();
                assert_eq!(
                    got.to_bits(),
                    expected.to_bits(),
                    "case {case}, hint {hint}"
                );
            }
        }
        assert_eq!(median_level_near(&[], 3), None);
        assert_eq!(median_level_near(&[7], 7), Some(7.0));
        assert_eq!(median_level_near(&[0, 0, 0], 255), Some(0.0));
        assert_eq!(median_level_near(&[255, 255], 0), Some(255.0));
    }

    #[test]
    fn median_of_a_uniform_image_is_its_level() {
        assert_eq!(median_level(&[150; 100]), Some(150.0));
        assert_eq!(median_level(&[]), None);
    }

    #[test]
    fn median_interpolates_inside_the_bin_and_ignores_a_minority() {
        // 40 % dark, 50 % at 150, 10 % at 151: the median lies 1/5 of the way into bin 150.
        let mut pixels = vec![40u8; 40];
        pixels.extend([150u8; 50]);
        pixels.extend([151u8; 10]);
        let median = median_level(&pixels).unwrap();
        assert!((median - (149.5 + 10.0 / 50.0)).abs() < 1e-12, "{median}");
    }

    #[test]
    fn median_of_rounded_gaussian_noise_is_sub_level_accurate() {
        // A symmetric rounded distribution around 150.3: 150 and 151 take most of the mass.
        let mut pixels = Vec::new();
        for (level, count) in [(148u8, 2), (149, 16), (150, 40), (151, 34), (152, 8)] {
            pixels.extend(std::iter::repeat_n(level, count));
        }
        let median = median_level(&pixels).unwrap();
        assert!((median - 150.3).abs() < 0.1, "{median}");
    }
}
