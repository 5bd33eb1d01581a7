//! Cost of one controller tick (SPEC §7: ≤ 1 µs median is the target) while tracking: FK,
//! Jacobian, J̇q̇, CRBA, RNEA, Cholesky, σ_min, force sensing, the hybrid law and its solve.
//! Run: `cargo bench -p visforce-control --bench tick`.

use divan::{black_box, Bencher};
use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_control::{
    Controller, ControllerParams, KnownPath, Measurement, PathGuidance, TaskState,
};
use visforce_model::{forward_kinematics, puma560, Data, JointVector, RigidBody, Tool, GRAVITY};

fn main() {
    divan::main();
}

const MASS: f64 = 0.2;
const FORCE: f64 = 2.942;

fn reading(rotation: &Matrix3<f64>, f_base: &Vector3<f64>) -> Vector6<f64> {
    let (com, tip) = (Vector3::new(0.0, 0.0, 0.07), Vector3::new(0.0, 0.0, 0.15));
    let weight = rotation.transpose() * (GRAVITY * MASS);
    let contact = rotation.transpose() * f_base;
    let (f, m) = (weight + contact, com.cross(&weight) + tip.cross(&contact));
    Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z)
}

/// A controller brought into `Track` (tare, contact, ramp) at a fixed tool-down pose.
fn tracking_controller() -> (Controller, JointVector, Vector6<f64>, f64) {
    let (com, tip) = (Vector3::new(0.0, 0.0, 0.07), Vector3::new(0.0, 0.0, 0.15));
    let model = puma560()
        .with_tool(Tool::new(RigidBody::point_mass(MASS, com), tip))
        .expect("tool");
    let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
    let mut data = Data::new(&model);
    let p = forward_kinematics(&model, &mut data, &q).translation.vector;
    let rotation = *data.base_from_flange().rotation.matrix();
    let markers = [[p.x, p.y], [p.x + 0.1, p.y + 0.05], [p.x + 0.2, p.y]];
    let path = KnownPath::new(&markers, 1e-3, 0.02, 0.2).expect("path");
    let mut params = ControllerParams::new(FORCE, MASS, com, tip);
    // The pose is held still while the controller drives the arm: to the joint monitor that is
    // a stuck encoder. Its checks still run; they only never trip.
    params.joint_monitor.stuck_limit = f64::INFINITY;
    params.joint_monitor.stuck_counts = f64::INFINITY;
    params.joint_monitor.actuator_limit = JointVector::repeat(f64::INFINITY);
    let mut ctl =
        Controller::new(model, params, Box::new(PathGuidance::new(path))).expect("controller");
    let pressed = reading(&rotation, &Vector3::new(0.0, 0.0, FORCE));
    let mut t = 0.0;
    for tick in 0..1600 {
        let wrench = if tick < 400 {
            reading(&rotation, &Vector3::zeros())
        } else {
            pressed
        };
        ctl.step(&Measurement {
            t,
            q,
            wrench: Some(wrench),
        })
        .expect("valid");
        t += 1e-3;
    }
    assert_eq!(ctl.state(), TaskState::Track);
    (ctl, q, pressed, t)
}

#[divan::bench]
fn controller_tick_tracking(b: Bencher) {
    let (mut ctl, q, wrench, mut t) = tracking_controller();
    b.bench_local(|| {
        t += 1e-3;
        black_box(
            ctl.step(black_box(&Measurement {
                t,
                q,
                wrench: Some(wrench),
            }))
            .map(|o| o.tau[0]),
        )
    });
}
