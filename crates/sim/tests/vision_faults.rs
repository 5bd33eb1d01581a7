//! The camera faults of issue 7's catalogue and defect 13 (a camera knocked in any phase), on
//! the closed loop with vision guidance (release profile): frames that never arrive, extra
//! latency, a blocked view, a lighting change, spurious specks, and a camera move in the
//! free-space pass, the approach, the ramp, the on-surface pass, tracking and both recoveries.
//!
//! The path bounds are what the loop keeps under faults, with a margin
//! (`targets::VISION_PATH_TODAY`; without faults it meets SPEC §7's `targets::VISION_PATH`, see
//! `tests/vision.rs`). Every run prints its summary as JSON
//! on stderr (`--nocapture` shows it).

use visforce_control::TaskState;
use visforce_sim::targets::{self, CAMERA_ANGLE_DEG, VISION_PATH_TODAY};
use visforce_sim::{Record, Simulation, Summary};
use visforce_test_support::scenario::{self as support, builtin, HashingSink};

/// Runs `sim` and prints its summary.
fn run_sim(mut sim: Simulation, label: &str) -> (Summary, HashingSink) {
    let mut sink = HashingSink::default();
    let summary = support::run_sim(&mut sim, label, &mut sink);
    (summary, sink)
}

fn run(name: &str, overrides: &[&str]) -> (Summary, Vec<Record>) {
    let sim = Simulation::new(&builtin(name, overrides)).expect("valid scenario");
    let (summary, sink) = run_sim(sim, &format!("{name} {overrides:?}"));
    (summary, sink.records)
}

/// Completed, with the force targets of SPEC §7, no contact loss, the path within today's
/// bound ([`VISION_PATH_TODAY`]) and the camera estimate within SPEC §7's bound.
fn assert_meets_targets(label: &str, s: &Summary) {
    let misses = support::misses(label, s, VISION_PATH_TODAY);
    assert!(misses.is_empty(), "{misses:#?}");
}

/// The first time the log shows `state`.
fn first(records: &[Record], state: TaskState) -> f64 {
    records
        .iter()
        .find(|r| r.state == state)
        .unwrap_or_else(|| panic!("never in {state:?}"))
        .t
}

#[test]
fn half_the_frames_dropped_the_task_completes() {
    let (s, records) = run("flat", &["faults.frame_drop_rate=0.5"]);
    assert_meets_targets("drop 0.5", &s);
    assert_eq!(s.recalibrations, 0, "a false camera move");
    // 30 frames a second, about half of them dropped.
    let captured = s.duration_s * 30.0;
    let rate = f64::from(s.frames_dropped) / captured;
    assert!((0.45..0.55).contains(&rate), "drop rate {rate:.3}");
    // Gaps in the frames stop the tool now and then (reported as hold), never for long.
    let track = first(&records, TaskState::Track);
    let blind = records
        .iter()
        .filter(|r| r.t > track && r.state == TaskState::Hold)
        .count();
    eprintln!(
        "drop 0.5: {} frames dropped, {blind} of the 10 ms records in hold while tracking",
        s.frames_dropped
    );
    assert!(f64::from(blind as u32) * 0.01 < 0.2 * s.tracking_s.unwrap());
}

#[test]
fn extra_latency_is_compensated_through_the_capture_time_stamps() {
    let (plain, _) = run("flat", &[]);
    let (late, records) = run("flat", &["faults.frame_latency_s=0.1"]);
    assert_meets_targets("latency 0.1 s", &late);
    assert_eq!(late.recalibrations, 0, "a false camera move");
    // A plan ages from its frame's delivery: 0.13 s after capture it is still fresh, so the
    // tool never slows for want of a plan (aged from the capture, every plan went stale before
    // the next frame and the path took 17.2 s instead of 14.7 s).
    let (a, b) = (plain.tracking_s.unwrap(), late.tracking_s.unwrap());
    eprintln!("tracking {a:.3} s without, {b:.3} s with 0.1 s latency");
    assert!((b - a).abs() <= 0.03 * a, "tracking {a:.3} s → {b:.3} s");
    let track = first(&records, TaskState::Track);
    let done = first(&records, TaskState::Done);
    if let Some(r) = records
        .iter()
        .find(|r| r.t > track && r.t < done && r.state != TaskState::Track)
    {
        panic!("t = {:.3} s: {:?} while tracking", r.t, r.state);
    }
    // The tool point's image is predicted to the delivery time: the path does not depend on
    // the latency.
    let (a, b) = (plain.path_rms_mm.unwrap(), late.path_rms_mm.unwrap());
    eprintln!(
        "path RMS {a:.4} mm without, {b:.4} mm with 0.1 s latency; max {:?} / {:?} mm",
        plain.path_max_mm, late.path_max_mm
    );
    assert!((a - b).abs() <= 0.03, "path RMS {a:.4} → {b:.4} mm");
}

