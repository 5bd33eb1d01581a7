//! Recursive Newton–Euler inverse dynamics in link frames (Luh–Walker–Paul, standard DH).

use nalgebra::Vector3;

use crate::kinematics::update_local_transforms;
use crate::{Data, JointVector, Model, NJ};

/// Outward pass: `ωᵢ, ω̇ᵢ` and the classical acceleration `aᵢ` of each frame origin, in frame `i`.
///
/// `ωᵢ = Rᵀωᵢ₋₁ + ẑᵢq̇ᵢ`, `ω̇ᵢ = Rᵀω̇ᵢ₋₁ + ẑᵢq̈ᵢ + (Rᵀωᵢ₋₁) × ẑᵢq̇ᵢ`,
/// `aᵢ = Rᵀaᵢ₋₁ + ω̇ᵢ × p*ᵢ + ωᵢ × (ωᵢ × p*ᵢ)` with `a₀ = base_accel` (use `−g` for gravity).
/// Requires the local transforms of `q` in `data`.
pub(crate) fn forward_pass(
    model: &Model,
    data: &mut Data,
    qd: &JointVector,
    qdd: &JointVector,
    base_accel: &Vector3<f64>,
) {
    let mut omega = Vector3::zeros();
    let mut omega_dot = Vector3::zeros();
    let mut accel = *base_accel;
    for i in 0..NJ {
        let link_rot_parent = data.parent_rot_link[i].transpose();
        let z = model.axis_in_link[i];
        let p = model.origin_step_in_link[i];
        let omega_parent = link_rot_parent * omega;
        omega = omega_parent + z * qd[i];
        omega_dot = link_rot_parent * omega_dot + z * qdd[i] + omega_parent.cross(&z) * qd[i];
        accel = link_rot_parent * accel + omega_dot.cross(&p) + omega.cross(&omega.cross(&p));
        data.omega[i] = omega;
        data.omega_dot[i] = omega_dot;
        data.accel[i] = accel;
    }
}

/// Inward pass: link wrenches and joint torques `τᵢ = nᵢ·ẑᵢ + Jmᵢ·Gᵢ²·q̈ᵢ`.
///
/// `Fᵢ = mᵢ a_cᵢ`, `Nᵢ = Iᵢω̇ᵢ + ωᵢ × Iᵢωᵢ`, `fᵢ = R fᵢ₊₁ + Fᵢ`,
/// `nᵢ = Nᵢ + R nᵢ₊₁ + p*ᵢ × R fᵢ₊₁ + (p*ᵢ + rᵢ) × Fᵢ` (moments about `o_{i−1}`).
fn backward_pass(model: &Model, data: &mut Data, qdd: &JointVector, tau: &mut JointVector) {
    for i in 0..NJ {
        let body = &model.bodies[i];
        let (w, wd) = (data.omega[i], data.omega_dot[i]);
        let r = body.com;
        let accel_com = data.accel[i] + wd.cross(&r) + w.cross(&w.cross(&r));
        data.body_force[i] = accel_com * body.mass;
        data.body_moment[i] = body.inertia_com * wd + w.cross(&(body.inertia_com * w));
    }
    let mut f = Vector3::zeros();
    let mut n = Vector3::zeros();
    for i in (0..NJ).rev() {
        let (f_child, n_child) = if i + 1 < NJ {
            let rot = &data.parent_rot_link[i + 1];
            (rot * f, rot * n)
        } else {
            (Vector3::zeros(), Vector3::zeros())
        };
        let p = model.origin_step_in_link[i];
        let force = data.body_force[i];
        n = data.body_moment[i]
            + n_child
            + p.cross(&f_child)
            + (p + model.bodies[i].com).cross(&force);
        f = force + f_child;
        tau[i] = n.dot(&model.axis_in_link[i]) + model.armature[i] * qdd[i];
    }
}

fn rnea_with_base_accel(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: &JointVector,
    base_accel: &Vector3<f64>,
) -> JointVector {
    update_local_transforms(model, data, q);
    forward_pass(model, data, qd, qdd, base_accel);
    let mut tau = JointVector::zeros();
    backward_pass(model, data, qdd, &mut tau);
    tau
}

/// Inverse dynamics `τ = D(q)q̈ + c(q,q̇) + p(q)` — paper (3.1)/(3.10), SPEC §8 — by RNEA.
/// Result in `data.tau`.
pub fn rnea<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: &JointVector,
) -> &'a JointVector {
    let base_accel = -model.gravity();
    data.tau = rnea_with_base_accel(model, data, q, qd, qdd, &base_accel);
    &data.tau
}

/// Gravity torque `p(q) = RNEA(q, 0, 0)` — paper (3.1). Result in `data.gravity_torque`.
pub fn gravity_torque<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a JointVector {
    let base_accel = -model.gravity();
    let zero = JointVector::zeros();
    data.gravity_torque = rnea_with_base_accel(model, data, q, &zero, &zero, &base_accel);
    &data.gravity_torque
}

/// Coriolis/centrifugal torque `c(q,q̇) = RNEA(q, q̇, 0) − p(q)` — paper (3.1), SPEC §9 —
/// computed directly with gravity off. Result in `data.coriolis_torque`.
pub fn coriolis_torque<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
) -> &'a JointVector {
    let zero = JointVector::zeros();
    data.coriolis_torque = rnea_with_base_accel(model, data, q, qd, &zero, &Vector3::zeros());
    &data.coriolis_torque
}

/// Nonlinear effects `c(q,q̇) + p(q) = RNEA(q, q̇, 0)`, the bias of (S.1). Returned by value.
pub fn nonlinear_effects(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
) -> JointVector {
    let base_accel = -model.gravity();
    rnea_with_base_accel(model, data, q, qd, &JointVector::zeros(), &base_accel)
}
