//! Joint velocity from encoder angles (the controller never sees the true `q̇`, SPEC §1).

use visforce_model::JointVector;

/// Which estimator turns encoder counts into `q̇`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum VelocityMethod {
    /// Backward difference through a first-order low-pass (cut-off `bandwidth`).
    FilteredDifference,
    /// Model-based observer: predicts with the known torques and the measured contact force
    /// through `D⁻¹`, corrects with the encoder (α–β gains from `bandwidth`).
    Observer,
}

/// Joint velocity estimator state.
#[derive(Debug, Clone, PartialEq)]
pub struct VelocityEstimator {
    method: VelocityMethod,
    bandwidth: f64,
    q: JointVector,
    qd: JointVector,
    initialised: bool,
    /// The last correction's `q_meas − q̂⁻` (reading minus prediction).
    innovation: JointVector,
}

impl VelocityEstimator {
    /// An estimator with bandwidth `bandwidth` rad/s.
    pub fn new(method: VelocityMethod, bandwidth: f64) -> Self {
        Self {
            method,
            bandwidth,
            q: JointVector::zeros(),
            qd: JointVector::zeros(),
            initialised: false,
            innovation: JointVector::zeros(),
        }
    }

    /// The method in use.
    pub fn method(&self) -> VelocityMethod {
        self.method
    }

    /// The joint angles expected at the next reading, `dt` s after the last one: the observer's
    /// prediction, or the last reading extrapolated with the filtered rate; `None` before the
    /// first reading.
    pub fn predicted(&self, dt: f64) -> Option<JointVector> {
        if !self.initialised {
            return None;
        }
        Some(match self.method {
            VelocityMethod::Observer => self.q,
            VelocityMethod::FilteredDifference => self.q + self.qd * dt,
        })
    }

    /// The last correction's innovation `q_meas − q̂⁻` (zero before the second reading). For
    /// the observer, a constant unmodelled acceleration `a` gives an innovation of `a/ω²`
    /// (the α–β error dynamics' steady state), which is what the joint monitor reads.
    pub fn innovation(&self) -> &JointVector {
        &self.innovation
    }

    /// The observer bandwidth ω, rad/s.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth
    }

    /// Corrects with the encoder reading `q_meas` taken `dt` s after the last call; returns
    /// `(q̂, q̇̂)`. For the observer, [`Self::predict`] must have been called in between.
    pub fn correct(&mut self, q_meas: &JointVector, dt: f64) -> (JointVector, JointVector) {
        if !self.initialised {
            self.q = *q_meas;
            self.qd = JointVector::zeros();
            self.initialised = true;
            return (self.q, self.qd);
        }
        self.innovation = match self.method {
            VelocityMethod::Observer => q_meas - self.q,
            VelocityMethod::FilteredDifference => q_meas - (self.q + self.qd * dt),
        };
        match self.method {
            VelocityMethod::FilteredDifference => {
                let raw = (q_meas - self.q) / dt;
                let a = 1.0 - (-self.bandwidth * dt).exp();
                self.qd += (raw - self.qd) * a;
                self.q = *q_meas;
            }
            VelocityMethod::Observer => {
                // α–β correction of the prediction: poles of the error dynamics at −ω (double).
                let w = self.bandwidth * dt;
                let innovation = q_meas - self.q;
                self.q += innovation * (2.0 * w).min(1.0);
                self.qd += innovation * (w * w / dt);
            }
        }
        (self.q, self.qd)
    }

    /// Observer prediction over `dt` with the model's acceleration `q̈ = D⁻¹(τ + Jᵀf − c − p)`
    /// (semi-implicit Euler). A no-op for the filtered difference.
    pub fn predict(&mut self, qdd: &JointVector, dt: f64) {
        if self.method == VelocityMethod::Observer && self.initialised {
            self.qd += qdd * dt;
            self.q += self.qd * dt;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quantise(q: &JointVector, res: f64) -> JointVector {
        q.map(|x| (x / res).round() * res)
    }

    /// RMS error of the estimate on a sinusoid with 1e-4 rad quantisation.
    fn rms_error(method: VelocityMethod) -> f64 {
        let mut est = VelocityEstimator::new(method, 100.0);
        let (dt, w) = (0.001, 2.0);
        let mut sum = 0.0;
        let mut n = 0;
        for k in 0..3000 {
            let t = k as f64 * dt;
            let q = JointVector::repeat((w * t).sin() * 0.3);
            let qd_true = (w * t).cos() * 0.3 * w;
            let qdd = JointVector::repeat(-(w * t).sin() * 0.3 * w * w);
            let (_, qd) = est.correct(&quantise(&q, 1e-4), dt);
            est.predict(&qdd, dt);
            if k > 500 {
                sum += (qd[0] - qd_true).powi(2);
                n += 1;
            }
        }
        (sum / n as f64).sqrt()
    }

    #[test]
    fn a_constant_unmodelled_acceleration_shows_as_an_innovation_of_a_over_omega_squared() {
        let (omega, dt, a) = (100.0, 0.001, 2.0);
        let mut est = VelocityEstimator::new(VelocityMethod::Observer, omega);
        let (mut q, mut qd) = (0.0, 0.0);
        for _ in 0..2000 {
            est.correct(&JointVector::repeat(q), dt);
            // The model predicts no acceleration; the joint accelerates at `a`.
            est.predict(&JointVector::zeros(), dt);
            qd += a * dt;
            q += qd * dt;
        }
        let expected = a / (omega * omega);
        let got = est.innovation()[0];
        assert!(
            (got - expected).abs() < 1e-3 * expected,
            "{got} vs {expected}"
        );
        assert_eq!(est.predicted(dt).map(|p| p[0]), Some(est.q[0]));
    }

    #[test]
    fn observer_with_the_true_model_beats_the_filtered_difference_on_coarse_encoders() {
        let diff = rms_error(VelocityMethod::FilteredDifference);
        let obs = rms_error(VelocityMethod::Observer);
        assert!(obs < 0.5 * diff, "observer {obs} vs difference {diff}");
        assert!(diff < 0.05, "{diff}");
    }
}
