//! The bright tool marker's centroid against its local background.
//!
//! The moments of `moments.rs` weigh every pixel by its contrast with the frame's background,
//! `w = I − b`: exact where the marker meets the table. Where it meets something darker — the
//! stylus under it, 25 grey levels below the table — a pixel the marker covers by `α` reads
//! `α·P + (1 − α)·b_s`, so `w` falls short by `(1 − α)(b − b_s)`, and the pixels the marker
//! only grazes there read darker than the table and are left out altogether: the centroid is
//! pulled away from the stylus, by 0.07 px at the envelope's views (0.2 mm of path on the
//! table, measured against the renderer's truth). Against the level `b_s` beside it a pixel's
//! coverage is `α = (I − b_s)/(P − b_s)`, whatever that level is, so each pixel where the
//! marker meets something darker than the table ([`Frame::meets_darker`]) is weighed
//! `w = (I − b_s)·(P − b)/(P − b_s)`, the weight it would have against the table, and the
//! others `w = I − b` as before, over the mask and the whole rim; between the two, by how
//! dark what it meets reads, so that the camera noise does not flip a pixel from one to the
//! other (with a hard threshold the camera estimate's reprojection residual was 0.040 px,
//! now 0.033, against 0.023 before any of this). In the envelope's frames this
//! halves the pull (0.07 → 0.02–0.05 px); what is left comes from pixels the marker grazes by
//! under 30 % over the stylus, which read within the noise band of the table.

use nalgebra::Vector2;

use super::PixelBox;

/// How far below the background a pixel beside the marker must read to be taken for something
/// darker than the table, grey levels: five times the camera noise (σ = 2), well short of
/// the stylus's 25.
pub const DARKER_BY: f64 = 10.0;

/// A labelled image and the frame's background level.
pub(super) struct Frame<'a> {
    pub pixels: &'a [u8],
    pub labels: &'a [u32],
    pub width: usize,
    pub height: usize,
    pub background: f64,
}

impl Frame<'_> {
    fn level(&self, x: usize, y: usize) -> f64 {
        f64::from(self.pixels[y * self.width + x])
    }

    fn label(&self, x: usize, y: usize) -> u32 {
        self.labels[y * self.width + x]
    }

    /// The pixels within `grow` of `bbox`, clipped to the image.
    fn around(&self, bbox: &PixelBox, grow: usize) -> impl Iterator<Item = (usize, usize)> {
        let (x0, y0) = (
            bbox.x_min.saturating_sub(grow),
            bbox.y_min.saturating_sub(grow),
        );
        let x1 = (bbox.x_max + grow).min(self.width - 1);
        let y1 = (bbox.y_max + grow).min(self.height - 1);
        (y0..=y1).flat_map(move |y| (x0..=x1).map(move |x| (x, y)))
    }

    /// The 8-neighbours of `(x, y)` (and itself), clipped to the image.
    fn neighbours(&self, x: usize, y: usize) -> impl Iterator<Item = (usize, usize)> {
        let (x0, x1) = (x.saturating_sub(1), (x + 1).min(self.width - 1));
        let (y0, y1) = (y.saturating_sub(1), (y + 1).min(self.height - 1));
        (y0..=y1).flat_map(move |ny| (x0..=x1).map(move |nx| (nx, ny)))
    }

    /// A background pixel darker than the table by [`DARKER_BY`].
    fn darker(&self, x: usize, y: usize) -> bool {
        self.label(x, y) == 0 && self.level(x, y) < self.background - DARKER_BY
    }

    /// How dark `level` reads against the table, 0 to 1: 0 within half of [`DARKER_BY`] of it,
    /// 1 from one and a half below, linear between (a hard threshold let the camera noise
    /// flip a pixel from one background to the other frame by frame).
    fn darkness(&self, level: f64) -> f64 {
        ((self.background - 0.5 * DARKER_BY - level) / DARKER_BY).clamp(0.0, 1.0)
    }

    /// How far what the marker meets at `(x, y)` — in the pixel besides the marker — is
    /// darker than the table, 0 (the table) to 1 (the darker level): a pixel reading below the
    /// table by its own [`Self::darkness`] (mostly stylus); one reading above it (partly
    /// marker) by the darkest of its 4-neighbours outside the marker's mask, fully from
    /// [`DARKER_BY`] above the table, not at all at the table's level (a table pixel beside
    /// the stylus must weigh nothing; one the marker grazes over the stylus by under 30 %
    /// then reads as table still).
    fn meets_darker(&self, x: usize, y: usize, label: u32) -> f64 {
        let (level, b) = (self.level(x, y), self.background);
        if level < b {
            return self.darkness(level);
        }
        let four = [
            (x.wrapping_sub(1), y),
            (x + 1, y),
            (x, y.wrapping_sub(1)),
            (x, y + 1),
        ];
        let beside = four
            .iter()
            .filter(|&&(nx, ny)| nx < self.width && ny < self.height)
            .filter(|&&(nx, ny)| self.label(nx, ny) != label && self.label(nx, ny) == 0)
            .map(|&(nx, ny)| self.darkness(self.level(nx, ny)))
            .fold(0.0, f64::max);
        beside * ((level - b) / DARKER_BY).clamp(0.0, 1.0)
    }
}

