//! Whole-scenario behaviour of the closed loop with known-path guidance (release profile).

use std::sync::atomic::AtomicBool;

use visforce_sim::{NullSink, Scenario, Simulation, Summary};

fn run(name: &str, overrides: &[&str]) -> Summary {
    let mut scenario = Scenario::builtin(name).expect("builtin");
    scenario.set("task.guidance=known_path").unwrap();
    for o in overrides {
        scenario.set(o).unwrap();
    }
    let mut sim = Simulation::new(&scenario).expect("valid scenario");
    let summary = sim
        .run(&mut NullSink, &mut |_| {}, &AtomicBool::new(false))
        .expect("run");
    eprintln!(
        "{name} {overrides:?}: {}",
        serde_json::to_string(&summary).unwrap()
    );
    summary
}

#[test]
fn smoke_flat() {
    let s = run("flat", &[]);
    assert!(s.completed, "{s:?}");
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
