//! The paper's loop on the built-in URDF arms (issue 9), release profile: the UR5 and the
//! Panda (7 joints, its 0.76 kg hand beyond the F/T sensor) meet SPEC §7 on the scenarios
//! where each once failed, with the camera; the Panda's null-space posture task converges in
//! contact without disturbing the force or the tip; the controller's model can be made to
//! differ from the plant's.

use visforce_control::TaskState;
use visforce_model::{joint_rates_for_twist, tip_jacobian, Data, JointVector, Model};
use visforce_sim::targets::{misses, FORCE, VISION_PATH};
use visforce_sim::{NullSink, Simulation, StepOutcome, Summary, VecSink};
use visforce_test_support::scenario as support;

fn run(name: &str, overrides: &[&str]) -> Summary {
    let label = format!("{name} {overrides:?}");
    support::run(&support::builtin(name, overrides), &label, &mut NullSink)
}

fn assert_paper_targets(label: &str, s: &Summary) {
    assert!(s.completed, "{label}: not completed ({:?})", s.final_state);
    assert_eq!(s.contact_losses, 0, "{label}: contact lost");
    let missed = misses(s, FORCE, VISION_PATH);
    assert!(missed.is_empty(), "{label}: {missed:?}");
}

#[test]
fn the_ur5_meets_the_paper_targets_on_the_slope() {
    let s = run("sloped", &["robot.model=ur5"]);
    assert_paper_targets("ur5 sloped", &s);
    assert_eq!(s.max_joint_residual_nm.len(), 6);
}

#[test]
fn the_panda_meets_the_paper_targets_on_the_slope_and_the_cylinder() {
    // The slope: the light arm's touch slid the tool 0.8 mm down it (path max 1.07 mm) until
    // the ramp held the approach line; the cylinder: a normal fixed during calibration bounced
    // the first touch until the approach forgot it.
    for name in ["sloped", "curved"] {
        let s = run(name, &["robot.model=panda"]);
        assert_paper_targets(&format!("panda {name}"), &s);
        assert_eq!(s.max_joint_residual_nm.len(), 7);
    }
}

#[test]
fn a_wrong_model_in_the_controller_leaves_the_plant_alone() {
    let scale = |overrides: &[&str]| {
        let mut sim = Simulation::new(&support::builtin("flat", overrides)).unwrap();
        let believed = sim.controller_mut().model().moving_mass();
        (believed, sim.plant_model().moving_mass())
    };
    let (exact, plant) = scale(&[]);
    assert_eq!(exact, plant);
    let (heavy, plant_too) = scale(&["controller.model_mass_scale=1.1"]);
    assert_eq!(plant_too, plant);
    // The stylus (0.2 kg) is the tool's, known apart from the arm: it is not scaled.
    assert!(
        (heavy - (1.1 * (plant - 0.2) + 0.2)).abs() < 1e-9,
        "{heavy} vs {plant}"
    );
}

/// `start` moved along the tip's self-motion until joint 3 has turned by `angle` (`q̇ = N e₃`,
/// `N = 1 − J⁺J`: the tip pose unchanged).
fn self_motion(model: &Model, start: &JointVector, angle: f64) -> JointVector {
    let mut data = Data::new(model);
    let mut q = *start;
    while (q[2] - start[2]).abs() < angle.abs() {
        let step = null_direction(model, &mut data, &q) * angle.signum();
        q += step * (1e-3 / step[2].abs().max(1e-6));
    }
    q
}

/// The unit self-motion direction at `q`, turning joint 3 positively.
fn null_direction(model: &Model, data: &mut Data, q: &JointVector) -> JointVector {
    let mut e3 = JointVector::zeros();
    e3[2] = 1.0;
    let j = *tip_jacobian(model, data, q);
    let task = joint_rates_for_twist(7, &j, &(j * e3)).expect("regular");
    (e3 - task).normalize()
}

