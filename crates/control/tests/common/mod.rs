//! Shared fixtures of the controller's integration tests: the PUMA 560 with the 0.2 kg stylus,
//! a pose with the tool pointing down, a known-path controller starting under its tip, and the
//! F/T reading a contact force gives.

#![allow(dead_code)]

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_control::{Controller, ControllerParams, KnownPath, PathGuidance};
use visforce_model::{
    forward_kinematics, puma560, Data, JointVector, Model, RigidBody, Tool, GRAVITY,
};

pub const TOOL_MASS: f64 = 0.2;
pub const FORCE: f64 = 2.942;

pub fn tool_com() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.07)
}

pub fn tool_tip() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, 0.15)
}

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

/// The flange rotation and the tip position at `q`.
pub fn flange_and_tip(model: &Model, q: &JointVector) -> (Matrix3<f64>, Vector3<f64>) {
    let mut data = Data::new(model);
    let tip = forward_kinematics(model, &mut data, q).translation.vector;
    (*data.base_from_flange().rotation.matrix(), tip)
}

/// A controller on a known path that starts under the tip at `q`.
pub fn controller(model: &Model, q: &JointVector) -> Controller {
    let (_, tip) = flange_and_tip(model, q);
    let markers = [
        [tip.x, tip.y],
        [tip.x + 0.03, tip.y + 0.01],
        [tip.x + 0.06, tip.y + 0.03],
    ];
    let path = KnownPath::new(&markers, 1e-3, 0.02, 0.2).expect("path");
    let mut params = ControllerParams::new(FORCE, TOOL_MASS, tool_com(), tool_tip());
    // These tests hold the joint readings still while the controller drives the arm: to the
    // model residual that is a stuck encoder. Its detection is tested in the closed loop.
    params.joint_monitor.stuck_limit = f64::INFINITY;
    params.joint_monitor.stuck_counts = f64::INFINITY;
    params.joint_monitor.actuator_limit = JointVector::repeat(f64::INFINITY);
    Controller::new(model.clone(), params, Box::new(PathGuidance::new(path))).expect("controller")
}

/// The raw F/T reading (flange frame) for the tool's weight plus a contact force `f_base` at
/// the tip: `(Rᵀ(m g + f); c × Rᵀ m g + t × Rᵀ f)`.
pub fn reading(rotation: &Matrix3<f64>, f_base: &Vector3<f64>) -> Vector6<f64> {
    let weight = rotation.transpose() * (GRAVITY * TOOL_MASS);
    let contact = rotation.transpose() * f_base;
    let force = weight + contact;
    let moment = tool_com().cross(&weight) + tool_tip().cross(&contact);
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}
