//! The uncalibrated camera loop (SPEC §4, the paper's §IV): the camera model, the grey image
//! the camera delivers, perception (blobs → markers and tool point), camera estimation, and
//! the visual planner.

pub mod calibration;
pub mod camera;
pub mod estimate;
pub mod guidance;
pub mod image;
pub mod perception;
pub mod planner;

pub use camera::{CameraIntrinsics, CameraPose};
pub use image::GreyImage;
