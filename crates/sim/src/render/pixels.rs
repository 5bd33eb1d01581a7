//! From the frame before noise to the 8-bit image: the Gaussian blur, the camera noise (read
//! from a table of normal samples at offsets drawn fresh for every row of every frame) and the
//! rounding to `u8`.

use std::sync::OnceLock;

use visforce_vision::GreyImage;

use super::normal::{NormalTable, SplitMix64};
use super::{Renderer, Span};
use crate::noise::Gaussian;

impl Renderer {
    /// Separable Gaussian blur of `accum`, edges replicated. The frame is the constant
    /// background outside the dirty spans, and a normalised blur keeps a constant, so only the
    /// dirty spans grown by the kernel radius are computed.
    pub(super) fn blur(&mut self) {
        if self.kernel.is_empty() {
            return;
        }
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let r = self.kernel.len() / 2;
        let background = self.config.background as f32;
        self.blur_tmp.fill(background);
        self.dirty_blur.fill(Span::EMPTY);
        for y in 0..h {
            let span = self.dirty[y];
            if span.is_empty() {
                continue;
            }
            let (lo, hi) = (span.lo.saturating_sub(r), (span.hi + r).min(w - 1));
            let row = &self.accum[y * w..(y + 1) * w];
            let tmp = &mut self.blur_tmp[y * w..(y + 1) * w];
            for (x, t) in tmp.iter_mut().enumerate().take(hi + 1).skip(lo) {
                let mut acc = 0.0;
                for (j, kj) in self.kernel.iter().enumerate() {
                    let xs = (x + j).saturating_sub(r).min(w - 1);
                    acc += kj * row[xs];
                }
                *t = acc;
            }
            for span in &mut self.dirty_blur[y.saturating_sub(r)..=(y + r).min(h - 1)] {
                span.include(lo, hi);
            }
        }
        for y in 0..h {
            let span = self.dirty_blur[y];
            if span.is_empty() {
                continue;
            }
            let out = &mut self.accum[y * w..(y + 1) * w];
            for (x, o) in out.iter_mut().enumerate().take(span.hi + 1).skip(span.lo) {
                let mut acc = 0.0;
                for (j, kj) in self.kernel.iter().enumerate() {
                    let ys = (y + j).saturating_sub(r).min(h - 1);
                    acc += kj * self.blur_tmp[ys * w + x];
                }
                *o = acc;
            }
        }
    }

    /// Camera noise on every pixel, then clamp and round to `u8` (SPEC §4 Images): pixel `x`
    /// of a row gets `σ·z`, `z` read from [`noise_table`] at `offset + x`, with a fresh random
    /// offset per row (per run of [`NOISE_RUN`] pixels) and frame. Two draws from `noise` seed
    /// the frame's offsets, so a seed fixes every frame.
    ///
    /// Where the frame is the background (outside `written`) the row is copied from
    /// `noisy_background`, the same formula precomputed for the background level: a frame
    /// costs a copy plus the pixels near objects. (A Box–Muller draw from `noise` per pixel
    /// costs ≈ 25 ns, 1.7 ms a frame; a table lookup per pixel ≈ 1.7 ns, 110 µs a frame.)
    pub(super) fn finish(&self, noise: &mut Gaussian, out: &mut GreyImage) {
        let sigma = self.config.background_noise as f32;
        let w = self.intrinsics.width;
        let pixels = out.pixels_mut();
        if self.noisy_background.is_empty() || w == 0 {
            for (o, a) in pixels.iter_mut().zip(&self.accum) {
                *o = to_u8(*a);
            }
            return;
        }
        let table = noise_table();
        let word = |g: &mut Gaussian| g.uniform(0.0, 4_294_967_296.0) as u64;
        let seed = (word(noise) << 32) | word(noise);
        let mut rng = SplitMix64(seed);
        let starts = (NOISE_TABLE_LEN - NOISE_RUN + 1) as u64;
        let rows = pixels.chunks_exact_mut(w).zip(self.accum.chunks_exact(w));
        for ((row_out, row_in), span) in rows.zip(&self.written) {
            for start in (0..w).step_by(NOISE_RUN) {
                let end = (start + NOISE_RUN).min(w);
                let offset = (((rng.next_u64() >> 32) * starts) >> 32) as usize;
                let noise_run = &table[offset..offset + (end - start)];
                row_out[start..end]
                    .copy_from_slice(&self.noisy_background[offset..offset + (end - start)]);
                let (lo, hi) = (span.lo.max(start), span.hi.min(end - 1));
                if lo <= hi {
                    let objects = row_out[lo..=hi].iter_mut().zip(&row_in[lo..=hi]);
                    for ((o, a), z) in objects.zip(&noise_run[lo - start..=hi - start]) {
                        *o = to_u8(a + sigma * z);
                    }
                }
            }
        }
    }
}

