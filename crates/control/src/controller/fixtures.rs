//! Test fixtures for the controller's unit tests: the PUMA 560 with SPEC §1's 0.2 kg stylus, a
//! pose with the tool pointing down, a controller holding the contact, and the F/T reading of
//! a contact force.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::{forward_kinematics, Data, JointVector};
use visforce_test_support::stylus;
pub use visforce_test_support::stylus::{model, pose, tool_com, tool_tip, FORCE, TOOL_MASS};

use super::events::{EstimateEvent, Events, GuidanceKind};
use super::{Controller, ControllerParams, Measurement};
use crate::force::ContactEstimate;
use crate::guidance::HoldContact;
use crate::law::TipState;
use visforce_vision::guidance::{VisionGuidance, VisionParams};

/// The controller's defaults for the stylus and the paper's force.
pub fn plain_params() -> ControllerParams {
    ControllerParams::new(FORCE, TOOL_MASS, tool_com(), tool_tip())
}

/// [`plain_params`] with the joint monitor's stuck-encoder and actuator checks off.
pub fn params() -> ControllerParams {
    let mut params = plain_params();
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

/// The raw F/T reading (flange frame) at the pose for the tool's weight plus a contact force
/// `f_base` at the tip.
pub fn reading(f_base: &Vector3<f64>) -> Vector6<f64> {
    stylus::reading(&flange_rotation(), f_base)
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

/// A tick's events at `t` with nothing happening: no contact, no camera news, no estimate.
pub fn quiet_events(t: f64, guidance: GuidanceKind) -> Events {
    Events {
        t,
        elapsed: 0.0,
        lambda: 0.0,
        ramp_duration: 1.0,
        contact_lost: false,
        touch_receding: false,
        guidance,
        move_pending: false,
        camera_moved: false,
        finished: false,
        pattern_done: false,
        on_surface_pass: false,
        recovery_since: None,
        estimate: EstimateEvent::Idle,
    }
}

/// A tip at rest at `position`, the tool pointing as the base frame.
pub fn tip_at(position: Vector3<f64>) -> TipState {
    TipState {
        position,
        rotation: Matrix3::identity(),
        velocity: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
    }
}

/// A contact pressing `lambda` (N) along `+z`, the surface's normal.
pub fn touching(lambda: f64) -> ContactEstimate {
    ContactEstimate {
        force: Vector3::z() * lambda,
        normal: Vector3::z(),
        normal_rate: Vector3::zeros(),
        lambda,
        moment_residual: 0.0,
    }
}
