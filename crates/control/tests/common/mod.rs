//! Shared fixtures of the controller's integration tests: the PUMA 560 with the 0.2 kg stylus,
//! a pose with the tool pointing down, a known-path controller starting under its tip, and the
//! F/T reading a contact force gives.

// Each test binary uses a part of these.
#![allow(dead_code, unused_imports)]

use nalgebra::{Matrix3, Vector3};
use visforce_control::{Controller, ControllerParams, KnownPath, PathGuidance};
use visforce_model::{forward_kinematics, Data, JointVector, Model};
pub use visforce_test_support::stylus::{
    model, pose, reading, tool_com, tool_tip, FORCE, TOOL_MASS,
};

/// The flange rotation and the tip position at `q`.
pub fn flange_and_tip(model: &Model, q: &JointVector) -> (Matrix3<f64>, Vector3<f64>) {
    let mut data = Data::new(model);
    let tip = forward_kinematics(model, &mut data, q).translation.vector;
    (*data.base_from_flange().rotation.matrix(), tip)
}

/// A controller on a known path that starts under the tip at `q`.
pub fn controller(model: &Model, q: &JointVector) -> Controller {
    // The joints are held still: the slide that opens the first ramp (tested in the closed
    // loop) cannot happen, and the ramp is SPEC's 1 s.
    controller_sliding(model, q, 0.0)
}

/// As [`controller`], the first ramp opening with a slide of `slide_m` (m; the default 5 mm
/// moves the reference only: the joints stay where the test holds them).
pub fn controller_sliding(model: &Model, q: &JointVector, slide_m: f64) -> Controller {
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
    params.ramp_slide.distance_m = slide_m;
    Controller::new(model.clone(), params, Box::new(PathGuidance::new(path))).expect("controller")
}
