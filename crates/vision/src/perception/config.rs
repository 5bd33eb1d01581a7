//! The thresholds and expected marker sizes of blob detection, and the classification rule.

use super::{BlobClass, PerceptionError, Polarity};

/// Thresholds and the expected marker sizes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PerceptionConfig {
    /// `Δ_dark`, grey levels below the background for the dark mask (40: markers at ≈ 40 on a
    /// ≈ 150 background with ≈ 2 levels of noise — 20σ of margin, and ≈ 36 % coverage).
    pub dark_delta: f64,
    /// `Δ_bright`, grey levels above the background for the bright mask (40; the tool marker is
    /// ≈ 250).
    pub bright_delta: f64,
    /// Expected image diameter of a path marker, px (3.1: 8 mm at ≈ 2 m with f = 12.5 mm and
    /// 16 µm pixels).
    pub path_marker_diameter_px: f64,
    /// Expected image diameter of the tool marker, px (3.5; set it from the marker on the tool).
    pub tool_marker_diameter_px: f64,
    /// Fewer mask pixels than this × the expected area: a speck, [`BlobClass::Unknown`] (0.3).
    pub min_area_factor: f64,
    /// More mask pixels than this × the expected area: [`BlobClass::Merged`] (1.8).
    pub merged_area_factor: f64,
    /// More mask pixels than this × the expected area: [`BlobClass::Unknown`] (8).
    pub max_area_factor: f64,
    /// [`Blob::elongation`](super::Blob::elongation) above this on a blob of more than the
    /// expected area: [`BlobClass::Merged`] (1.5; a noisy single marker seen face-on stays below
    /// ≈ 1.15, two touching ones are ≈ 2 at twice the area). A marker seen at an angle θ off its
    /// surface's normal is as elongated, 1/cos θ (1.56 at 50°), but smaller, cos θ × the area:
    /// it stays a marker.
    pub max_elongation: f64,
    /// Blob capacity per frame (64); more components fail the frame with
    /// [`PerceptionError::TooManyBlobs`].
    pub max_blobs: usize,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            dark_delta: 40.0,
            bright_delta: 40.0,
            path_marker_diameter_px: 3.1,
            tool_marker_diameter_px: 3.5,
            min_area_factor: 0.3,
            merged_area_factor: 1.8,
            max_area_factor: 8.0,
            max_elongation: 1.5,
            max_blobs: 64,
        }
    }
}

impl PerceptionConfig {
    /// Expected mask area `π d²/4` of a marker of this polarity, px.
    pub fn expected_area_px(&self, polarity: Polarity) -> f64 {
        let d = match polarity {
            Polarity::Dark => self.path_marker_diameter_px,
            Polarity::Bright => self.tool_marker_diameter_px,
        };
        std::f64::consts::FRAC_PI_4 * d * d
    }

    /// The class of a blob of this polarity, mask pixel count and elongation.
    pub fn classify(&self, polarity: Polarity, pixel_count: usize, elongation: f64) -> BlobClass {
        let area = self.expected_area_px(polarity);
        let n = pixel_count as f64;
        if n < self.min_area_factor * area || n > self.max_area_factor * area {
            BlobClass::Unknown
        } else if n > self.merged_area_factor * area
            || elongation.is_nan()
            || (elongation > self.max_elongation && n > area)
        {
            BlobClass::Merged
        } else {
            match polarity {
                Polarity::Dark => BlobClass::PathMarker,
                Polarity::Bright => BlobClass::ToolMarker,
            }
        }
    }

    pub(super) fn validate(&self) -> Result<(), PerceptionError> {
        let check = |name, value: f64, ok: bool, requirement| {
            if ok && value.is_finite() {
                Ok(())
            } else {
                Err(PerceptionError::InvalidParameter {
                    name,
                    value,
                    requirement,
                })
            }
        };
        let level = "expected in (0, 255)";
        check(
            "dark_delta",
            self.dark_delta,
            self.dark_delta > 0.0 && self.dark_delta < 255.0,
            level,
        )?;
        check(
            "bright_delta",
            self.bright_delta,
            self.bright_delta > 0.0 && self.bright_delta < 255.0,
            level,
        )?;
        let positive = "expected > 0";
        check(
            "path_marker_diameter_px",
            self.path_marker_diameter_px,
            self.path_marker_diameter_px > 0.0,
            positive,
        )?;
        check(
            "tool_marker_diameter_px",
            self.tool_marker_diameter_px,
            self.tool_marker_diameter_px > 0.0,
            positive,
        )?;
        check(
            "min_area_factor",
            self.min_area_factor,
            self.min_area_factor >= 0.0,
            "expected ≥ 0",
        )?;
        check(
            "merged_area_factor",
            self.merged_area_factor,
            self.merged_area_factor > self.min_area_factor,
            "expected > min_area_factor",
        )?;
        check(
            "max_area_factor",
            self.max_area_factor,
            self.max_area_factor >= self.merged_area_factor,
            "expected ≥ merged_area_factor",
        )?;
        check(
            "max_elongation",
            self.max_elongation,
            self.max_elongation >= 1.0,
            "expected ≥ 1",
        )?;
        check(
            "max_blobs",
            self.max_blobs as f64,
            self.max_blobs >= 1,
            "expected ≥ 1",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_elongated_blob_is_merged_only_when_bigger_than_a_marker() {
        let config = PerceptionConfig::default();
        let area = config.expected_area_px(Polarity::Dark);
        let class = |n: f64, e| config.classify(Polarity::Dark, n.round() as usize, e);
        // Face-on, foreshortened to 0.6 (53° off the normal), and at the area limits.
        assert_eq!(class(area, 1.1), BlobClass::PathMarker);
        assert_eq!(class(0.6 * area, 1.0 / 0.6), BlobClass::PathMarker);
        assert_eq!(class(0.95 * area, 1.6), BlobClass::PathMarker);
        // Two markers: twice the area, or elongated and bigger than one.
        assert_eq!(class(2.0 * area, 2.0), BlobClass::Merged);
        assert_eq!(class(1.3 * area, 1.6), BlobClass::Merged);
        assert_eq!(class(1.3 * area, 1.2), BlobClass::PathMarker);
        assert_eq!(class(0.6 * area, f64::NAN), BlobClass::Merged);
        assert_eq!(class(0.2 * area, 1.0), BlobClass::Unknown);
        assert_eq!(
            config.classify(Polarity::Bright, 9, 1.7),
            BlobClass::ToolMarker
        );
    }
}
