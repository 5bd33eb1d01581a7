//! Forward kinematics of the chain: every link frame, the flange and the tool tip.

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

use crate::model::AxisKind;
use crate::trig::sin_cos;
use crate::{Data, JointVector, Model};

/// `Rot(a, q) = cos q 1 + sin q [a]× + (1 − cos q) a aᵀ` (Rodrigues), `a` a unit axis.
fn axis_rotation(a: &Vector3<f64>, q: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos(q);
    let v = 1.0 - c;
    let (x, y, z) = (a.x, a.y, a.z);
    Matrix3::new(
        c + v * x * x,
        v * x * y - s * z,
        v * x * z + s * y,
        v * x * y + s * z,
        c + v * y * y,
        v * y * z - s * x,
        v * x * z - s * y,
        v * y * z + s * x,
        c + v * z * z,
    )
}

/// `P Rot(±e_k, q)`: a placement times a rotation about its own `k`-th axis, which mixes the
/// other two columns `i, j` of `P` (`eᵢ → c eᵢ + s eⱼ`, `eⱼ → c eⱼ − s eᵢ`, `(i, j, k)`
/// cyclic) and keeps the `k`-th. `I`, `J`, `K` are compile-time, so each axis gets its own
/// straight-line code.
fn placement_times_basis_rotation<const I: usize, const J: usize, const K: usize>(
    placement: &Matrix3<f64>,
    sign: f64,
    q: f64,
) -> Matrix3<f64> {
    let (s, c) = sin_cos(q);
    let s = sign * s;
    let p = placement;
    let mut out = Matrix3::zeros();
    for r in 0..3 {
        out[(r, I)] = p[(r, I)] * c + p[(r, J)] * s;
        out[(r, J)] = p[(r, J)] * c - p[(r, I)] * s;
        out[(r, K)] = p[(r, K)];
    }
    out
}

/// Local rotations `ⁱ⁻¹Rᵢ = P_R,ᵢ Rot(aᵢ, qᵢ)` of each link in its parent (the placement's
/// translation is constant and read from the model) into `data`.
pub(crate) fn update_local_transforms(model: &Model, data: &mut Data, q: &JointVector) {
    for i in 0..model.dof() {
        let p = &model.placement_rot[i];
        data.parent_rot_link[i] = match model.axis_kind[i] {
            AxisKind::X(sign) => placement_times_basis_rotation::<1, 2, 0>(p, sign, q[i]),
            AxisKind::Y(sign) => placement_times_basis_rotation::<2, 0, 1>(p, sign, q[i]),
            AxisKind::Z(sign) => placement_times_basis_rotation::<0, 1, 2>(p, sign, q[i]),
            AxisKind::General => p * axis_rotation(&model.axis[i], q[i]),
        };
    }
}

/// Forward kinematics: `⁰Tᵢ = ⁰Tᵢ₋₁ · Pᵢ · Rot(aᵢ, qᵢ)` for every link, then the flange
/// `⁰T_F = ⁰Tₙ · ⁿT_F` and the tip `⁰T_tip = ⁰T_F · ᶠT_tip`. Fills `data.link_pose`,
/// `data.flange_pose` and `data.base_from_tip`, and returns the tip pose.
pub fn forward_kinematics<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
) -> &'a IsometryMatrix3<f64> {
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    &data.base_from_tip
}

/// Composes the local transforms already in `data` into base-frame poses.
pub(crate) fn compose_frames(model: &Model, data: &mut Data) {
    let mut rot = Matrix3::identity();
    let mut pos = Vector3::zeros();
    for i in 0..model.dof() {
        pos += rot * model.placement_pos[i];
        rot *= data.parent_rot_link[i];
        data.link_pose[i] = IsometryMatrix3::from_parts(
            Translation3::from(pos),
            Rotation3::from_matrix_unchecked(rot),
        );
    }
    data.flange_pose = data.link_pose[model.dof() - 1] * model.last_from_flange;
    data.base_from_tip = data.flange_pose * model.flange_from_tip;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axis_rotation_matches_nalgebra_for_an_oblique_axis() {
        let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
        let q = 1.234;
        let expected = Rotation3::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), q);
        assert!((axis_rotation(&axis, q) - expected.matrix()).abs().max() < 1e-15);
    }

    #[test]
    fn a_basis_axis_rotation_is_the_general_one() {
        let placement = *Rotation3::from_euler_angles(0.3, -0.7, 1.9).matrix();
        for k in 0..3 {
            for sign in [1.0, -1.0] {
                let axis = Vector3::ith(k, sign);
                let kind = AxisKind::of(&axis);
                for q in [0.0, 0.4, -2.5, 3.1, 7.0] {
                    let general = placement * axis_rotation(&axis, q);
                    let special = match kind {
                        AxisKind::X(s) => {
                            placement_times_basis_rotation::<1, 2, 0>(&placement, s, q)
                        }
                        AxisKind::Y(s) => {
                            placement_times_basis_rotation::<2, 0, 1>(&placement, s, q)
                        }
                        AxisKind::Z(s) => {
                            placement_times_basis_rotation::<0, 1, 2>(&placement, s, q)
                        }
                        AxisKind::General => panic!("{axis} is a basis axis"),
                    };
                    assert!((general - special).abs().max() < 1e-15, "{axis} {q}");
                }
            }
        }
        assert_eq!(
            AxisKind::of(&Vector3::new(0.6, 0.8, 0.0)),
            AxisKind::General
        );
        assert_eq!(
            AxisKind::of(&Vector3::new(1.0, 1e-17, 0.0)),
            AxisKind::General
        );
    }
}
