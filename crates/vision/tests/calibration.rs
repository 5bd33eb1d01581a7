//! Camera estimation (SPEC §4 "Camera estimation") on the SPEC §1 camera: exact recovery,
//! accuracy under 0.1 px noise, the planar two-fold ambiguity, false minima and degenerate sets.

use nalgebra::{Rotation3, Vector2, Vector3};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use visforce_vision::calibration::{
    estimate_camera, estimate_camera_from_layers, estimate_camera_on, CalibrationError,
    Correspondence, Degeneracy, Method, MIN_POINTS_DLT,
};
use visforce_vision::{CameraIntrinsics, CameraPose};

/// SplitMix64 with Box–Muller: seeded noise without a `rand` dependency.
struct Noise(u64);

impl Noise {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform on (0, 1].
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    fn gaussian(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// SPEC §1: `R_BC = Rz(yaw)·Ry(tilt)·Rx(π)`, `C = T − (h/cos tilt)·z_C`, `R = R_BCᵀ`, `S = −R C`.
fn spec_camera(yaw_deg: f64, tilt_deg: f64) -> CameraPose {
    let target = Vector3::new(0.60, 0.025, 0.20);
    let height = 2.0;
    let base_from_camera = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt_deg.to_radians())
        * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let z_c = base_from_camera * Vector3::z();
    let centre = target - z_c * (height / tilt_deg.to_radians().cos());
    let rotation = base_from_camera.inverse().into_inner();
    CameraPose {
        rotation,
        translation: -(rotation * centre),
    }
}

/// `count` points evenly spaced (by arc length) around a square of side `side` centred above
/// the SPEC target at height `z`: the tool marker tracing a calibration square.
fn square(side: f64, z: f64, count: usize) -> Vec<Vector3<f64>> {
    let corner = Vector2::new(0.60 - side / 2.0, 0.025 - side / 2.0);
    let directions = [Vector2::x(), Vector2::y(), -Vector2::x(), -Vector2::y()];
    (0..count)
        .map(|i| {
            let s = 4.0 * side * i as f64 / count as f64;
            let leg = ((s / side) as usize).min(3);
            let start = directions[..leg].iter().fold(corner, |p, d| p + d * side);
            (start + directions[leg] * (s - leg as f64 * side)).push(z)
        })
        .collect()
}

fn layers(heights: &[f64], per_layer: usize) -> Vec<Vector3<f64>> {
    heights
        .iter()
        .flat_map(|&z| square(0.10, z, per_layer))
        .collect()
}

fn observe(
    pose: &CameraPose,
    points: &[Vector3<f64>],
    sigma_px: f64,
    noise: &mut Noise,
) -> Vec<Correspondence> {
    let k = CameraIntrinsics::default();
    points
        .iter()
        .map(|p| {
            let pixel = pose.project(&k, p).expect("in front of the camera");
            assert!(k.contains(&pixel));
            let jitter = Vector2::new(noise.gaussian(), noise.gaussian()) * sigma_px;
            Correspondence {
                point: *p,
                pixel: pixel + jitter,
            }
        })
        .collect()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

mod calibration {
    use super::*;

    #[test]
    fn noise_free_three_layers_recover_the_pose_exactly_for_several_cameras() {
        let k = CameraIntrinsics::default();
        let points = layers(&[0.30, 0.35, 0.40], 20);
        for yaw in [0.0, 30.0, -45.0, 90.0, 180.0] {
            for tilt in [0.0, 15.0, 30.0] {
                let truth = spec_camera(yaw, tilt);
                let estimate =
                    estimate_camera(&k, &observe(&truth, &points, 0.0, &mut Noise(1))).unwrap();
                assert_eq!(estimate.method, Method::Dlt);
                let rotation_deg = estimate.pose.rotation_error_deg(&truth);
                let translation_m = (estimate.pose.translation - truth.translation).norm();
                assert!(
                    rotation_deg < 1e-6,
                    "yaw {yaw} tilt {tilt}: {rotation_deg} deg"
                );
                assert!(
                    translation_m < 1e-6,
                    "yaw {yaw} tilt {tilt}: {translation_m} m"
                );
                assert!(
                    estimate.reprojection_rms_px < 1e-6,
                    "yaw {yaw} tilt {tilt}: {} px",
                    estimate.reprojection_rms_px
                );
            }
        }
    }

    #[test]
    fn the_starts_shared_among_threads_give_the_same_estimate_to_the_bit() {
        let k = CameraIntrinsics::default();
        let points = layers(&[0.30, 0.35], 30);
        for (seed, (yaw, tilt)) in [(0.0, 15.0), (90.0, 15.0), (-135.0, 25.0)]
            .into_iter()
            .enumerate()
        {
            let truth = spec_camera(yaw, tilt);
            let observed = observe(&truth, &points, 0.1, &mut Noise(seed as u64));
            let alone = estimate_camera_from_layers(&k, &observed).unwrap();
            assert_eq!(estimate_camera_on(&k, &observed, true, 1), Ok(alone));
            for threads in [2, 3, 7, 64] {
                assert_eq!(
                    estimate_camera_on(&k, &observed, true, threads),
                    Ok(alone),
                    "{threads} threads"
                );
            }
            let planar = estimate_camera(&k, &observed[..30]);
            assert_eq!(estimate_camera_on(&k, &observed[..30], false, 2), planar);
        }
    }

    #[test]
    fn two_layers_50_mm_apart_with_0_1_px_noise_meet_the_0_2_degree_target() {
        let k = CameraIntrinsics::default();
        let points = layers(&[0.30, 0.35], 30);
        for (yaw, tilt) in [
            (0.0, 15.0),
            (0.0, 0.0),
            (0.0, 30.0),
            (90.0, 15.0),
            (-135.0, 25.0),
        ] {
            let truth = spec_camera(yaw, tilt);
            let mut errors = Vec::new();
            let mut rms = Vec::new();
            for seed in 0..50 {
                let observed = observe(&truth, &points, 0.1, &mut Noise(seed));
                let estimate = estimate_camera(&k, &observed).unwrap();
                errors.push(estimate.pose.rotation_error_deg(&truth));
                rms.push(estimate.reprojection_rms_px);
            }
            errors.sort_by(f64::total_cmp);
            rms.sort_by(f64::total_cmp);
            let worst = errors[errors.len() - 1];
            println!(
                "two layers, yaw {yaw}° tilt {tilt}°, σ = 0.1 px, 50 trials: rotation error median {:.3}°, 95th percentile {:.3}°, worst {worst:.3}°; RMS median {:.3} px",
                percentile(&errors, 0.5),
                percentile(&errors, 0.95),
                percentile(&rms, 0.5),
            );
            // SPEC §4's target (its study quotes the median); the 95th percentile meets it too.
            assert!(percentile(&errors, 0.5) < 0.2);
            assert!(percentile(&errors, 0.95) < 0.2, "yaw {yaw} tilt {tilt}");
        }
    }

    #[test]
    fn noise_free_planar_set_returns_the_true_solution_not_its_mirror() {
        let k = CameraIntrinsics::default();
        let points = square(0.10, 0.30, 60);
        for yaw in [0.0, 45.0, 180.0] {
            for tilt in [15.0, 30.0] {
                let truth = spec_camera(yaw, tilt);
                let estimate =
                    estimate_camera(&k, &observe(&truth, &points, 0.0, &mut Noise(1))).unwrap();
                assert_eq!(estimate.method, Method::Planar);
                let rotation_deg = estimate.pose.rotation_error_deg(&truth);
                assert!(
                    rotation_deg < 1e-6,
                    "yaw {yaw} tilt {tilt}: {rotation_deg} deg"
                );
                assert!((estimate.pose.translation - truth.translation).norm() < 1e-6);
                assert!(estimate.reprojection_rms_px < 1e-6);
                // The mirror twin is a distinct minimum the multi-start found and out-voted.
                let mirror = estimate
                    .runner_up_rms_px
                    .expect("the mirror solution is a second minimum");
                println!("planar, yaw {yaw}° tilt {tilt}°: mirror minimum at {mirror:.3} px");
                assert!(mirror > 0.1);
            }
        }
    }

    #[test]
    fn planar_sets_with_0_1_px_noise_are_accepted_only_when_the_mirror_is_out_voted() {
        let k = CameraIntrinsics::default();
        for (side, tilt) in [(0.10, 15.0), (0.10, 30.0), (0.20, 15.0), (0.30, 15.0)] {
            let points = square(side, 0.30, 60);
            let truth = spec_camera(0.0, tilt);
            let mut accepted = Vec::new();
            for seed in 0..50 {
                match estimate_camera(&k, &observe(&truth, &points, 0.1, &mut Noise(seed))) {
                    Ok(estimate) => accepted.push(estimate.pose.rotation_error_deg(&truth)),
                    Err(CalibrationError::FalseMinimum { .. }) => {}
                    Err(e) => panic!("side {side} tilt {tilt} seed {seed}: {e}"),
                }
            }
            accepted.sort_by(f64::total_cmp);
            let summary = match accepted.last() {
                Some(worst) => format!(
                    "rotation error median {:.3}°, worst {worst:.3}°",
                    percentile(&accepted, 0.5)
                ),
                None => "none accepted".to_owned(),
            };
            println!(
                "planar {side} m square, tilt {tilt}°, σ = 0.1 px: {} of 50 accepted ({summary}), {} rejected as false minima",
                accepted.len(),
                50 - accepted.len()
            );
            assert!(
                accepted.iter().all(|&e| e < 1.0),
                "an accepted planar estimate is the mirror: {accepted:?}"
            );
            // A 20 cm or larger square tells the two solutions apart under this noise.
            if side >= 0.2 {
                assert_eq!(accepted.len(), 50);
            }
        }
    }

    #[test]
    fn small_noisy_planar_sets_seen_from_far_are_rejected_as_false_minima() {
        // A 4 cm square 2 m away is nearly orthographic: the mirror solution fits 0.1 px noise about
        // as well as the truth (with the check disabled, 6 of 50 best minima were the ≈ 31° mirror).
        let k = CameraIntrinsics::default();
        let truth = spec_camera(0.0, 15.0);
        let points = square(0.04, 0.30, 60);
        for seed in 0..10 {
            match estimate_camera(&k, &observe(&truth, &points, 0.1, &mut Noise(seed))) {
                Err(CalibrationError::FalseMinimum {
                    best_px,
                    runner_up_px,
                }) => {
                    println!("4 cm square, seed {seed}: best {best_px:.3} px, runner-up {runner_up_px:.3} px");
                    assert!(runner_up_px < 2.0 * best_px.max(0.05));
                }
                other => panic!("seed {seed}: expected a false minimum, got {other:?}"),
            }
        }
    }

    #[test]
    fn too_few_collinear_or_tiny_sets_are_rejected() {
        let k = CameraIntrinsics::default();
        let truth = spec_camera(0.0, 15.0);
        let estimate = |points: &[Vector3<f64>]| {
            estimate_camera(&k, &observe(&truth, points, 0.0, &mut Noise(1)))
        };

        let three = square(0.10, 0.30, 4)[..3].to_vec();
        assert_eq!(
            estimate(&three),
            Err(CalibrationError::TooFewPoints {
                got: 3,
                required: 4
            })
        );

        let mut five = square(0.10, 0.30, 4);
        five.push(Vector3::new(0.60, 0.025, 0.35));
        assert_eq!(
            estimate(&five),
            Err(CalibrationError::TooFewPoints {
                got: 5,
                required: 6
            })
        );

        let line: Vec<Vector3<f64>> = (0..20)
            .map(|i| Vector3::new(0.55 + 0.005 * i as f64, 0.0, 0.30 + 0.002 * i as f64))
            .collect();
        assert!(
            matches!(estimate(&line), Err(CalibrationError::Degenerate { .. })),
            "{:?}",
            estimate(&line)
        );

        // A plane through the optical centre is seen edge-on: its image is a line.
        let target = Vector3::new(0.60, 0.025, 0.20);
        let sight = (truth.centre() - target).normalize();
        let edge_on: Vec<Vector3<f64>> = (0..20)
            .map(|i| {
                target + Vector3::x() * (0.01 * (i % 5) as f64) + sight * (0.05 * (i / 5) as f64)
            })
            .collect();
        assert!(
            matches!(
                estimate(&edge_on),
                Err(CalibrationError::Degenerate(Degeneracy::ImageCollinear { ratio, limit }))
                    if ratio < limit
            ),
            "{:?}",
            estimate(&edge_on)
        );

        let tiny: Vec<Vector3<f64>> = layers(&[0.30, 0.3005], 10)
            .iter()
            .map(|p| {
                Vector3::new(0.60, 0.025, 0.30) + (p - Vector3::new(0.60, 0.025, 0.30)) * 0.005
            })
            .collect();
        assert!(
            matches!(estimate(&tiny), Err(CalibrationError::Degenerate { .. })),
            "{:?}",
            estimate(&tiny)
        );
    }

    #[test]
    fn each_degeneracy_is_named_with_its_measure() {
        let k = CameraIntrinsics::default();
        let truth = spec_camera(0.0, 15.0);
        let estimate = |points: &[Vector3<f64>]| {
            estimate_camera(&k, &observe(&truth, points, 0.0, &mut Noise(1)))
        };
        let centre = Vector3::new(0.60, 0.025, 0.30);

        // 5 mm across: below the 1 cm the estimate needs.
        let small: Vec<Vector3<f64>> = layers(&[0.30, 0.35], 10)
            .iter()
            .map(|p| centre + (p - centre) * 0.05)
            .collect();
        match estimate(&small) {
            Err(CalibrationError::Degenerate(Degeneracy::TooSmall { extent_m, min_m })) => {
                assert!(extent_m < min_m && extent_m > 0.004, "{extent_m}");
                assert_eq!(min_m, 0.01);
            }
            other => panic!("small: {other:?}"),
        }
        let message = estimate(&small).map_err(|e| e.to_string());
        assert!(
            matches!(&message, Err(m) if m.contains("mm, required ≥ 10 mm")),
            "{message:?}"
        );

        // 3 cm along the line of sight: 3 cm in space, under 3 px in the image.
        let sight = (truth.centre() - centre).normalize();
        let mut along_sight: Vec<Vector3<f64>> = (0..8)
            .map(|i| centre + sight * (0.004 * i as f64))
            .collect();
        along_sight.extend(
            (0..8).map(|i| centre + sight * (0.004 * i as f64) + Vector3::new(0.0, 0.0005, 0.0)),
        );
        match estimate(&along_sight) {
            Err(CalibrationError::Degenerate(Degeneracy::ImageTooSmall { extent_px, min_px })) => {
                assert!(extent_px < min_px, "{extent_px}");
            }
            other => panic!("along the line of sight: {other:?}"),
        }

        let line: Vec<Vector3<f64>> = (0..20)
            .map(|i| Vector3::new(0.55 + 0.005 * i as f64, 0.0, 0.30 + 0.002 * i as f64))
            .collect();
        match estimate(&line) {
            Err(CalibrationError::Degenerate(Degeneracy::Collinear { ratio, limit })) => {
                assert!(ratio < limit, "{ratio}");
            }
            other => panic!("line: {other:?}"),
        }

        // One layer where two were required: the plane homography is not tried.
        let one_layer = observe(&truth, &square(0.10, 0.30, 40), 0.0, &mut Noise(1));
        assert!(estimate_camera(&k, &one_layer).is_ok());
        match estimate_camera_from_layers(&k, &one_layer) {
            Err(CalibrationError::Degenerate(Degeneracy::Coplanar { ratio, limit })) => {
                assert!(ratio < 1e-9 && limit == 1e-3, "{ratio}");
            }
            other => panic!("one layer: {other:?}"),
        }
        let two_layers = observe(&truth, &layers(&[0.30, 0.35], 20), 0.0, &mut Noise(1));
        assert_eq!(
            estimate_camera_from_layers(&k, &two_layers).map(|e| e.method),
            Ok(Method::Dlt)
        );
        assert_eq!(
            estimate_camera_from_layers(&k, &two_layers[..3]),
            Err(CalibrationError::TooFewPoints {
                got: 3,
                required: MIN_POINTS_DLT
            })
        );
    }

    #[test]
    fn points_behind_the_camera_or_non_finite_inputs_are_errors() {
        let k = CameraIntrinsics::default();
        let truth = spec_camera(0.0, 15.0);
        // The pinhole formula applied to points behind the camera (z_c < 0), as a bad detector or a
        // mislabelled frame might deliver.
        let raw_pixel = |p: &Vector3<f64>| {
            let pc = truth.to_camera(p);
            Vector2::new(k.u0, k.v0) + Vector2::new(pc.x, pc.y) * (k.focal_m / (k.pixel_m * pc.z))
        };
        let raw = |points: &[Vector3<f64>]| -> Vec<Correspondence> {
            points
                .iter()
                .map(|p| Correspondence {
                    point: *p,
                    pixel: raw_pixel(p),
                })
                .collect()
        };

        let above_camera: Vec<Vector3<f64>> = layers(&[2.6, 2.7], 10);
        assert!(above_camera.iter().all(|p| truth.to_camera(p).z < 0.0));
        assert_eq!(
            estimate_camera(&k, &raw(&above_camera)),
            Err(CalibrationError::BehindCamera)
        );

        let mut mixed = layers(&[0.30, 0.35], 20);
        mixed.extend(square(0.10, 2.6, 4));
        assert_eq!(
            estimate_camera(&k, &raw(&mixed)),
            Err(CalibrationError::BehindCamera)
        );

        let mut observed = observe(&truth, &layers(&[0.30, 0.35], 20), 0.0, &mut Noise(1));
        observed[7].pixel.x = f64::NAN;
        assert_eq!(
            estimate_camera(&k, &observed),
            Err(CalibrationError::NonFinite { index: 7 })
        );
        observed[7].pixel.x = 100.0;
        observed[3].point.z = f64::INFINITY;
        assert_eq!(
            estimate_camera(&k, &observed),
            Err(CalibrationError::NonFinite { index: 3 })
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 32,
            rng_seed: RngSeed::Fixed(0x5eed_2000),
            failure_persistence: None,
            ..ProptestConfig::default()
        })]

        #[test]
        fn any_camera_above_the_table_is_recovered_exactly_from_two_layers(yaw in -180.0..180.0f64, tilt in 0.0..35.0f64) {
            let truth = spec_camera(yaw, tilt);
            let points = layers(&[0.30, 0.35], 30);
            let estimate = estimate_camera(&CameraIntrinsics::default(), &observe(&truth, &points, 0.0, &mut Noise(3))).unwrap();
            prop_assert!(estimate.pose.rotation_error_deg(&truth) < 1e-6);
            prop_assert!((estimate.pose.translation - truth.translation).norm() < 1e-6);
        }
    }
}
