//! A renderer used frame after frame draws each frame as a fresh one would: it puts back only
//! what the last frame wrote, and the rest of its workspace must still be the background.

use super::*;
use nalgebra::Matrix3;

fn pose() -> CameraPose {
    let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let centre = Vector3::new(0.6, 0.0, 2.2);
    CameraPose {
        rotation,
        translation: -(rotation * centre),
    }
}

fn tool_at(x: f64, y: f64) -> ToolGeometry {
    let tip = Vector3::new(x, y, 0.2);
    ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.1),
        marker: tip + Vector3::new(0.0, 0.0, 0.1),
    }
}

#[test]
fn a_reused_renderer_draws_each_frame_as_a_fresh_one() {
    let markers: Vec<MarkerDisk> = (0..6)
        .map(|i| MarkerDisk {
            center: Vector3::new(0.5 + 0.04 * i as f64, -0.05 + 0.02 * i as f64, 0.2),
            normal: Vector3::z(),
        })
        .collect();
    for blur_sigma_px in [0.0, 0.8] {
        let config = RenderConfig {
            blur_sigma_px,
            ..RenderConfig::default()
        };
        let intrinsics = CameraIntrinsics::default();
        let mut reused = Renderer::new(config, intrinsics);
        let mut noise = Gaussian::new(3, 7);
        let mut frame = GreyImage::new(intrinsics.width, intrinsics.height);
        // Frames with the tool in different places, then one without markers.
        let scenes: [(&[MarkerDisk], ToolGeometry); 4] = [
            (&markers, tool_at(0.55, 0.0)),
            (&markers, tool_at(0.65, 0.06)),
            (&[], tool_at(0.62, -0.04)),
            (&markers, tool_at(0.58, 0.02)),
        ];
        for (k, (ms, tool)) in scenes.iter().enumerate() {
            reused.render(&pose(), ms, Some(tool), &mut noise, &mut frame);
            // A fresh renderer, its noise stream where the reused one's was before this frame.
            let mut fresh = Renderer::new(config, intrinsics);
            let mut fresh_noise = Gaussian::new(3, 7);
            for _ in 0..2 * k {
                fresh_noise.uniform(0.0, 1.0);
            }
            let mut expected = GreyImage::new(intrinsics.width, intrinsics.height);
            fresh.render(&pose(), ms, Some(tool), &mut fresh_noise, &mut expected);
            assert!(
                frame.pixels() == expected.pixels(),
                "blur {blur_sigma_px}, frame {k}: the reused renderer's frame differs"
            );
        }
    }
}
