//! Whole frames: geometry of the blobs, occlusion, noise, blur, degenerate input.

use super::*;
use crate::scenario::S_PATH;
use nalgebra::{Matrix3, Rotation3, Vector2};
use std::time::Instant;

const SURFACE_Z: f64 = 0.20;

/// A camera 2 m above (0.6, 0, 0.2) looking straight down: `R = diag(1, −1, −1)`.
fn top_down_pose() -> CameraPose {
    let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let centre = Vector3::new(0.6, 0.0, SURFACE_Z + 2.0);
    CameraPose {
        rotation,
        translation: -(rotation * centre),
    }
}

/// SPEC §1: `R_BC = Rz(yaw)·Ry(tilt)·Rx(π)`, `C = T − (h / cos tilt)·z_C`, `R = R_BCᵀ`,
/// `S = −R C`, with the default target and height.
fn spec_pose(tilt_deg: f64, yaw_deg: f64) -> CameraPose {
    let target = Vector3::new(0.60, 0.025, SURFACE_Z);
    let height = 2.0;
    let tilt = tilt_deg.to_radians();
    let base_from_camera = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let z_c = base_from_camera.matrix().column(2).into_owned();
    let centre = target - z_c * (height / tilt.cos());
    let rotation = base_from_camera.matrix().transpose();
    CameraPose {
        rotation,
        translation: -(rotation * centre),
    }
}

fn quiet() -> RenderConfig {
    RenderConfig {
        background_noise: 0.0,
        ..RenderConfig::default()
    }
}

fn flat_marker(x: f64, y: f64) -> MarkerDisk {
    MarkerDisk {
        center: Vector3::new(x, y, SURFACE_Z),
        normal: Vector3::z(),
    }
}

/// The S path of SPEC §5 on the plane z = 0.20.
fn s_path() -> Vec<MarkerDisk> {
    S_PATH.iter().map(|&[x, y]| flat_marker(x, y)).collect()
}

/// A vertical stylus with its tip `height` above `point`, top 0.15 m and marker 0.10 m
/// above the tip (SPEC §1 Tool).
fn vertical_tool(point: Vector3<f64>, height: f64) -> ToolGeometry {
    let tip = point + Vector3::new(0.0, 0.0, height);
    ToolGeometry {
        tip,
        top: tip + Vector3::new(0.0, 0.0, 0.15),
        marker: tip + Vector3::new(0.0, 0.0, 0.10),
    }
}

fn render_one(
    config: RenderConfig,
    pose: &CameraPose,
    markers: &[MarkerDisk],
    tool: Option<&ToolGeometry>,
    seed: u64,
) -> GreyImage {
    let k = CameraIntrinsics::default();
    let mut renderer = Renderer::new(config, k);
    let mut out = GreyImage::new(k.width, k.height);
    renderer.render(pose, markers, tool, &mut Gaussian::new(seed, 0), &mut out);
    out
}

/// Intensity-weighted centroid and total darkness of `background − pixel` within `radius`
/// px of `around`.
fn dark_blob(
    image: &GreyImage,
    background: f64,
    around: Vector2<f64>,
    radius: f64,
) -> (Vector2<f64>, f64) {
    let mut sum = 0.0;
    let mut moment = Vector2::zeros();
    for y in 0..image.height() {
        for x in 0..image.width() {
            let p = Vector2::new(x as f64, y as f64);
            if (p - around).norm() > radius {
                continue;
            }
            let weight = background - f64::from(image.get(x, y).unwrap());
            sum += weight;
            moment += p * weight;
        }
    }
    (moment / sum, sum)
}

