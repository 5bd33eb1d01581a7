//! The arm as a physical plant. The runner sees it through [`Plant`], so that another engine
//! can stand in; [`RigidBodyPlant`] is the built-in one: the arm's rigid-body dynamics (ABA)
//! with the contact force at the tool tip, integrated by semi-implicit (symplectic) Euler.

use nalgebra::{IsometryMatrix3, Vector3, Vector6};
use visforce_model::{aba, tip_jacobian, Data, JointVector, Model};

use crate::contact::{ContactState, KelvinVoigt};
use crate::surface::SurfaceShape;

/// The joint state of a plant: angles, rad, rates, rad/s, and the accelerations of the last
/// step, rad/s² (the truth the controller never sees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    pub q: JointVector,
    pub qd: JointVector,
    pub qdd: JointVector,
}

/// What the runner needs of a physical plant: its state, its tool tip, one integration step
/// under held torques against the surface, the contact of that step, and a check that the
/// state is still physical.
pub trait Plant {
    /// The joint state now.
    fn state(&self) -> JointState;
    /// Tip pose and linear velocity (base frame) at the current state.
    fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>);
    /// One step of `dt` s with joint torques `tau` held, the tip in compliant contact with
    /// `surface` under `law`.
    fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64);
    /// The contact of the last step.
    fn contact(&self) -> &ContactState;
    /// The contact the F/T sensor and the metrics see with the tip at `tip` moving at `v` (its
    /// current state): by default SPEC §1's law evaluated there; a plant that computes its own
    /// contact (MuJoCo) reports that one.
    fn contact_at(
        &self,
        surface: &SurfaceShape,
        law: &KelvinVoigt,
        tip: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> ContactState {
        law.evaluate(surface, tip, v)
    }
    /// The wrench the tool exerts on the F/T sensor (flange frame, about the flange origin),
    /// when the plant measures it itself (MuJoCo's sensors); `None`: the runner computes it
    /// from the state, the tool and the contact (SPEC §1).
    fn ft_wrench(&self) -> Option<Vector6<f64>> {
        None
    }
    /// Where the plant's arm differs from the model it was built from (a sentence each).
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
    /// Why the state is no longer a physical one, or `None` while it is sane.
    fn divergence(&self) -> Option<String>;
    /// Test hook (fault injection): makes the state non-finite, as a diverging integrator
    /// would leave it.
    #[doc(hidden)]
    fn poison(&mut self);
}

/// The built-in plant: state and workspace.
#[derive(Debug, Clone)]
pub struct RigidBodyPlant {
    model: Model,
    data: Data,
    /// Joint angles, rad, and rates, rad/s (the truth the controller never sees).
    pub q: JointVector,
    pub qd: JointVector,
    /// Joint accelerations of the last step.
    pub qdd: JointVector,
    contact: ContactState,
}

impl RigidBodyPlant {
    /// A plant at rest at `q`.
    pub fn new(model: Model, q: JointVector) -> Self {
        let data = Data::new(&model);
        Self {
            model,
            data,
            q,
            qd: JointVector::zeros(),
            qdd: JointVector::zeros(),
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
}

impl Plant for RigidBodyPlant {
    fn state(&self) -> JointState {
        JointState {
            q: self.q,
            qd: self.qd,
            qdd: self.qdd,
        }
    }

    /// The contact of the last step.
    fn contact(&self) -> &ContactState {
        &self.contact
    }

    /// Tip pose and linear velocity at the current state.
    fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
        let j = *tip_jacobian(&self.model, &mut self.data, &self.q);
        let v = j.fixed_rows::<3>(0) * self.qd;
        (self.data.base_from_tip, v)
    }

    /// One step of `dt` s with joint torques `tau` held: contact force from the tip state,
    /// `q̈ = ABA(q, q̇, τ + J_vᵀ f_c − b q̇)`, then `q̇ += q̈ dt`, `q += q̇ dt`.
    fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64) {
        let j = *tip_jacobian(&self.model, &mut self.data, &self.q);
        let jv = j.fixed_rows::<3>(0);
        let tip = self.data.base_from_tip.translation.vector;
        let v = jv * self.qd;
        self.contact = law.evaluate(surface, &tip, &v);
        let total = tau + jv.transpose() * self.contact.force;
        self.qdd = *aba(&self.model, &mut self.data, &self.q, &self.qd, &total);
        self.qd += self.qdd * dt;
        self.q += self.qd * dt;
    }

    /// Why the state is no longer a physical one — a non-finite value, or a joint rate beyond
    /// [`DIVERGED_JOINT_RATE`] (no arm of this size moves so fast: the integration has blown up)
    /// — or `None` while it is sane.
    fn divergence(&self) -> Option<String> {
        for (name, values) in [("q", &self.q), ("qd", &self.qd), ("qdd", &self.qdd)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Some(format!("joint {} {name} is {}", i + 1, values[i]));
            }
        }
        if !self.contact.normal_force.is_finite() {
            return Some("the contact force is not finite".to_owned());
        }
        self.qd
            .iter()
            .position(|v| v.abs() > DIVERGED_JOINT_RATE)
            .map(|i| {
                format!(
                    "joint {} rate {:.4e} rad/s exceeds {DIVERGED_JOINT_RATE} rad/s",
                    i + 1,
                    self.qd[i]
                )
            })
    }

    fn poison(&mut self) {
        self.qd[0] = f64::NAN;
    }
}

/// A joint rate no simulated arm reaches unless the integration has diverged, rad/s.
pub const DIVERGED_JOINT_RATE: f64 = 100.0;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_sane_state_passes_and_a_poisoned_or_exploding_one_is_named() {
        let mut plant = RigidBodyPlant::new(visforce_model::puma560(), JointVector::zeros());
        assert_eq!(plant.divergence(), None);
        plant.qd[2] = f64::NAN;
        assert!(plant.divergence().unwrap().contains("joint 3 qd"));
        plant.qd[2] = 150.0;
        assert!(plant.divergence().unwrap().contains("joint 3 rate"));
        plant.qd[2] = 1.0;
        assert_eq!(plant.divergence(), None);
    }
}