/// The centroid of the bright blob `label` (box `bbox`) over its mask and one-pixel rim, each
/// pixel weighed against its local background; `None` when nothing darker than the table lies
/// beside it (the moments' centroid is then exact), or when the weights do not make a blob.
pub(super) fn bright_centroid(frame: &Frame, label: u32, bbox: &PixelBox) -> Option<Vector2<f64>> {
    let b = frame.background;
    let in_mask = |x: usize, y: usize| frame.label(x, y) == label;
    let touches_mask = |x: usize, y: usize| frame.neighbours(x, y).any(|(nx, ny)| in_mask(nx, ny));
    // The darker level beside the marker: the mean of the darker pixels near it that it does
    // not touch (pure stylus); the darkest one if it touches all of them.
    let (mut sum, mut n, mut darkest) = (0.0, 0.0, f64::INFINITY);
    let mut peak = f64::NEG_INFINITY;
    for (x, y) in frame.around(bbox, 2) {
        if in_mask(x, y) {
            peak = peak.max(frame.level(x, y));
        } else if frame.darker(x, y) {
            darkest = darkest.min(frame.level(x, y));
            if !touches_mask(x, y) {
                sum += frame.level(x, y);
                n += 1.0;
            }
        }
    }
    if !darkest.is_finite() || peak <= b {
        return None;
    }
    let beside = if n > 0.0 { sum / n } else { darkest };
    let scale = (peak - b) / (peak - beside);
    let (mut mass, mut mx, mut my) = (0.0, 0.0, 0.0);
    for (x, y) in frame.around(bbox, 1) {
        let mask = in_mask(x, y);
        if !mask && (frame.label(x, y) != 0 || !touches_mask(x, y)) {
            continue;
        }
        let level = frame.level(x, y);
        let darker = frame.meets_darker(x, y, label);
        let w = darker * (level - beside) * scale + (1.0 - darker) * (level - b);
        mass += w;
        mx += w * x as f64;
        my += w * y as f64;
    }
    (mass > 0.0).then(|| Vector2::new(mx / mass, my / mass))
}

#[cfg(test)]
mod tests {
    use super::*;

    const W: usize = 24;
    const TABLE: f64 = 150.0;
    const MARKER: f64 = 250.0;
    const STYLUS: f64 = 125.0;