#[test]
fn a_top_down_disk_has_its_centroid_at_the_projected_centre_and_its_analytic_area() {
    let config = quiet();
    let pose = top_down_pose();
    let k = CameraIntrinsics::default();
    let contrast = config.background - config.marker_level;
    let radius_px = 0.5 * config.marker_diameter_m * k.focal_m / (k.pixel_m * 2.0);
    let analytic_area = std::f64::consts::PI * radius_px * radius_px;
    for (x, y) in [
        (0.6, 0.0),
        (0.6137, -0.0213),
        (0.55, 0.0871),
        (0.672, 0.1333),
    ] {
        let marker = flat_marker(x, y);
        let image = render_one(config, &pose, &[marker], None, 1);
        let centre = pose.project(&k, &marker.center).unwrap();
        let (centroid, darkness) = dark_blob(&image, config.background, centre, 6.0);
        let error = (centroid - centre).norm();
        let area = darkness / contrast;
        let area_error = area / analytic_area - 1.0;
        println!(
            "top-down marker at ({x}, {y}): centroid error {error:.4} px, area {area:.4} px² \
             vs analytic {analytic_area:.4} px² ({:+.3} %)",
            100.0 * area_error
        );
        assert!(error <= 0.05, "centroid error {error} px");
        assert!(area_error.abs() <= 0.02, "area {area} vs {analytic_area}");
    }
}

#[test]
fn a_tilted_camera_sees_the_disk_centroid_at_the_projected_centre() {
    let config = quiet();
    let pose = spec_pose(15.0, 0.0);
    let k = CameraIntrinsics::default();
    for marker in s_path() {
        let image = render_one(config, &pose, &[marker], None, 1);
        let centre = pose.project(&k, &marker.center).unwrap();
        let (centroid, _) = dark_blob(&image, config.background, centre, 6.0);
        let error = (centroid - centre).norm();
        println!(
            "tilt 15°: marker ({:.3}, {:.3}) at ({:.2}, {:.2}) px, centroid error {error:.4} px",
            marker.center.x, marker.center.y, centre.x, centre.y
        );
        assert!(error <= 0.1, "centroid error {error} px");
    }
}

#[test]
fn the_tool_hides_the_marker_under_its_tip_and_not_one_5_cm_away() {
    let config = quiet();
    let pose = spec_pose(15.0, 0.0);
    let k = CameraIntrinsics::default();
    let under = flat_marker(0.60, 0.025);
    let away = flat_marker(0.60, 0.075);
    let tool = vertical_tool(under.center, 0.001);
    let markers = [under, away];
    let with_tool = render_one(config, &pose, &markers, Some(&tool), 1);
    let without = render_one(config, &pose, &markers, None, 1);

    let c = pose.project(&k, &under.center).unwrap();
    let (cx, cy) = (c.x.round() as usize, c.y.round() as usize);
    let centre_level = f64::from(with_tool.get(cx, cy).unwrap());
    let tool_levels = [config.tool_level, config.tool_marker_level];
    assert!(
        tool_levels.iter().any(|l| (centre_level - l).abs() < 0.5),
        "pixel at the hidden marker's centre is {centre_level}"
    );
    // Mixtures of background, body and tool marker are never darker than the body.
    let mut darkest = 255u8;
    for y in cy - 3..=cy + 3 {
        for x in cx - 3..=cx + 3 {
            darkest = darkest.min(with_tool.get(x, y).unwrap());
        }
    }
    assert!(
        f64::from(darkest) >= config.tool_level - 0.5,
        "marker shows through: {darkest}"
    );

    let a = pose.project(&k, &away.center).unwrap();
    let (ax, ay) = (a.x.round() as usize, a.y.round() as usize);
    for y in ay - 4..=ay + 4 {
        for x in ax - 4..=ax + 4 {
            assert_eq!(with_tool.get(x, y), without.get(x, y), "({x}, {y})");
        }
    }
    assert!(
        without.get(ax, ay).unwrap() < 100,
        "the far marker is visible"
    );
}

