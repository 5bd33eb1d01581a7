//! Test fixtures for the controller's unit tests: the PUMA 560 with SPEC §1's 0.2 kg stylus, a
//! pose with the tool pointing down, a controller holding the contact, and the F/T reading of
//! a contact force.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::GRAVITY;
use visforce_model::{forward_kinematics, puma560, Data, JointVector, Model, RigidBody, Tool};

use super::{Controller, ControllerParams, Measurement};
use crate::guidance::HoldContact;
use visforce_vision::guidance::{VisionGuidance, VisionParams};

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

pub fn params() -> ControllerParams {
    let mut params = ControllerParams::new(FORCE, TOOL_MASS, tool_com(), tool_tip());
    // The joint readings are held still while the controller drives the arm: to the model
    // residual that is a stuck encoder, which these tests do not exercise.
    params.joint_monitor.stuck_limit = f64::INFINITY;
    params.joint_monitor.stuck_counts = f64::INFINITY;
    params.joint_monitor.actuator_limit = JointVector::repeat(f64::INFINITY);
    params
}

/// A controller that holds the contact point (no path), with [`params`].
pub fn controller() -> Controller {
    Controller::new(model(), params(), Box::new(HoldContact)).expect("controller")
}

/// A controller guided by a camera loop of the default camera (no reference image, no
/// estimate), with [`params`].
pub fn camera_controller() -> Controller {
    let camera = VisionGuidance::new(VisionParams::default()).expect("camera loop");
    Controller::with_camera(model(), params(), camera).expect("controller")
}

/// The flange rotation at the pose.
pub fn flange_rotation() -> Matrix3<f64> {
    let model = model();
    let mut data = Data::new(&model);
    forward_kinematics(&model, &mut data, &pose());
    *data.base_from_flange().rotation.matrix()
}

/// The raw F/T reading (flange frame) for the tool's weight plus a contact force `f_base` at
/// the tip: `(Rᵀ(m g + f); c × Rᵀ m g + t × Rᵀ f)`.
pub fn reading(f_base: &Vector3<f64>) -> Vector6<f64> {
    let rotation = flange_rotation();
    let weight = rotation.transpose() * (GRAVITY * TOOL_MASS);
    let contact = rotation.transpose() * f_base;
    let force = weight + contact;
    let moment = tool_com().cross(&weight) + tool_tip().cross(&contact);
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}

/// The measurement at tick `k` (1 ms ticks) at the pose, with a contact force `f_base`.
pub fn at(k: u32, f_base: &Vector3<f64>) -> Measurement {
    Measurement {
        t: f64::from(k) * 1e-3,
        q: pose(),
        wrench: Some(reading(f_base)),
    }
}

/// Runs `controller` through `ticks` ticks from tick `from` with the contact force `f_base`.
pub fn run(controller: &mut Controller, from: u32, ticks: u32, f_base: &Vector3<f64>) {
    for k in from..from + ticks {
        controller.step(&at(k, f_base)).expect("tick");
    }
}
