//! The URDF arms against Pinocchio 4.1.0: every field of 24 random states per arm
//! (`tests/reference/*.json`, written by `bench/peers/pinocchio_reference.sh`) to 1e-9.

use serde_json::Value;
use visforce_model::{
    aba, coriolis_torque, crba, forward_dynamics_cholesky, forward_kinematics, gravity_torque,
    point_bias_acceleration, rnea, tip_jacobian, AttachedPoint, BuiltinRobot, Data, JointVector,
    Model,
};

const TOLERANCE: f64 = 1e-9;

fn reference(robot: &str) -> Value {
    let path = format!(
        "{}/tests/reference/{robot}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn numbers(value: &Value) -> Vec<f64> {
    value
        .as_array()
        .expect("an array")
        .iter()
        .map(|v| v.as_f64().expect("a number"))
        .collect()
}

fn matrix(value: &Value) -> Vec<Vec<f64>> {
    value
        .as_array()
        .expect("rows")
        .iter()
        .map(numbers)
        .collect()
}

fn joint_vector(value: &Value) -> JointVector {
    let mut v = JointVector::zeros();
    for (slot, x) in v.iter_mut().zip(numbers(value)) {
        *slot = x;
    }
    v
}

/// Fails with the field, the case and the entry if any value is off by more than 1e-9.
fn assert_close(field: &str, case: usize, got: impl Fn(usize, usize) -> f64, want: &[Vec<f64>]) {
    for (r, row) in want.iter().enumerate() {
        for (c, &expected) in row.iter().enumerate() {
            let value = got(r, c);
            assert!(
                (value - expected).abs() <= TOLERANCE,
                "case {case}: {field}[{r}][{c}] = {value}, Pinocchio {expected} (diff {:e})",
                value - expected
            );
        }
    }
}

fn check_robot(robot: BuiltinRobot) {
    let reference = reference(robot.name());
    assert_eq!(reference["tip_link"], robot.tip_link());
    let base = robot.model();
    let n = base.dof();
    assert_eq!(reference["nq"].as_u64(), Some(n as u64));
    let names: Vec<&str> = base.joints().iter().map(|j| j.name.as_str()).collect();
    let expected_names: Vec<&str> = reference["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, expected_names);
    let moving = reference["total_mass_moving"].as_f64().unwrap();
    assert!((base.moving_mass() - moving).abs() < TOLERANCE);
    for (key, limits) in [
        ("lower", base.lower_limits()),
        ("upper", base.upper_limits()),
        ("effort", base.effort_limits()),
        ("velocity", base.velocity_limits()),
    ] {
        assert_close(key, 0, |_, c| limits[c], &[numbers(&reference[key])]);
    }
    let cases = reference["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 24);
    for case in cases {
        let index = case["index"].as_u64().unwrap() as usize;
        let model: Model = base
            .clone()
            .with_armature_values(&numbers(&case["armature"]))
            .unwrap();
        let mut data = Data::new(&model);
        let (q, qd, qdd) = (
            joint_vector(&case["q"]),
            joint_vector(&case["qd"]),
            joint_vector(&case["qdd"]),
        );
        let vector = |v: &JointVector| vec![v.iter().take(n).copied().collect::<Vec<_>>()];
        let tau = *rnea(&model, &mut data, &q, &qd, &qdd);
        assert_close("tau", index, |_, c| tau[c], &[numbers(&case["tau"])]);
        let m = *crba(&model, &mut data, &q);
        assert_close("M", index, |r, c| m[(r, c)], &matrix(&case["M"]));
        let g = *gravity_torque(&model, &mut data, &q);
        assert_close("g", index, |_, c| g[c], &[numbers(&case["g"])]);
        let c_torque = *coriolis_torque(&model, &mut data, &q, &qd);
        assert_close("c", index, |_, c| c_torque[c], &[numbers(&case["c"])]);
        let want_tau = joint_vector(&case["tau"]);
        let ddq = *aba(&model, &mut data, &q, &qd, &want_tau);
        assert_close(
            "qdd_aba",
            index,
            |_, c| ddq[c],
            &[numbers(&case["qdd_aba"])],
        );
        let ddq = *forward_dynamics_cholesky(&model, &mut data, &q, &qd, &want_tau).unwrap();
        assert_close("qdd_cholesky", index, |_, c| ddq[c], &vector(&qdd));
        let pose = forward_kinematics(&model, &mut data, &q).to_homogeneous();
        assert_close("T", index, |r, c| pose[(r, c)], &matrix(&case["T"]));
        let j = *tip_jacobian(&model, &mut data, &q);
        assert_close("J", index, |r, c| j[(r, c)], &matrix(&case["J"]));
        let bias = point_bias_acceleration(&model, &mut data, &q, &qd, &AttachedPoint::tip(&model));
        assert_close(
            "Jdot_qd",
            index,
            |_, c| bias[c],
            &[numbers(&case["Jdot_qd"])],
        );
    }
}

#[test]
fn ur5_matches_pinocchio() {
    check_robot(BuiltinRobot::Ur5);
}

#[test]
fn panda_matches_pinocchio() {
    check_robot(BuiltinRobot::Panda);
}