#[test]
fn the_pandas_elbow_returns_to_its_posture_in_contact_while_the_force_holds() {
    let scenario = support::builtin(
        "flat",
        &[
            "robot.model=panda",
            "task.guidance=known_path",
            "log.rate_hz=1000",
        ],
    );
    let lambda_d = scenario.task.force_n;
    let mut sim = Simulation::new(&scenario).unwrap();
    let model = sim.plant_model().clone();
    let mut sink = VecSink::default();
    // Track for a second, then move the posture 0.3 rad of elbow turn along the self-motion.
    let mut tracking_since = None;
    let set_at = loop {
        assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Running);
        let Some(last) = sink.0.last() else { continue };
        if last.state == TaskState::Track {
            let since = *tracking_since.get_or_insert(last.t);
            if last.t - since >= 1.0 {
                break last.t;
            }
        }
    };
    let q_now = sink.0.last().unwrap().q;
    let mut nan = q_now;
    nan[2] = f64::NAN;
    assert!(sim.controller_mut().set_posture_target(nan).is_err());
    let target = self_motion(&model, &q_now, 0.3);
    sim.controller_mut()
        .set_posture_target(target)
        .expect("a posture inside the limits");
    let before = sink.0.len();
    while sink.0.last().unwrap().t < set_at + 2.0 {
        assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Running);
    }
    let after = &sink.0[before..];
    assert!(after.iter().all(|r| r.state == TaskState::Track));
    // The posture error along the self-motion (the tip's task moves q too, along the path, so
    // a fixed target drifts off the self-motion through the tip: judged over 2 s).
    let mut data = Data::new(&model);
    let errors: Vec<(f64, f64)> = after
        .iter()
        .map(|r| {
            let n = null_direction(&model, &mut data, &r.q);
            (r.t - set_at, n.dot(&(target - r.q)).abs())
        })
        .collect();
    let initial = errors[0].1;

    let settled = errors
        .iter()
        .rev()
        .take_while(|(_, e)| *e < 0.01)
        .last()
        .map(|(t, _)| *t)
        .expect("the posture converges");
    let force_rms = (after
        .iter()
        .map(|r| (r.lambda_true - lambda_d).powi(2))
        .sum::<f64>()
        / after.len() as f64)
        .sqrt()
        / lambda_d;
    let tip_error_mm = |records: &[visforce_sim::Record]| {
        records
            .iter()
            .map(|r| (r.tip - r.tip_desired).xy().norm() * 1e3)
            .fold(0.0, f64::max)
    };
    // The tracking second before the posture moved, as the reference.
    let baseline_mm = tip_error_mm(&sink.0[before - 1000..before]);
    let tip_error_mm = tip_error_mm(after);
    eprintln!(
        "posture error {initial:.3} rad → < 0.01 rad after {settled:.3} s; force RMS {:.3} %; tangential tip error ≤ {tip_error_mm:.4} mm (the second before: {baseline_mm:.4} mm)",
        100.0 * force_rms
    );
    assert!(initial > 0.25, "{initial}");
    assert!(settled <= 2.0, "settled after {settled} s");
    assert!(force_rms <= 0.01, "force RMS {force_rms}");
    // The tip's tracking error grows by at most 0.03 mm while the elbow turns (seen: 0.017).
    assert!(
        tip_error_mm <= baseline_mm + 0.03,
        "tip error {tip_error_mm} mm, before {baseline_mm} mm"
    );
}

#[test]
fn a_controller_whose_arm_model_is_10_percent_off_meets_the_targets() {
    // The disturbance observer of `controller.model_uncertainty` learns the model's error in
    // free space (the tare waits for it) and, while pressing, all of it but what a normal
    // force would explain.
    for (arm, scale) in [("panda", "0.9"), ("puma560", "1.1")] {
        let s = run(
            "sloped",
            &[
                &format!("robot.model={arm}"),
                &format!("controller.model_mass_scale={scale}"),
                "controller.model_uncertainty=0.15",
            ],
        );
        assert_paper_targets(&format!("{arm} with masses x{scale}"), &s);
    }
}
