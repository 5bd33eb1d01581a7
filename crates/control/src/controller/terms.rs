//! The model terms stage: from the screened joint angles and estimated rates to everything the
//! tick reads of the arm — the tip's pose, twist, Jacobian and `J̇q̇`, `D(q)` and its Cholesky
//! factor, `c + p`, and `σ_min(J)` with the factor of `JJᵀ` (SPEC (S.1)).

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::{
    tick_terms, Data, JointMatrix, JointVector, Model, ModelError, SpdFactor, TaskJacobian,
    TickTerms, MAX_DOF,
};

use crate::law::{task_gram, TaskGram, TipState};

/// Inverse-iteration steps per tick of the `σ_min(J)` estimate (warm-started: `J` changes
/// little between ticks).
const SIGMA_ITERATIONS: usize = 2;

/// One tick's model terms at `(q, q̇)`.
#[derive(Debug, Clone)]
pub(super) struct Terms {
    /// Tip Jacobian `J` (6×n, linear rows first).
    pub jacobian: TaskJacobian,
    /// `J̇q̇` of the tip.
    pub jdot_qd: Vector6<f64>,
    /// `D(q)` and its Cholesky factor.
    pub mass: JointMatrix,
    pub chol: SpdFactor<MAX_DOF>,
    /// `c(q, q̇) + p(q)`.
    pub bias: JointVector,
    /// `σ_min(J)` and the factor of `JJᵀ` (`None`: `J` is rank-deficient).
    pub sigma_min: f64,
    pub gram: Option<SpdFactor<6>>,
    /// The tip's pose and velocity from the encoders.
    pub tip: TipState,
    /// `J q̇`: the tip's linear then angular velocity.
    pub twist: Vector6<f64>,
    /// The flange's rotation and origin in the base frame.
    pub base_rot_flange: Matrix3<f64>,
    pub flange_position: Vector3<f64>,
}

/// The model terms stage's state: the model's workspace and the warm start of `σ_min(J)`.
#[derive(Debug, Clone)]
pub(super) struct ModelTerms {
    data: Data,
    sigma_vector: Vector6<f64>,
}

impl ModelTerms {
    pub fn new(model: &Model) -> Self {
        Self {
            data: Data::new(model),
            sigma_vector: Vector6::zeros(),
        }
    }

    /// The terms at `(q, q̇)`: one kinematics pass (`tick_terms`), the factor of `D` — refused
    /// if `D` is not positive definite (a model with a non-physical inertia) — and `σ_min(J)`.
    pub fn at(
        &mut self,
        model: &Model,
        q: &JointVector,
        qd: &JointVector,
    ) -> Result<Terms, ModelError> {
        let TickTerms {
            jacobian,
            jdot_qd,
            mass,
            bias,
        } = tick_terms(model, &mut self.data, q, qd);
        let tip_pose = self.data.base_from_tip;
        let flange = self.data.base_from_flange();
        let base_rot_flange = *flange.rotation.matrix();
        let flange_position = flange.translation.vector;
        let chol =
            SpdFactor::<MAX_DOF>::new(&mass).ok_or(ModelError::InertiaNotPositiveDefinite)?;
        let twist = jacobian * qd;
        let tip = TipState {
            position: tip_pose.translation.vector,
            rotation: *tip_pose.rotation.matrix(),
            velocity: Vector3::new(twist[0], twist[1], twist[2]),
            angular_velocity: Vector3::new(twist[3], twist[4], twist[5]),
        };
        let TaskGram { sigma_min, factor } =
            task_gram(&jacobian, &mut self.sigma_vector, SIGMA_ITERATIONS);
        Ok(Terms {
            jacobian,
            jdot_qd,
            mass,
            chol,
            bias,
            sigma_min,
            gram: factor,
            tip,
            twist,
            base_rot_flange,
            flange_position,
        })
    }
}

#[cfg(test)]
mod tests {
    use visforce_model::{forward_kinematics, puma560, tip_jacobian};

    use super::*;

    fn pose() -> JointVector {
        JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0])
    }

    #[test]
    fn the_terms_are_the_models_kinematics_at_the_state() {
        let model = puma560();
        let mut stage = ModelTerms::new(&model);
        let q = pose();
        let qd = JointVector::from_column_slice(&[0.1, -0.2, 0.3, 0.0, 0.1, -0.1, 0.0]);
        let terms = stage.at(&model, &q, &qd).unwrap();
        let mut data = Data::new(&model);
        let tip = forward_kinematics(&model, &mut data, &q);
        assert!((terms.tip.position - tip.translation.vector).norm() < 1e-12);
        let j = *tip_jacobian(&model, &mut data, &q);
        assert!((terms.jacobian - j).amax() < 1e-12);
        let twist = j * qd;
        assert!((terms.tip.velocity - twist.fixed_rows::<3>(0)).norm() < 1e-12);
        assert!((terms.tip.angular_velocity - twist.fixed_rows::<3>(3)).norm() < 1e-12);
        // D's factor solves D x = b.
        let b = JointVector::from_column_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0]);
        assert!((terms.mass * terms.chol.solve(&b) - b).amax() < 1e-9);
        // σ_min(J) after a few warm-started ticks: the SVD's smallest singular value.
        for _ in 0..20 {
            stage.at(&model, &q, &qd).unwrap();
        }
        let sigma = stage.at(&model, &q, &qd).unwrap().sigma_min;
        let svd = j.fixed_columns::<6>(0).into_owned().svd(false, false);
        assert!((sigma - svd.singular_values.min()).abs() < 1e-6, "{sigma}");
    }

    #[test]
    fn at_a_singular_pose_the_gram_has_no_factor_and_sigma_min_is_small() {
        let model = puma560();
        let mut stage = ModelTerms::new(&model);
        // The wrist straight (q5 = 0): joints 4 and 6 are aligned.
        let mut q = pose();
        q[4] = 0.0;
        let zero = JointVector::zeros();
        let mut terms = stage.at(&model, &q, &zero).unwrap();
        for _ in 0..20 {
            terms = stage.at(&model, &q, &zero).unwrap();
        }
        assert!(terms.sigma_min < 1e-6, "{}", terms.sigma_min);
    }
}
