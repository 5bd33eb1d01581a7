//! What one sweep of [`super::Perception::detect`] gathers for each blob — its weighted moments
//! over the mask and over the one-pixel rim, apart — and the blob made from them.

use nalgebra::Vector2;

use super::config::PerceptionConfig;
use super::{Blob, PixelBox, Polarity};

/// Weighted sums `Σ w·(1, x, y, x², xy, y²)` with `w = I − b` (the sign of the polarity is
/// applied at the end, so a rim pixel met before its blob's first mask pixel needs no polarity).
#[derive(Debug, Clone, Copy)]
pub(super) struct Moments {
    mass: f64,
    x: f64,
    y: f64,
    xx: f64,
    xy: f64,
    yy: f64,
}

impl Moments {
    const ZERO: Moments = Moments {
        mass: 0.0,
        x: 0.0,
        y: 0.0,
        xx: 0.0,
        xy: 0.0,
        yy: 0.0,
    };

    pub(super) fn add(&mut self, w: f64, x: f64, y: f64) {
        self.mass += w;
        self.x += w * x;
        self.y += w * y;
        self.xx += w * x * x;
        self.xy += w * x * y;
        self.yy += w * y * y;
    }

    /// `sign·self + sign·other`.
    fn signed_sum(&self, other: &Moments, sign: f64) -> Moments {
        Moments {
            mass: sign * (self.mass + other.mass),
            x: sign * (self.x + other.x),
            y: sign * (self.y + other.y),
            xx: sign * (self.xx + other.xx),
            xy: sign * (self.xy + other.xy),
            yy: sign * (self.yy + other.yy),
        }
    }
}

/// What one sweep gathers for one blob: its mask pixels and its rim apart.
#[derive(Debug, Clone, Copy)]
pub(super) struct Accumulator {
    pub(super) polarity: Polarity,
    pub(super) pixel_count: usize,
    pub(super) bbox: PixelBox,
    pub(super) touches_border: bool,
    pub(super) touches_opposite: bool,
    pub(super) mask: Moments,
    /// Rim pixels brighter and darker than the background, apart: a blob uses only the rim on
    /// its own side (see [`Accumulator::finish`]).
    pub(super) rim_bright: Moments,
    pub(super) rim_dark: Moments,
}

impl Accumulator {
    pub(super) const EMPTY: Accumulator = Accumulator {
        polarity: Polarity::Dark,
        pixel_count: 0,
        bbox: PixelBox {
            x_min: usize::MAX,
            y_min: usize::MAX,
            x_max: 0,
            y_max: 0,
        },
        touches_border: false,
        touches_opposite: false,
        mask: Moments::ZERO,
        rim_bright: Moments::ZERO,
        rim_dark: Moments::ZERO,
    };

    /// The blob: centroid and second moments from mask + rim with `w = ±(I − b)`, unless the
    /// rim's signed weights cancel more than half the mask's (then the mask alone — never for a
    /// marker on a flat background, but it keeps the division safe: every mask pixel has
    /// `w > Δ > 0`).
    pub(super) fn finish(&self, config: &PerceptionConfig) -> Blob {
        let sign = match self.polarity {
            Polarity::Dark => -1.0,
            Polarity::Bright => 1.0,
        };
        let mask = self.mask.signed_sum(&Moments::ZERO, sign);
        // Only rim pixels on the blob's own side of the background count: a rim pixel on the
        // other side is not marker but something else next to it — the stylus beside the
        // bright tool marker, at 25 grey levels below the table, pulled the centroid 0.1 px
        // away from it with signed weights. Untouched rim pixels then add |noise|/2 on average
        // all round the blob, which does not move its centroid.
        let rim = match self.polarity {
            Polarity::Dark => &self.rim_dark,
            Polarity::Bright => &self.rim_bright,
        };
        let total = self.mask.signed_sum(rim, sign);
        let m = if total.mass >= 0.5 * mask.mass {
            total
        } else {
            mask
        };
        let (cx, cy) = (m.x / m.mass, m.y / m.mass);
        let sxx = m.xx / m.mass - cx * cx;
        let sxy = m.xy / m.mass - cx * cy;
        let syy = m.yy / m.mass - cy * cy;
        let mean = 0.5 * (sxx + syy);
        let spread = (0.25 * (sxx - syy).powi(2) + sxy * sxy).sqrt();
        let (major, minor) = (mean + spread, mean - spread);
        let elongation = if minor > 1e-9 {
            (major / minor).sqrt()
        } else {
            f64::INFINITY
        };
        Blob {
            polarity: self.polarity,
            class: config.classify(self.polarity, self.pixel_count, elongation),
            pixel_count: self.pixel_count,
            centroid: Vector2::new(cx, cy),
            mass: m.mass,
            bbox: self.bbox,
            elongation,
            touches_border: self.touches_border,
            touches_opposite: self.touches_opposite,
        }
    }
}
