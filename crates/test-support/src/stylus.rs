//! The PUMA 560 with SPEC §1's 0.2 kg stylus, as the controller's tests use it: the tool's
//! mass properties, the arm with it attached, a pose with the tool pointing down, and the F/T
//! reading of a contact force.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::{puma560, JointVector, Model, RigidBody, Tool, GRAVITY};

/// The stylus's mass, kg (SPEC §1).
pub const TOOL_MASS: f64 = 0.2;
/// The desired contact force of the paper's experiments, N (0.3 kgf).
pub const FORCE: f64 = 2.942;

/// The stylus's centre of mass in the flange frame, m.
pub fn tool_com() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.07)
}

/// The stylus's tip in the flange frame, m.
pub fn tool_tip() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.15)
}

/// The PUMA 560 with the stylus attached.
pub fn model() -> Model {
    puma560()
        .with_tool(Tool::new(
            RigidBody::point_mass(TOOL_MASS, tool_com()),
            tool_tip(),
        ))
        .expect("tool")
}

/// A pose inside the joint limits, away from singularities, the tool pointing down.
pub fn pose() -> JointVector {
    JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0])
}

/// The raw F/T reading (flange frame) with the flange at `rotation`, for the tool's weight
/// plus a contact force `f_base` at the tip: `(Rᵀ(m g + f); c × Rᵀ m g + t × Rᵀ f)`.
pub fn reading(rotation: &Matrix3<f64>, f_base: &Vector3<f64>) -> Vector6<f64> {
    let weight = rotation.transpose() * (GRAVITY * TOOL_MASS);
    let contact = rotation.transpose() * f_base;
    let force = weight + contact;
    let moment = tool_com().cross(&weight) + tool_tip().cross(&contact);
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}
