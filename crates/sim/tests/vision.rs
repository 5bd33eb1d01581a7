//! Whole-scenario behaviour of the closed loop with vision guidance (release profile): SPEC §7's
//! force, path and camera targets on the four built-in scenarios and on other paths (a mirrored
//! S, 20° turns, a straight line), automatic recovery after a camera
//! move, the logged image columns while tracking, the paper's marker-servo option against the
//! tip prediction (SPEC §4), lens distortion, camera estimates delivered late (off the tick),
//! and bit-identical frames and logs per seed.
//!
//! Every run prints its summary as JSON on stderr (`--nocapture` shows it).

use std::sync::atomic::AtomicBool;

use visforce_control::TaskState;
use visforce_sim::scenario::Guidance;
use visforce_sim::targets::{PathTarget, CAMERA_ANGLE_DEG, VISION_PATH, VISION_PATH_TODAY};
use visforce_sim::{NullSink, Record, Simulation, Sink, Summary, VecSink};
use visforce_test_support::scenario::{self as support, builtin, state_sequence, HashingSink};

/// Image size of the simulated camera (SPEC §1), px.
const IMAGE_PX: f64 = 256.0;

/// Runs builtin `name` with `overrides` into `sink` and prints the summary.
fn run_into(name: &str, overrides: &[&str], sink: &mut dyn Sink) -> Summary {
    let label = format!("{name} {overrides:?}");
    support::run(&builtin(name, overrides), &label, sink)
}

fn run(name: &str, overrides: &[&str]) -> Summary {
    run_into(name, overrides, &mut NullSink)
}

fn run_recorded(name: &str, overrides: &[&str]) -> (Summary, Vec<Record>) {
    let mut sink = VecSink::default();
    let summary = run_into(name, overrides, &mut sink);
    (summary, sink.0)
}

/// Whether `pattern` occurs in `seq` in order (not necessarily contiguously).
fn contains_in_order(seq: &[TaskState], pattern: &[TaskState]) -> bool {
    let mut rest = seq.iter();
    pattern.iter().all(|p| rest.any(|s| s == p))
}

/// Vision guidance, and [`support::misses`]: completed, no contact loss, SPEC §7's force and
/// camera targets and the path within `path` ([`VISION_PATH`], SPEC §7's, or
/// [`VISION_PATH_TODAY`], the bound under faults); every miss, so that all runs can be reported
/// at once.
fn vision_target_misses(label: &str, s: &Summary, path: PathTarget) -> Vec<String> {
    let mut misses = Vec::new();
    if s.guidance != Guidance::Vision {
        misses.push(format!("{label}: guidance {:?}, not vision", s.guidance));
    }
    misses.extend(support::misses(label, s, path));
    misses
}

