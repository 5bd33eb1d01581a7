//! Whole-scenario behaviour of the closed loop with known-path guidance (release profile):
//! the SPEC §7 targets on the built-in scenarios, stability on the extreme surfaces, the
//! paper's undamped force loop failing where the SPEC §3 normal damping fixes it, contact loss
//! and recovery, the start transient, the paper-W law against the projected one, seeding,
//! coarse encoders, and rejection of bad scenarios before anything runs.
//!
//! Every run prints its summary as JSON on stderr (`--nocapture` shows it).

use std::sync::atomic::AtomicBool;

use visforce_control::TaskState;
use visforce_sim::targets::{FORCE, KNOWN_PATH};
use visforce_sim::{NullSink, Record, Scenario, SimError, Simulation, Summary, VecSink};
use visforce_test_support::scenario::{self as support, state_sequence};

/// The expected first contact: 20 mm above the surface at 2 mm/s after the 0.3 s tare.
const EXPECTED_FIRST_CONTACT_S: f64 = 0.3 + 0.020 / 0.002;

/// Builtin `name` with known-path guidance, then `overrides`.
fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    support::builtin(name, &[&["task.guidance=known_path"], overrides].concat())
}

/// Runs builtin `name` with `overrides` (known-path guidance) and prints the summary.
fn run(name: &str, overrides: &[&str]) -> Summary {
    let label = format!("{name} {overrides:?}");
    support::run(&scenario(name, overrides), &label, &mut NullSink)
}

/// As [`run`], keeping the records.
fn run_recorded(name: &str, overrides: &[&str]) -> (Summary, Vec<Record>) {
    let label = format!("{name} {overrides:?}");
    let mut sink = VecSink::default();
    let summary = support::run(&scenario(name, overrides), &label, &mut sink);
    (summary, sink.0)
}

/// SPEC §7's force and known-path targets (and a ramp overshoot of at most 3 %).
fn assert_known_path_targets(label: &str, s: &Summary) {
    assert!(s.completed, "{label}: not completed: {s:?}");
    assert_eq!(
        s.contact_losses, 0,
        "{label}: contact lost (or bounced): {s:?}"
    );
    let rms = s.force_rms_pct.expect("force rms");
    let max = s.force_max_pct.expect("force max");
    let peak = s.ramp_peak_pct.expect("ramp peak");
    let path = s.path_rms_mm.expect("path rms");
    assert!(
        rms <= FORCE.rms_pct,
        "{label}: force RMS {rms:.3} % > {} %",
        FORCE.rms_pct
    );
    assert!(
        max <= FORCE.max_pct,
        "{label}: force max {max:.3} % > {} %",
        FORCE.max_pct
    );
    assert!(peak <= 103.0, "{label}: ramp peak {peak:.2} % > 103 %");
    assert!(
        path <= KNOWN_PATH.rms_mm,
        "{label}: path RMS {path:.4} mm > {} mm",
        KNOWN_PATH.rms_mm
    );
}

/// RMS of `λ_true − λ_d` over the last `window_s` of tracking, as a fraction of λ_d.
fn late_tracking_rms_fraction(records: &[Record], lambda_d: f64, window_s: f64) -> f64 {
    let track: Vec<&Record> = records
        .iter()
        .filter(|r| r.state == TaskState::Track)
        .collect();
    let end = track.last().expect("tracking records").t;
    let late: Vec<f64> = track
        .iter()
        .filter(|r| r.t >= end - window_s)
        .map(|r| r.lambda_true - lambda_d)
        .collect();
    assert!(
        late.len() > 10,
        "too few late tracking records: {}",
        late.len()
    );
    (late.iter().map(|e| e * e).sum::<f64>() / late.len() as f64).sqrt() / lambda_d
}

fn relative_gap(a: f64, reference: f64) -> f64 {
    (a - reference).abs() / reference.abs()
}

#[test]
fn builtin_scenarios_meet_the_known_path_targets() {
    for name in ["flat", "sloped", "curved"] {
        let s = run(name, &[]);
        assert_known_path_targets(name, &s);
    }
}

