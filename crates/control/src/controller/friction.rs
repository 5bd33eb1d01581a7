//! The friction stage (an addition to SPEC (S.1), for surfaces with friction): the joint
//! torques that cancel the tangential contact force the wrist sensor measures — sliding
//! friction, and static friction holding the tip back — released gently when it falls, and
//! the normal force against the pull of what is left of it.

use nalgebra::Vector3;
use visforce_model::JointVector;

use super::contact::friction_torque;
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

/// The tangential part of the contact force on the tool, `f − n (n·f)`: friction, sliding or
/// static (a frictionless surface's is the sensor's noise and the normal estimate's error).
pub(super) fn tangential_force(contact: &ContactEstimate) -> Vector3<f64> {
    let n = contact.normal;
    contact.force - n * n.dot(&contact.force)
}

/// What the friction stage does this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Pressing on a fresh reading: cancel this share `c` of the measured tangential force.
    Cancel(f64),
    /// Pressing, the F/T silent and ridden through: the friction the last reading showed is
    /// still there, unseen, and stays cancelled. Released, its push gone, a sliding tip braked
    /// and the true force swung by 10.4 % of λ_d after a 50 ms dropout (sloped, μ = 0.3).
    Keep,
    /// Not pressing (or paused): what was cancelled is released.
    Release,
}

/// The tangential contact force the wrist sensor measures this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Measured {
    /// From the low-passed force (what is cancelled: the reading's noise stays out of it).
    filtered: Vector3<f64>,
    /// From this tick's reading (what the tip feels now).
    now: Vector3<f64>,
}

impl Measured {
    /// A tangential force that has held long enough for the filter to have caught up.
    #[cfg(test)]
    fn steady(f: Vector3<f64>) -> Self {
        Self {
            filtered: f,
            now: f,
        }
    }
}

/// The friction stage's torque, `−J_vᵀ f` plus the normal force against the pull of what is
/// left of the tangential force the tip feels now, `t.now − f`, and the force `f` cancelled
/// now, from `t.filtered` and `previous` ([`friction_release`]). What is left is the released
/// part, and the filter's lag: static friction taking up the push of a starting reference
/// grows faster than the 5 ms low-pass follows, and the lag's pull along the normal moved
/// the force on a 50 kN/m cylinder by 5 % of λ_d at μ = 0.2 (cancelling the raw reading
/// itself instead, noise and all, lost the contact in 11 of 400 envelope cases).
fn friction_stage(
    terms: &Terms,
    normal: &NormalTerms,
    t: &Measured,
    previous: &Vector3<f64>,
    stage: Stage,
    dt: f64,
) -> (JointVector, Vector3<f64>) {
    let c = match stage {
        Stage::Cancel(c) => c,
        Stage::Keep => {
            return (
                friction_torque(&terms.arm.jacobian, previous, 1.0),
                *previous,
            )
        }
        Stage::Release => {
            let f = friction_release(previous, &Vector3::zeros(), dt);
            return (friction_torque(&terms.arm.jacobian, &f, 1.0), f);
        }
    };
    let f = friction_release(previous, &(t.filtered * c), dt);
    let cancel = friction_torque(&terms.arm.jacobian, &f, 1.0);
    let pull = normal.jv_t_n * (normal.tangential_pull(&(t.now - f)) * c);
    (cancel + pull, f)
}