#[test]
fn a_seed_fixes_the_noise() {
    let pose = spec_pose(15.0, 0.0);
    let markers = s_path();
    let tool = vertical_tool(markers[2].center, 0.01);
    let config = RenderConfig::default();
    let a = render_one(config, &pose, &markers, Some(&tool), 5);
    let b = render_one(config, &pose, &markers, Some(&tool), 5);
    let c = render_one(config, &pose, &markers, Some(&tool), 6);
    assert_eq!(a, b);
    assert_ne!(a, c);
    let differing = a
        .pixels()
        .iter()
        .zip(c.pixels())
        .filter(|(p, q)| p != q)
        .count();
    assert!(
        differing > a.pixels().len() / 2,
        "only {differing} pixels differ"
    );
}

#[test]
fn the_noise_has_the_configured_sigma() {
    let config = RenderConfig::default();
    let image = render_one(config, &top_down_pose(), &[], None, 3);
    let n = image.pixels().len() as f64;
    let mean = image.pixels().iter().map(|&p| f64::from(p)).sum::<f64>() / n;
    let var = image
        .pixels()
        .iter()
        .map(|&p| (f64::from(p) - mean).powi(2))
        .sum::<f64>()
        / n;
    // Rounding to integers adds 1/12 grey level² of variance.
    let expected = config.background_noise.powi(2) + 1.0 / 12.0;
    assert!((mean - config.background).abs() < 0.05, "mean {mean}");
    assert!(
        (var / expected - 1.0).abs() < 0.03,
        "variance {var} vs {expected}"
    );
}

#[test]
fn blur_keeps_the_centroid_and_the_total_darkness() {
    let pose = spec_pose(15.0, 0.0);
    let k = CameraIntrinsics::default();
    for (x, y) in [(0.6137, 0.0313), (0.55, -0.08)] {
        let marker = flat_marker(x, y);
        let centre = pose.project(&k, &marker.center).unwrap();
        let sharp = render_one(quiet(), &pose, &[marker], None, 1);
        let blurred_config = RenderConfig {
            blur_sigma_px: 1.0,
            ..quiet()
        };
        let blurred = render_one(blurred_config, &pose, &[marker], None, 1);
        let (c0, d0) = dark_blob(&sharp, quiet().background, centre, 10.0);
        let (c1, d1) = dark_blob(&blurred, quiet().background, centre, 10.0);
        let shift = (c1 - c0).norm();
        let change = d1 / d0 - 1.0;
        println!(
            "blur σ = 1 px on marker ({x}, {y}): centroid shift {shift:.4} px, darkness \
             {d0:.0} → {d1:.0} ({:+.3} %)",
            100.0 * change
        );
        assert!(shift <= 0.02, "centroid shift {shift}");
        assert!(change.abs() <= 0.01, "darkness {d0} → {d1}");
    }
}

