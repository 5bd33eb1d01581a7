//! The ceiling camera as the controller meets it (SPEC §1, §4): frames captured at 30 Hz from
//! the true (possibly moving) camera, rendered with the markers and the tool, distorted by the
//! lens, and delivered one frame period after their capture.

use nalgebra::Vector3;
use visforce_control::vision::GreyImage;

use crate::camera::{LensDistortion, TrueCamera};
use crate::noise::Gaussian;
use crate::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};
use crate::runner::{render_config, FRAME_DT};
use crate::scenario::Scenario;
use crate::surface::{Surface, SurfaceShape};

/// The camera, its renderer and the frame in flight.
pub struct CameraRig {
    camera: TrueCamera,
    renderer: Renderer,
    noise: Gaussian,
    markers: Vec<MarkerDisk>,
    frame: GreyImage,
    lens: LensDistortion,
    next_capture: f64,
    /// The capture time of the frame in `frame`, not yet delivered.
    pending: Option<f64>,
}

impl CameraRig {
    /// The rig of `scenario`, the markers at `lifted` (on `surface`).
    pub fn new(scenario: &Scenario, surface: &SurfaceShape, lifted: &[Vector3<f64>]) -> Self {
        let camera = TrueCamera::new(&scenario.camera);
        let markers = lifted
            .iter()
            .map(|p| MarkerDisk {
                center: *p,
                normal: surface.normal(p),
            })
            .collect();
        Self {
            renderer: Renderer::new(
                RenderConfig {
                    blur_sigma_px: scenario.camera.blur_px,
                    ..render_config()
                },
                camera.intrinsics,
            ),
            frame: GreyImage::new(camera.intrinsics.width, camera.intrinsics.height),
            camera,
            noise: Gaussian::new(scenario.seed, 23),
            markers,
            lens: LensDistortion::new(scenario.camera.distortion_k1),
            next_capture: 0.0,
            pending: None,
        }
    }

    /// The true camera (for the metrics).
    pub fn camera(&self) -> &TrueCamera {
        &self.camera
    }

    /// The true camera, to schedule its move.
    pub fn camera_mut(&mut self) -> &mut TrueCamera {
        &mut self.camera
    }

    /// The image taken before the arm covers the markers (the arm parked out of view).
    pub fn reference_frame(&mut self) -> &GreyImage {
        let pose = self.camera.pose_at(0.0);
        self.renderer
            .render(&pose, &self.markers, None, &mut self.noise, &mut self.frame);
        self.lens.apply(&self.camera.intrinsics, &mut self.frame);
        &self.frame
    }

    /// Whether a frame is due at `t` (30 Hz from t = 0).
    pub fn due(&self, t: f64) -> bool {
        t >= self.next_capture - 1e-9
    }

    /// At a due time: the frame captured one period ago and its capture time, for delivery.
    pub fn delivery(&self) -> Option<(f64, &GreyImage)> {
        self.pending.map(|t| (t, &self.frame))
    }

    /// Captures the frame of time `t` with the tool at `tool`.
    pub fn capture(&mut self, t: f64, tool: &ToolGeometry) {
        let pose = self.camera.pose_at(t);
        self.renderer.render(
            &pose,
            &self.markers,
            Some(tool),
            &mut self.noise,
            &mut self.frame,
        );
        self.lens.apply(&self.camera.intrinsics, &mut self.frame);
        self.pending = Some(t);
        self.next_capture += FRAME_DT;
    }
}
