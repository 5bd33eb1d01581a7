//! Recursive Newton–Euler inverse dynamics in link frames (Luh–Walker–Paul), for joints whose
//! axis passes through their child link's origin (URDF's convention; DH converts into it).

use nalgebra::Vector3;

use crate::kinematics::update_local_transforms;
use crate::{Data, JointVector, Model};

/// Outward pass: `ωᵢ, ω̇ᵢ` and the classical acceleration `aᵢ` of each link origin, in link
/// frame `i` (`Rᵢ = ⁱ⁻¹Rᵢ`, `pᵢ` the placement's origin in the parent frame, `âᵢ` the axis):
///
/// `aᵢ = Rᵢᵀ(aᵢ₋₁ + ω̇ᵢ₋₁ × pᵢ + ωᵢ₋₁ × (ωᵢ₋₁ × pᵢ))`, `ωᵢ = Rᵢᵀωᵢ₋₁ + âᵢq̇ᵢ`,
/// `ω̇ᵢ = Rᵢᵀω̇ᵢ₋₁ + âᵢq̈ᵢ + (Rᵢᵀωᵢ₋₁) × âᵢq̇ᵢ`, with `a₀ = base_accel` (use `−g` for gravity).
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
    for i in 0..model.dof() {
        let link_rot_parent = data.parent_rot_link[i].transpose();
        let a = model.axis[i];
        let p = model.placement_pos[i];
        accel = link_rot_parent * (accel + omega_dot.cross(&p) + omega.cross(&omega.cross(&p)));
        let omega_parent = link_rot_parent * omega;
        omega = omega_parent + a * qd[i];
        omega_dot = link_rot_parent * omega_dot + a * qdd[i] + omega_parent.cross(&a) * qd[i];
        data.omega[i] = omega;
        data.omega_dot[i] = omega_dot;
        data.accel[i] = accel;
    }
}

/// Adds a base acceleration `a₀` to a forward pass already in `data` (run with the link
/// frames of its `q` composed): `aᵢ` is linear in `a₀`, which adds `ⁱR₀ a₀ = ⁰Rᵢᵀ a₀` to every
/// link's and nothing to `ωᵢ, ω̇ᵢ` — gravity superposed on a gravity-free pass (issue 11).
pub(crate) fn add_base_acceleration(model: &Model, data: &mut Data, base_accel: &Vector3<f64>) {
    for i in 0..model.dof() {
        data.accel[i] += data.link_pose[i].rotation.matrix().tr_mul(base_accel);
    }
}

/// Inward pass: link wrenches about each link origin and joint torques
/// `τᵢ = nᵢ·âᵢ + Jmᵢ·Gᵢ²·q̈ᵢ`.
///
/// `Fᵢ = mᵢ a_cᵢ`, `Nᵢ = Iᵢω̇ᵢ + ωᵢ × Iᵢωᵢ`, `fᵢ = Fᵢ + Rᵢ₊₁fᵢ₊₁`,
/// `nᵢ = Nᵢ + rᵢ × Fᵢ + Rᵢ₊₁nᵢ₊₁ + pᵢ₊₁ × Rᵢ₊₁fᵢ₊₁`.
pub(crate) fn backward_pass(
    model: &Model,
    data: &mut Data,
    qdd: &JointVector,
    tau: &mut JointVector,
) {
    let n_dof = model.dof();
    for i in 0..n_dof {
        let body = &model.bodies[i];
        let (w, wd) = (data.omega[i], data.omega_dot[i]);
        let r = body.com;
        let accel_com = data.accel[i] + wd.cross(&r) + w.cross(&w.cross(&r));
        data.body_force[i] = accel_com * body.mass;
        data.body_moment[i] = body.inertia_com * wd + w.cross(&(body.inertia_com * w));
    }
    let mut f = Vector3::zeros();
    let mut n = Vector3::zeros();
    for i in (0..n_dof).rev() {
        let (f_child, n_child, p_child) = if i + 1 < n_dof {
            let rot = &data.parent_rot_link[i + 1];
            (rot * f, rot * n, model.placement_pos[i + 1])
        } else {
            (Vector3::zeros(), Vector3::zeros(), Vector3::zeros())
        };
        let force = data.body_force[i];
        n = data.body_moment[i]
            + model.bodies[i].com.cross(&force)
            + n_child
            + p_child.cross(&f_child);
        f = force + f_child;
        tau[i] = n.dot(&model.axis[i]) + model.armature[i] * qdd[i];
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
