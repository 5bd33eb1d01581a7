//! What runs on the robot: force sensing, the hybrid force/position law of SPEC §3 (the paper's
//! §III, corrected), guidance along the surface (a known path, the camera, or a user's [`Guidance`]), joint-velocity estimation and the task state machine.
//!
//! The crate takes sensor readings (joint angles, a wrench, a time stamp) and returns torques; it
//! owns no clock and no I/O, and [`Controller::step`] does not allocate. Neither the tick nor a
//! camera frame starts a thread, and the crate owns none: the camera loop is `visforce-vision`'s,
//! whose camera estimate (made off the tick) may share its starts among scoped threads.

pub mod chatter;
mod controller;
mod error;
pub mod filter;
pub mod force;
pub mod guidance;
pub mod joint_monitor;
pub mod law;
pub mod path;
pub mod probe;
pub mod recovery;
pub mod safe_stop;
pub mod spline;
mod stiffness;
pub mod trajectory;
pub mod velocity;
pub mod wrench_guard;

pub use controller::{
    Controller, ControllerParams, FailureReason, Measurement, OrientationMode, Output,
    PostureParams, SafetyLimits, TaskState, Telemetry,
};
pub use error::ControlError;
pub use guidance::{Guidance, HoldContact, PathGuidance};
pub use law::{Gains, NormalLaw};
pub use path::KnownPath;
pub use stiffness::StiffnessEstimator;
pub use velocity::VelocityMethod;
