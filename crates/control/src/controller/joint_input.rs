//! The joint input stage: the encoder screen (a reading that jumped for a tick takes the
//! observer's prediction), the velocity observer, the model residual that judges the joints,
//! and the observer's prediction with the torque actually applied.

use visforce_model::{JointMatrix, JointVector, SpdFactor, MAX_DOF};

use super::ControllerParams;
use crate::joint_monitor::{JointFault, JointMonitor};
use crate::velocity::{VelocityEstimator, VelocityMethod};

/// A contact force estimate below this in free space is taken for the sensor's noise by the
/// dead reckoning of a frozen encoder, N (3σ of the filtered estimate with SPEC's sensor).
pub(super) const FREE_SPACE_FORCE_NOISE_N: f64 = 0.1;

/// What the observer predicts with at the end of a tick: the torque applied, the measured
/// contact force's joint torques `J_vᵀf`, the disturbance learnt, and the model's `c + p`.
#[derive(Debug, Clone, Copy)]
pub(super) struct Prediction<'a> {
    pub chol: &'a SpdFactor<MAX_DOF>,
    pub tau: &'a JointVector,
    pub contact_torque: &'a JointVector,
    pub disturbance: &'a JointVector,
    pub bias: &'a JointVector,
    /// This tick's estimated rates.
    pub qd: &'a JointVector,
    /// Whether the contact force is real (the tool presses, or the force is above the
    /// sensor's noise): the dead reckoning of a frozen reading includes it only then.
    pub contact_real: bool,
    /// The surface holds the tool still (the tip sticks, the wrench shows static friction):
    /// the dead reckoning starts again from rest.
    pub held_by_surface: bool,
    pub dt: f64,
}

/// The joint input stage's state.
#[derive(Debug, Clone)]
pub(super) struct JointInput {
    monitor: JointMonitor,
    velocity: VelocityEstimator,
    /// The last tick's screened joint angles.
    q: JointVector,
    /// The last tick's predicted joint accelerations (for the tool's inertial load).
    last_qdd: JointVector,
}

impl JointInput {
    pub fn new(params: &ControllerParams) -> Self {
        Self {
            monitor: JointMonitor::new(params.joint_monitor),
            velocity: VelocityEstimator::new(params.velocity_method, params.velocity_bandwidth),
            q: JointVector::zeros(),
            last_qdd: JointVector::zeros(),
        }
    }

    /// The joint angles to use at `t` from the encoders' `raw` reading, `dt` after the last.
    pub fn screen(&mut self, t: f64, raw: &JointVector, dt: f64) -> JointVector {
        let predicted = self.velocity.predicted(dt);
        self.q = self.monitor.screen(t, raw, predicted.as_ref());
        self.q
    }

    /// The estimated joint rates from the screened angles `q` (the observer's correction).
    pub fn rates(&mut self, q: &JointVector, dt: f64) -> JointVector {
        self.velocity.correct(q, dt).1
    }

    /// The last screened joint angles.
    pub fn q(&self) -> &JointVector {
        &self.q
    }

    /// Whether the model-based observer runs (and with it the residual, the bias and
    /// disturbance observers and the dead reckoning).
    pub fn observer_on(&self) -> bool {
        self.velocity.method() == VelocityMethod::Observer
    }

    /// The model residual's update with the inertia `mass`, the torque last applied and the
    /// model error already accounted for: a joint that does not move as its torque says is a
    /// fault. `None` without the observer.
    pub fn supervise(
        &mut self,
        t: f64,
        dt: f64,
        mass: &JointMatrix,
        tau: &JointVector,
        accounted: &JointVector,
    ) -> Option<JointFault> {
        if !self.observer_on() {
            return None;
        }
        let omega = self.velocity.bandwidth();
        let innovation = *self.velocity.innovation();
        self.monitor
            .update(t, dt, &innovation, mass, omega, tau, accounted)
    }

    /// Whether the residual has warmed up (it is not judged before).
    pub fn warmed_up(&self, t: f64) -> bool {
        self.monitor.warmed_up(t)
    }

    /// The low-passed unexplained joint torque, N·m.
    pub fn residual(&self) -> &JointVector {
        self.monitor.residual()
    }

