//! Small discrete filters used by the force sensing (allocation-free, `Copy`).

use nalgebra::Vector3;

/// First-order low-pass `ẏ = (x − y)/τ`, exact discretisation for a held input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LowPass3 {
    time_constant: f64,
    value: Option<Vector3<f64>>,
}

impl LowPass3 {
    /// A filter with time constant `time_constant` s (0 passes the input through).
    pub fn new(time_constant: f64) -> Self {
        Self {
            time_constant,
            value: None,
        }
    }

    /// Feeds `x` held for `dt` s; returns the filtered value (the first sample initialises it).
    pub fn update(&mut self, x: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        let y = match self.value {
            None => *x,
            Some(y) if self.time_constant > 0.0 => {
                let a = 1.0 - (-dt / self.time_constant).exp();
                y + (x - y) * a
            }
            Some(_) => *x,
        };
        self.value = Some(y);
        y
    }

    /// The current output (zero before the first sample).
    pub fn value(&self) -> Vector3<f64> {
        self.value.unwrap_or_else(Vector3::zeros)
    }
}

/// Critically damped second-order filter `ÿ = ω²(x − y) − 2ωẏ` on a 3-vector, giving the
/// filtered value and its derivative (SPEC §3, the normal filter with `ω_c = 20 rad/s`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrder3 {
    omega: f64,
    value: Vector3<f64>,
    rate: Vector3<f64>,
}

impl SecondOrder3 {
    /// A filter of bandwidth `omega` rad/s resting at `initial`.
    pub fn new(omega: f64, initial: Vector3<f64>) -> Self {
        Self {
            omega,
            value: initial,
            rate: Vector3::zeros(),
        }
    }

    /// Restarts the filter at rest at `value`.
    pub fn reset(&mut self, value: Vector3<f64>) {
        self.value = value;
        self.rate = Vector3::zeros();
    }

    /// Advances by `dt` with input `x` (semi-implicit Euler, stable for `ω dt < 1`).
    pub fn update(&mut self, x: &Vector3<f64>, dt: f64) {
        let w = self.omega;
        let accel = (x - self.value) * (w * w) - self.rate * (2.0 * w);
        self.rate += accel * dt;
        self.value += self.rate * dt;
    }

    /// Filtered value.
    pub fn value(&self) -> Vector3<f64> {
        self.value
    }

    /// Derivative of the filtered value.
    pub fn rate(&self) -> Vector3<f64> {
        self.rate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn low_pass_reaches_63_percent_after_one_time_constant() {
        let mut f = LowPass3::new(0.005);
        f.update(&Vector3::zeros(), 0.001);
        let mut y = Vector3::zeros();
        for _ in 0..5 {
            y = f.update(&Vector3::x(), 0.001);
        }
        assert!((y.x - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{}", y.x);
    }

    #[test]
    fn second_order_settles_without_overshoot_and_rate_tracks_a_ramp() {
        let mut f = SecondOrder3::new(20.0, Vector3::zeros());
        let mut peak: f64 = 0.0;
        for _ in 0..2000 {
            f.update(&Vector3::x(), 0.001);
            peak = peak.max(f.value().x);
        }
        assert!((f.value().x - 1.0).abs() < 1e-6);
        assert!(peak <= 1.0 + 1e-3, "overshoot {peak}");
        let mut g = SecondOrder3::new(20.0, Vector3::zeros());
        for k in 0..3000 {
            g.update(&(Vector3::x() * (k as f64 * 0.001 * 0.5)), 0.001);
        }
        assert!((g.rate().x - 0.5).abs() < 1e-3, "{}", g.rate().x);
    }
}