/// Normal samples in the camera-noise table: 2²⁰ (4 MB, made once per process). Two rows
/// share noise only where their random offsets come within a row of each other: for a
/// 256-pixel row, 1 in 2048 pairs of rows, and then shifted.
pub(super) const NOISE_TABLE_LEN: usize = 1 << 20;
/// A row takes its noise in runs of at most this many pixels, each from its own offset.
pub(super) const NOISE_RUN: usize = 1024;
/// Seed of the table's samples (any fixed value: the per-frame offsets carry the randomness).
const NOISE_TABLE_SEED: u64 = 0x7669_7366_6f72_6365;

/// [`NOISE_TABLE_LEN`] independent N(0, 1) samples, f32: [`NormalTable`] fed by
/// [`SplitMix64`] from a fixed seed, made on first use and shared by every renderer.
pub(super) fn noise_table() -> &'static [f32] {
    static TABLE: OnceLock<Box<[f32]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        let normal = NormalTable::new();
        let mut rng = SplitMix64(NOISE_TABLE_SEED);
        (0..NOISE_TABLE_LEN / 2)
            .flat_map(|_| {
                let bits = rng.next_u64();
                [
                    normal.sample(bits as u32),
                    normal.sample((bits >> 32) as u32),
                ]
            })
            .collect()
    })
}

/// The background as the camera sees it at every table entry, `to_u8(b + σ·z)`; empty
/// without noise.
pub(super) fn noisy_background(background: f32, sigma: f32) -> Vec<u8> {
    if !(sigma.is_finite() && sigma > 0.0) {
        return Vec::new();
    }
    noise_table()
        .iter()
        .map(|z| to_u8(background + sigma * z))
        .collect()
}

