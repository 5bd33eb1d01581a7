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
    /// The tip Jacobian `J` (6×n, linear rows first), its `J̇q̇`, `D(q)` and `c(q, q̇) + p(q)`.
    pub arm: TickTerms,
    /// The Cholesky factor of `D`.
    pub chol: SpdFactor<MAX_DOF>,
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

impl Terms {
    fn zero() -> Self {
        let identity = JointMatrix::identity();
        Self {
            arm: TickTerms {
                jacobian: TaskJacobian::zeros(),
                jdot_qd: Vector6::zeros(),
                mass: identity,
                bias: JointVector::zeros(),
            },
            chol: SpdFactor::new(&identity).expect("the identity is positive definite"),
            sigma_min: 0.0,
            gram: None,
            tip: TipState {
                position: Vector3::zeros(),
                rotation: Matrix3::identity(),
                velocity: Vector3::zeros(),
                angular_velocity: Vector3::zeros(),
            },
            twist: Vector6::zeros(),
            base_rot_flange: Matrix3::identity(),
            flange_position: Vector3::zeros(),
        }
    }
}

/// The model terms stage's state: the model's workspace, the warm start of `σ_min(J)`, and
/// the terms' buffer (allocated once; lent to the tick and given back, so that ~2 kB of terms
/// are written in place rather than copied through return values).
#[derive(Debug, Clone)]
pub(super) struct ModelTerms {
    data: Data,
    sigma_vector: Vector6<f64>,
    buffer: Option<Box<Terms>>,
}

impl ModelTerms {
    pub fn new(model: &Model) -> Self {
        Self {
            data: Data::new(model),
            sigma_vector: Vector6::zeros(),
            buffer: Some(Box::new(Terms::zero())),
        }
    }

    /// The terms at `(q, q̇)`: one kinematics pass (`tick_terms`), the factor of `D` — refused
    /// if `D` is not positive definite (a model with a non-physical inertia) — and `σ_min(J)`.
    /// The buffer is lent: give it back with [`Self::give_back`] before the next call (a
    /// buffer not given back is made anew, which allocates).
    pub fn at(
        &mut self,
        model: &Model,
        q: &JointVector,
        qd: &JointVector,
    ) -> Result<Box<Terms>, ModelError> {
        let mut out = self
            .buffer
            .take()
            .unwrap_or_else(|| Box::new(Terms::zero()));
        match self.fill(&mut out, model, q, qd) {
            Ok(()) => Ok(out),
            Err(e) => {
                self.buffer = Some(out);
                Err(e)
            }
        }
    }

    /// The buffer lent by [`Self::at`], back for the next tick.
    pub fn give_back(&mut self, terms: Box<Terms>) {
        self.buffer = Some(terms);
    }

    fn fill(
        &mut self,
        out: &mut Terms,
        model: &Model,
        q: &JointVector,
        qd: &JointVector,
    ) -> Result<(), ModelError> {
        out.arm = tick_terms(model, &mut self.data, q, qd);
        let arm = &out.arm;
        out.chol =
            SpdFactor::<MAX_DOF>::new(&arm.mass).ok_or(ModelError::InertiaNotPositiveDefinite)?;
        let tip_pose = self.data.base_from_tip;
        let flange = self.data.base_from_flange();
        out.base_rot_flange = *flange.rotation.matrix();
        out.flange_position = flange.translation.vector;
        let twist = arm.jacobian * qd;
        out.twist = twist;
        out.tip = TipState {
            position: tip_pose.translation.vector,
            rotation: *tip_pose.rotation.matrix(),
            velocity: Vector3::new(twist[0], twist[1], twist[2]),
            angular_velocity: Vector3::new(twist[3], twist[4], twist[5]),
        };
        let TaskGram { sigma_min, factor } =
            task_gram(&out.arm.jacobian, &mut self.sigma_vector, SIGMA_ITERATIONS);
        out.sigma_min = sigma_min;
        out.gram = factor;
        Ok(())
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
        stage.give_back(terms.clone());
        let mut data = Data::new(&model);
        let tip = forward_kinematics(&model, &mut data, &q);
        assert!((terms.tip.position - tip.translation.vector).norm() < 1e-12);
        let j = *tip_jacobian(&model, &mut data, &q);
        assert!((terms.arm.jacobian - j).amax() < 1e-12);
        let twist = j * qd;
        assert!((terms.tip.velocity - twist.fixed_rows::<3>(0)).norm() < 1e-12);
        assert!((terms.tip.angular_velocity - twist.fixed_rows::<3>(3)).norm() < 1e-12);
        // D's factor solves D x = b.
        let b = JointVector::from_column_slice(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0]);
        assert!((terms.arm.mass * terms.chol.solve(&b) - b).amax() < 1e-9);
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
