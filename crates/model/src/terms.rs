//! One kinematics pass for everything a control tick needs at `(q, q̇)` (issue 11: the
//! controller's four algorithms each recomputed the link frames).

use nalgebra::Vector6;

use crate::crba::crba_from_frames;
use crate::jacobian::{point_bias_from_frames, point_jacobian_from_frames};
use crate::kinematics::{compose_frames, update_local_transforms};
use crate::rnea::{add_base_acceleration, backward_pass};
use crate::{AttachedPoint, Data, JointMatrix, JointVector, Model, TaskJacobian};

/// The tip's Jacobian and `J̇q̇`, `D(q)` and the bias `c(q, q̇) + p(q)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickTerms {
    pub jacobian: TaskJacobian,
    pub jdot_qd: Vector6<f64>,
    pub mass: JointMatrix,
    pub bias: JointVector,
}

/// [`crate::tip_jacobian`], [`crate::point_bias_acceleration`] of the tip, [`crate::crba`]
/// and [`crate::nonlinear_effects`] at `(q, q̇)` from one forward kinematics and one
/// Newton–Euler outward pass: J, J̇q̇ and D are the same operations on the same frames as
/// those functions (the same bits); `c + p` superposes gravity on J̇q̇'s gravity-free pass
/// (equal to rounding). Leaves the frames of `q` in `data` (as
/// [`crate::forward_kinematics`]).
pub fn tick_terms(model: &Model, data: &mut Data, q: &JointVector, qd: &JointVector) -> TickTerms {
    let tip = AttachedPoint::tip(model);
    update_local_transforms(model, data, q);
    compose_frames(model, data);
    let jacobian = *point_jacobian_from_frames(model, data, &tip);
    let jdot_qd = point_bias_from_frames(model, data, qd, &tip);
    let mass = *crba_from_frames(model, data);
    // J̇q̇'s forward pass is RNEA's at q̈ = 0 without gravity: gravity is added to it.
    add_base_acceleration(model, data, &-model.gravity());
    let zero = JointVector::zeros();
    let mut bias = JointVector::zeros();
    backward_pass(model, data, &zero, &mut bias);
    TickTerms {
        jacobian,
        jdot_qd,
        mass,
        bias,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{
        crba, nonlinear_effects, panda, point_bias_acceleration, puma560, tip_jacobian, ur5,
    };

    #[test]
    fn one_pass_gives_what_the_four_algorithms_give() {
        for model in [puma560(), ur5(), panda()] {
            let model = model.with_armature(true);
            let mut fused = Data::new(&model);
            let mut apart = Data::new(&model);
            for k in 0..20 {
                let x = k as f64;
                let q = JointVector::from_fn(|i, _| (0.37 * x + 0.91 * i as f64).sin() * 2.0);
                let qd = JointVector::from_fn(|i, _| (0.53 * x - 0.29 * i as f64).cos());
                let terms = tick_terms(&model, &mut fused, &q, &qd);
                let tip = AttachedPoint::tip(&model);
                assert_eq!(terms.jacobian, *tip_jacobian(&model, &mut apart, &q));
                assert_eq!(
                    terms.jdot_qd,
                    point_bias_acceleration(&model, &mut apart, &q, &qd, &tip)
                );
                assert_eq!(terms.mass, *crba(&model, &mut apart, &q));
                // Gravity superposed: equal to rounding, not bit for bit.
                let bias = nonlinear_effects(&model, &mut apart, &q, &qd);
                let scale = bias.amax().max(1.0);
                assert!(
                    (terms.bias - bias).amax() < 1e-13 * scale,
                    "{}",
                    terms.bias - bias
                );
                assert_eq!(fused.base_from_tip, apart.base_from_tip);
                assert_eq!(fused.flange_pose, apart.flange_pose);
            }
        }
    }
}
