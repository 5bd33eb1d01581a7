//! Surface stiffness from making contact (SPEC §3): a running least-squares line
//! `λ ≈ k·d + c` of the measured contact force against the tip's travel into the surface since
//! the first touch. The travel is the integral of the estimated tip velocity along `−n̂`, which
//! is smoother than differencing encoder positions, so a usable estimate exists within a few
//! milliseconds of touching even a stiff surface — early enough to set the force-loop gains
//! before the contact can bounce. The intercept absorbs the unknown onset and the damping
//! force at touch. The estimate is frozen at the end of the first force ramp.

use nalgebra::Vector3;

/// Samples needed before the running estimate is used.
const MIN_SAMPLES: f64 = 5.0;
/// Travel needed before the running estimate is used, m.
const MIN_SPAN: f64 = 2e-6;
/// Bounds of a plausible estimate, N/m.
const RANGE: (f64, f64) = (1e2, 1e7);

/// Running least-squares fit `λ ≈ k·d + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessEstimator {
    depth: f64,
    sums: [f64; 5],
    frozen: Option<f64>,
}

impl StiffnessEstimator {
    /// An empty estimator.
    pub fn new() -> Self {
        Self {
            depth: 0.0,
            sums: [0.0; 5],
            frozen: None,
        }
    }

    /// Adds one tick of contact: the force magnitude λ, the tip velocity and the normal.
    pub fn add(&mut self, lambda: f64, velocity: &Vector3<f64>, normal: &Vector3<f64>, dt: f64) {
        if self.frozen.is_some() {
            return;
        }
        self.depth += -normal.dot(velocity) * dt;
        let d = self.depth;
        let s = &mut self.sums;
        s[0] += 1.0;
        s[1] += d;
        s[2] += lambda;
        s[3] += d * d;
        s[4] += d * lambda;
    }

    fn fit(&self) -> Option<f64> {
        let [n, sx, sy, sxx, sxy] = self.sums;
        if n < MIN_SAMPLES {
            return None;
        }
        let denom = n * sxx - sx * sx;
        // Spread of the travel: √(denom)/n is its standard deviation.
        if denom <= (MIN_SPAN * n).powi(2) {
            return None;
        }
        let slope = (n * sxy - sx * sy) / denom;
        (slope.is_finite() && slope > 0.0).then(|| slope.clamp(RANGE.0, RANGE.1))
    }

    /// Freezes the estimate (end of the first ramp).
    pub fn finish(&mut self) {
        if self.frozen.is_none() {
            self.frozen = self.fit();
        }
    }

    /// The estimate: frozen after the first ramp, the running fit before it.
    pub fn estimate(&self) -> Option<f64> {
        self.frozen.or_else(|| self.fit())
    }

    /// Whether the estimate is final.
    pub fn is_final(&self) -> bool {
        self.frozen.is_some()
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
    fn recovers_the_slope_with_an_unknown_onset_and_a_damping_offset() {
        let n = Vector3::new(0.17, -0.3, 0.94).normalize();
        let mut est = StiffnessEstimator::new();
        let dt = 1e-3;
        let speed = 2e-3;
        let (k, b) = (5e3, 30.0);
        for step in 0..400 {
            let depth = 1e-5 + speed * dt * step as f64;
            let noise = if step % 2 == 0 { 0.01 } else { -0.01 };
            est.add(k * depth + b * speed + noise, &(-n * speed), &n, dt);
        }
        let running = est.estimate().unwrap();
        assert!((running - k).abs() < 0.02 * k, "{running}");
        est.finish();
        assert!(est.is_final());
        est.add(1e3, &(-n * 1.0), &n, dt);
        assert_eq!(est.estimate(), Some(running));
    }

    #[test]
    fn no_estimate_from_too_few_samples_or_no_travel() {
        let mut est = StiffnessEstimator::new();
        for _ in 0..3 {
            est.add(1.0, &Vector3::new(0.0, 0.0, -1e-3), &Vector3::z(), 1e-3);
        }
        assert_eq!(est.estimate(), None);
        let mut still = StiffnessEstimator::new();
        for _ in 0..100 {
            still.add(1.0, &Vector3::zeros(), &Vector3::z(), 1e-3);
        }
        assert_eq!(still.estimate(), None);
    }
}
