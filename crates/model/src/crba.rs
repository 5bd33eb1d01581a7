//! Composite-rigid-body algorithm for the joint-space inertia `D(q)`.

use crate::kinematics::forward_kinematics;
use crate::spatial::{joint_motion_axis, OriginInertia};
use crate::{Data, JointMatrix, JointVector, Model, MAX_DOF};

pub(crate) type Composite = OriginInertia;

/// Fills the base-frame joint twists `Sⱼ` from the frames in `data`.
pub(crate) fn update_motion_axes(model: &Model, data: &mut Data) {
    for j in 0..model.dof() {
        let frame = &data.link_pose[j];
        let z = model.world_axis(j, frame.rotation.matrix());
        data.motion_axis[j] = joint_motion_axis(&z, &frame.translation.vector);
    }
}

/// Joint-space inertia by CRBA: `Dᵢⱼ = Sᵢᵀ I^cⱼ Sⱼ` for `i ≤ j`, with `I^cⱼ` the composite
/// inertia of links `j..n` about the base origin, plus `Jm·G²` on the diagonal — the paper's
/// `D(q)` of (3.1), SPEC §8. Runs forward kinematics; result (full, symmetric, the identity
/// past `n`) in `data.mass_matrix`.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a JointMatrix {
    forward_kinematics(model, data, q);
    crba_from_frames(model, data)
}

/// [`crba`] on the link frames already in `data` (after forward kinematics).
pub(crate) fn crba_from_frames<'a>(model: &Model, data: &'a mut Data) -> &'a JointMatrix {
    let n = model.dof();
    update_motion_axes(model, data);
    for i in 0..n {
        let frame = &data.link_pose[i];
        data.composite[i] = OriginInertia::from_body(
            &model.bodies[i],
            frame.rotation.matrix(),
            &frame.translation.vector,
        );
    }
    for i in (1..n).rev() {
        let child = data.composite[i];
        data.composite[i - 1].add(&child);
    }
    for j in 0..n {
        let momentum = data.composite[j].momentum(&data.motion_axis[j]);
        for i in 0..=j {
            let value = data.motion_axis[i].dot(&momentum);
            data.mass_matrix[(i, j)] = value;
            data.mass_matrix[(j, i)] = value;
        }
        data.mass_matrix[(j, j)] += model.armature[j];
    }
    for j in n..MAX_DOF {
        data.mass_matrix.column_mut(j).fill(0.0);
        data.mass_matrix.row_mut(j).fill(0.0);
        data.mass_matrix[(j, j)] = 1.0;
    }
    &data.mass_matrix
}
