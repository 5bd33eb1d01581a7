//! Surface stiffness from the approach (SPEC §3): a least-squares line of the measured force
//! against the penetration along the approach direction since the first touch.

use nalgebra::Vector3;

use crate::force::ContactEstimate;

/// Force below which the surface is not yet considered touched, N.
const TOUCH_FORCE: f64 = 0.2;

/// Running least-squares fit `λ ≈ k·d + c` over the approach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessEstimator {
    direction: Vector3<f64>,
    origin: Option<Vector3<f64>>,
    sums: [f64; 5],
    estimate: Option<f64>,
}

impl StiffnessEstimator {
    /// An estimator for an approach along `direction` (unit).
    pub fn new(direction: Vector3<f64>) -> Self {
        Self {
            direction,
            origin: None,
            sums: [0.0; 5],
            estimate: None,
        }
    }

    /// Adds a sample: tip position and the contact estimate.
    pub fn add(&mut self, tip: &Vector3<f64>, contact: &ContactEstimate) {
        if self.estimate.is_some() {
            return;
        }
        let force = contact.force.norm();
        if force < TOUCH_FORCE {
            return;
        }
        let origin = *self.origin.get_or_insert(*tip);
        let depth = (tip - origin).dot(&self.direction);
        let s = &mut self.sums;
        s[0] += 1.0;
        s[1] += depth;
        s[2] += force;
        s[3] += depth * depth;
        s[4] += depth * force;
    }

    /// Closes the fit; the estimate is kept only if the slope is positive and well defined.
    pub fn finish(&mut self) {
        if self.estimate.is_some() {
            return;
        }
        let [n, sx, sy, sxx, sxy] = self.sums;
        let denom = n * sxx - sx * sx;
        if n >= 10.0 && denom > 1e-18 {
            let slope = (n * sxy - sx * sy) / denom;
            if slope.is_finite() && slope > 0.0 {
                self.estimate = Some(slope);
            }
        }
    }

    /// The estimated stiffness, N/m, once the approach has ended.
    pub fn estimate(&self) -> Option<f64> {
        self.estimate
    }
}
