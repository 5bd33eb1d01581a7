//! `visforce bench` (issue 11): the figures a user reads to know what the machine can do.

use std::process::Command;

#[test]
fn bench_json_has_every_figure_and_a_bad_robot_exits_2() {
    let out = Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(["bench", "--json", "--robot", "ur5"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    for key in [
        "fk_ns",
        "jacobian_ns",
        "jdot_qd_ns",
        "rnea_ns",
        "crba_ns",
        "aba_ns",
        "control_tick_ns",
        "plant_step_ns",
        "render_ns",
        "perception_ns",
        "realtime_factor",
    ] {
        let x = v[key].as_f64().unwrap_or_else(|| panic!("{key}: {v}"));
        assert!(x.is_finite() && x > 0.0, "{key} = {x}");
    }
    assert_eq!(v["robot"], "ur5");
    assert_eq!(v["dof"], 6);
    // The run is the whole flat scenario: over a minute simulated.
    assert!(v["scenario_simulated_s"].as_f64().unwrap() > 60.0, "{v}");

    let bad = Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(["bench", "--robot", "no-such-arm"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        err.contains("--robot") && err.contains("no-such-arm"),
        "{err}"
    );
    assert!(bad.stdout.is_empty());
}
