//! Surface stiffness from making contact (SPEC §3): a running least-squares line
//! `λ ≈ k·d + c` of the measured contact force against the tip's travel into the surface since
//! the first touch. The travel is the integral of the estimated tip velocity along `−n̂`, which
//! is smoother than differencing encoder positions, so a usable estimate exists within a few
//! milliseconds of touching even a stiff surface — early enough to set the force-loop gains
//! before the contact can bounce. The intercept absorbs the unknown onset and the damping
//! force at touch. The estimate is frozen at the end of the first force ramp.
//!
//! While tracking, a second fit of the same line with exponential forgetting (time constant
//! [`TRACKING_MEMORY_S`]) follows a surface whose stiffness changes: it replaces the estimate
//! when the window's travel spreads enough ([`TRACKING_MIN_SPREAD`]) and force and travel are
//! well correlated ([`TRACKING_MIN_R2`]) — during the change itself the force loop holds λ
//! while the tip moves, the correlation is poor, and nothing is taken; as the loop settles on
//! the new surface, force and travel move together along its stiffness.

use nalgebra::Vector3;

/// Samples needed before the running estimate is used.
const MIN_SAMPLES: f64 = 5.0;
/// Travel needed before the running estimate is used, m.
const MIN_SPAN: f64 = 2e-6;
/// Bounds of a plausible estimate, N/m.
const RANGE: (f64, f64) = (1e2, 1e7);
/// Memory of the tracking fit, s.
pub const TRACKING_MEMORY_S: f64 = 0.15;
/// Spread (standard deviation) of the travel in the tracking window needed to use it, m.
pub const TRACKING_MIN_SPREAD: f64 = 2e-5;
/// Squared correlation of force and travel needed to use the tracking window (the damping
/// force, a quarter period out of phase in a ringing settle, keeps it below 0.8 on metal).
pub const TRACKING_MIN_R2: f64 = 0.7;

/// Running least-squares fit `λ ≈ k·d + c`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessEstimator {
    depth: f64,
    sums: [f64; 5],
    frozen: Option<f64>,
    /// The tracking fit's forgetting sums `(w, Σd, Σλ, Σd², Σdλ, Σλ²)` and its latest estimate.
    tracking: [f64; 6],
    tracked: Option<f64>,
}

impl StiffnessEstimator {
    /// An empty estimator.
    pub fn new() -> Self {
        Self {
            depth: 0.0,
            sums: [0.0; 5],
            frozen: None,
            tracking: [0.0; 6],
            tracked: None,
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

    /// Adds one tick of tracking (after the first ramp): the forgetting fit, which replaces the
    /// estimate when its window is informative.
    pub fn track(&mut self, lambda: f64, velocity: &Vector3<f64>, normal: &Vector3<f64>, dt: f64) {
        if self.frozen.is_none() {
            return;
        }
        self.depth += -normal.dot(velocity) * dt;
        let forget = (-dt / TRACKING_MEMORY_S).exp();
        let d = self.depth;
        let s = &mut self.tracking;
        for (sum, x) in s
            .iter_mut()
            .zip([1.0, d, lambda, d * d, d * lambda, lambda * lambda])
        {
            *sum = *sum * forget + x;
        }
        let [w, sx, sy, sxx, sxy, syy] = *s;
        let var_d = sxx / w - (sx / w).powi(2);
        let var_l = syy / w - (sy / w).powi(2);
        let cov = sxy / w - (sx / w) * (sy / w);
        if var_d <= TRACKING_MIN_SPREAD * TRACKING_MIN_SPREAD || var_l <= 0.0 {
            return;
        }
        let r2 = cov * cov / (var_d * var_l);
        let slope = cov / var_d;
        if r2 >= TRACKING_MIN_R2 && slope.is_finite() && slope > 0.0 {
            self.tracked = Some(slope.clamp(RANGE.0, RANGE.1));
        }
    }

    /// Freezes the estimate (end of the first ramp).
    pub fn finish(&mut self) {
        if self.frozen.is_none() {
            self.frozen = self.fit();
        }
    }

    /// The estimate: the running fit before the end of the first ramp, then the frozen one
    /// until the tracking fit has found a newer one.
    pub fn estimate(&self) -> Option<f64> {
        self.tracked.or(self.frozen).or_else(|| self.fit())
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
    fn the_tracking_fit_follows_a_stiffness_change_once_force_and_travel_move_together() {
        let n = Vector3::z();
        let dt = 1e-3;
        let mut est = StiffnessEstimator::new();
        for step in 0..400 {
            let depth = 2e-3 * dt * step as f64;
            est.add(5e3 * depth, &(-n * 2e-3), &n, dt);
        }
        est.finish();
        let first = est.estimate().unwrap();
        // Steady tracking: no travel, nothing learnt.
        for _ in 0..500 {
            est.track(3.0, &Vector3::zeros(), &n, dt);
        }
        assert_eq!(est.estimate(), Some(first));
        // The loop holds λ while the tip moves (the surface softening): poor correlation.
        for _ in 0..300 {
            est.track(3.0, &(-n * 1e-3), &n, dt);
        }
        assert_eq!(est.estimate(), Some(first));
        // Settling on the new surface: the tip presses on at 1 mm/s and the force follows
        // k = 1e3.
        let mut depth = 0.0;
        for _ in 0..600 {
            depth += 1e-3 * dt;
            est.track(3.0 + 1e3 * depth, &(-n * 1e-3), &n, dt);
        }
        let k = est.estimate().unwrap();
        // The forgotten phase still weighs a little (e^−4): within 10 %.
        assert!((k - 1e3).abs() < 100.0, "{k}");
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
