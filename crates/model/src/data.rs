//! The preallocated workspace and results of the algorithms (Pinocchio's `Data`).

use nalgebra::{IsometryMatrix3, Matrix3, Matrix6, Vector3, Vector6};

use crate::{JointVector, Model, NJ};

/// Scratch space and results for one [`Model`]. Create it once, reuse it every tick: no
/// algorithm allocates.
#[derive(Debug, Clone)]
pub struct Data {
    /// `ⁱ⁻¹Rᵢ`: rotation of DH frame `i` in frame `i−1` (index `i−1`).
    pub(crate) parent_rot_link: [Matrix3<f64>; NJ],
    /// Origin of frame `i` in frame `i−1` coordinates (index `i−1`).
    pub(crate) parent_pos_link: [Vector3<f64>; NJ],
    /// Pose of DH frame `i` in the base frame; index 0 is the base, index 6 the flange.
    pub base_from_frame: [IsometryMatrix3<f64>; NJ + 1],
    /// Pose of the tool tip in the base frame.
    pub base_from_tip: IsometryMatrix3<f64>,
    /// Newton–Euler forward pass, link frames: angular velocity, angular acceleration, and
    /// classical linear acceleration of the frame origin.
    pub(crate) omega: [Vector3<f64>; NJ],
    pub(crate) omega_dot: [Vector3<f64>; NJ],
    pub(crate) accel: [Vector3<f64>; NJ],
    pub(crate) body_force: [Vector3<f64>; NJ],
    pub(crate) body_moment: [Vector3<f64>; NJ],
    /// Joint torques from the last [`crate::rnea`] call.
    pub tau: JointVector,
    /// Gravity torque `p(q)` from the last [`crate::gravity_torque`] call.
    pub gravity_torque: JointVector,
    /// Coriolis/centrifugal torque `c(q, q̇)` from the last [`crate::coriolis_torque`] call.
    pub coriolis_torque: JointVector,
    /// Joint-space inertia `D(q)` from the last [`crate::crba`] call (full, symmetric).
    pub mass_matrix: Matrix6<f64>,
    /// Geometric Jacobian from the last Jacobian call (linear rows first, base frame).
    pub jacobian: Matrix6<f64>,
    /// Joint accelerations from the last forward-dynamics call.
    pub ddq: JointVector,
    /// World-frame spatial quantities (Plücker, angular first, about the base origin).
    pub(crate) motion_axis: [Vector6<f64>; NJ],
    pub(crate) spatial_velocity: [Vector6<f64>; NJ],
    pub(crate) velocity_bias: [Vector6<f64>; NJ],
    pub(crate) articulated_inertia: [Matrix6<f64>; NJ],
    pub(crate) articulated_bias: [Vector6<f64>; NJ],
    pub(crate) aba_u: [Vector6<f64>; NJ],
    pub(crate) aba_d: [f64; NJ],
    pub(crate) aba_torque: [f64; NJ],
    pub(crate) composite: [super::crba::Composite; NJ],
}

impl Data {
    /// A workspace sized for `model`.
    pub fn new(_model: &Model) -> Self {
        let identity = IsometryMatrix3::identity();
        Self {
            parent_rot_link: [Matrix3::identity(); NJ],
            parent_pos_link: [Vector3::zeros(); NJ],
            base_from_frame: [identity; NJ + 1],
            base_from_tip: identity,
            omega: [Vector3::zeros(); NJ],
            omega_dot: [Vector3::zeros(); NJ],
            accel: [Vector3::zeros(); NJ],
            body_force: [Vector3::zeros(); NJ],
            body_moment: [Vector3::zeros(); NJ],
            tau: JointVector::zeros(),
            gravity_torque: JointVector::zeros(),
            coriolis_torque: JointVector::zeros(),
            mass_matrix: Matrix6::zeros(),
            jacobian: Matrix6::zeros(),
            ddq: JointVector::zeros(),
            motion_axis: [Vector6::zeros(); NJ],
            spatial_velocity: [Vector6::zeros(); NJ],
            velocity_bias: [Vector6::zeros(); NJ],
            articulated_inertia: [Matrix6::zeros(); NJ],
            articulated_bias: [Vector6::zeros(); NJ],
            aba_u: [Vector6::zeros(); NJ],
            aba_d: [0.0; NJ],
            aba_torque: [0.0; NJ],
            composite: [super::crba::Composite::ZERO; NJ],
        }
    }

    /// Pose of the flange (DH frame 6) in the base frame, from the last kinematics call.
    pub fn base_from_flange(&self) -> &IsometryMatrix3<f64> {
        &self.base_from_frame[NJ]
    }
}
