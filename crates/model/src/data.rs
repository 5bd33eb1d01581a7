//! The preallocated workspace and results of the algorithms (Pinocchio's `Data`).

use nalgebra::{IsometryMatrix3, Matrix3, Matrix6, Vector3, Vector6};

use crate::{JointMatrix, JointVector, Model, TaskJacobian, MAX_DOF};

/// Scratch space and results for one [`Model`]. Create it once, reuse it every tick: no
/// algorithm allocates. Arrays have room for [`MAX_DOF`] joints; entries past the model's
/// `n` are unused.
#[derive(Debug, Clone)]
pub struct Data {
    /// `ⁱ⁻¹Rᵢ`: rotation of link `i`'s frame in its parent's frame.
    pub(crate) parent_rot_link: [Matrix3<f64>; MAX_DOF],
    /// Pose of each moved link's frame in the base (root) frame; link `i` is moved by joint
    /// `i` (0-based), its origin on the joint's axis.
    pub link_pose: [IsometryMatrix3<f64>; MAX_DOF],
    /// Pose of the flange in the base frame.
    pub flange_pose: IsometryMatrix3<f64>,
    /// Pose of the tool tip in the base frame.
    pub base_from_tip: IsometryMatrix3<f64>,
    /// Newton–Euler forward pass, link frames: angular velocity, angular acceleration, and
    /// classical linear acceleration of the frame origin.
    pub(crate) omega: [Vector3<f64>; MAX_DOF],
    pub(crate) omega_dot: [Vector3<f64>; MAX_DOF],
    pub(crate) accel: [Vector3<f64>; MAX_DOF],
    pub(crate) body_force: [Vector3<f64>; MAX_DOF],
    pub(crate) body_moment: [Vector3<f64>; MAX_DOF],
    /// Joint torques from the last [`crate::rnea`] call.
    pub tau: JointVector,
    /// Gravity torque `p(q)` from the last [`crate::gravity_torque`] call.
    pub gravity_torque: JointVector,
    /// Coriolis/centrifugal torque `c(q, q̇)` from the last [`crate::coriolis_torque`] call.
    pub coriolis_torque: JointVector,
    /// Joint-space inertia `D(q)` from the last [`crate::crba`] call (full, symmetric; the
    /// identity past `n`).
    pub mass_matrix: JointMatrix,
    /// Geometric Jacobian from the last Jacobian call (linear rows first, base frame).
    pub jacobian: TaskJacobian,
    /// Joint accelerations from the last forward-dynamics call.
    pub ddq: JointVector,
    /// World-frame spatial quantities (Plücker, angular first, about the base origin).
    pub(crate) motion_axis: [Vector6<f64>; MAX_DOF],
    pub(crate) spatial_velocity: [Vector6<f64>; MAX_DOF],
    pub(crate) velocity_bias: [Vector6<f64>; MAX_DOF],
    pub(crate) articulated_inertia: [Matrix6<f64>; MAX_DOF],
    pub(crate) articulated_bias: [Vector6<f64>; MAX_DOF],
    pub(crate) aba_u: [Vector6<f64>; MAX_DOF],
    /// ABA's `1/dᵢ`.
    pub(crate) aba_d: [f64; MAX_DOF],
    pub(crate) aba_torque: [f64; MAX_DOF],
    pub(crate) composite: [super::crba::Composite; MAX_DOF],
}

impl Data {
    /// A workspace sized for `model`.
    pub fn new(_model: &Model) -> Self {
        let identity = IsometryMatrix3::identity();
        Self {
            parent_rot_link: [Matrix3::identity(); MAX_DOF],
            link_pose: [identity; MAX_DOF],
            flange_pose: identity,
            base_from_tip: identity,
            omega: [Vector3::zeros(); MAX_DOF],
            omega_dot: [Vector3::zeros(); MAX_DOF],
            accel: [Vector3::zeros(); MAX_DOF],
            body_force: [Vector3::zeros(); MAX_DOF],
            body_moment: [Vector3::zeros(); MAX_DOF],
            tau: JointVector::zeros(),
            gravity_torque: JointVector::zeros(),
            coriolis_torque: JointVector::zeros(),
            mass_matrix: JointMatrix::identity(),
            jacobian: TaskJacobian::zeros(),
            ddq: JointVector::zeros(),
            motion_axis: [Vector6::zeros(); MAX_DOF],
            spatial_velocity: [Vector6::zeros(); MAX_DOF],
            velocity_bias: [Vector6::zeros(); MAX_DOF],
            articulated_inertia: [Matrix6::zeros(); MAX_DOF],
            articulated_bias: [Vector6::zeros(); MAX_DOF],
            aba_u: [Vector6::zeros(); MAX_DOF],
            aba_d: [0.0; MAX_DOF],
            aba_torque: [0.0; MAX_DOF],
            composite: [super::crba::Composite::ZERO; MAX_DOF],
        }
    }

    /// Pose of the flange in the base frame, from the last kinematics call.
    pub fn base_from_flange(&self) -> &IsometryMatrix3<f64> {
        &self.flange_pose
    }
}
