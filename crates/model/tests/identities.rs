//! Identities of rigid-body dynamics checked on random states (fixed seed): each algorithm is
//! tested against another one or against a finite difference, never against its own output.

mod common;

use common::{config, joint_vector, rigid, small_rotation_vector, with_stylus};
use nalgebra::Vector3;
use proptest::prelude::*;
use visforce_model::{
    aba, coriolis_torque, crba, forward_dynamics_cholesky, forward_kinematics, gravity_torque,
    inverse_task_inertia, kinetic_energy, panda, point_bias_acceleration, point_jacobian,
    potential_energy, puma560, rnea, tip_jacobian, ur5, AttachedPoint, Data, JointVector, Model,
};

/// The PUMA rigid, with armature and with a stylus, and the URDF arms with the stylus.
fn models() -> [Model; 5] {
    [
        rigid(),
        puma560(),
        with_stylus(puma560()),
        with_stylus(ur5()),
        with_stylus(panda()),
    ]
}

/// Seven joint angles in ±3 rad (the identities hold anywhere; a 6-joint arm ignores the last).
fn angles() -> impl Strategy<Value = JointVector> {
    proptest::array::uniform7(-3.0..3.0f64).prop_map(|v| JointVector::from_column_slice(&v))
}

fn unit(j: usize) -> JointVector {
    let mut e = JointVector::zeros();
    e[j] = 1.0;
    e
}