#[test]
fn objects_behind_the_camera_or_with_nan_do_not_panic() {
    let k = CameraIntrinsics::default();
    let pose = spec_pose(15.0, 0.0);
    let nan = Vector3::new(f64::NAN, 0.0, 0.2);
    let camera = pose.centre();
    let markers = [
        flat_marker(0.6, 0.0),
        MarkerDisk {
            center: Vector3::new(0.6, 0.0, 10.0),
            normal: Vector3::z(),
        },
        MarkerDisk {
            center: nan,
            normal: Vector3::z(),
        },
        MarkerDisk {
            center: Vector3::new(0.6, 0.0, 0.2),
            normal: nan,
        },
        MarkerDisk {
            center: Vector3::new(0.6, 0.0, 0.2),
            normal: Vector3::zeros(),
        },
        MarkerDisk {
            center: Vector3::new(f64::INFINITY, 0.0, 0.2),
            normal: Vector3::z(),
        },
        // Straddling the camera plane: ray-cast over the whole image.
        MarkerDisk {
            center: camera,
            normal: Vector3::x(),
        },
    ];
    let tools = [
        ToolGeometry {
            tip: nan,
            top: nan,
            marker: nan,
        },
        ToolGeometry {
            tip: Vector3::new(0.6, 0.0, 0.3),
            top: Vector3::new(0.6, 0.0, 0.3),
            marker: nan,
        },
        ToolGeometry {
            tip: Vector3::new(0.6, 0.0, 5.0),
            top: Vector3::new(0.6, 0.0, 5.2),
            marker: Vector3::new(0.6, 0.0, 5.1),
        },
        ToolGeometry {
            tip: camera - Vector3::z(),
            top: camera + Vector3::z(),
            marker: camera,
        },
    ];
    let bad_configs = [
        quiet(),
        RenderConfig {
            supersampling: 0,
            blur_sigma_px: f64::NAN,
            ..RenderConfig::default()
        },
        RenderConfig {
            supersampling: usize::MAX,
            blur_sigma_px: 1e300,
            ..RenderConfig::default()
        },
        RenderConfig {
            marker_diameter_m: f64::NAN,
            tool_radius_m: -1.0,
            tool_marker_diameter_m: f64::INFINITY,
            background_noise: f64::NAN,
            background: f64::NAN,
            ..RenderConfig::default()
        },
    ];
    let nan_pose = CameraPose {
        rotation: Matrix3::from_element(f64::NAN),
        translation: Vector3::zeros(),
    };
    for config in bad_configs {
        let mut renderer = Renderer::new(config, k);
        let mut out = GreyImage::new(3, 5);
        let mut noise = Gaussian::new(1, 0);
        for tool in tools.iter().map(Some).chain([None]) {
            renderer.render(&pose, &markers, tool, &mut noise, &mut out);
            renderer.render(&nan_pose, &markers, tool, &mut noise, &mut out);
        }
        assert_eq!((out.width(), out.height()), (k.width, k.height));
    }
    let odd = CameraIntrinsics {
        width: 0,
        height: 7,
        focal_m: 0.0,
        ..k
    };
    let mut out = GreyImage::new(0, 0);
    Renderer::new(
        RenderConfig {
            blur_sigma_px: 2.0,
            ..RenderConfig::default()
        },
        odd,
    )
    .render(
        &pose,
        &markers,
        Some(&tools[3]),
        &mut Gaussian::new(1, 0),
        &mut out,
    );
}

#[test]
fn timing_of_a_full_frame() {
    let k = CameraIntrinsics::default();
    let pose = spec_pose(15.0, 0.0);
    let markers = s_path();
    let tool = vertical_tool(markers[2].center, 0.01);
    let mut out = GreyImage::new(k.width, k.height);
    let mut noise = Gaussian::new(9, 0);
    let mut times = vec![0.0; 300];
    for (name, config) in [
        (
            "default (8×8 samples, noise σ 2, no blur)",
            RenderConfig::default(),
        ),
        (
            "with blur σ 1 px",
            RenderConfig {
                blur_sigma_px: 1.0,
                ..RenderConfig::default()
            },
        ),
        (
            "4×4 samples",
            RenderConfig {
                supersampling: 4,
                ..RenderConfig::default()
            },
        ),
        ("no noise, no blur", quiet()),
    ] {
        let mut renderer = Renderer::new(config, k);
        renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
        for t in times.iter_mut() {
            let start = Instant::now();
            renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
            *t = start.elapsed().as_secs_f64() * 1e6;
        }
        times.sort_by(f64::total_cmp);
        println!(
            "render, 9 markers + tool, {name}: min {:.0} µs, median {:.0} µs per frame",
            times[0],
            times[times.len() / 2]
        );
    }
}