/// Clamps to 0–255 (NaN to 0) and rounds to nearest: adding 2²³ leaves the rounded integer in
/// the low mantissa bits, which vectorises where a saturating `as u8` does not (5× faster).
fn to_u8(v: f32) -> u8 {
    const ROUNDING: f32 = 8_388_608.0;
    let v = if v >= 0.0 { v.min(255.0) } else { 0.0 };
    ((v + ROUNDING).to_bits() & 0xFF) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{MarkerDisk, RenderConfig, ToolGeometry};
    use nalgebra::{Matrix3, Vector3};
    use visforce_vision::{CameraIntrinsics, CameraPose};

    fn pose() -> CameraPose {
        let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        CameraPose {
            rotation,
            translation: -(rotation * Vector3::new(0.6, 0.0, 2.2)),
        }
    }

    /// `frames` noise-only frames (no objects), seed 11.
    fn empty_frames(frames: usize) -> Vec<Vec<f64>> {
        let k = CameraIntrinsics::default();
        let mut renderer = Renderer::new(RenderConfig::default(), k);
        let mut noise = Gaussian::new(11, 0);
        let mut out = GreyImage::new(k.width, k.height);
        (0..frames)
            .map(|_| {
                renderer.render(&pose(), &[], None, &mut noise, &mut out);
                out.pixels().iter().map(|&p| f64::from(p)).collect()
            })
            .collect()
    }

    /// Pearson correlation of two equally long series.
    fn correlation(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() as f64;
        let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
        let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
        let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
        let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    }

    #[test]
    fn the_copied_background_is_what_the_per_pixel_formula_gives() {
        let k = CameraIntrinsics::default();
        let mut renderer = Renderer::new(RenderConfig::default(), k);
        let markers: Vec<MarkerDisk> = (0..4)
            .map(|i| MarkerDisk {
                center: Vector3::new(0.5 + 0.05 * i as f64, 0.02 * i as f64, 0.2),
                normal: Vector3::z(),
            })
            .collect();
        let tip = Vector3::new(0.6, -0.03, 0.2);
        let tool = ToolGeometry {
            tip,
            top: tip + Vector3::z() * 0.1,
            marker: tip + Vector3::z() * 0.1,
        };
        let mut frame = GreyImage::new(k.width, k.height);
        renderer.render(
            &pose(),
            &markers,
            Some(&tool),
            &mut Gaussian::new(5, 1),
            &mut frame,
        );
        // The same noise stream, with every pixel computed from the frame before noise.
        let mut again = Gaussian::new(5, 1);
        renderer.written.fill(Span {
            lo: 0,
            hi: k.width - 1,
        });
        let mut formula = GreyImage::new(k.width, k.height);
        renderer.finish(&mut again, &mut formula);
        assert!(frame.pixels() == formula.pixels());
        let darker = frame.pixels().iter().filter(|&&p| p < 100).count();
        assert!(darker > 10, "the markers are drawn ({darker} dark pixels)");
    }

    #[test]
    fn the_noise_is_independent_between_frames_and_between_neighbours() {
        let frames = empty_frames(64);
        let w = CameraIntrinsics::default().width;
        // The same pixel in consecutive frames, and neighbours across and down in one frame.
        // With 65 536 pairs a correlation's standard error is 0.004.
        for pair in frames.windows(2) {
            let r = correlation(&pair[0], &pair[1]);
            assert!(r.abs() < 0.02, "frame to frame: {r}");
        }
        let f = &frames[0];
        let across = correlation(&f[..f.len() - 1], &f[1..]);
        let down = correlation(&f[..f.len() - w], &f[w..]);
        assert!(across.abs() < 0.02 && down.abs() < 0.02, "{across}, {down}");
        // Averaging a pixel over frames shrinks its variance as 1/frames: no frame repeats
        // another's pattern in the same place.
        let n = frames.len() as f64;
        let means: Vec<f64> = (0..f.len())
            .map(|i| frames.iter().map(|fr| fr[i]).sum::<f64>() / n)
            .collect();
        let grand = means.iter().sum::<f64>() / means.len() as f64;
        let var = means.iter().map(|m| (m - grand).powi(2)).sum::<f64>() / means.len() as f64;
        // σ = 2 plus the rounding's 1/12, over 64 frames.
        let expected = (4.0 + 1.0 / 12.0) / n;
        assert!((var / expected - 1.0).abs() < 0.05, "{var} vs {expected}");
    }

    #[test]
    fn the_noise_table_is_standard_normal() {
        let table = noise_table();
        assert_eq!(table.len(), NOISE_TABLE_LEN);
        let n = table.len() as f64;
        let mean = table.iter().map(|&z| f64::from(z)).sum::<f64>() / n;
        let var = table.iter().map(|&z| f64::from(z).powi(2)).sum::<f64>() / n - mean * mean;
        assert!(
            mean.abs() < 4e-3 && (var - 1.0).abs() < 6e-3,
            "{mean}, {var}"
        );
        assert!(noisy_background(150.0, 0.0).is_empty());
        assert!(noisy_background(150.0, f32::NAN).is_empty());
    }

    #[test]
    fn to_u8_clamps_and_rounds() {
        for (v, expected) in [
            (-3.0, 0),
            (0.4, 0),
            (0.6, 1),
            (127.3, 127),
            (254.6, 255),
            (300.0, 255),
        ] {
            assert_eq!(to_u8(v), expected, "{v}");
        }
        assert_eq!(to_u8(f32::NAN), 0);
        assert_eq!(to_u8(f32::INFINITY), 255);
        assert_eq!(to_u8(f32::NEG_INFINITY), 0);
    }
}
