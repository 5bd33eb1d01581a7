//! Forward kinematics of the DH chain: every link frame, the flange and the tool tip.

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

use crate::{Data, JointVector, Model, NJ};

/// Local transforms `ⁱ⁻¹Aᵢ = Rz(qᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ)` (SPEC §8) into `data`.
pub(crate) fn update_local_transforms(model: &Model, data: &mut Data, q: &JointVector) {
    for i in 0..NJ {
        let (sq, cq) = q[i].sin_cos();
        let (sa, ca) = (model.sin_alpha[i], model.cos_alpha[i]);
        let dh = &model.links()[i].dh;
        data.parent_rot_link[i] =
            Matrix3::new(cq, -sq * ca, sq * sa, sq, cq * ca, -cq * sa, 0.0, sa, ca);
        data.parent_pos_link[i] = Vector3::new(dh.a * cq, dh.a * sq, dh.d);
    }
}

/// Forward kinematics: `⁰Tᵢ = ⁰Tᵢ₋₁ · ⁱ⁻¹Aᵢ` for every DH frame and `⁰T_tip = ⁰T₆ · ⁶T_tip`.
/// Fills `data.base_from_frame` and `data.base_from_tip`, and returns the tip pose.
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
    for i in 0..NJ {
        let parent = data.base_from_frame[i];
        let rot = parent.rotation.matrix() * data.parent_rot_link[i];
        let pos = parent.translation.vector + parent.rotation.matrix() * data.parent_pos_link[i];
        data.base_from_frame[i + 1] = IsometryMatrix3::from_parts(
            Translation3::from(pos),
            Rotation3::from_matrix_unchecked(rot),
        );
    }
    data.base_from_tip = data.base_from_frame[NJ] * model.flange_from_tip;
}
