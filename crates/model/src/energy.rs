//! Mechanical energy computed from the links' own velocities and positions (independent of
//! `D(q)`, so it cross-checks CRBA and the forward dynamics).

use crate::kinematics::update_local_transforms;
use crate::rnea::forward_pass;
use crate::{forward_kinematics, Data, JointVector, Model};
use nalgebra::Vector3;

/// Kinetic energy `Σ ½mᵢ|v_cᵢ|² + ½ωᵢᵀIᵢωᵢ + ½Jmᵢ·Gᵢ²q̇ᵢ²` (the last term: armature).
pub fn kinetic_energy(model: &Model, data: &mut Data, q: &JointVector, qd: &JointVector) -> f64 {
    update_local_transforms(model, data, q);
    // Velocities are the outward recursion of the Newton–Euler pass; the velocity of each link
    // origin follows `vᵢ = Rᵢᵀ(vᵢ₋₁ + ωᵢ₋₁ × pᵢ)`.
    forward_pass(model, data, qd, &JointVector::zeros(), &Vector3::zeros());
    let mut v = Vector3::zeros();
    let mut w_parent = Vector3::zeros();
    let mut energy = 0.0;
    for i in 0..model.dof() {
        let body = &model.bodies[i];
        let w = data.omega[i];
        v = data.parent_rot_link[i].transpose() * (v + w_parent.cross(&model.placement_pos[i]));
        w_parent = w;
        let v_com = v + w.cross(&body.com);
        energy += 0.5 * body.mass * v_com.norm_squared()
            + 0.5 * w.dot(&(body.inertia_com * w))
            + 0.5 * model.armature[i] * qd[i] * qd[i];
    }
    energy
}

/// Potential energy `−Σ mᵢ gᵀ cᵢ` (zero at the base origin).
pub fn potential_energy(model: &Model, data: &mut Data, q: &JointVector) -> f64 {
    forward_kinematics(model, data, q);
    (0..model.dof())
        .map(|i| {
            let frame = &data.link_pose[i];
            let com = frame.translation.vector + frame.rotation.matrix() * model.bodies[i].com;
            -model.bodies[i].mass * model.gravity().dot(&com)
        })
        .sum()
}
