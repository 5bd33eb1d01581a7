//! Surface stiffness from making contact (SPEC §3): a least-squares line `λ ≈ k·d + c` of the
//! measured force against the tip's displacement into the surface along the measured normal,
//! over the force ramp. The ramp is quasi-static (1 s smoothstep), so the damping force `b·δ̇`
//! stays small, and it spans 0.3–1.0 λ_d, a range the encoder noise cannot swamp even on metal
//! (≈ 70 µm there). The intercept absorbs the unknown contact onset.

use nalgebra::Vector3;

use crate::force::ContactEstimate;

/// Running least-squares fit `λ ≈ k·d + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessEstimator {
    origin: Option<Vector3<f64>>,
    sums: [f64; 5],
    estimate: Option<f64>,
}

impl StiffnessEstimator {
    /// An empty estimator.
    pub fn new() -> Self {
        Self {
            origin: None,
            sums: [0.0; 5],
            estimate: None,
        }
    }

    /// Adds a sample: tip position and the contact estimate (depth along `−n̂`).
    pub fn add(&mut self, tip: &Vector3<f64>, contact: &ContactEstimate) {
        if self.estimate.is_some() {
            return;
        }
        let force = contact.lambda;
        let origin = *self.origin.get_or_insert(*tip);
        let depth = -(tip - origin).dot(&contact.normal);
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

    /// The estimated stiffness, N/m, once the ramp has ended.
    pub fn estimate(&self) -> Option<f64> {
        self.estimate
    }
}

impl Default for StiffnessEstimator {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_the_slope_with_an_unknown_onset_and_noise() {
        let n = Vector3::new(0.17, -0.3, 0.94).normalize();
        let mut est = StiffnessEstimator::new();
        for k in 0..1000 {
            let depth = 2e-4 + 4e-4 * k as f64 / 1000.0;
            let wobble = if k % 2 == 0 { 3e-6 } else { -3e-6 };
            let tip = Vector3::new(0.6, 0.0, 0.2) - n * (depth + wobble);
            let contact = ContactEstimate {
                force: n * (5e3 * depth),
                normal: n,
                normal_rate: Vector3::zeros(),
                lambda: 5e3 * depth,
                moment_residual: 0.0,
            };
            est.add(&tip, &contact);
        }
        est.finish();
        let k = est.estimate().unwrap();
        assert!((k - 5e3).abs() < 100.0, "{k}");
    }
}
