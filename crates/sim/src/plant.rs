//! The arm as a physical plant: PUMA 560 rigid-body dynamics (ABA) with the contact force at
//! the tool tip, integrated by semi-implicit (symplectic) Euler.

use nalgebra::{IsometryMatrix3, Vector3};
use visforce_model::{aba, tip_jacobian, Data, JointVector, Model};

use crate::contact::{ContactState, KelvinVoigt};
use crate::surface::Surface;

/// Plant state and workspace.
#[derive(Debug, Clone)]
pub struct Plant {
    model: Model,
    data: Data,
    /// Joint angles, rad, and rates, rad/s (the truth the controller never sees).
    pub q: JointVector,
    pub qd: JointVector,
    /// Joint accelerations of the last step.
    pub qdd: JointVector,
    /// Viscous joint friction, N·m·s/rad (an unmodelled disturbance; 0 by default).
    pub viscous_friction: f64,
    contact: ContactState,
}

impl Plant {
    /// A plant at rest at `q`.
    pub fn new(model: Model, q: JointVector) -> Self {
        let data = Data::new(&model);
        Self {
            model,
            data,
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
            viscous_friction: 0.0,
            contact: ContactState {
                force: Vector3::zeros(),
                normal_force: 0.0,
                penetration: -1.0,
                normal: Vector3::z(),
            },
        }
    }

    /// The plant's model (with the tool).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The contact of the last step.
    pub fn contact(&self) -> &ContactState {
        &self.contact
    }

    /// Tip pose and linear velocity at the current state.
    pub fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
        let j = *tip_jacobian(&self.model, &mut self.data, &self.q);
        let v = j.fixed_rows::<3>(0) * self.qd;
        (self.data.base_from_tip, v)
    }

    /// One step of `dt` s with joint torques `tau` held: contact force from the tip state,
    /// `q̈ = ABA(q, q̇, τ + J_vᵀ f_c − b q̇)`, then `q̇ += q̈ dt`, `q += q̇ dt`.
    pub fn step(&mut self, tau: &JointVector, surface: &impl Surface, law: &KelvinVoigt, dt: f64) {
        let j = *tip_jacobian(&self.model, &mut self.data, &self.q);
        let jv = j.fixed_rows::<3>(0);
        let tip = self.data.base_from_tip.translation.vector;
        let v = jv * self.qd;
        self.contact = law.evaluate(surface, &tip, &v);
        let total = tau + jv.transpose() * self.contact.force - self.qd * self.viscous_friction;
        self.qdd = *aba(&self.model, &mut self.data, &self.q, &self.qd, &total);
        self.qd += self.qdd * dt;
        self.q += self.qd * dt;
    }
}
