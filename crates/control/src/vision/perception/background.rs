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

#[cfg(test)]
mod tests {
    use super::*;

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
