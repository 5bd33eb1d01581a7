//! The controller's perception on the simulator's rendered frames: sub-pixel centroids against
//! the projections of the markers' true centres (SPEC §4: ≤ 0.1 px RMS), and the tool marker.

use nalgebra::Vector3;
use visforce_sim::camera::TrueCamera;
use visforce_sim::noise::Gaussian;
use visforce_sim::render::{MarkerDisk, Renderer, ToolGeometry};
use visforce_sim::scenario::{CameraConfig, Scenario, S_PATH};
use visforce_sim::surface::Surface;
use visforce_sim::workcell::render_config;
use visforce_vision::guidance::VisionParams;
use visforce_vision::perception::{BlobClass, Perception};
use visforce_vision::GreyImage;

/// The nearest blob of `class` to `pixel`, and its distance.
fn nearest(
    blobs: &[visforce_vision::perception::Blob],
    class: BlobClass,
    pixel: &nalgebra::Vector2<f64>,
) -> Option<f64> {
    blobs
        .iter()
        .filter(|b| b.class == class)
        .map(|b| (b.centroid - pixel).norm())
        .min_by(f64::total_cmp)
}

#[test]
fn marker_centroids_on_rendered_frames_are_within_a_tenth_of_a_pixel_rms() {
    // The sloped plane: tilted disks, perspective, σ = 2 grey levels of camera noise.
    let scenario = Scenario::builtin("sloped").unwrap();
    let surface = visforce_sim::workcell::surface_of(&scenario);
    let camera = TrueCamera::new(&CameraConfig::default());
    let markers: Vec<MarkerDisk> = S_PATH
        .iter()
        .map(|m| {
            let p = Vector3::new(m[0], m[1], surface.height_at(m[0], m[1]).unwrap());
            MarkerDisk {
                center: p,
                normal: surface.normal(&p),
            }
        })
        .collect();
    let mut renderer = Renderer::new(render_config(), camera.intrinsics);
    let mut perception = Perception::new(VisionParams::default().perception, 256, 256).unwrap();
    let mut frame = GreyImage::new(256, 256);
    let (mut sum, mut n, mut worst) = (0.0, 0, 0.0f64);
    for seed in 0..20 {
        renderer.render(
            &camera.pose,
            &markers,
            None,
            &mut Gaussian::new(seed, 23),
            &mut frame,
        );
        let blobs = perception.detect(&frame).unwrap();
        assert_eq!(
            blobs
                .iter()
                .filter(|b| b.class == BlobClass::PathMarker)
                .count(),
            9,
            "seed {seed}"
        );
        for m in &markers {
            let truth = camera.pose.project(&camera.intrinsics, &m.center).unwrap();
            let d = nearest(blobs, BlobClass::PathMarker, &truth).unwrap();
            sum += d * d;
            n += 1;
            worst = worst.max(d);
        }
    }
    let rms = (sum / f64::from(n)).sqrt();
    eprintln!("rendered marker centroids: RMS {rms:.4} px, worst {worst:.4} px over {n}");
    assert!(rms <= 0.1, "{rms}");
}

#[test]
fn the_tool_marker_is_found_where_it_projects_and_the_marker_under_the_tool_is_hidden() {
    let camera = TrueCamera::new(&CameraConfig::default());
    let markers: Vec<MarkerDisk> = S_PATH
        .iter()
        .map(|m| MarkerDisk {
            center: Vector3::new(m[0], m[1], 0.2),
            normal: Vector3::z(),
        })
        .collect();
    // The tip 1 mm above marker 3, the tool vertical, its marker 0.10 m up.
    let tip = Vector3::new(0.58, -0.05, 0.201);
    let marker = tip + Vector3::new(0.0, 0.0, 0.10);
    let tool = ToolGeometry {
        tip,
        top: marker,
        marker,
    };
    let mut renderer = Renderer::new(render_config(), camera.intrinsics);
    let mut frame = GreyImage::new(256, 256);
    renderer.render(
        &camera.pose,
        &markers,
        Some(&tool),
        &mut Gaussian::new(3, 23),
        &mut frame,
    );
    let mut perception = Perception::new(VisionParams::default().perception, 256, 256).unwrap();
    let blobs = perception.detect(&frame).unwrap();
    let truth = camera.pose.project(&camera.intrinsics, &marker).unwrap();
    let d = nearest(blobs, BlobClass::ToolMarker, &truth).expect("tool marker found");
    eprintln!("tool marker centroid error {d:.4} px");
    assert!(d < 0.1, "{d}");
    let hidden = camera
        .pose
        .project(&camera.intrinsics, &markers[2].center)
        .unwrap();
    assert!(
        nearest(blobs, BlobClass::PathMarker, &hidden).is_none_or(|d| d > 2.0),
        "marker 3 should be hidden"
    );
    assert_eq!(
        blobs
            .iter()
            .filter(|b| b.class == BlobClass::PathMarker)
            .count(),
        8
    );
}

/// The built-in scenarios' markers are SPEC §5's S-path that the other crates' tests share.
#[test]
fn the_builtin_markers_are_the_s_path_the_tests_share() {
    assert_eq!(S_PATH, visforce_test_support::S_PATH);
}
