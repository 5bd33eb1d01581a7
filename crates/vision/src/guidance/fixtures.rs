//! Fixtures for the vision loop's unit tests: an overhead camera estimate and a marker map
//! under it.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::{VisionGuidance, VisionParams};
use crate::calibration::{Estimate, Method};
use crate::perception::MarkerMap;
use crate::CameraPose;

/// A camera 2 m above (0.6, 0) looking straight down.
pub fn overhead() -> Estimate {
    let rotation = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let centre = Vector3::new(0.6, 0.0, 2.0);
    Estimate {
        pose: CameraPose {
            rotation,
            translation: -(rotation * centre),
        },
        reprojection_rms_px: 0.02,
        method: Method::Dlt,
        runner_up_rms_px: None,
        iterations: 5,
    }
}

/// A loop whose reference image showed three markers, the first at the image of `first`
/// (on the table), the others 30 and 60 px on.
pub fn with_markers(first: Vector3<f64>) -> VisionGuidance {
    let mut v = VisionGuidance::new(VisionParams::default()).expect("vision");
    let k = v.params.intrinsics;
    let a = overhead().pose.project(&k, &first).expect("in view");
    let positions = [a, a + Vector2::new(30.0, 0.0), a + Vector2::new(60.0, 5.0)];
    v.reference = Some(MarkerMap::from_positions(&positions).expect("map"));
    v
}