#[test]
fn camera_moved_behaves_like_sloped_without_vision() {
    // With known-path guidance the camera is not used, so its move must change nothing.
    let s = run("camera-moved", &[]);
    assert_known_path_targets("camera-moved", &s);
}

#[test]
fn stable_on_the_stiffest_and_softest_surfaces() {
    // Both surfaces are run before anything is asserted, so a failure shows both sets of figures.
    let mut failures = Vec::new();
    for (k, b) in [("1e5", "100"), ("1e3", "10")] {
        let stiffness = format!("surface.stiffness_n_per_m={k}");
        let damping = format!("surface.damping_ns_per_m={b}");
        let overrides = [stiffness.as_str(), damping.as_str()];
        let label = format!("flat k={k} b={b}");
        let (s, records) = run_recorded("flat", &overrides);
        let lambda_d = scenario("flat", &[]).task.force_n;
        let late = late_tracking_rms_fraction(&records, lambda_d, 3.0);
        eprintln!(
            "{label}: RMS(λ_true − λ_d) over the last 3 s of tracking = {:.3} % of λ_d",
            100.0 * late
        );
        if !s.completed {
            failures.push(format!("{label}: not completed ({:?})", s.failure_reason));
        }
        if s.contact_losses != 0 {
            let lost: Vec<f64> = records
                .windows(2)
                .filter(|w| w[0].lambda_true > 0.0 && w[1].lambda_true <= 0.0)
                .map(|w| w[1].t)
                .collect();
            failures.push(format!(
                "{label}: {} contact loss(es), separations logged at t = {lost:?} s",
                s.contact_losses
            ));
        }
        let rms = s.force_rms_pct.unwrap_or(f64::INFINITY);
        if rms > 2.0 {
            failures.push(format!("{label}: force RMS {rms:.3} % > 2 %"));
        }
        if late > 0.02 {
            failures.push(format!(
                "{label}: sustained oscillation, RMS over the last 3 s {:.3} % of λ_d > 2 %",
                100.0 * late
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn paper_law_without_normal_damping_is_unstable_on_foam() {
    // SPEC §3: with normal penetration δ and λ = kδ + bδ̇, the paper's pure integral force loop
    // (K_dn = 0) has the characteristic polynomial
    //     s³ + Φb s² + Φ(k + bK_f) s + Φk K_f,
    // which by Routh–Hurwitz is stable only if Φb·(k + bK_f) > k K_f. On foam (k = 5e3 N/m,
    // b = 30 N·s/m) with K_f = 10 the right side needs Φb > kK_f/(k + bK_f) ≈ 9.4 s⁻¹, but the
    // arm's Φ = 0.05–0.28 gives Φb = 1.5–8.4 s⁻¹: unstable along the whole path. With the normal
    // damping K_dn the s² coefficient becomes K_dn + Φb, and K_dn = 15 puts it well above 9.4.
    let undamped = ["controller.kdn=0", "controller.gain_schedule=false"];
    let s = run("flat", &undamped);
    let max = s.force_max_pct.unwrap_or(f64::INFINITY);
    assert!(
        s.contact_losses > 0 || !s.completed || max > 20.0,
        "the paper's undamped force loop should fail on foam: {s:?}"
    );

    let damped = ["controller.kdn=15", "controller.gain_schedule=false"];
    let s = run("flat", &damped);
    assert!(s.completed, "K_dn = 15: not completed: {s:?}");
    assert_eq!(s.contact_losses, 0, "K_dn = 15: contact lost: {s:?}");
    let max = s.force_max_pct.expect("force max");
    assert!(
        max <= FORCE.max_pct,
        "K_dn = 15: force max {max:.3} % > {} %",
        FORCE.max_pct
    );
}

#[test]
fn recovers_from_a_dropped_surface() {
    let (s, records) = run_recorded("flat", &["surface.drop_at_s=15", "surface.drop_m=0.003"]);
    assert!(s.completed, "not completed after a 3 mm drop: {s:?}");
    assert!(s.contact_losses >= 1, "the drop should lose contact: {s:?}");
    assert!(s.lost_time_s > 0.5, "lost for only {} s", s.lost_time_s);
    let states = state_sequence(&records);
    let expected = [
        TaskState::Track,
        TaskState::Lost,
        TaskState::Ramp,
        TaskState::Track,
    ];
    assert!(
        states.windows(4).any(|w| w == expected),
        "no Track → Lost → Ramp → Track in {states:?}"
    );

    // Too deep to regain within the 5 s timeout at 2 mm/s: fails, with a summary.
    let s = run("flat", &["surface.drop_at_s=15", "surface.drop_m=0.02"]);
    assert!(!s.completed, "{s:?}");
    assert_eq!(s.final_state, TaskState::Failed, "{s:?}");
    let reason = s.failure_reason.as_deref().expect("a failure reason");
    assert!(
        reason.contains("contact"),
        "the failure reason should name the contact: {reason}"
    );
}

#[test]
fn start_transient_has_no_bounce_and_bounded_force() {
    for name in ["flat", "curved"] {
        // Log every control tick so that a short separation cannot fall between records.
        let (s, records) = run_recorded(name, &["log.rate_hz=1000"]);
        let lambda_d = scenario(name, &[]).task.force_n;
        let first = records
            .iter()
            .position(|r| r.lambda_true > 0.0)
            .expect("contact");
        let track = records
            .iter()
            .position(|r| r.state == TaskState::Track)
            .expect("tracking");
        assert!(first < track, "{name}: tracking before contact");
        let transient = &records[first..track];
        if let Some(r) = transient.iter().find(|r| r.lambda_true <= 0.0) {
            panic!(
                "{name}: separation at t = {:.3} s after first contact at {:.3} s",
                r.t, records[first].t
            );
        }
        let peak = transient.iter().map(|r| r.lambda_true).fold(0.0, f64::max);
        eprintln!(
            "{name}: start transient peak {:.2} % of λ_d, first contact {:?} s",
            100.0 * peak / lambda_d,
            s.first_contact_s
        );
        assert!(
            peak <= 1.05 * lambda_d,
            "{name}: peak {peak:.3} N before the end of the ramp > 1.05 λ_d = {:.3} N",
            1.05 * lambda_d
        );
        let t = s.first_contact_s.expect("first contact");
        assert!(
            (t - EXPECTED_FIRST_CONTACT_S).abs() <= 1.0,
            "{name}: first contact at {t:.3} s, expected ≈ {EXPECTED_FIRST_CONTACT_S} s"
        );
        assert_eq!(s.contact_losses, 0, "{name}: {s:?}");
    }
}

#[test]
fn paper_w_law_matches_the_projected_law_within_10_percent() {
    for name in ["flat", "sloped", "curved"] {
        let projected = run(name, &[]);
        let paper = run(name, &["controller.normal_law=paper_w"]);
        assert!(projected.completed, "{name} projected: {projected:?}");
        assert!(paper.completed, "{name} paper_w: {paper:?}");
        let (fp, fw) = (
            projected.force_rms_pct.unwrap(),
            paper.force_rms_pct.unwrap(),
        );
        assert!(
            relative_gap(fw, fp) <= 0.10,
            "{name}: force RMS paper_w {fw:.4} % vs projected {fp:.4} %"
        );
        let (pp, pw) = (projected.path_rms_mm.unwrap(), paper.path_rms_mm.unwrap());
        assert!(
            relative_gap(pw, pp) <= 0.10 || (pw - pp).abs() <= 0.005,
            "{name}: path RMS paper_w {pw:.5} mm vs projected {pp:.5} mm"
        );
    }
}

#[test]
fn same_seed_gives_identical_records_and_another_seed_differs() {
    let (_, a) = run_recorded("sloped", &["seed=7"]);
    let (_, b) = run_recorded("sloped", &["seed=7"]);
    assert!(!a.is_empty());
    assert_eq!(a.len(), b.len(), "same seed, different lengths");
    if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
        panic!("same seed, record {i} differs:\n{:?}\n{:?}", a[i], b[i]);
    }
    assert!(a == b);
    let (_, c) = run_recorded("sloped", &["seed=8"]);
    assert!(a != c, "seed 8 gave the same records as seed 7");
}

#[test]
fn coarse_puma_encoders_still_complete() {
    // Figures for the notes (1e-4 rad is about the PUMA's own encoder step); only sanity bounds
    // are asserted, after both scenarios have run.
    let mut failures = Vec::new();
    for name in ["flat", "curved"] {
        let s = run(name, &["encoder.resolution_rad=1e-4"]);
        let rms = s.force_rms_pct.unwrap_or(f64::INFINITY);
        let max = s.force_max_pct.unwrap_or(f64::INFINITY);
        eprintln!(
            "{name} with 1e-4 rad encoders: force RMS {rms:.3} %, max {max:.3} %, ramp peak {:?} %, path RMS {:?} mm",
            s.ramp_peak_pct, s.path_rms_mm
        );
        if !s.completed {
            failures.push(format!("{name}: not completed ({:?})", s.failure_reason));
        }
        if s.contact_losses != 0 {
            failures.push(format!("{name}: {} contact loss(es)", s.contact_losses));
        }
        if rms > 5.0 {
            failures.push(format!("{name}: force RMS {rms:.3} % > 5 %"));
        }
        if max > 20.0 {
            failures.push(format!("{name}: force max {max:.3} % > 20 %"));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn bad_scenarios_are_rejected_before_running() {
    // Out of reach (the plane extends there, the arm does not), though inside the markers' range.
    let err =
        Simulation::new(&scenario("flat", &["task.markers=[[0.8,0.35],[0.8,0.3]]"])).unwrap_err();
    assert!(
        matches!(
            err,
            SimError::UnreachableMarker { index: 0, .. } | SimError::MarkerOffSurface { .. }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("task.markers"), "{err}");

    // A start pose the arm cannot take: 0.9 m above the first marker.
    let err = Simulation::new(&scenario("flat", &["task.start_height_m=0.9"])).unwrap_err();
    assert!(
        matches!(
            err,
            SimError::UnreachableStart { .. } | SimError::SurfaceNotReached { .. }
        ),
        "{err:?}"
    );

    // Beyond the cylinder's radius (axis at x = 0.60, r = 0.10): no surface under the marker.
    let err = Simulation::new(&scenario(
        "flat",
        &[
            "surface.kind=cylinder",
            "surface.center_m=[0.60,0.0,0.10]",
            "surface.radius_m=0.10",
            "task.markers=[[0.75,0.0],[0.75,0.05]]",
        ],
    ))
    .unwrap_err();
    assert!(
        matches!(err, SimError::MarkerOffSurface { index: 0, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("task.markers"), "{err}");
}

#[test]
#[ignore]
fn trace_flat() {
    let mut scenario = Scenario::builtin(&std::env::var("SCEN").unwrap_or("flat".into())).unwrap();
    for o in std::env::var("SETS").unwrap_or_default().split_whitespace() {
        scenario.set(o).unwrap();
    }
    let mut sim = Simulation::new(&scenario).unwrap();
    let mut sink = visforce_sim::VecSink::default();
    let s = sim
        .run(&mut sink, &mut |_| {}, &AtomicBool::new(false))
        .unwrap();
    let from: f64 = std::env::var("FROM")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let to: f64 = std::env::var("TO")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1e9);
    for r in sink.0.iter().filter(|r| r.t >= from && r.t <= to) {
        eprintln!(
            "{:7.3} {:9} tip=({:.5},{:.5},{:.5}) d=({:.5},{:.5},{:.5}) lt={:.3} le={:.3} ld={:.3} n=({:.3},{:.3},{:.3}) pen={:.3} pe={:?}",
            r.t, r.state.as_str(), r.tip.x, r.tip.y, r.tip.z, r.tip_desired.x, r.tip_desired.y, r.tip_desired.z,
            r.lambda_true, r.lambda_est, r.lambda_d, r.n_est.x, r.n_est.y, r.n_est.z, r.penetration_mm, r.path_error_mm
        );
    }
    eprintln!("{}", serde_json::to_string(&s).unwrap());
}
