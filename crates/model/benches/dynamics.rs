//! Per-call cost of the rigid-body algorithms on each built-in arm (armature on, the stylus of
//! SPEC §1 at the tip link). Run: `cargo bench -p visforce-model --bench dynamics`.

use divan::{black_box, Bencher};
use visforce_model::{
    aba, crba, forward_dynamics_cholesky, forward_kinematics, nonlinear_effects,
    point_bias_acceleration, rnea, tick_terms, tip_jacobian, AttachedPoint, BuiltinRobot, Data,
    JointVector, Model, RigidBody, Tool,
};

fn main() {
    divan::main();
}

/// The arms, by name (divan's argument).
const ARMS: [&str; 3] = ["puma560", "ur5", "panda"];

fn setup(arm: &str) -> (Model, Data, JointVector, JointVector, JointVector) {
    let tool = Tool::new(
        RigidBody::point_mass(0.2, nalgebra::Vector3::new(0.0, 0.0, 0.07)),
        nalgebra::Vector3::new(0.0, 0.0, 0.15),
    );
    let robot = BuiltinRobot::from_name(arm).expect("a built-in");
    let model = robot.model().with_tool(tool).expect("valid tool");
    let data = Data::new(&model);
    let seventh = |x: f64| if model.dof() == 7 { x } else { 0.0 };
    let q = JointVector::from_column_slice(&[0.1, 0.7, -2.4, 0.2, 0.5, -0.3, seventh(0.4)]);
    let qd = JointVector::from_column_slice(&[0.3, -0.2, 0.5, 0.4, -0.6, 0.7, seventh(-0.2)]);
    let qdd = JointVector::from_column_slice(&[1.0, -0.5, 0.8, 2.0, -1.5, 0.9, seventh(0.6)]);
    (model, data, q, qd, qdd)
}

#[divan::bench(args = ARMS)]
fn forward_kinematics_all_frames(b: Bencher, arm: &str) {
    let (model, mut data, q, _, _) = setup(arm);
    b.bench_local(|| *forward_kinematics(&model, &mut data, black_box(&q)));
}

#[divan::bench(args = ARMS)]
fn jacobian_tip(b: Bencher, arm: &str) {
    let (model, mut data, q, _, _) = setup(arm);
    b.bench_local(|| *tip_jacobian(&model, &mut data, black_box(&q)));
}

#[divan::bench(args = ARMS)]
fn jacobian_dot_qd_tip(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, _) = setup(arm);
    let tip = AttachedPoint::tip(&model);
    b.bench_local(|| point_bias_acceleration(&model, &mut data, black_box(&q), &qd, &tip));
}

#[divan::bench(args = ARMS)]
fn rnea_full(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, qdd) = setup(arm);
    b.bench_local(|| *rnea(&model, &mut data, black_box(&q), &qd, &qdd));
}

#[divan::bench(args = ARMS)]
fn crba_mass_matrix(b: Bencher, arm: &str) {
    let (model, mut data, q, _, _) = setup(arm);
    b.bench_local(|| *crba(&model, &mut data, black_box(&q)));
}

#[divan::bench(args = ARMS)]
fn aba_forward_dynamics(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, tau) = setup(arm);
    b.bench_local(|| *aba(&model, &mut data, black_box(&q), &qd, &tau));
}

#[divan::bench(args = ARMS)]
fn crba_cholesky_forward_dynamics(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, tau) = setup(arm);
    b.bench_local(|| {
        *forward_dynamics_cholesky(&model, &mut data, black_box(&q), &qd, &tau).expect("SPD")
    });
}

/// What the controller tick needs (tip J, J̇q̇, D, c + p) from one kinematics pass.
#[divan::bench(args = ARMS)]
fn tick_terms_one_pass(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, _) = setup(arm);
    b.bench_local(|| tick_terms(&model, &mut data, black_box(&q), &qd));
}

/// The same four terms by the four algorithms, each with its own kinematics (the tick before
/// issue 11).
#[divan::bench(args = ARMS)]
fn tick_terms_four_passes(b: Bencher, arm: &str) {
    let (model, mut data, q, qd, _) = setup(arm);
    let tip = AttachedPoint::tip(&model);
    b.bench_local(|| {
        let j = *tip_jacobian(&model, &mut data, black_box(&q));
        let a = point_bias_acceleration(&model, &mut data, &q, &qd, &tip);
        let m = *crba(&model, &mut data, &q);
        let c = nonlinear_effects(&model, &mut data, &q, &qd);
        (j, a, m, c)
    });
}