proptest! {
    #![proptest_config(config(64))]

    #[test]
    fn mass_matrix_is_symmetric_positive_definite(q in angles()) {
        for model in models() {
            let mut data = Data::new(&model);
            let d = *crba(&model, &mut data, &q);
            prop_assert!((d - d.transpose()).abs().max() < 1e-14);
            let eig = d.symmetric_eigenvalues();
            prop_assert!(eig.min() > 0.0, "eigenvalues {eig}");
        }
    }

    #[test]
    fn rnea_equals_crba_times_qdd_plus_bias(
        q in angles(), qd in joint_vector(2.0), qdd in joint_vector(5.0)
    ) {
        for model in models() {
            let mut data = Data::new(&model);
            let tau = *rnea(&model, &mut data, &q, &qd, &qdd);
            let d = *crba(&model, &mut data, &q);
            let c = *coriolis_torque(&model, &mut data, &q, &qd);
            let g = *gravity_torque(&model, &mut data, &q);
            let rebuilt = d * qdd + c + g;
            prop_assert!((tau - rebuilt).abs().max() < 1e-10, "{tau} vs {rebuilt}");
        }
    }

    #[test]
    fn aba_inverts_rnea_and_matches_cholesky(
        q in angles(), qd in joint_vector(2.0), qdd in joint_vector(5.0)
    ) {
        for model in models() {
            let mut data = Data::new(&model);
            let tau = *rnea(&model, &mut data, &q, &qd, &qdd);
            let by_aba = *aba(&model, &mut data, &q, &qd, &tau);
            let by_chol = *forward_dynamics_cholesky(&model, &mut data, &q, &qd, &tau).unwrap();
            // The rigid PUMA's D has an eigenvalue ≈ 4e-5 (SPEC §8): scale by its conditioning.
            let tol = if model.armature_enabled() { 1e-10 } else { 1e-7 };
            prop_assert!((by_aba - qdd).abs().max() < tol, "ABA {by_aba} vs {qdd}");
            prop_assert!((by_aba - by_chol).abs().max() < tol, "ABA {by_aba} vs Cholesky {by_chol}");
        }
    }

    #[test]
    fn kinetic_energy_from_link_velocities_equals_half_qd_d_qd(
        q in angles(), qd in joint_vector(2.0)
    ) {
        for model in models() {
            let mut data = Data::new(&model);
            let from_links = kinetic_energy(&model, &mut data, &q, &qd);
            let d = *crba(&model, &mut data, &q);
            let quadratic = 0.5 * qd.dot(&(d * qd));
            prop_assert!((from_links - quadratic).abs() < 1e-12 * (1.0 + quadratic));
        }
    }

    #[test]
    fn gravity_torque_is_the_gradient_of_potential_energy(q in angles()) {
        let h = 1e-6;
        for model in models() {
            let mut data = Data::new(&model);
            let g = *gravity_torque(&model, &mut data, &q);
            for j in 0..model.dof() {
                let up = potential_energy(&model, &mut data, &(q + unit(j) * h));
                let down = potential_energy(&model, &mut data, &(q - unit(j) * h));
                let fd = (up - down) / (2.0 * h);
                prop_assert!((g[j] - fd).abs() < 1e-7, "joint {j}: {} vs {fd}", g[j]);
            }
        }
    }

    #[test]
    fn coriolis_satisfies_passivity_qd_dot_d_minus_two_c_is_zero(
        q in angles(), qd in joint_vector(2.0)
    ) {
        // q̇ᵀ Ḋ q̇ = 2 q̇ᵀ c(q, q̇) (Ḋ − 2C skew); Ḋ by central differences along q̇.
        let h = 1e-6;
        for model in models() {
            let mut data = Data::new(&model);
            let d_up = *crba(&model, &mut data, &(q + qd * h));
            let d_down = *crba(&model, &mut data, &(q - qd * h));
            let d_dot = (d_up - d_down) / (2.0 * h);
            let c = *coriolis_torque(&model, &mut data, &q, &qd);
            let lhs = qd.dot(&(d_dot * qd));
            prop_assert!((lhs - 2.0 * qd.dot(&c)).abs() < 1e-6, "{lhs} vs {}", 2.0 * qd.dot(&c));
        }
    }

    #[test]
    fn coriolis_is_quadratic_in_velocity(q in angles(), qd in joint_vector(2.0)) {
        let model = with_stylus(puma560());
        let mut data = Data::new(&model);
        let c1 = *coriolis_torque(&model, &mut data, &q, &qd);
        let c3 = *coriolis_torque(&model, &mut data, &q, &(qd * 3.0));
        prop_assert!((c3 - c1 * 9.0).abs().max() < 1e-11);
    }

    #[test]
    fn jacobian_matches_finite_differences_of_kinematics(q in angles()) {
        let h = 1e-6;
        let model = with_stylus(puma560());
        let mut data = Data::new(&model);
        let j = *tip_jacobian(&model, &mut data, &q);
        for k in 0..model.dof() {
            let up = *forward_kinematics(&model, &mut data, &(q + unit(k) * h));
            let down = *forward_kinematics(&model, &mut data, &(q - unit(k) * h));
            let v = (up.translation.vector - down.translation.vector) / (2.0 * h);
            let w = small_rotation_vector(&(up.rotation.matrix() * down.rotation.matrix().transpose()))
                / (2.0 * h);
            let col = j.column(k);
            prop_assert!((col.fixed_rows::<3>(0) - v).abs().max() < 1e-8, "linear column {k}");
            prop_assert!((col.fixed_rows::<3>(3) - w).abs().max() < 1e-8, "angular column {k}");
        }
    }

    #[test]
    fn jdot_qd_matches_finite_differences_of_the_jacobian(
        q in angles(), qd in joint_vector(2.0)
    ) {
        // J̇q̇ = d/dt (J(q) q̇) at q̈ = 0 = [J(q + h q̇) − J(q − h q̇)] q̇ / 2h.
        let h = 1e-6;
        let model = with_stylus(puma560());
        let mut data = Data::new(&model);
        for point in [AttachedPoint::tip(&model), AttachedPoint { link: 3, offset: Vector3::new(0.1, -0.05, 0.2) }] {
            let bias = point_bias_acceleration(&model, &mut data, &q, &qd, &point);
            let up = *point_jacobian(&model, &mut data, &(q + qd * h), &point);
            let down = *point_jacobian(&model, &mut data, &(q - qd * h), &point);
            let fd = (up - down) * qd / (2.0 * h);
            prop_assert!((bias - fd).abs().max() < 1e-7, "{bias} vs {fd}");
        }
    }

    #[test]
    fn armature_adds_exactly_jm_g2_to_the_diagonal(q in angles()) {
        let on = puma560();
        let off = rigid();
        let d_on = *crba(&on, &mut Data::new(&on), &q);
        let d_off = *crba(&off, &mut Data::new(&off), &q);
        let mut armature = JointVector::zeros();
        for (slot, joint) in armature.iter_mut().zip(on.joints()) {
            *slot = joint.armature;
        }
        let expected = visforce_model::JointMatrix::from_diagonal(&armature);
        prop_assert!((d_on - d_off - expected).abs().max() < 1e-14);
    }

    #[test]
    fn tool_weight_adds_jacobian_transpose_of_its_gravity_force(q in angles()) {
        // p_tool(q) − p(q) = −J_comᵀ (m_tool g), J_com the tool-COM Jacobian.
        let bare = puma560();
        let tooled = with_stylus(puma560());
        let tool = *tooled.tool().unwrap();
        let g_bare = *gravity_torque(&bare, &mut Data::new(&bare), &q);
        let g_tool = *gravity_torque(&tooled, &mut Data::new(&tooled), &q);
        let mut data = Data::new(&tooled);
        let j = *point_jacobian(&tooled, &mut data, &q, &AttachedPoint::on_flange(&tooled, tool.body.com));
        let weight = tooled.gravity() * tool.body.mass;
        let expected = -j.fixed_rows::<3>(0).transpose() * weight;
        prop_assert!((g_tool - g_bare - expected).abs().max() < 1e-12);
    }

    #[test]
    fn task_inertia_inverse_is_symmetric_positive_definite(q in angles()) {
        let model = with_stylus(puma560());
        let mut data = Data::new(&model);
        let lambda_inv = inverse_task_inertia(&model, &mut data, &q).unwrap();
        prop_assert!((lambda_inv - lambda_inv.transpose()).abs().max() < 1e-12);
        prop_assert!(lambda_inv.symmetric_eigenvalues().min() > -1e-12);
    }
}

#[test]
fn task_inertia_inverse_equals_j_dinv_jt_by_explicit_inverse() {
    let model = with_stylus(puma560());
    let mut data = Data::new(&model);
    let q = JointVector::from_column_slice(&[0.1, 0.8, -2.3, 0.2, 0.9, 0.1, 0.0]);
    let lambda_inv = inverse_task_inertia(&model, &mut data, &q).unwrap();
    let d = *crba(&model, &mut data, &q);
    let j = *tip_jacobian(&model, &mut data, &q);
    let explicit = j * d.try_inverse().unwrap() * j.transpose();
    assert!((lambda_inv - explicit).abs().max() < 1e-12);
}
