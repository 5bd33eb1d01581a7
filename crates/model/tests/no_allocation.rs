//! Every algorithm runs without touching the heap (a counting global allocator proves it).

use visforce_model::{
    aba, coriolis_torque, crba, forward_dynamics_cholesky, forward_kinematics, gravity_torque,
    inverse_task_inertia, nonlinear_effects, point_bias_acceleration, puma560, rnea, tip_jacobian,
    AttachedPoint, Data, JointVector, RigidBody, Tool,
};
use visforce_test_support::alloc::{in_process, Counting};

// Counted over the process: this binary's one test runs alone, so nothing else allocates.
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn algorithms_do_not_allocate() {
    let tool = Tool::new(
        RigidBody::point_mass(0.2, nalgebra::Vector3::new(0.0, 0.0, 0.07)),
        nalgebra::Vector3::new(0.0, 0.0, 0.15),
    );
    let model = puma560().with_tool(tool).unwrap();
    let mut data = Data::new(&model);
    let q = JointVector::from_column_slice(&[0.1, 0.7, -2.4, 0.2, 0.5, -0.3, 0.0]);
    let qd = JointVector::from_column_slice(&[0.3, -0.2, 0.5, 0.4, -0.6, 0.7, 0.0]);
    let tip = AttachedPoint::tip(&model);
    let before = in_process();
    let mut checksum = 0.0;
    for _ in 0..10 {
        checksum += forward_kinematics(&model, &mut data, &q).translation.x;
        checksum += tip_jacobian(&model, &mut data, &q)[(0, 0)];
        checksum += point_bias_acceleration(&model, &mut data, &q, &qd, &tip)[0];
        checksum += rnea(&model, &mut data, &q, &qd, &qd)[0];
        checksum += gravity_torque(&model, &mut data, &q)[1];
        checksum += coriolis_torque(&model, &mut data, &q, &qd)[1];
        checksum += nonlinear_effects(&model, &mut data, &q, &qd)[2];
        checksum += crba(&model, &mut data, &q)[(1, 1)];
        checksum += aba(&model, &mut data, &q, &qd, &qd)[0];
        checksum += forward_dynamics_cholesky(&model, &mut data, &q, &qd, &qd).unwrap()[0];
        checksum += inverse_task_inertia(&model, &mut data, &q).unwrap()[(2, 2)];
    }
    let after = in_process();
    assert!(checksum.is_finite());
    assert_eq!(after - before, 0, "heap allocations in the algorithms");
}
