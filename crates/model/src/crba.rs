//! Composite-rigid-body algorithm for the joint-space inertia `D(q)`.

use nalgebra::Matrix6;

use crate::kinematics::forward_kinematics;
use crate::spatial::{joint_motion_axis, OriginInertia};
use crate::{Data, JointVector, Model, NJ};

pub(crate) type Composite = OriginInertia;

/// Fills the base-frame joint twists `Sⱼ` from the frames in `data`.
pub(crate) fn update_motion_axes(data: &mut Data) {
    for j in 0..NJ {
        let frame = &data.base_from_frame[j];
        let z = frame.rotation.matrix().column(2).into_owned();
        data.motion_axis[j] = joint_motion_axis(&z, &frame.translation.vector);
    }
}

/// Joint-space inertia by CRBA: `Dᵢⱼ = Sᵢᵀ I^cⱼ Sⱼ` for `i ≤ j`, with `I^cⱼ` the composite
/// inertia of links `j..6` about the base origin, plus `Jm·G²` on the diagonal — the paper's
/// `D(q)` of (3.1), SPEC §8. Runs forward kinematics; result (full, symmetric) in
/// `data.mass_matrix`.
pub fn crba<'a>(model: &Model, data: &'a mut Data, q: &JointVector) -> &'a Matrix6<f64> {
    forward_kinematics(model, data, q);
    update_motion_axes(data);
    for i in 0..NJ {
        let frame = &data.base_from_frame[i + 1];
        data.composite[i] = OriginInertia::from_body(
            &model.bodies[i],
            frame.rotation.matrix(),
            &frame.translation.vector,
        );
    }
    for i in (1..NJ).rev() {
        let child = data.composite[i];
        data.composite[i - 1].add(&child);
    }
    for j in 0..NJ {
        let momentum = data.composite[j].momentum(&data.motion_axis[j]);
        for i in 0..=j {
            let value = data.motion_axis[i].dot(&momentum);
            data.mass_matrix[(i, j)] = value;
            data.mass_matrix[(j, i)] = value;
        }
        data.mass_matrix[(j, j)] += model.armature[j];
    }
    &data.mass_matrix
}
