//! Choosing among the minima of the multi-start (SPEC §4 "Camera estimation"): the best is the
//! lowest RMS; the estimate is rejected when a distinct second minimum explains the data almost
//! as well ("residual < 1 px" alone proves nothing: a false minimum at ≈ 30° had 0.22–0.30 px
//! against 0.10 px at the truth).

use super::CalibrationError;
use crate::camera::CameraPose;

/// Minima whose rotations are closer than this (deg) are the same minimum.
pub(super) const DISTINCT_DEG: f64 = 1.0;
/// A distinct runner-up within this factor of the best residual rejects the estimate.
pub(super) const FALSE_MINIMUM_RATIO: f64 = 2.0;
/// Residual floor (px) for the ratio test. Measured centroids are never better than a few
/// hundredths of a pixel, so exact (simulated, noise-free) data with a best residual ≈ 0 must not
/// make every other minimum look infinitely worse: the test is
/// `runner-up < 2 · max(best, 0.05 px)`.
pub(super) const RESIDUAL_FLOOR_PX: f64 = 0.05;

/// A converged LM result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Minimum {
    pub pose: CameraPose,
    pub rms_px: f64,
    pub iterations: usize,
}

/// The best minimum and the RMS of the best distinct runner-up, or `FalseMinimum` when that
/// runner-up is within [`FALSE_MINIMUM_RATIO`] of the (floored) best; `None` when `minima` is
/// empty.
pub(super) fn select(
    minima: &[Minimum],
) -> Option<Result<(Minimum, Option<f64>), CalibrationError>> {
    let best = *minima.iter().min_by(|a, b| a.rms_px.total_cmp(&b.rms_px))?;
    let runner_up = minima
        .iter()
        .filter(|m| m.pose.rotation_error_deg(&best.pose) > DISTINCT_DEG)
        .map(|m| m.rms_px)
        .min_by(f64::total_cmp);
    Some(match runner_up {
        Some(r) if r < FALSE_MINIMUM_RATIO * best.rms_px.max(RESIDUAL_FLOOR_PX) => {
            Err(CalibrationError::FalseMinimum {
                best_px: best.rms_px,
                runner_up_px: r,
            })
        }
        _ => Ok((best, runner_up)),
    })
}

#[cfg(test)]
mod tests {
    use nalgebra::{Rotation3, Vector3};

    use super::*;

    fn minimum(angle_deg: f64, rms_px: f64) -> Minimum {
        let rotation = Rotation3::from_scaled_axis(Vector3::new(angle_deg.to_radians(), 0.0, 0.0))
            .into_inner();
        Minimum {
            pose: CameraPose {
                rotation,
                translation: Vector3::new(0.0, 0.0, 2.0),
            },
            rms_px,
            iterations: 5,
        }
    }

    #[test]
    fn a_distinct_runner_up_within_twice_the_best_is_a_false_minimum() {
        let found = select(&[minimum(30.0, 0.15), minimum(0.0, 0.10)]).unwrap();
        assert_eq!(
            found,
            Err(CalibrationError::FalseMinimum {
                best_px: 0.10,
                runner_up_px: 0.15
            })
        );
    }

    #[test]
    fn the_spec_false_minimum_at_more_than_twice_the_best_is_outvoted_by_the_truth() {
        let (best, runner_up) = select(&[minimum(30.0, 0.22), minimum(0.0, 0.10)])
            .unwrap()
            .unwrap();
        assert_eq!(best.rms_px, 0.10);
        assert_eq!(runner_up, Some(0.22));
    }

    #[test]
    fn minima_within_one_degree_are_the_same_minimum() {
        let (best, runner_up) = select(&[minimum(0.5, 0.11), minimum(0.0, 0.10)])
            .unwrap()
            .unwrap();
        assert_eq!(best.rms_px, 0.10);
        assert_eq!(runner_up, None);
    }

    #[test]
    fn exact_data_compares_against_the_residual_floor() {
        assert!(matches!(
            select(&[minimum(0.0, 1e-12), minimum(40.0, 0.08)]),
            Some(Err(CalibrationError::FalseMinimum { .. }))
        ));
        let (best, runner_up) = select(&[minimum(0.0, 1e-12), minimum(40.0, 0.3)])
            .unwrap()
            .unwrap();
        assert_eq!(best.rms_px, 1e-12);
        assert_eq!(runner_up, Some(0.3));
    }

    #[test]
    fn no_minima_selects_nothing() {
        assert!(select(&[]).is_none());
    }
}