#[test]
fn vision_guided_scenarios_meet_the_force_path_and_camera_targets() {
    let jobs: Vec<(&str, Vec<&str>)> = ["flat", "sloped", "curved", "camera-moved"]
        .into_iter()
        .flat_map(|name| [(name, vec!["seed=1"]), (name, vec!["seed=2"])])
        .collect();
    let results = run_all(&jobs);
    let mut misses = Vec::new();
    for ((name, seed), s) in jobs.iter().zip(&results) {
        eprintln!(
            "{name} {seed:?}: force RMS {:?} %, max {:?} %, path RMS {:?} mm, max {:?} mm, camera {:?}°, reproj {:?} px, recal {}",
            s.force_rms_pct,
            s.force_max_pct,
            s.path_rms_mm,
            s.path_max_mm,
            s.camera_angle_error_deg,
            s.reprojection_rms_px,
            s.recalibrations
        );
        misses.extend(vision_target_misses(
            &format!("{name} {seed:?}"),
            s,
            VISION_PATH,
        ));
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

/// Runs every `(builtin, overrides)` job on two workers; the results keep the job order.
fn run_all(jobs: &[(&str, Vec<&str>)]) -> Vec<Summary> {
    support::on_two_workers(jobs.len(), |i| run(jobs[i].0, &jobs[i].1))
}

/// Paths beyond the built-in S (on `flat`, seed 1), with what the corner-aware look-ahead
/// (SPEC §4 Path) reached on seeds 1–5, path RMS / max: the S mirrored in y (0.16 / 0.32 mm; the
/// chord look-ahead cut its corners by 1.24 mm), nine turns of 20° alternating in sign three at a
/// time (0.13 / 0.24 mm; chord 1.50 mm), and a straight line through six markers (0.13 / 0.25
/// mm, as the chord).
const OTHER_PATHS: [(&str, &str); 3] = [
    (
        "mirrored S",
        "task.markers=[[0.52,0.15],[0.55,0.125],[0.58,0.1],[0.6,0.07],[0.61,0.04],[0.62,0.01],\
         [0.64,-0.02],[0.66,-0.045],[0.68,-0.07]]",
    ),
    (
        "20° turns",
        "task.markers=[[0.56,-0.12],[0.586,-0.105],[0.6053,-0.082],[0.6156,-0.0538],\
         [0.6156,-0.0238],[0.6259,0.0044],[0.6452,0.0274],[0.6712,0.0424],[0.6905,0.0654],\
         [0.7008,0.0936]]",
    ),
    (
        "straight line",
        "task.markers=[[0.5,-0.1],[0.54,-0.06],[0.58,-0.02],[0.62,0.02],[0.66,0.06],[0.7,0.1]]",
    ),
];

#[test]
fn a_mirrored_s_20_degree_turns_and_a_straight_line_meet_the_spec_targets() {
    let jobs: Vec<(&str, Vec<&str>)> = OTHER_PATHS
        .iter()
        .map(|&(_, markers)| ("flat", vec!["seed=1", markers]))
        .collect();
    let results = run_all(&jobs);
    let mut misses = Vec::new();
    for ((label, _), s) in OTHER_PATHS.iter().zip(&results) {
        eprintln!(
            "{label}: force RMS {:?} %, max {:?} %, path RMS {:?} mm, max {:?} mm",
            s.force_rms_pct, s.force_max_pct, s.path_rms_mm, s.path_max_mm
        );
        misses.extend(vision_target_misses(label, s, VISION_PATH));
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

#[test]
fn a_camera_estimate_half_a_second_late_still_meets_the_targets() {
    // The estimates are made off the tick (issue 8): the arm waits for the free-space pass's,
    // the on-surface refinement's and the recovery's, each delivered 0.5 s after its request.
    let s = run(
        "camera-moved",
        &["seed=1", "controller.estimate_latency_s=0.5"],
    );
    let misses = vision_target_misses("camera-moved, 0.5 s estimates", &s, VISION_PATH);
    assert!(misses.is_empty(), "{misses:#?}");
    assert_eq!(s.recalibrations, 1, "{s:?}");
}

#[test]
fn a_pure_turn_of_the_camera_is_followed_without_stopping() {
    // `camera-moved` as built in: 10° about the optical axis, the optical centre still.
    let (s, records) = run_recorded("camera-moved", &["seed=1"]);
    let states = state_sequence(&records);
    assert!(s.completed, "not completed: {s:?}");
    assert_eq!(s.recalibrations, 1, "{s:?}");
    assert!(!states.contains(&TaskState::Hold), "stopped: {states:?}");
    assert_eq!(s.recalibration_s, 0.0);
    let angle = s.camera_angle_error_deg.expect("camera estimate");
    assert!(angle <= 0.05, "final camera estimate {angle:.4}° off");
    assert!(s.path_max_mm.is_some_and(|m| m <= 1.0), "{s:?}");
}

#[test]
fn a_turn_too_small_to_jump_the_move_threshold_is_followed_from_the_averaged_markers() {
    // 0.3° about the optical axis moves the markers by under the 0.3 px move threshold; left
    // unfollowed, R̂ stayed 0.30° off and the path 0.36 mm RMS (measured before the averages).
    let (s, records) = run_recorded("camera-moved", &["seed=1", "camera.move_deg=0.3"]);
    let states = state_sequence(&records);
    assert!(s.completed, "not completed: {s:?}");
    assert!(!states.contains(&TaskState::Hold), "stopped: {states:?}");
    assert_eq!(s.recalibrations, 1, "{s:?}");
    let angle = s.camera_angle_error_deg.expect("camera estimate");
    assert!(angle <= 0.1, "final camera estimate {angle:.4}° off");
    assert!(s.path_rms_mm.is_some_and(|m| m <= 0.25), "{s:?}");
}

#[test]
fn camera_move_is_detected_and_recovered_automatically() {
    // The knock shifts the camera 20 mm as well: no turn the loop follows at once.
    let (s, records) = run_recorded("camera-moved", &["seed=1", "camera.move_shift_m=0.02"]);
    let states = state_sequence(&records);
    eprintln!("camera-moved seed=1 states: {states:?}");
    assert!(s.completed, "not completed: {s:?}");
    assert_eq!(s.recalibrations, 1, "{s:?}");
    let expected = [
        TaskState::Track,
        TaskState::Hold,
        TaskState::Track,
        TaskState::Done,
    ];
    assert!(
        contains_in_order(&states, &expected),
        "no Track → Hold → Track → Done in {states:?}"
    );
    assert!(
        s.recalibration_s > 0.0 && s.recalibration_s < 15.0,
        "Hold lasted {} s (want 0 < t < 15 s)",
        s.recalibration_s
    );
    let angle = s.camera_angle_error_deg.expect("camera estimate");
    assert!(
        angle <= CAMERA_ANGLE_DEG,
        "final camera estimate {angle:.4}° from the moved camera > {CAMERA_ANGLE_DEG}°"
    );
    let hold: Vec<&Record> = records
        .iter()
        .filter(|r| r.state == TaskState::Hold)
        .collect();
    assert!(!hold.is_empty(), "no Hold records");
    if let Some(r) = hold.iter().find(|r| r.path_error_mm.is_some()) {
        panic!(
            "Hold record at t = {:.3} s carries a path error {:?} mm",
            r.t, r.path_error_mm
        );
    }
}

#[test]
fn the_image_columns_are_logged_while_tracking() {
    let (s, records) = run_recorded("sloped", &["seed=1"]);
    assert!(s.completed, "not completed: {s:?}");
    let start = records
        .iter()
        .find(|r| r.state == TaskState::Track)
        .expect("tracking records")
        .t;
    let inside = |p: [f64; 2]| {
        p.iter()
            .all(|&c| c.is_finite() && (-0.5..IMAGE_PX - 0.5).contains(&c))
    };
    let mut checked = 0usize;
    let mut worst = 0.0f64;
    for r in records
        .iter()
        .filter(|r| r.state == TaskState::Track && r.t >= start + 0.5)
    {
        let tool = r
            .tool_uv
            .unwrap_or_else(|| panic!("t = {:.3} s: no tool_uv", r.t));
        let target = r
            .target_uv
            .unwrap_or_else(|| panic!("t = {:.3} s: no target_uv", r.t));
        assert!(inside(tool), "t = {:.3} s: tool_uv {tool:?} outside", r.t);
        assert!(
            inside(target),
            "t = {:.3} s: target_uv {target:?} outside",
            r.t
        );
        let d = (tool[0] - target[0]).hypot(tool[1] - target[1]);
        worst = worst.max(d);
        assert!(
            d <= 6.0,
            "t = {:.3} s: |tool − target| = {d:.3} px > 6 px ({tool:?} vs {target:?})",
            r.t
        );
        checked += 1;
    }
    eprintln!(
        "sloped seed=1: {checked} tracking records checked, max |tool − target| = {worst:.3} px"
    );
    assert!(checked > 100, "only {checked} tracking records checked");
}

#[test]
fn marker_servo_option_costs_path_accuracy() {
    let tip = run("sloped", &["seed=1"]);
    let paper = run("sloped", &["seed=1", "controller.tool_point=paper"]);
    eprintln!(
        "sloped seed=1 path RMS: tip {:?} mm (max {:?}), paper {:?} mm (max {:?})",
        tip.path_rms_mm, tip.path_max_mm, paper.path_rms_mm, paper.path_max_mm
    );
    assert!(tip.completed, "tip: not completed: {tip:?}");
    assert!(paper.completed, "paper: not completed: {paper:?}");
    let (t, p) = (
        tip.path_rms_mm.expect("tip path RMS"),
        paper.path_rms_mm.expect("paper path RMS"),
    );
    assert!(
        p > t,
        "servoing the marker (0.10 m above the tip) should cost path accuracy: paper {p:.4} mm ≤ tip {t:.4} mm"
    );
}

#[test]
fn lens_distortion_is_tolerated_and_its_cost_reported() {
    let plain = run("sloped", &["seed=1"]);
    let distorted = run("sloped", &["seed=1", "camera.distortion_k1=0.5"]);
    eprintln!(
        "sloped seed=1 k1=0 → 0.5: camera angle error {:?} → {:?} deg, reprojection RMS {:?} → {:?} px, path RMS {:?} → {:?} mm, path max {:?} → {:?} mm",
        plain.camera_angle_error_deg,
        distorted.camera_angle_error_deg,
        plain.reprojection_rms_px,
        distorted.reprojection_rms_px,
        plain.path_rms_mm,
        distorted.path_rms_mm,
        plain.path_max_mm,
        distorted.path_max_mm
    );
    assert!(
        distorted.completed,
        "k1 = 0.5: not completed: {distorted:?}"
    );
    let path = distorted.path_rms_mm.expect("path RMS");
    let bound = VISION_PATH_TODAY.rms_mm;
    assert!(
        path <= bound,
        "k1 = 0.5: path RMS {path:.4} mm > {bound} mm (today's bound)"
    );
}

/// The frames painted on the camera's thread or in place, perceived there or by the
/// controller: the same records to the bit, through a camera move and its recovery (whose
/// marker match reads the latest frame's blobs, wherever they were found).
#[test]
fn camera_thread_and_perception_outside_the_controller_change_nothing() {
    let scenario = builtin("camera-moved", &["camera.move_shift_m=0.02"]);
    let runs: Vec<Vec<Record>> = [(false, false), (true, false), (false, true), (true, true)]
        .into_iter()
        .map(|(threaded, perceive_on_rig)| {
            let mut sim = Simulation::new(&scenario).expect("valid scenario");
            sim.set_camera_mode(threaded, perceive_on_rig);
            let mut sink = VecSink::default();
            sim.run(&mut sink, &mut |_| {}, &AtomicBool::new(false))
                .expect("run");
            sink.0
        })
        .collect();
    let states = state_sequence(&runs[0]);
    assert!(
        states.contains(&TaskState::Hold) && states.last() == Some(&TaskState::Done),
        "the run sees the move and recovers: {states:?}"
    );
    for (k, run) in runs.iter().enumerate().skip(1) {
        assert_eq!(run.len(), runs[0].len(), "mode {k}");
        let first = run.iter().zip(&runs[0]).position(|(a, b)| a != b);
        assert_eq!(first, None, "mode {k} differs from tick {first:?} on");
    }
}

#[test]
fn same_seed_same_frames_and_log() {
    let mut a = HashingSink::default();
    let mut b = HashingSink::default();
    let sa = run_into("sloped", &["seed=5"], &mut a);
    let sb = run_into("sloped", &["seed=5"], &mut b);
    eprintln!(
        "sloped seed=5: {} records, {} frames per run",
        a.records.len(),
        a.frames.len()
    );
    assert!(!a.records.is_empty(), "no records");
    assert!(a.frames.len() > 100, "only {} frames", a.frames.len());
    assert_eq!(
        a.records.len(),
        b.records.len(),
        "same seed, different lengths"
    );
    if let Some(i) = (0..a.records.len()).find(|&i| a.records[i] != b.records[i]) {
        panic!(
            "same seed, record {i} differs:\n{:?}\n{:?}",
            a.records[i], b.records[i]
        );
    }
    assert!(a.records == b.records);
    assert_eq!(
        a.frames.len(),
        b.frames.len(),
        "same seed, different frame counts"
    );
    if let Some(i) = (0..a.frames.len()).find(|&i| a.frames[i] != b.frames[i]) {
        panic!(
            "same seed, frame {i} differs: (t bits, hash) {:?} vs {:?}",
            a.frames[i], b.frames[i]
        );
    }
    assert!(a.reference.is_some(), "no reference image");
    assert_eq!(
        a.reference, b.reference,
        "same seed, different reference images"
    );
    // The summaries agree apart from the wall-clock figures.
    assert_eq!(sa.path_rms_mm, sb.path_rms_mm);
    assert_eq!(sa.force_rms_pct, sb.force_rms_pct);
    assert_eq!(sa.camera_angle_error_deg, sb.camera_angle_error_deg);
}

#[test]
fn a_knock_after_the_task_is_done_is_not_counted_against_the_camera_estimate() {
    // SPEC §7's camera target covers every phase of the task; the arm lingers a moment in
    // `Done`, where no frame guides it, and a knock then is nobody's.
    let (s, records) = run_recorded("flat", &["seed=1"]);
    let done = records
        .iter()
        .find(|r| r.state == TaskState::Done)
        .map(|r| r.t)
        .expect("the run reaches Done");
    let knock = format!("camera.move_at_s={}", done + 0.05);
    let (moved, after) = run_recorded("flat", &["seed=1", &knock, "camera.move_deg=5"]);
    assert!(moved.completed, "{moved:?}");
    assert!(
        after.last().is_some_and(|r| r.t > done + 0.05),
        "the run ended before the knock"
    );
    assert_eq!(moved.camera_angle_error_deg, s.camera_angle_error_deg);
    let angle = moved.camera_angle_error_deg.expect("camera estimate");
    assert!(angle <= CAMERA_ANGLE_DEG, "{angle:.4}°");
}
