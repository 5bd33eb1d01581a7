//! SPEC §8 reference values and closed-form special cases.

mod common;

use std::f64::consts::{FRAC_PI_4, PI};

use common::{rigid, with_stylus};
use visforce_model::{
    crba, forward_kinematics, gravity_torque, puma560, tip_jacobian, Data, JointVector,
};

#[test]
fn gravity_torque_matches_spec_at_zero_pose() {
    let model = rigid();
    let mut data = Data::new(&model);
    let g = gravity_torque(&model, &mut data, &JointVector::zeros());
    let expected = JointVector::from_column_slice(&[0.0, 37.4837, 0.24893, 0.0, 0.0, 0.0, 0.0]);
    assert!((g - expected).abs().max() < 1e-4, "{g}");
}

#[test]
fn gravity_torque_matches_spec_at_bent_pose() {
    let model = rigid();
    let mut data = Data::new(&model);
    let q = JointVector::from_column_slice(&[0.0, FRAC_PI_4, -PI, 0.0, FRAC_PI_4, 0.0, 0.0]);
    let g = gravity_torque(&model, &mut data, &q);
    let expected =
        JointVector::from_column_slice(&[0.0, 31.6399, 6.03514, 0.0, 0.028253, 0.0, 0.0]);
    assert!((g - expected).abs().max() < 1e-4, "{g}");
}

#[test]
fn gravity_torque_does_not_depend_on_armature() {
    let q = JointVector::from_column_slice(&[0.3, 0.9, -2.0, 0.4, 0.8, -1.0, 0.0]);
    let on = puma560();
    let off = rigid();
    let (mut d_on, mut d_off) = (Data::new(&on), Data::new(&off));
    assert_eq!(
        gravity_torque(&on, &mut d_on, &q),
        gravity_torque(&off, &mut d_off, &q)
    );
}

#[test]
fn flange_pose_at_zero_is_the_closed_form_dh_product() {
    // q = 0: x = a2 + a3, y = −d3 (z1 = −y0), z = d1 + d4 (SPEC §8 table); the tool points
    // along +z0.
    let model = rigid();
    let mut data = Data::new(&model);
    let pose = *forward_kinematics(&model, &mut data, &JointVector::zeros());
    let p = pose.translation.vector;
    assert!(
        (p - nalgebra::Vector3::new(0.4521, -0.15005, 0.67183 + 0.4318)).norm() < 1e-12,
        "{p}"
    );
    let z = pose.rotation.matrix().column(2).into_owned();
    assert!((z - nalgebra::Vector3::z()).norm() < 1e-12, "{z}");
}

#[test]
fn joint1_inertia_at_zero_is_the_sum_of_link_moments_about_the_base_axis() {
    // D₁₁ at q = 0 by hand: Σ (I_zz,base + m·ρ²) with ρ the COM distance to z0 — link 1's
    // 0.35 about its y (= z0), link 2, 3, … from their rotated diagonal inertias.
    let model = rigid();
    let mut data = Data::new(&model);
    let d = *crba(&model, &mut data, &JointVector::zeros());
    forward_kinematics(&model, &mut data, &JointVector::zeros());
    let mut expected = 0.0;
    for i in 0..model.dof() {
        let frame = &data.link_pose[i];
        let body = model.effective_body(i);
        let rot = frame.rotation.matrix();
        let inertia_base = rot * body.inertia_com * rot.transpose();
        let com = frame.translation.vector + rot * body.com;
        expected += inertia_base[(2, 2)] + body.mass * (com.x * com.x + com.y * com.y);
    }
    assert!(
        (d[(0, 0)] - expected).abs() < 1e-12,
        "{} vs {expected}",
        d[(0, 0)]
    );
}

#[test]
fn tool_tip_is_offset_along_the_flange_z_axis() {
    let model = with_stylus(rigid());
    let mut data = Data::new(&model);
    let q = JointVector::from_column_slice(&[0.2, 0.4, -2.5, 0.1, 0.6, 0.3, 0.0]);
    let tip = *forward_kinematics(&model, &mut data, &q);
    let flange = *data.base_from_flange();
    let expected = flange.translation.vector + flange.rotation.matrix().column(2) * 0.15;
    assert!((tip.translation.vector - expected).norm() < 1e-15);
    // The tip Jacobian's angular rows equal the flange's (same rigid body).
    let j_tip = *tip_jacobian(&model, &mut data, &q);
    let j_flange = *tip_jacobian(&rigid(), &mut Data::new(&rigid()), &q);
    assert!(
        (j_tip.fixed_rows::<3>(3) - j_flange.fixed_rows::<3>(3))
            .abs()
            .max()
            < 1e-15
    );
}