#[test]
fn a_blocked_view_holds_pressing_and_tracking_resumes() {
    let (s, records) = run(
        "flat",
        &[
            "faults.phase=track",
            "faults.occlusion_at_s=3",
            "faults.occlusion_s=1",
        ],
    );
    assert_meets_targets("occlusion 1 s", &s);
    assert_eq!(
        s.recalibrations, 0,
        "a blocked view taken for a camera move"
    );
    // 30 frames captured in the second, refused one by one as a blocked view.
    assert!(
        (29..=31).contains(&s.frames_rejected.view_blocked),
        "{:?}",
        s.frames_rejected
    );
    let start = first(&records, TaskState::Track) + 3.0;
    // From a plan's age (0.15 s) plus the frame's delivery on, the tool stands pressing.
    let blocked: Vec<&Record> = records
        .iter()
        .filter(|r| r.t > start + 0.25 && r.t < start + 1.0)
        .collect();
    assert!(blocked.len() > 60, "{} records", blocked.len());
    let lambda_d = blocked[0].lambda_d;
    for r in &blocked {
        assert_eq!(r.state, TaskState::Hold, "t = {:.3} s", r.t);
        assert!(
            (r.lambda_true - lambda_d).abs() <= 0.05 * lambda_d,
            "t = {:.3} s: λ {:.4} N",
            r.t,
            r.lambda_true
        );
    }
    let moved = (blocked[blocked.len() - 1].tip - blocked[0].tip).norm();
    assert!(
        moved < 2e-4,
        "the tool moved {:.3} mm while blind",
        moved * 1e3
    );
    // Tracking resumes once the view is back.
    assert!(
        records
            .iter()
            .any(|r| r.t > start + 1.0 && r.t < start + 1.3 && r.state == TaskState::Track),
        "tracking did not resume"
    );
}

#[test]
fn a_lighting_change_is_no_camera_move() {
    for (name, gain) in [("sloped", "0.5"), ("flat", "2")] {
        let gain = format!("faults.lighting_gain={gain}");
        let overrides = ["faults.phase=track", "faults.lighting_at_s=2", &gain];
        let (s, records) = run(name, &overrides);
        let label = format!("{name} {gain}");
        assert_meets_targets(&label, &s);
        assert_eq!(s.recalibrations, 0, "{label}: a false camera move");
        let track = first(&records, TaskState::Track);
        assert!(
            records
                .iter()
                .filter(|r| r.t > track)
                .all(|r| matches!(r.state, TaskState::Track | TaskState::Done)),
            "{label}: tracking paused"
        );
    }
}

#[test]
fn spurious_specks_are_ignored() {
    let (s, _) = run("flat", &["faults.spurious_blobs=10"]);
    assert_meets_targets("10 specks", &s);
    assert_eq!(s.recalibrations, 0, "a false camera move");
    assert_eq!(s.frames_rejected.perception, 0);
}

#[test]
fn same_seed_same_faulty_frames_and_log() {
    let overrides = [
        "faults.frame_drop_rate=0.3",
        "faults.frame_latency_s=0.05",
        "faults.spurious_blobs=5",
        "sim.max_duration_s=3",
    ];
    let runs: Vec<(Summary, HashingSink)> = [5, 5, 6]
        .iter()
        .map(|seed| {
            let mut scenario = builtin("sloped", &overrides);
            scenario.seed = *seed;
            run_sim(Simulation::new(&scenario).unwrap(), &format!("seed {seed}"))
        })
        .collect();
    let (a, b, c) = (&runs[0].1, &runs[1].1, &runs[2].1);
    assert!(a.frames.len() > 40, "{} frames", a.frames.len());
    assert!(a.records == b.records, "same seed, different logs");
    assert_eq!(a.frames, b.frames, "same seed, different frames");
    assert_eq!(
        a.reference, b.reference,
        "same seed, different reference images"
    );
    assert_eq!(runs[0].0.frames_dropped, runs[1].0.frames_dropped);
    assert_ne!(a.frames, c.frames, "another seed, the same frames");
}

