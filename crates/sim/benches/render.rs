//! One camera frame: rendering (SPEC §4 Images) and the controller's perception of it.
//! Run: `cargo bench -p visforce-sim --bench render`.

use divan::{black_box, Bencher};
use nalgebra::Vector3;
use visforce_sim::camera::TrueCamera;
use visforce_sim::noise::Gaussian;
use visforce_sim::render::{MarkerDisk, Renderer, ToolGeometry};
use visforce_sim::scenario::{CameraConfig, S_PATH};
use visforce_sim::workcell::render_config;
use visforce_vision::guidance::VisionParams;
use visforce_vision::perception::Perception;
use visforce_vision::GreyImage;

fn main() {
    divan::main();
}

fn scene() -> (TrueCamera, Vec<MarkerDisk>, ToolGeometry) {
    let camera = TrueCamera::new(&CameraConfig::default());
    let markers = S_PATH
        .iter()
        .map(|m| MarkerDisk {
            center: Vector3::new(m[0], m[1], 0.2),
            normal: Vector3::z(),
        })
        .collect();
    let tip = Vector3::new(0.60, -0.02, 0.2);
    let tool = ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.1),
        marker: tip + Vector3::new(0.0, 0.0, 0.1),
    };
    (camera, markers, tool)
}

#[divan::bench]
fn render_frame(b: Bencher) {
    let (camera, markers, tool) = scene();
    let mut renderer = Renderer::new(render_config(), camera.intrinsics);
    let mut noise = Gaussian::new(1, 23);
    let mut frame = GreyImage::new(256, 256);
    b.bench_local(|| {
        renderer.render(&camera.pose, &markers, Some(&tool), &mut noise, &mut frame);
        black_box(frame.pixels()[0])
    });
}

#[divan::bench]
fn perceive_frame(b: Bencher) {
    let (camera, markers, tool) = scene();
    let mut renderer = Renderer::new(render_config(), camera.intrinsics);
    let mut frame = GreyImage::new(256, 256);
    renderer.render(
        &camera.pose,
        &markers,
        Some(&tool),
        &mut Gaussian::new(1, 23),
        &mut frame,
    );
    let mut perception =
        Perception::new(VisionParams::default().perception, 256, 256).expect("perception");
    b.bench_local(|| {
        black_box(
            perception
                .detect(black_box(&frame))
                .map(|blobs| blobs.len()),
        )
    });
}
