//! Geometric Jacobians of points attached to the links, and their acceleration bias `J̇q̇`.

use nalgebra::{Matrix6, Vector3, Vector6};

use crate::kinematics::{compose_frames, update_local_transforms};
use crate::rnea::forward_pass;
use crate::{Data, JointVector, Model, NJ};

/// A point rigidly attached to a link: `link` is the DH frame index (1..=6, 6 = flange) and
/// `offset` the point's coordinates in that frame, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttachedPoint {
    pub link: usize,
    pub offset: Vector3<f64>,
}

impl AttachedPoint {
    /// The origin of the flange (DH frame 6).
    pub const FLANGE: AttachedPoint = AttachedPoint {
        link: NJ,
        offset: Vector3::new(0.0, 0.0, 0.0),
    };

    /// A point on the flange (link 6) at `offset` in the flange frame.
    pub fn on_flange(offset: Vector3<f64>) -> Self {
        Self { link: NJ, offset }
    }

    /// The origin of the model's tool-tip frame.
    pub fn tip(model: &Model) -> Self {
        Self::on_flange(model.flange_from_tip().translation.vector)
    }
}

/// Geometric Jacobian of `point` in the base frame, linear rows first: column `j` is
/// `(z_{j−1} × (p − o_{j−1}); z_{j−1})` for joints moving the point, zero beyond `point.link`.
/// SPEC §2. Runs forward kinematics; result in `data.jacobian`.
///
/// `point.link` must be in `1..=6` (a programming error otherwise: it panics).
pub fn point_jacobian<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    point: &AttachedPoint,
) -> &'a Matrix6<f64> {
    assert!((1..=NJ).contains(&point.link), "link index must be 1..=6");
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    let frame = &data.base_from_frame[point.link];
    let p = frame.translation.vector + frame.rotation.matrix() * point.offset;
    data.jacobian = Matrix6::zeros();
    for j in 0..point.link {
        let joint_frame = &data.base_from_frame[j];
        let z = joint_frame.rotation.matrix().column(2).into_owned();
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
pub fn tip_jacobian<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a Matrix6<f64> {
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
    assert!((1..=NJ).contains(&point.link), "link index must be 1..=6");
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    forward_pass(model, data, qd, &JointVector::zeros(), &Vector3::zeros());
    let k = point.link - 1;
    let (w, wd, r) = (data.omega[k], data.omega_dot[k], point.offset);
    let linear = data.accel[k] + wd.cross(&r) + w.cross(&w.cross(&r));
    let rot = data.base_from_frame[point.link].rotation.matrix();
    let linear = rot * linear;
    let angular = rot * wd;
    Vector6::new(
        linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
    )
}
