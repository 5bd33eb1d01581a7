//! The redundant arm (issue 9): on the Panda the seventh degree of freedom goes into the posture
//! task through the dynamically consistent null space, and the tip does not feel it.
//!
//! Closed loop in free space: the controller holds the tip while it tares the F/T sensor (a
//! long tare), the plant integrates the model's own forward dynamics (ABA) at 4 kHz, and the
//! posture target is the start configuration moved 0.3 rad along the elbow's self-motion.

mod common;

use nalgebra::Vector6;
use visforce_control::{Controller, ControllerParams, KnownPath, Measurement, PathGuidance};
use visforce_model::{
    aba, forward_kinematics, joint_rates_for_twist, panda, tip_jacobian, Data, JointVector, Model,
    RigidBody, Tool,
};

/// The Panda's "ready" pose: the hand points down.
fn ready() -> JointVector {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};
    JointVector::from_column_slice(&[
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ])
}

fn model() -> Model {
    panda()
        .with_tool(Tool::new(
            RigidBody::point_mass(common::TOOL_MASS, common::tool_com()),
            common::tool_tip(),
        ))
        .expect("tool")
}

/// `start` moved along the tip's self-motion until joint 3 has turned by `angle`: `q̇ = N e₃`
/// with `N = 1 − J⁺J`, the tip pose unchanged.
fn self_motion(model: &Model, start: &JointVector, angle: f64) -> JointVector {
    let mut data = Data::new(model);
    let mut q = *start;
    let mut e3 = JointVector::zeros();
    e3[2] = angle.signum();
    while (q[2] - start[2]).abs() < angle.abs() {
        let j = *tip_jacobian(model, &mut data, &q);
        let task = joint_rates_for_twist(7, &j, &(j * e3)).expect("regular");
        let step = e3 - task;
        q += step * (1e-3 / step[2].abs().max(1e-6));
    }
    q
}

#[test]
fn the_posture_converges_in_the_null_space_while_the_tip_holds() {
    let model = model();
    let start = ready();
    let target = self_motion(&model, &start, 0.3);
    let mut data = Data::new(&model);
    let tip0 = forward_kinematics(&model, &mut data, &start)
        .translation
        .vector;
    let tip_target = forward_kinematics(&model, &mut data, &target)
        .translation
        .vector;
    assert!(
        (tip0 - tip_target).norm() < 1e-4,
        "the target keeps the tip"
    );
    assert!((target - start).norm() > 0.3, "{}", target - start);

    let (_, tip) = common::flange_and_tip(&model, &start);
    let markers = [[tip.x, tip.y], [tip.x + 0.03, tip.y + 0.01]];
    let path = KnownPath::new(&markers, 1e-3, 0.02, 0.2).expect("path");
    let mut params = ControllerParams::new(
        common::FORCE,
        common::TOOL_MASS,
        common::tool_com(),
        common::tool_tip(),
    );
    params.tare_s = 10.0;
    params.safety = visforce_control::SafetyLimits::for_model(&model);
    params.posture.target = Some(target);
    let mut controller =
        Controller::new(model.clone(), params, Box::new(PathGuidance::new(path))).unwrap();

    let (mut q, mut qd) = (start, JointVector::zeros());
    let mut plant = Data::new(&model);
    let mut tau = JointVector::zeros();
    let (mut worst_tip_mm, mut settled_at) = (0.0f64, None);
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let (rotation, _) = common::flange_and_tip(&model, &q);
        let wrench: Vector6<f64> = common::reading(&rotation, &nalgebra::Vector3::zeros());
        let output = controller
            .step(&Measurement {
                t,
                q,
                wrench: Some(wrench),
            })
            .expect("a valid measurement");
        tau.copy_from(&output.tau);
        for _ in 0..4 {
            let qdd = *aba(&model, &mut plant, &q, &qd, &tau);
            qd += qdd * 2.5e-4;
            q += qd * 2.5e-4;
        }
        let tip_now = forward_kinematics(&model, &mut data, &q).translation.vector;
        worst_tip_mm = worst_tip_mm.max((tip_now - tip0).norm() * 1e3);
        let error = (q - target).norm();
        if error < 0.01 && settled_at.is_none() {
            settled_at = Some(t);
        } else if error >= 0.01 {
            settled_at = None;
        }
    }
    assert_eq!(controller.failure(), None);
    let settled_at = settled_at.expect("the posture converges");
    eprintln!(
        "posture within 0.01 rad after {settled_at:.3} s; tip moved at most {worst_tip_mm:.4} mm"
    );
    assert!(settled_at < 2.0, "settled at {settled_at} s");
    assert!(worst_tip_mm < 0.1, "the tip moved {worst_tip_mm} mm");
}
