//! Per-call cost of the rigid-body algorithms on the PUMA 560 (armature on, SPEC §7).
//! Run: `cargo bench -p visforce-model --bench dynamics`.

use divan::{black_box, Bencher};
use visforce_model::{
    aba, crba, forward_dynamics_cholesky, forward_kinematics, point_bias_acceleration, puma560,
    rnea, tip_jacobian, AttachedPoint, Data, JointVector, Model, RigidBody, Tool,
};

fn main() {
    divan::main();
}

fn setup() -> (Model, Data, JointVector, JointVector, JointVector) {
    let tool = Tool::new(
        RigidBody::point_mass(0.2, nalgebra::Vector3::new(0.0, 0.0, 0.07)),
        nalgebra::Vector3::new(0.0, 0.0, 0.15),
    );
    let model = puma560().with_tool(tool).expect("valid tool");
    let data = Data::new(&model);
    let q = JointVector::from_column_slice(&[0.1, 0.7, -2.4, 0.2, 0.5, -0.3, 0.0]);
    let qd = JointVector::from_column_slice(&[0.3, -0.2, 0.5, 0.4, -0.6, 0.7, 0.0]);
    let qdd = JointVector::from_column_slice(&[1.0, -0.5, 0.8, 2.0, -1.5, 0.9, 0.0]);
    (model, data, q, qd, qdd)
}

#[divan::bench]
fn forward_kinematics_all_frames(b: Bencher) {
    let (model, mut data, q, _, _) = setup();
    b.bench_local(|| *forward_kinematics(&model, &mut data, black_box(&q)));
}

#[divan::bench]
fn jacobian_tip(b: Bencher) {
    let (model, mut data, q, _, _) = setup();
    b.bench_local(|| *tip_jacobian(&model, &mut data, black_box(&q)));
}

#[divan::bench]
fn jacobian_dot_qd_tip(b: Bencher) {
    let (model, mut data, q, qd, _) = setup();
    let tip = AttachedPoint::tip(&model);
    b.bench_local(|| point_bias_acceleration(&model, &mut data, black_box(&q), &qd, &tip));
}

#[divan::bench]
fn rnea_full(b: Bencher) {
    let (model, mut data, q, qd, qdd) = setup();
    b.bench_local(|| *rnea(&model, &mut data, black_box(&q), &qd, &qdd));
}

#[divan::bench]
fn crba_mass_matrix(b: Bencher) {
    let (model, mut data, q, _, _) = setup();
    b.bench_local(|| *crba(&model, &mut data, black_box(&q)));
}

#[divan::bench]
fn aba_forward_dynamics(b: Bencher) {
    let (model, mut data, q, qd, tau) = setup();
    b.bench_local(|| *aba(&model, &mut data, black_box(&q), &qd, &tau));
}

#[divan::bench]
fn crba_cholesky_forward_dynamics(b: Bencher) {
    let (model, mut data, q, qd, tau) = setup();
    b.bench_local(|| {
        *forward_dynamics_cholesky(&model, &mut data, black_box(&q), &qd, &tau).expect("SPD")
    });
}
