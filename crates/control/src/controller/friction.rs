//! The friction stage (an addition to SPEC (S.1), for surfaces with friction): the joint
//! torques that cancel the friction the tip meets — the estimated sliding friction, the
//! friction a reference's motion will meet before the tip slides, released gently when it
//! falls — and the normal force against the pull of what is left of the tangential force.

use nalgebra::Vector3;
use visforce_model::JointVector;

use super::contact::{friction_torque, starting_friction};
use super::force_loop::NormalTerms;
use super::terms::Terms;
use super::Controller;
use crate::force::ContactEstimate;

/// Time constant of the release of the friction force the torques cancel, s.
const FRICTION_RELEASE_TIME_S: f64 = 0.02;

/// The friction force to cancel this tick, from last tick's `previous` and this tick's
/// `target`: a larger one at once (friction met is friction to cancel), a smaller one released
/// over [`FRICTION_RELEASE_TIME_S`]. A tip coming to rest drops the sliding friction (7 N at
/// μ = 0.6 and 12 N) within a few ticks, and that step of torque jolted the force by ±25 %.
fn friction_release(previous: &Vector3<f64>, target: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    if target.norm() >= previous.norm() {
        return *target;
    }
    let a = 1.0 - (-dt / FRICTION_RELEASE_TIME_S).exp();
    previous + (target - previous) * a
}

impl Controller {
    /// While pressing, the friction force the sliding tip meets is cancelled through the
    /// Jacobian, `τ −= c J_vᵀ f̂_fr` (c = `friction_compensation`; an addition to SPEC (S.1)),
    /// so that the tangential loop does not lag by `μλ/(Λ K_p)`; before the tip slides, the
    /// friction its reference's motion will meet ([`starting_friction`]).
    ///
    /// What of the measured tangential force is left (static friction holding the tip, or
    /// friction the estimate misses) has its pull along the normal cancelled
    /// ([`NormalTerms::tangential_pull`]).
    pub(super) fn cancel_friction(
        &mut self,
        tau: JointVector,
        terms: &Terms,
        contact: &ContactEstimate,
        normal: &NormalTerms,
        reference_velocity: &Vector3<f64>,
        dt: f64,
    ) -> JointVector {
        let c = self.params.friction_compensation;
        let on = c != 0.0 && self.pressing() && self.contact.fresh();
        let target = if on {
            let starting = starting_friction(
                contact,
                self.contact.friction(),
                self.contact.sliding(),
                reference_velocity,
                2.0 * self.params.sensing.slide_min_speed,
            );
            (self.contact.friction_force() + starting) * c
        } else {
            Vector3::zeros()
        };
        let f = friction_release(&self.friction_cancelled, &target, dt);
        self.friction_cancelled = f;
        if !on {
            return tau + friction_torque(&terms.arm.jacobian, &f, 1.0);
        }
        let n = contact.normal;
        let tangential = contact.force - n * n.dot(&contact.force);
        let left = tangential - f;
        tau + friction_torque(&terms.arm.jacobian, &f, 1.0)
            + normal.jv_t_n * (normal.tangential_pull(&left) * c)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn more_friction_is_cancelled_at_once_and_less_is_released_over_its_time() {
        let dt = 1e-3;
        let seven = Vector3::new(-7.0, 0.0, 0.0);
        assert_eq!(friction_release(&Vector3::zeros(), &seven, dt), seven);
        // Released to nothing: after one time constant e⁻¹ of it is left.
        let mut f = seven;
        let ticks = (FRICTION_RELEASE_TIME_S / dt).round() as usize;
        for _ in 0..ticks {
            f = friction_release(&f, &Vector3::zeros(), dt);
        }
        assert!((f.norm() / 7.0 - (-1.0f64).exp()).abs() < 1e-9, "{f}");
        assert!(f.y == 0.0 && f.z == 0.0);
    }
}
