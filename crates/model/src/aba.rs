//! Articulated-body algorithm: forward dynamics in O(n), in the base frame.

use crate::crba::update_motion_axes;
use crate::kinematics::forward_kinematics;
use crate::spatial::{cross_force, cross_motion, join, OriginInertia};
use crate::{Data, JointVector, Model, MAX_DOF};
use nalgebra::{Vector3, Vector6};

/// Forward dynamics `q̈ = D⁻¹(τ − c − p)` by Featherstone's ABA (armature `Jm·G²` added to each
/// joint's `dᵢ = Sᵢᵀ Iᴬᵢ Sᵢ`). Result in `data.ddq`.
pub fn aba<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
    tau: &JointVector,
) -> &'a JointVector {
    forward_kinematics(model, data, q);
    aba_from_frames(model, data, qd, tau)
}

/// [`aba`] on the link frames already in `data`: call it after
/// [`forward_kinematics`] (or any function that runs it, such as
/// [`tip_jacobian`](crate::tip_jacobian)) at the `q` meant, so that a plant step computing its
/// contact from the tip shares one kinematics pass with the dynamics. Result in `data.ddq`.
pub fn aba_from_frames<'a>(
    model: &Model,
    data: &'a mut Data,
    qd: &JointVector,
    tau: &JointVector,
) -> &'a JointVector {
    let n = model.dof();
    update_motion_axes(model, data);
    // Outward: velocities vᵢ = vᵢ₋₁ + Sᵢq̇ᵢ, bias cᵢ = vᵢ ×ₘ Sᵢq̇ᵢ, bias force vᵢ ×* Iᵢvᵢ.
    let mut v = Vector6::zeros();
    for i in 0..n {
        let frame = &data.link_pose[i];
        let inertia = OriginInertia::from_body(
            &model.bodies[i],
            frame.rotation.matrix(),
            &frame.translation.vector,
        );
        let joint_velocity = data.motion_axis[i] * qd[i];
        v += joint_velocity;
        data.spatial_velocity[i] = v;
        data.velocity_bias[i] = cross_motion(&v, &joint_velocity);
        inertia.write_matrix(&mut data.articulated_inertia[i]);
        data.articulated_bias[i] = cross_force(&v, &inertia.momentum(&v));
    }
    // Inward: Uᵢ = Iᴬᵢ Sᵢ, dᵢ = Sᵢᵀ Uᵢ + armature, uᵢ = τᵢ − Sᵢᵀ pᴬᵢ; project onto the parent:
    // Iᴬᵢ − UᵢUᵢᵀ/dᵢ (in place, one reciprocal per joint) and pᴬᵢ + (Iᴬᵢ − UᵢUᵢᵀ/dᵢ)cᵢ + Uᵢuᵢ/dᵢ.
    for i in (0..n).rev() {
        let s = data.motion_axis[i];
        let u_vec = data.articulated_inertia[i] * s;
        let inv_d = 1.0 / (s.dot(&u_vec) + model.armature[i]);
        let u = tau[i] - s.dot(&data.articulated_bias[i]);
        data.aba_u[i] = u_vec;
        data.aba_d[i] = inv_d;
        data.aba_torque[i] = u;
        if i > 0 {
            let (parents, rest) = data.articulated_inertia.split_at_mut(i);
            let projected = &mut rest[0];
            projected.ger(-inv_d, &u_vec, &u_vec, 1.0);
            let bias =
                data.articulated_bias[i] + *projected * data.velocity_bias[i] + u_vec * (u * inv_d);
            parents[i - 1] += &*projected;
            data.articulated_bias[i - 1] += bias;
        }
    }
    // Outward: aᵢ = aᵢ₋₁ + cᵢ, q̈ᵢ = (uᵢ − Uᵢᵀaᵢ)/dᵢ, aᵢ += Sᵢq̈ᵢ; a₀ = −g (spatial).
    let mut a = join(&Vector3::zeros(), &(-model.gravity()));
    for i in 0..n {
        a += data.velocity_bias[i];
        let qdd = (data.aba_torque[i] - data.aba_u[i].dot(&a)) * data.aba_d[i];
        data.ddq[i] = qdd;
        a += data.motion_axis[i] * qdd;
    }
    for i in n..MAX_DOF {
        data.ddq[i] = 0.0;
    }
    &data.ddq
}