/// Defect 13: a camera knocked in any phase. Each case must either complete with the camera
/// estimate within 0.2° of the moved camera, or stop with a named vision failure — never a
/// joint-speed or torque trip, never a false completion. Today every case completes.
#[test]
fn a_camera_knocked_in_any_phase_is_recalibrated() {
    type Case = (&'static str, &'static str, Vec<&'static str>, Option<f64>);
    let cases: Vec<Case> = vec![
        // The reproduction: the move falls in the on-surface pass.
        (
            "on-surface pass (issue)",
            "flat",
            vec!["seed=23", "camera.move_at_s=25", "camera.move_deg=12"],
            None,
        ),
        (
            "free-space pass",
            "flat",
            vec![
                "faults.phase=calibrate",
                "camera.move_at_s=1",
                "camera.move_deg=12",
            ],
            None,
        ),
        (
            "approach",
            "sloped",
            vec![
                "faults.phase=approach",
                "camera.move_at_s=2",
                "camera.move_deg=10",
            ],
            None,
        ),
        (
            "ramp",
            "flat",
            vec![
                "faults.phase=ramp",
                "camera.move_at_s=0.5",
                "camera.move_deg=12",
            ],
            None,
        ),
        (
            "on-surface pass",
            "sloped",
            vec![
                "faults.phase=ramp",
                "camera.move_at_s=6",
                "camera.move_deg=11",
            ],
            None,
        ),
        (
            "tracking, about the vertical",
            "sloped",
            vec![
                "faults.phase=track",
                "camera.move_at_s=5",
                "camera.move_deg=11",
                "camera.move_axis=vertical",
            ],
            None,
        ),
        // A second knock 4 s into the recovery from the first (the turns last 8 s); each
        // shifts the camera 20 mm too, so that it is no turn the vision loop follows at once.
        (
            "camera-move recovery",
            "camera-moved",
            vec!["camera.move_deg=10", "camera.move_shift_m=0.02"],
            Some(4.3),
        ),
        // Contact lost (the surface drops 3 mm), the camera knocked while re-approaching.
        (
            "contact-loss recovery",
            "flat",
            vec![
                "faults.phase=track",
                "surface.drop_at_s=3",
                "surface.drop_m=0.003",
                "camera.move_at_s=3.5",
                "camera.move_deg=12",
            ],
            None,
        ),
    ];
    let results = support::on_two_workers(cases.len(), |i| {
        let (label, name, overrides, again) = &cases[i];
        let mut sim = Simulation::new(&builtin(name, overrides)).unwrap();
        if let Some(delay) = again {
            sim.move_camera_again(*delay);
        }
        let (s, sink) = run_sim(sim, label);
        (s, sink.records)
    });
    let mut misses = Vec::new();
    for ((label, _, _, again), (s, records)) in cases.iter().zip(&results) {
        let reason = s.failure_reason.as_deref().unwrap_or("");
        eprintln!(
            "{label}: completed {}, camera {:?}°, recalibrations {}, path RMS {:?} / max {:?} mm, force RMS {:?} / max {:?} %, σ_min {:.3}, {reason}",
            s.completed,
            s.camera_angle_error_deg,
            s.recalibrations,
            s.path_rms_mm,
            s.path_max_mm,
            s.force_rms_pct,
            s.force_max_pct,
            s.min_jacobian_sigma
        );
        if reason.contains("speed") || reason.contains("torque") {
            misses.push(format!("{label}: a limit tripped: {reason}"));
        }
        if !s.completed {
            misses.push(format!("{label}: not completed: {reason}"));
            continue;
        }
        if s.recalibrations == 0 {
            misses.push(format!("{label}: no recalibration"));
        }
        // A second knock during the turns voids them: they run again (8.5 s each).
        if again.is_some() && s.recalibration_s < 2.0 * 8.3 {
            misses.push(format!(
                "{label}: {} s in hold, the recovery did not run again",
                s.recalibration_s
            ));
        }
        match s.camera_angle_error_deg {
            Some(e) if e <= CAMERA_ANGLE_DEG => {}
            e => misses.push(format!(
                "{label}: camera estimate {e:?}° from the moved camera"
            )),
        }
        // No false completion: the path was followed, the last marker reached.
        if !targets::at_most(
            s.path_max_mm,
            VISION_PATH_TODAY.max_mm.unwrap_or(f64::INFINITY),
        ) {
            misses.push(format!("{label}: path max {:?} mm", s.path_max_mm));
        }
        if records.last().map(|r| r.state) != Some(TaskState::Done) {
            misses.push(format!("{label}: the log does not end in done"));
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}