    /// A `W × W` frame of a disk of `radius` at `centre` over the table, a bar `stylus_width`
    /// wide running from the centre towards +x behind it, 16×16 samples a pixel, no noise; the
    /// disk's pixels above the bright threshold labelled 1.
    fn scene(
        centre: Vector2<f64>,
        radius: f64,
        stylus_width: f64,
    ) -> (Vec<u8>, Vec<u32>, PixelBox) {
        let n = 16;
        let mut pixels = vec![0u8; W * W];
        let mut labels = vec![0u32; W * W];
        let mut bbox = PixelBox {
            x_min: usize::MAX,
            y_min: usize::MAX,
            x_max: 0,
            y_max: 0,
        };
        for y in 0..W {
            for x in 0..W {
                let mut sum = 0.0;
                for j in 0..n {
                    for i in 0..n {
                        let p = Vector2::new(
                            x as f64 - 0.5 + (i as f64 + 0.5) / n as f64,
                            y as f64 - 0.5 + (j as f64 + 0.5) / n as f64,
                        );
                        let d = p - centre;
                        sum += if d.norm() <= radius {
                            MARKER
                        } else if d.x > 0.0 && d.y.abs() <= 0.5 * stylus_width {
                            STYLUS
                        } else {
                            TABLE
                        };
                    }
                }
                let level = (sum / (n * n) as f64).round();
                pixels[y * W + x] = level as u8;
                if level > TABLE + 40.0 {
                    labels[y * W + x] = 1;
                    bbox.x_min = bbox.x_min.min(x);
                    bbox.y_min = bbox.y_min.min(y);
                    bbox.x_max = bbox.x_max.max(x);
                    bbox.y_max = bbox.y_max.max(y);
                }
            }
        }
        (pixels, labels, bbox)
    }

    /// A `W × W` frame over the table.
    fn frame_of<'a>(pixels: &'a [u8], labels: &'a [u32]) -> Frame<'a> {
        Frame {
            pixels,
            labels,
            width: W,
            height: W,
            background: TABLE,
        }
    }

    /// The plain centroid of `moments.rs`: `w = I − b` over the mask and the rim pixels above
    /// the table.
    fn plain_centroid(pixels: &[u8], labels: &[u32]) -> Vector2<f64> {
        let frame = frame_of(pixels, labels);
        let (mut m, mut mx, mut my) = (0.0, 0.0, 0.0);
        for y in 0..W {
            for x in 0..W {
                let w = frame.level(x, y) - TABLE;
                let take = labels[y * W + x] == 1
                    || (w > 0.0 && frame.neighbours(x, y).any(|(a, b)| labels[b * W + a] == 1));
                if take {
                    m += w;
                    mx += w * x as f64;
                    my += w * y as f64;
                }
            }
        }
        Vector2::new(mx / m, my / m)
    }

    #[test]
    fn a_marker_on_a_darker_stylus_is_pulled_off_less_than_by_the_plain_centroid() {
        let (mut plain_mean, mut local_mean) = (0.0, 0.0);
        let (mut plain_worst, mut local_worst): (f64, f64) = (0.0, 0.0);
        for k in 0..25 {
            // Sub-pixel positions over a pixel, a 4.6 px marker on a 3 px stylus along +x.
            let centre = Vector2::new(11.0 + 0.2 * (k % 5) as f64, 11.0 + 0.2 * (k / 5) as f64);
            let (pixels, labels, bbox) = scene(centre, 2.3, 3.0);
            let frame = frame_of(&pixels, &labels);
            let plain = plain_centroid(&pixels, &labels) - centre;
            let local = bright_centroid(&frame, 1, &bbox).expect("a stylus beside it") - centre;
            plain_mean += plain.x / 25.0;
            local_mean += local.x / 25.0;
            plain_worst = plain_worst.max(plain.norm());
            local_worst = local_worst.max(local.norm());
        }
        // Measured: the plain centroid 0.043 px away from the stylus on average (0.070 at
        // worst), the local background's 0.017 (0.061): pixels the marker grazes by under 30 %
        // over the stylus read as table still.
        assert!(
            plain_mean < -0.04,
            "plain centroid {plain_mean:.4} px along the stylus"
        );
        assert!(
            local_mean.abs() < 0.025,
            "local-background centroid {local_mean:.4} px along it"
        );
        assert!(
            local_worst <= plain_worst,
            "worst {local_worst:.4} px vs plain {plain_worst:.4}"
        );
    }

    #[test]
    fn nothing_darker_beside_the_marker_leaves_the_plain_centroid() {
        let (pixels, labels, bbox) = scene(Vector2::new(11.3, 10.8), 2.3, 0.0);
        let frame = frame_of(&pixels, &labels);
        assert_eq!(bright_centroid(&frame, 1, &bbox), None);
        // At the image's corner, clipped, the same.
        let (pixels, labels, bbox) = scene(Vector2::new(0.6, 0.4), 2.3, 0.0);
        let frame = frame_of(&pixels, &labels);
        assert_eq!(bright_centroid(&frame, 1, &bbox), None);
    }
}