/// With the stylus ending at the tool marker the whole sphere is seen: its bright blob is
/// centred on the marker's projection. With the stylus going on to the flange (5 cm above
/// the marker, SPEC §1) a tilted camera sees part of the sphere hidden behind it.
#[test]
fn the_tool_marker_blob_is_centred_unless_the_stylus_above_hides_part_of_it() {
    let k = CameraIntrinsics::default();
    let pose = spec_pose(15.0, 0.0);
    // The body at the background level: only the sphere changes the image.
    let config = RenderConfig {
        tool_level: 150.0,
        ..quiet()
    };
    let contrast = config.tool_marker_level - config.background;
    let mut tool = vertical_tool(Vector3::new(0.58, -0.05, SURFACE_Z), 0.01);
    let m = pose.project(&k, &tool.marker).unwrap();
    let to_flange = tool.top;
    tool.top = tool.marker;
    let bright = |image: &GreyImage| {
        let (c, sum) = dark_blob(image, config.background, m, 8.0);
        // `dark_blob` weights by background − pixel; the blob is bright.
        (c, -sum / contrast)
    };
    let (centre, area) = bright(&render_one(config, &pose, &[], Some(&tool), 1));
    let radius_px = 0.5 * config.tool_marker_diameter_m * k.focal_m
        / (k.pixel_m * pose.to_camera(&tool.marker).norm());
    let disk_area = std::f64::consts::PI * radius_px * radius_px;
    println!(
        "tool marker, stylus ending at it: centroid error {:.4} px, area {area:.2} px² (disk of \
         the sphere's angular radius {disk_area:.2} px²)",
        (centre - m).norm()
    );
    assert!((centre - m).norm() < 0.05);
    assert!((area / disk_area - 1.0).abs() < 0.02);

    tool.top = to_flange;
    let (hidden_centre, hidden_area) = bright(&render_one(config, &pose, &[], Some(&tool), 1));
    println!(
        "tool marker, stylus on to the flange: centroid off by {:.3} px, {:.0} % of the sphere \
         visible",
        (hidden_centre - m).norm(),
        100.0 * hidden_area / area
    );
    assert!(hidden_area < area);
}

/// The S path with the tip 10 mm above the 3rd marker, seen by the SPEC §1 camera, with the
/// stylus ending at the tool marker and going on to the flange. Set
/// `VISFORCE_RENDER_DIR=/some/dir` to write both frames there as binary PGM.
#[test]
fn a_realistic_scene_shows_dark_markers_and_the_bright_tool_marker() {
    let k = CameraIntrinsics::default();
    let pose = spec_pose(15.0, 0.0);
    let markers = s_path();
    let to_flange = vertical_tool(markers[2].center, 0.010);
    let to_marker = ToolGeometry {
        top: to_flange.marker,
        ..to_flange
    };
    let config = RenderConfig::default();
    let m = pose.project(&k, &to_flange.marker).unwrap();
    let (mx, my) = (m.x.round() as usize, m.y.round() as usize);
    for (name, tool, brightest_at_least) in [
        ("scene", &to_marker, 240),
        ("scene_to_flange", &to_flange, 200),
    ] {
        let image = render_one(config, &pose, &markers, Some(tool), 11);
        for (i, marker) in markers.iter().enumerate().filter(|(i, _)| *i != 2) {
            let c = pose.project(&k, &marker.center).unwrap();
            let (cx, cy) = (c.x.round() as usize, c.y.round() as usize);
            assert!(
                image.get(cx, cy).unwrap() < 90,
                "{name}: marker {i} at ({cx}, {cy})"
            );
        }
        let brightest = (my - 3..=my + 3)
            .flat_map(|y| (mx - 3..=mx + 3).map(move |x| (x, y)))
            .map(|(x, y)| image.get(x, y).unwrap())
            .max()
            .unwrap();
        assert!(
            brightest >= brightest_at_least,
            "{name}: tool marker peak {brightest}"
        );
        if let Ok(dir) = std::env::var("VISFORCE_RENDER_DIR") {
            let mut bytes = format!("P5\n{} {}\n255\n", image.width(), image.height()).into_bytes();
            bytes.extend_from_slice(image.pixels());
            std::fs::write(
                std::path::Path::new(&dir).join(format!("{name}.pgm")),
                bytes,
            )
            .unwrap();
        }
    }
}
