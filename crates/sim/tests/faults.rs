//! Every fault has a defined, tested answer (issue 7): the safe stop after a failure in any
//! state (the first tick included), and a simulator that notices its own divergence.
//!
//! Every run prints its summary as JSON on stderr (`--nocapture` shows it).

use visforce_control::TaskState;
use visforce_sim::{Record, Scenario, Simulation, Summary, VecSink};
use visforce_test_support::scenario as support;

/// Builtin `name` logged at every tick, then `overrides`.
fn scenario(name: &str, overrides: &[&str]) -> Scenario {
    support::builtin(name, &[&["log.rate_hz=1000"], overrides].concat())
}

fn run_sim(mut sim: Simulation, label: &str) -> (Summary, Vec<Record>) {
    let mut sink = VecSink::default();
    let summary = support::run_sim(&mut sim, label, &mut sink);
    (summary, sink.0)
}

fn run(name: &str, overrides: &[&str]) -> (Summary, Vec<Record>) {
    let sim = Simulation::new(&scenario(name, overrides)).expect("valid scenario");
    run_sim(sim, &format!("{name} {overrides:?}"))
}

fn max_force(records: &[Record]) -> f64 {
    records.iter().map(|r| r.lambda_true).fold(0.0, f64::max)
}

#[test]
fn a_failure_on_the_first_tick_holds_the_measured_pose_in_free_space() {
    let (s, records) = run(
        "flat",
        &["task.guidance=known_path", "ft_sensor.saturation_n=1"],
    );
    assert!(!s.completed);
    assert_eq!(s.final_state, TaskState::Failed);
    assert!(
        s.failure_reason.as_deref().unwrap().contains("wrench"),
        "{s:?}"
    );
    let start = records[0].tip;
    for r in &records {
        assert_eq!(r.state, TaskState::Failed, "t = {}", r.t);
        assert!(
            (r.tip_desired - start).norm() < 1e-3,
            "t = {}: target {:?} is not the start {:?}",
            r.t,
            r.tip_desired,
            start
        );
        assert!((r.tip - start).norm() < 1e-3, "t = {}: tip moved", r.t);
    }
    assert_eq!(max_force(&records), 0.0, "the tool touched the surface");
}

/// On the surface, a failure unloads the tool and draws it back 5 mm along the last normal.
fn assert_retracts(label: &str, records: &[Record], lambda_d: f64) {
    let failed_at = records
        .iter()
        .position(|r| r.state == TaskState::Failed)
        .unwrap_or_else(|| panic!("{label}: never failed"));
    let at_failure = records[failed_at];
    let n = at_failure.n_est;
    assert!(
        max_force(&records[failed_at..]) <= 5.0 * lambda_d,
        "{label}: force over 5 λ_d after the failure"
    );
    let end = records.last().unwrap();
    assert!(
        end.t - at_failure.t >= 0.99,
        "{label}: the run ended before the stop was complete"
    );
    assert_eq!(end.lambda_true, 0.0, "{label}: still pressing at the end");
    let moved = end.tip - at_failure.tip;
    let along = moved.dot(&n);
    assert!(
        (along - 5e-3).abs() < 1.5e-3,
        "{label}: retracted {:.2} mm along the normal, expected ≈ 5 (plus the penetration)",
        along * 1e3
    );
    let tangential = (moved - n * along).norm();
    assert!(
        tangential < 1e-3,
        "{label}: slid {:.2} mm tangentially during the stop",
        tangential * 1e3
    );
}

#[test]
fn a_safety_trip_while_tracking_ramps_the_force_down_then_retracts() {
    // A tip-speed limit the tracking speed exceeds: a trusted-force failure mid-track.
    let mut sc = scenario("sloped", &["task.guidance=known_path"]);
    sc.set("task.vmax_m_s=0.03").unwrap();
    let mut sim = Simulation::new(&sc).expect("valid");
    let mut limits = sim.controller_mut().params().safety;
    limits.tip_speed = 0.025;
    sim.controller_mut().set_safety_limits(limits);
    let (s, records) = run_sim(sim, "sloped, tip speed limit 25 mm/s");
    assert!(
        s.failure_reason.as_deref().unwrap().contains("tip speed"),
        "{s:?}"
    );
    let failed_at = records
        .iter()
        .position(|r| r.state == TaskState::Failed)
        .unwrap();
    // The force reference goes down smoothly from λ_d: no step.
    let refs: Vec<f64> = records[failed_at..].iter().map(|r| r.lambda_d).collect();
    for w in refs.windows(2) {
        assert!(w[1] <= w[0] + 1e-9 && w[0] - w[1] < 0.05, "{w:?}");
    }
    assert_retracts("sloped, mid-track trip", &records, 2.942);
}

#[test]
fn a_diverged_plant_stops_the_run_at_once_and_the_log_agrees() {
    let mut sim = Simulation::new(&scenario("flat", &["task.guidance=known_path"])).unwrap();
    sim.poison_plant_after_tick(2000);
    let (s, records) = run_sim(sim, "flat, plant poisoned at tick 2000");
    assert!(!s.completed);
    assert_eq!(s.final_state, TaskState::Failed);
    let reason = s.failure_reason.clone().unwrap();
    assert!(reason.starts_with("simulator diverged"), "{reason}");
    assert!(s.duration_s < 2.01, "ran on for {} s", s.duration_s);
    let last = records.last().unwrap();
    assert_eq!(last.state, TaskState::Failed);
    for r in &records {
        assert!(r.q.iter().all(|v| v.is_finite()), "a NaN reached the log");
        assert!(r.tau.iter().all(|v| v.is_finite()));
    }
}
