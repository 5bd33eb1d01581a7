//! The disturbance observer of a model trusted only to a fraction (issue 9): `d̂` integrates the
//! model residual, the velocity observer predicts with it and the law cancels it, `τ −= d̂`.

use visforce_model::JointVector;

use super::force_loop::NormalTerms;

/// Time constant of the disturbance observer, s.
pub(super) const DISTURBANCE_TIME_CONSTANT_S: f64 = 0.1;

/// The observer's state: the model error found so far, N·m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct DisturbanceObserver {
    estimate: JointVector,
}

impl Default for DisturbanceObserver {
    fn default() -> Self {
        Self {
            estimate: JointVector::zeros(),
        }
    }
}

impl DisturbanceObserver {
    /// One step, `d̂ += τ_r dt/T` with `τ_r` the residual the model leaves. While pressing,
    /// the part of the residual a normal force at the tip would explain,
    /// `J_vᵀn (nᵀJ_v D⁻¹ τ_r)/Φ`, is the contact estimate's error, not the model's, and is left
    /// out.
    pub fn learn(&mut self, residual: &JointVector, pressing: Option<&NormalTerms>, dt: f64) {
        let mut residual = *residual;
        if let Some(normal) = pressing {
            let normal_force = normal.w.dot(&residual) / normal.phi;
            residual -= normal.jv_t_n * normal_force;
        }
        self.estimate += residual * (dt / DISTURBANCE_TIME_CONSTANT_S);
    }

    /// `d̂`, N·m.
    pub fn estimate(&self) -> &JointVector {
        &self.estimate
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector6;

    use super::*;

    #[test]
    fn a_constant_model_error_is_learnt_with_the_observers_time_constant() {
        // The residual the arm shows is what d̂ has not yet learnt: τ_r = e − d̂, a first-order
        // lag of time constant T.
        let error = JointVector::from_column_slice(&[1.0, -2.0, 0.5, 0.0, 0.1, 0.0, 0.0]);
        let mut d = DisturbanceObserver::default();
        let dt = 1e-3;
        let steps = (DISTURBANCE_TIME_CONSTANT_S / dt).round() as usize;
        for _ in 0..steps {
            let residual = error - d.estimate();
            d.learn(&residual, None, dt);
        }
        // One time constant: 1 − e⁻¹ of the error (the discrete lag, to its rounding).
        let expected = 1.0 - (1.0 - dt / DISTURBANCE_TIME_CONSTANT_S).powi(steps as i32);
        assert!((d.estimate() - error * expected).amax() < 1e-12);
        assert!((expected - (1.0 - (-1.0f64).exp())).abs() < 2e-3);
        for _ in 0..20 * steps {
            let residual = error - d.estimate();
            d.learn(&residual, None, dt);
        }
        assert!((d.estimate() - error).amax() < 1e-8);
    }

    #[test]
    fn pressing_leaves_out_what_a_normal_force_at_the_tip_would_explain() {
        // D = I: w = J_vᵀn, Φ = |J_vᵀn|². A residual along J_vᵀn is all contact error.
        let jv_t_n = JointVector::from_column_slice(&[0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0]);
        let normal = NormalTerms {
            jv_t_n,
            w: jv_t_n,
            m_t: Vector6::zeros(),
            phi: jv_t_n.norm_squared(),
        };
        let mut d = DisturbanceObserver::default();
        d.learn(&(jv_t_n * 3.0), Some(&normal), 0.1);
        assert!(d.estimate().amax() < 1e-15, "{}", d.estimate());
        // A residual across it is learnt in full.
        let across = JointVector::from_column_slice(&[1.0, 0.5, -0.5, 0.0, 0.0, 0.0, 0.0]);
        d.learn(&across, Some(&normal), 0.1);
        assert!((d.estimate() - across).amax() < 1e-15);
    }
}
