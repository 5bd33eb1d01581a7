//! Geometric Jacobians of points attached to the links, and their acceleration bias `J̇q̇`.

use nalgebra::{Vector3, Vector6};

use crate::kinematics::{compose_frames, update_local_transforms};
use crate::rnea::forward_pass;
use crate::{Data, JointVector, Model, TaskJacobian};

/// A point rigidly attached to a link: `link` is the link number (`1..=n`, link `i` moved by
/// joint `i`) and `offset` the point's coordinates in that link's chain frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttachedPoint {
    pub link: usize,
    pub offset: Vector3<f64>,
}

impl AttachedPoint {
    /// The origin of the flange frame.
    pub fn flange(model: &Model) -> Self {
        Self::on_flange(model, Vector3::zeros())
    }

    /// A point at `offset` in the flange frame (rigid with the last link).
    pub fn on_flange(model: &Model, offset: Vector3<f64>) -> Self {
        let last = model.last_from_flange();
        Self {
            link: model.dof(),
            offset: last.rotation * offset + last.translation.vector,
        }
    }

    /// The origin of the model's tool-tip frame.
    pub fn tip(model: &Model) -> Self {
        Self::on_flange(model, model.flange_from_tip().translation.vector)
    }
}

/// Geometric Jacobian of `point` in the base frame, linear rows first: column `j` is
/// `(zⱼ × (p − oⱼ); zⱼ)` with `zⱼ = ⁰Rⱼ âⱼ` and `oⱼ` link `j`'s origin (on the joint axis),
/// for the joints moving the point; zero beyond `point.link`. SPEC §2. Runs forward kinematics;
/// result in `data.jacobian`.
///
/// `point.link` must be in `1..=n` (a programming error otherwise: it panics).
pub fn point_jacobian<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    point: &AttachedPoint,
) -> &'a TaskJacobian {
    // The `*_from_frames` step checks `point.link`.
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    point_jacobian_from_frames(model, data, point)
}

/// [`point_jacobian`] on the link frames already in `data`: call it after
/// [`forward_kinematics`](crate::forward_kinematics) (or any function that runs it) at the `q`
/// meant, to share one kinematics pass between several points. `point.link` must be in
/// `1..=n`.
pub fn point_jacobian_from_frames<'a>(
    model: &Model,
    data: &'a mut Data,
    point: &AttachedPoint,
) -> &'a TaskJacobian {
    assert!(
        (1..=model.dof()).contains(&point.link),
        "link index must be 1..=n"
    );
    let frame = &data.link_pose[point.link - 1];
    let p = frame.translation.vector + frame.rotation.matrix() * point.offset;
    data.jacobian = TaskJacobian::zeros();
    for j in 0..point.link {
        let joint_frame = &data.link_pose[j];
        let z = model.world_axis(j, joint_frame.rotation.matrix());
        let lever = p - joint_frame.translation.vector;
        let linear = z.cross(&lever);
        data.jacobian
            .fixed_view_mut::<3, 1>(0, j)
            .copy_from(&linear);
        data.jacobian.fixed_view_mut::<3, 1>(3, j).copy_from(&z);
    }
    &data.jacobian
}

/// Geometric Jacobian of the tool tip (the flange origin without a tool).
pub fn tip_jacobian<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a TaskJacobian {
    let tip = AttachedPoint::tip(model);
    point_jacobian(model, data, q, &tip)
}

/// Acceleration bias `J̇q̇` of `point` in the base frame: the classical linear acceleration of
/// the point and the angular acceleration of its link when `q̈ = 0`, no gravity (SPEC §9).
/// `a_p = a_o + ω̇ × r + ω × (ω × r)` from the Newton–Euler outward pass.
pub fn point_bias_acceleration(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
    point: &AttachedPoint,
) -> Vector6<f64> {
    // The `*_from_frames` step checks `point.link`.
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    point_bias_from_frames(model, data, qd, point)
}

/// [`point_bias_acceleration`] on the link frames already in `data`: call it after
/// [`forward_kinematics`](crate::forward_kinematics) at the `q` meant. `point.link` must be in
/// `1..=n`.
pub fn point_bias_from_frames(
    model: &Model,
    data: &mut Data,
    qd: &JointVector,
    point: &AttachedPoint,
) -> Vector6<f64> {
    assert!(
        (1..=model.dof()).contains(&point.link),
        "link index must be 1..=n"
    );
    forward_pass(model, data, qd, &JointVector::zeros(), &Vector3::zeros());
    let k = point.link - 1;
    let (w, wd, r) = (data.omega[k], data.omega_dot[k], point.offset);
    let linear = data.accel[k] + wd.cross(&r) + w.cross(&w.cross(&r));
    let rot = data.link_pose[k].rotation.matrix();
    let linear = rot * linear;
    let angular = rot * wd;
    Vector6::new(
        linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
    )
}

/// Joint rates realising a tip twist, `q̇ = J⁺ v`: `J⁻¹v` for a square `J` (n = 6, by LU),
/// the minimum-norm `Jᵀ(JJᵀ)⁻¹v` for a redundant one (n = 7); `None` if `J` is singular.
pub fn joint_rates_for_twist(
    dof: usize,
    jacobian: &TaskJacobian,
    twist: &Vector6<f64>,
) -> Option<JointVector> {
    let mut rates = JointVector::zeros();
    if dof == 6 {
        let square: nalgebra::Matrix6<f64> = jacobian.fixed_columns::<6>(0).into_owned();
        rates
            .fixed_rows_mut::<6>(0)
            .copy_from(&square.lu().solve(twist)?);
    } else {
        let jjt = jacobian * jacobian.transpose();
        rates = jacobian.transpose() * jjt.cholesky()?.solve(twist);
    }
    rates.iter().all(|v| v.is_finite()).then_some(rates)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_rates_realise_the_twist_for_square_and_redundant_jacobians() {
        let full = TaskJacobian::from_fn(|i, k| {
            ((i * 7 + k * 3) % 5) as f64 * 0.1 + if i == k { 0.8 } else { 0.0 }
        });
        let mut square = full;
        square.column_mut(6).fill(0.0);
        let twist = Vector6::new(0.1, -0.2, 0.3, 0.05, 0.0, -0.1);
        for (dof, j) in [(6, square), (7, full)] {
            let rates = joint_rates_for_twist(dof, &j, &twist).unwrap();
            assert!((j * rates - twist).norm() < 1e-12, "n = {dof}");
        }
        let rates = joint_rates_for_twist(6, &square, &twist).unwrap();
        assert_eq!(rates[6], 0.0);
        assert!(joint_rates_for_twist(6, &TaskJacobian::zeros(), &twist).is_none());
    }
}
