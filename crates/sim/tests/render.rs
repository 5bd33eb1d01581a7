//! The renderer allocates nothing per frame after its first (SPEC §4 Images; STYLE "Fixed
//! sizes, no allocation"): counted with a global allocator, per thread.

use nalgebra::{Matrix3, Vector3};
use visforce_sim::camera::LensDistortion;
use visforce_sim::noise::Gaussian;
use visforce_sim::render::{MarkerDisk, RenderConfig, Renderer, ToolGeometry};
use visforce_test_support::alloc::{on_this_thread, Counting};
use visforce_vision::{CameraIntrinsics, CameraPose, GreyImage};

// Counted per thread, so that the harness and the binary's other tests, running on their own
// threads, do not disturb the count.
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn rendering_a_frame_does_not_allocate() {
    let k = CameraIntrinsics::default();
    let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let pose = CameraPose {
        rotation,
        translation: -(rotation * Vector3::new(0.6, 0.0, 2.2)),
    };
    let markers: Vec<MarkerDisk> = (0..9)
        .map(|i| MarkerDisk {
            center: Vector3::new(0.52 + 0.02 * f64::from(i), 0.01 * f64::from(i), 0.2),
            normal: Vector3::z(),
        })
        .collect();
    let tip = Vector3::new(0.6, 0.02, 0.21);
    let tool = ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.15),
        marker: tip + Vector3::new(0.0, 0.0, 0.10),
    };
    for config in [
        RenderConfig::default(),
        RenderConfig {
            blur_sigma_px: 1.2,
            ..RenderConfig::default()
        },
    ] {
        let mut renderer = Renderer::new(config, k);
        let mut out = GreyImage::new(k.width, k.height);
        let mut noise = Gaussian::new(3, 0);
        renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
        let before = on_this_thread();
        for _ in 0..5 {
            renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
            renderer.render(&pose, &markers[..3], None, &mut noise, &mut out);
        }
        assert_eq!(
            on_this_thread() - before,
            0,
            "blur σ {}",
            config.blur_sigma_px
        );
    }
}

#[test]
fn distorting_a_frame_does_not_allocate_after_the_first() {
    let k = CameraIntrinsics::default();
    let mut frame = GreyImage::new(k.width, k.height);
    for (i, p) in frame.pixels_mut().iter_mut().enumerate() {
        *p = (i % 251) as u8;
    }
    let original = frame.clone();
    let mut lens = LensDistortion::new(2.0);
    lens.apply(&k, &mut frame);
    assert_ne!(frame, original, "k1 = 2 changed nothing");
    let before = on_this_thread();
    for _ in 0..5 {
        lens.apply(&k, &mut frame);
    }
    assert_eq!(on_this_thread() - before, 0);
}
