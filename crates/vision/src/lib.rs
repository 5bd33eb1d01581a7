//! The uncalibrated camera loop (SPEC §4, the paper's §IV): the camera model, the grey image
//! the camera delivers, perception (blobs → markers and tool point), camera estimation, and
//! the visual planner.
//!
//! The crate knows no arm: it depends on neither the model nor the controller. The controller
//! feeds it kinematics and task events and reads its plan; a frame's path through it is
//! `perception` (blobs → markers, tool point) → `guidance` (calibration points, camera-move
//! watch, matching) → `planner` (the image-space plan). Nothing here runs per control tick
//! but [`guidance::VisionGuidance::velocity_at`]; the camera estimate
//! ([`calibration::estimate_camera_on`]) is the one place that starts threads, scoped ones,
//! and only when a caller asks for more than one.

pub mod calibration;
pub mod camera;
mod error;
pub mod estimate;
pub mod guidance;
pub mod image;
mod pass;
pub mod perception;
pub mod planner;

pub use camera::{CameraIntrinsics, CameraPose};
pub use error::VisionError;
pub use image::GreyImage;
pub use pass::{CalibrationPass, PassFrames};