    /// Encoder readings replaced as glitches so far.
    pub fn glitches(&self) -> u32 {
        self.monitor.glitches()
    }

    /// The joint accelerations the tool moves with: the last tick's prediction (the plant is
    /// still under that torque) plus what the observer saw the model miss, `D⁻¹τ_r` — an arm
    /// held back by something the model does not know does not shake its tool.
    pub fn accelerations(&self, chol: &SpdFactor<MAX_DOF>) -> JointVector {
        let mut qdd = self.last_qdd;
        if self.observer_on() {
            qdd += chol.solve(self.monitor.residual());
        }
        qdd
    }

    /// The observer's prediction over the next tick, `q̈ = D⁻¹(τ + J_vᵀf + d̂ − c − p)`, and the
    /// dead reckoning of frozen readings (without the contact force where it is only noise).
    /// A prediction that is not finite is not used.
    #[inline]
    pub fn predict(&mut self, p: &Prediction) {
        let qdd = p
            .chol
            .solve(&(p.tau + p.contact_torque + p.disturbance - p.bias));
        if !qdd.iter().all(|v| v.is_finite()) {
            return;
        }
        self.last_qdd = qdd;
        self.velocity.predict(&qdd, p.dt);
        // The dead reckoning integrates twice: in free space a force within the sensor's noise
        // would walk a light wrist joint's reckoning off its reading (the Panda's).
        let reckoned = if p.contact_real {
            qdd
        } else {
            p.chol.solve(&(p.tau - p.bias))
        };
        if p.held_by_surface {
            self.monitor.hold_reckoning();
        } else {
            self.monitor
                .reckon(p.qd, &reckoned, self.velocity.bandwidth(), p.dt);
        }
    }
}

#[cfg(test)]
mod tests {

    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    #[test]
    fn a_one_tick_encoder_glitch_takes_the_prediction() {
        let mut input = JointInput::new(&params());
        let q0 = JointVector::repeat(0.1);
        let q = input.screen(0.0, &q0, 1e-3);
        assert_eq!(q, q0);
        input.rates(&q, 1e-3);
        let mut glitch = q0;
        glitch[2] += 0.05;
        let q = input.screen(0.001, &glitch, 1e-3);
        assert_eq!(
            q, q0,
            "the observer's prediction (at rest) replaces the jump"
        );
        assert_eq!(input.glitches(), 1);
        assert_eq!(input.q(), &q0);
    }

    #[test]
    fn the_observer_follows_a_constant_acceleration_it_predicts() {
        // D = I, c + p = 0, τ = a: the prediction carries the motion, the residual stays 0.
        let mut input = JointInput::new(&params());
        let chol = SpdFactor::<MAX_DOF>::new(&JointMatrix::identity()).unwrap();
        let a = JointVector::repeat(0.5);
        let zero = JointVector::zeros();
        let dt = 1e-3;
        let mut qd = zero;
        for k in 0..=500 {
            let t = k as f64 * dt;
            let truth = a * (0.5 * t * t);
            let q = input.screen(t, &truth, dt);
            qd = input.rates(&q, dt);
            input.supervise(t, dt, &JointMatrix::identity(), &a, &zero);
            input.predict(&Prediction {
                chol: &chol,
                tau: &a,
                contact_torque: &zero,
                disturbance: &zero,
                bias: &zero,
                qd: &qd,
                contact_real: true,
                held_by_surface: false,
                dt,
            });
        }
        assert!((qd - a * 0.5).amax() < 1e-3, "{qd}");
        assert!(input.residual().amax() < 1e-2, "{}", input.residual());
        assert!((input.accelerations(&chol) - a).amax() < 1e-2);
    }

    #[test]
    fn a_prediction_that_is_not_finite_is_not_used() {
        let mut input = JointInput::new(&params());
        let chol = SpdFactor::<MAX_DOF>::new(&JointMatrix::identity()).unwrap();
        let zero = JointVector::zeros();
        let bad = JointVector::repeat(f64::NAN);
        input.predict(&Prediction {
            chol: &chol,
            tau: &bad,
            contact_torque: &zero,
            disturbance: &zero,
            bias: &zero,
            qd: &zero,
            contact_real: true,
            held_by_surface: false,
            dt: 1e-3,
        });
        assert_eq!(input.accelerations(&chol), zero);
    }
}