impl Controller {
    /// While pressing, the tangential contact force the F/T measures is cancelled through
    /// the Jacobian, `τ −= c J_vᵀ f_t` (c = `friction_compensation`; an addition to SPEC
    /// (S.1)): sliding, that is the friction `μλ` the tangential loop would otherwise lag by
    /// `μλ/(Λ K_p)`; sticking, it is the static friction holding the tip back, so that the
    /// tangential loop's own push grows the cancelled force tick by tick until the tip breaks
    /// away, instead of winding up a position error that throws it forward once it does.
    /// Cancelling a model of the friction instead (`−μ̂ λ ŝ` along the measured slide, and
    /// a starting friction along the reference's motion) passed 153 of the 300 envelope
    /// cases; this 166 (the breakaway stage it makes redundant removed).
    ///
    /// What of the tangential force the tip feels is left uncancelled (released, or not yet
    /// through the filter) has its pull along the normal cancelled
    /// ([`NormalTerms::tangential_pull`]); this tick's reading stands for what the tip feels
    /// once the stiffness is taken (before, at the touch, the raw reading's pull fed a
    /// Panda's bounce on a stiff slope until it failed) or the F/T is silent.
    pub(super) fn cancel_friction(
        &mut self,
        tau: JointVector,
        terms: &Terms,
        contact: &ContactEstimate,
        normal: &NormalTerms,
        dt: f64,
    ) -> JointVector {
        let c = self.params.friction_compensation;
        let stage = match (c != 0.0 && self.pressing(), self.contact.fresh()) {
            (true, true) => Stage::Cancel(c),
            (true, false) if self.task.pause.is_none() => Stage::Keep,
            _ => Stage::Release,
        };
        let filtered = tangential_force(contact);
        let now = if self.stiffness.is_final() {
            tangential_force(&ContactEstimate {
                force: self.contact.predicted_force(contact),
                ..*contact
            })
        } else {
            filtered
        };
        let (add, f) = friction_stage(
            terms,
            normal,
            &Measured { filtered, now },
            &self.friction_cancelled,
            stage,
            dt,
        );
        self.friction_cancelled = f;
        tau + add
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arm() -> (Terms, NormalTerms) {
        use super::super::terms::ModelTerms;
        use visforce_model::puma560;
        let model = puma560();
        let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
        let terms = ModelTerms::new(&model)
            .at(&model, &q, &JointVector::zeros())
            .unwrap();
        let normal = NormalTerms::new(&terms, &Vector3::z());
        (*terms, normal)
    }

    #[test]
    fn the_tangential_force_is_the_contact_force_off_the_normal() {
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let along = Vector3::new(1.0, 0.0, 0.0);
        let contact = ContactEstimate {
            force: n * 10.0 - along * 3.0,
            normal: n,
            normal_rate: Vector3::zeros(),
            lambda: 10.0,
            moment_residual: 0.0,
        };
        assert!((tangential_force(&contact) + along * 3.0).norm() < 1e-12);
    }

    #[test]
    fn pressing_the_measured_tangential_force_is_cancelled_through_the_jacobian() {
        let (terms, normal) = arm();
        let f_t = Vector3::new(-4.0, 2.0, 0.0);
        let dt = 1e-3;
        let (tau, f) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(f_t),
            &Vector3::zeros(),
            Stage::Cancel(1.0),
            dt,
        );
        assert_eq!(f, f_t);
        // All of it cancelled: nothing left to pull along the normal.
        let jv_t = terms.arm.jacobian.fixed_rows::<3>(0).transpose();
        assert!((tau + jv_t * f_t).amax() < 1e-12, "{tau}");
        // Half of it (c = 0.5): half the torque.
        let (half, f) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(f_t),
            &Vector3::zeros(),
            Stage::Cancel(0.5),
            dt,
        );
        assert_eq!(f, f_t * 0.5);
        let left = normal.tangential_pull(&(f_t * 0.5)) * 0.5;
        assert!((half + jv_t * (f_t * 0.5) - normal.jv_t_n * left).amax() < 1e-12);
        // Released, not pressing: the cancelled force decays, the torque with it.
        let (off, f) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(f_t),
            &f_t,
            Stage::Release,
            dt,
        );
        let a = 1.0 - (-dt / FRICTION_RELEASE_TIME_S).exp();
        assert!((f - f_t * (1.0 - a)).norm() < 1e-12, "{f}");
        assert!((off + jv_t * f).amax() < 1e-12);
        // Ridden through: kept as it was, whatever the (stale) reading says.
        let (kept, f) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(Vector3::zeros()),
            &f_t,
            Stage::Keep,
            dt,
        );
        assert_eq!(f, f_t);
        assert!((kept + jv_t * f_t).amax() < 1e-12);
    }

    #[test]
    fn while_the_cancelled_force_is_released_the_normal_pull_of_the_rest_is_cancelled() {
        let (terms, normal) = arm();
        // The tip stops: the measured friction drops to 1 N while 6 N is still cancelled.
        let (f_t, previous) = (Vector3::new(-1.0, 0.0, 0.0), Vector3::new(-6.0, 0.0, 0.0));
        let (tau, f) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(f_t),
            &previous,
            Stage::Cancel(1.0),
            1e-3,
        );
        assert!(f.norm() < 6.0 && f.norm() > 1.0, "{f}");
        // The contact's f_t and the stage's torque leave the tip no acceleration along the
        // normal: the pull of f_t − f is cancelled.
        let jv_t = terms.arm.jacobian.fixed_rows::<3>(0).transpose();
        let w = terms.chol.solve(&(tau + jv_t * f_t));
        let a = terms.arm.jacobian.fixed_rows::<3>(0) * w;
        assert!(a.z.abs() < 1e-9, "{a}");
        assert!(a.norm() > 1e-6, "it does accelerate along the surface: {a}");
        let pull = normal.tangential_pull(&(f_t - f));
        assert!(pull.abs() > 1e-6, "the PUMA couples the two: {pull}");
    }

    #[test]
    fn the_pull_of_the_friction_the_filter_has_not_caught_up_with_is_cancelled() {
        let (terms, normal) = arm();
        // Static friction growing: 2 N through the filter, 3 N in this tick's reading.
        let t = Measured {
            filtered: Vector3::new(-2.0, 0.0, 0.0),
            now: Vector3::new(-3.0, 0.0, 0.0),
        };
        let (tau, f) = friction_stage(
            &terms,
            &normal,
            &t,
            &Vector3::zeros(),
            Stage::Cancel(1.0),
            1e-3,
        );
        assert_eq!(f, t.filtered, "what is cancelled is the filtered force");
        // The contact as the tip feels it and the stage's torque: no acceleration along the
        // normal; along the surface the 1 N not yet cancelled still acts.
        let jv = terms.arm.jacobian.fixed_rows::<3>(0);
        let a = jv * terms.chol.solve(&(tau + jv.transpose() * t.now));
        assert!(a.z.abs() < 1e-9, "{a}");
        assert!(a.x.hypot(a.y) > 1e-6, "{a}");
        // Steady, the reading adds nothing.
        let (steady, _) = friction_stage(
            &terms,
            &normal,
            &Measured::steady(t.filtered),
            &Vector3::zeros(),
            Stage::Cancel(1.0),
            1e-3,
        );
        assert!((steady + jv.transpose() * t.filtered).amax() < 1e-12);
    }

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
