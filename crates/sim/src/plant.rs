//! The arm as a physical plant. The runner sees it through [`Plant`], so that another engine
//! can stand in; [`RigidBodyPlant`] is the built-in one: the arm's rigid-body dynamics (ABA)
//! with the contact force at the tool tip, integrated by semi-implicit (symplectic) Euler.

use nalgebra::{IsometryMatrix3, Matrix3, Vector3, Vector6};
use visforce_model::{
    aba_from_frames, point_bias_from_frames, point_jacobian_from_frames, tip_jacobian,
    AttachedPoint, Data, JointVector, Model, TaskJacobian,
};

use crate::contact::{ContactState, KelvinVoigt, Stick};
use crate::surface::SurfaceShape;

/// The joint state of a plant: angles, rad, rates, rad/s, and the accelerations of the last
/// step, rad/s² (the truth the controller never sees).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointState {
    pub q: JointVector,
    pub qd: JointVector,
    pub qdd: JointVector,
}

/// How a point on the flange moves at a joint state (what the F/T model needs of the tool's
/// centre of mass, SPEC §1): its base-frame Jacobian, linear rows first, its `J̇q̇` and the
/// flange's rotation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointMotion {
    pub jacobian: TaskJacobian,
    pub bias: Vector6<f64>,
    pub flange_rotation: Matrix3<f64>,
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
        law.at(surface, tip, v, &Stick::default())
    }
    /// The wrench the tool exerts on the F/T sensor (flange frame, about the flange origin),
    /// when the plant measures it itself (MuJoCo's sensors); `None`: the runner computes it
    /// from the state, the tool and the contact (SPEC §1).
    fn ft_wrench(&self) -> Option<Vector6<f64>> {
        None
    }
    /// The motion of a point rigidly attached to the flange at `offset` (flange frame) at the
    /// current state, from the plant's own kinematics; `None`: the runner computes it from its
    /// copy of the model (the same numbers, one more kinematics pass).
    fn flange_point_motion(&mut self, _offset: &Vector3<f64>) -> Option<PointMotion> {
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
    /// The `q` whose forward kinematics and tip Jacobian `data` holds (`None`: stale).
    kinematics_at: Option<JointVector>,
    /// The friction's stick (where a sticking tip is anchored).
    stick: Stick,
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
            kinematics_at: None,
            stick: Stick::default(),
        }
    }

    /// The tip Jacobian at `q`, with the link frames and the tip pose in `data`: computed once
    /// per state, shared by [`Plant::tip`] and the next [`Plant::step`] (the same `q`, to the
    /// bit, gives the same frames).
    fn tip_kinematics(&mut self) -> &TaskJacobian {
        let same = |a: &JointVector| {
            a.iter()
                .zip(&self.q)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        };
        if !self.kinematics_at.as_ref().is_some_and(same) {
            tip_jacobian(&self.model, &mut self.data, &self.q);
            self.kinematics_at = Some(self.q);
        }
        &self.data.jacobian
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

    /// The contact at the current state, held by the stick of the last step.
    fn contact_at(
        &self,
        surface: &SurfaceShape,
        law: &KelvinVoigt,
        tip: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> ContactState {
        law.at(surface, tip, v, &self.stick)
    }

    /// Tip pose and linear velocity at the current state.
    fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
        let j = *self.tip_kinematics();
        let v = j.fixed_rows::<3>(0) * self.qd;
        (self.data.base_from_tip, v)
    }

    /// From the frames the tip and the next step share (the tip Jacobian is kept).
    fn flange_point_motion(&mut self, offset: &Vector3<f64>) -> Option<PointMotion> {
        let tip_jacobian = *self.tip_kinematics();
        let point = AttachedPoint::on_flange(&self.model, *offset);
        let jacobian = *point_jacobian_from_frames(&self.model, &mut self.data, &point);
        let bias = point_bias_from_frames(&self.model, &mut self.data, &self.qd, &point);
        self.data.jacobian = tip_jacobian;
        Some(PointMotion {
            jacobian,
            bias,
            flange_rotation: *self.data.base_from_flange().rotation.matrix(),
        })
    }

    /// One step of `dt` s with joint torques `tau` held: contact force from the tip state,
    /// `q̈ = ABA(q, q̇, τ + J_vᵀ f_c − b q̇)`, then `q̇ += q̈ dt`, `q += q̇ dt`.
    fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64) {
        let j = *self.tip_kinematics();
        let jv = j.fixed_rows::<3>(0);
        let tip = self.data.base_from_tip.translation.vector;
        let v = jv * self.qd;
        self.contact = law.step(surface, &tip, &v, &mut self.stick, dt);
        let total = tau + jv.transpose() * self.contact.force;
        // The frames are the tip Jacobian's, at this `q`.
        self.qdd = *aba_from_frames(&self.model, &mut self.data, &self.qd, &total);
        self.qd += self.qdd * dt;
        self.q += self.qd * dt;
        self.kinematics_at = None;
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

    #[test]
    fn sharing_the_kinematics_between_tip_and_step_changes_nothing() {
        use crate::surface::Plane;
        let model = visforce_model::puma560();
        let q0 = JointVector::from_column_slice(&[0.1, -0.6, 0.4, 0.2, 0.9, -0.3, 0.0]);
        // The tip at q0, in contact with a plane just below it.
        let mut probe = RigidBodyPlant::new(model.clone(), q0);
        let tip = probe.tip().0.translation.vector;
        let surface = SurfaceShape::Plane(Plane {
            point: tip + Vector3::z() * 1e-3,
            normal: Vector3::z(),
        });
        let law = KelvinVoigt {
            stiffness: 5000.0,
            damping: 30.0,
            friction: 0.0,
        };
        let tau = JointVector::from_column_slice(&[0.5, -1.0, 2.0, 0.1, 0.0, 0.05, 0.0]);
        let (mut shared, mut fresh) = (probe.clone(), probe);
        let mut pressed = 0.0f64;
        for k in 0..50 {
            // `shared` asks for its tip every step; `fresh` never keeps frames between steps.
            let (pose, v) = shared.tip();
            if k == 20 {
                // Someone sets the state from outside after the tip was read: the frames of the
                // old `q` must not be used by the step.
                shared.q[1] += 0.01;
                fresh.q[1] += 0.01;
            }
            shared.step(&tau, &surface, &law, 5e-4);
            fresh.kinematics_at = None;
            fresh.step(&tau, &surface, &law, 5e-4);
            pressed = pressed.max(fresh.contact().normal_force);
            assert!(pose.translation.vector.iter().all(|x| x.is_finite()) && v.norm() < 10.0);
        }
        let bits = |v: &JointVector| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&shared.q), bits(&fresh.q));
        assert_eq!(bits(&shared.qd), bits(&fresh.qd));
        assert!(pressed > 1.0, "the tip pressed the plane ({pressed} N)");
    }
}
