//! One control tick (SPEC §3) as a pipeline of stages: input validation, sensing (the F/T and
//! encoder screens, the velocity observer, the model terms, the tare and the contact), the task
//! transitions, the references, the force loop and hybrid law (S.2)–(S.3), the inner loop
//! (S.1), the disturbance observer, the safety limits, the observers' prediction and the
//! telemetry. Each stage owns its state; this file passes what one returns to the next.

use nalgebra::{Vector3, Vector6};
use visforce_model::JointVector;

use super::contact::{bias_step, held_by_surface, no_contact, tool_motion, HOLD_FRACTION};
use super::force_loop::{force_gains, normal_feedforward, NormalTerms};
use super::joint_input::{Prediction, FREE_SPACE_FORCE_NOISE_N};
use super::limits::{check_limits, LimitInputs};
use super::reference::{references, ReferenceInputs, References};
use super::terms::Terms;
use super::wrench_input::ScreenedWrench;
use super::{Controller, FailureReason, Measurement, Output, TaskState, Telemetry};
use crate::force::{ContactEstimate, ToolMotion};
use crate::law::{
    feedback_linearisation, guarded_damping, hybrid_force, hybrid_motion, motion_control,
    posture_torque, ArmDynamics, ForceGains, InnerLoop, NormalFeedforward, TipState,
};
use crate::ControlError;
use visforce_vision::guidance::Kinematics;

/// What the force loop and the hybrid law made of the references.
struct Command {
    /// The task-space acceleration `u = u_m + u_f` (S.2)–(S.3), or `u_m` alone.
    u: Vector6<f64>,
    lambda_ref: f64,
    lambda_cmd: f64,
}

impl Controller {
    /// One tick, SPEC §3's list in order; a rejected input returns before anything uses it.
    pub(super) fn try_step(&mut self, input: &Measurement) -> Result<(), ControlError> {
        let failed = self.task.state == TaskState::Failed;
        let dt = self.input.check(input, &self.params, failed)?;
        let t = input.t;
        let wrench = self.wrench.screen(t, input.wrench.as_ref(), &self.params);
        self.input.accept(t);
        // Sensing: the encoders screened, the limits checked on the screened reading.
        let q = self.joints.screen(t, &input.q, dt);
        if !failed {
            self.model.check_joint_limits(&q)?;
        }
        let qd = self.joints.rates(&q, dt);
        let terms = self.terms.at(&self.model, &q, &qd)?;
        self.supervise(t, dt, &terms, wrench.fresh());
        self.record_kinematics(t, &terms);
        if self.task.last_tip.replace(terms.tip.position).is_none() {
            let posture = self.params.posture.target.unwrap_or(q);
            let tip = &terms.tip;
            self.task.begin(t, &tip.position, &tip.rotation, posture);
        }
        let contact = self.sense_contact(t, dt, &wrench, &terms);
        self.answer_silence(t, wrench.availability, &terms.tip.position);
        // The task's transitions (none while a silent F/T pauses the motion).
        if self.task.pause.is_none() {
            self.transitions(t, dt, &terms.tip, &contact);
        }
        let normal = NormalTerms::new(&terms, &contact.normal);
        let gains = self.gains(normal.phi);
        if self.task.pause.is_some() {
            self.end_probe();
        }
        let refs = self.references(t, dt, &terms.tip, &contact);
        if self.task.state == TaskState::Ramp {
            // A slide held back decelerates a tip that may stick: its force then leans
            // anywhere in the friction cone, and read as sliding it turned the normal 10° the
            // wrong way (100 kN/m, μ 0.3). The normal stays until the slide runs again.
            self.contact.hold_normal(self.task.slide_rate < 1.0);
        }
        let command = self.hybrid_law(t, dt, &refs, &terms, &contact, &normal, &gains);
        let inner = self.inner_loop(&terms, &command.u, &q, &qd);
        let tau = self.cancel_disturbance(t, dt, inner.tau, &normal);
        let tau = self.cancel_friction(tau, &terms, &contact, &normal, dt);
        let tau = self.limit(t, tau, &qd, &terms.tip, contact.lambda);
        self.predict(&terms, &tau, &qd, &contact, dt);
        self.output = Output {
            tau,
            telemetry: self.telemetry(
                t, &terms, &refs, &command, &contact, &normal, &gains, &inner, &qd,
            ),
        };
        self.terms.give_back(terms);
        Ok(())
    }

    /// The model residual judges the joints (a joint that does not move as its torque says
    /// stops the task); on a fresh sample, after the warm-up, the bias observer follows a
    /// drifting F/T.
    fn supervise(&mut self, t: f64, dt: f64, terms: &Terms, fresh: bool) {
        if !self.joints.observer_on() {
            return;
        }
        let d = *self.disturbance.estimate();
        if let Some(fault) = self
            .joints
            .supervise(t, dt, &terms.arm.mass, &self.output.tau, &d)
        {
            self.fail(t, FailureReason::Joint(fault));
        }
        // A model trusted only to a fraction cannot tell a drifting sensor from its own error
        // (a 10 % heavy arm's residual read as 3 N of sensor drift): no observer then.
        let rate = self.params.bias_observer_rate;
        let trusted = self.params.joint_monitor.model_uncertainty == 0.0;
        let observing = rate > 0.0
            && trusted
            && !matches!(self.task.state, TaskState::Tare | TaskState::Failed);
        if fresh && self.joints.warmed_up(t) && self.contact.tared() && observing {
            let residual = self.joints.residual();
            let r = &terms.base_rot_flange;
            if let Some(step) = bias_step(&terms.arm.jacobian, r, residual, rate, dt) {
                self.contact.correct_bias(step);
            }
        }
    }

    /// The vision loop pairs the tool marker's image with the kinematics at its capture time.
    fn record_kinematics(&mut self, t: f64, terms: &Terms) {
        if let Some(camera) = self.camera.as_mut() {
            camera.record(&Kinematics {
                t,
                tip: terms.tip.position,
                flange_position: terms.flange_position,
                flange_rotation: terms.base_rot_flange,
            });
        }
    }

    /// Force sensing: tare samples in the second half of the tare, then the contact from each
    /// fresh sample, ridden through on the last one while the F/T is silent.
    fn sense_contact(
        &mut self,
        t: f64,
        dt: f64,
        wrench: &ScreenedWrench,
        terms: &Terms,
    ) -> ContactEstimate {
        let motion = || {
            tool_motion(
                &self.params.sensing,
                terms,
                &self.joints.accelerations(&terms.chol),
            )
        };
        let r = &terms.base_rot_flange;
        if self.task.state == TaskState::Tare {
            if wrench.fresh() && self.task.elapsed(t) >= 0.5 * self.params.tare_s {
                let m = motion();
                self.contact.tare(&wrench.wrench, r, &m);
            }
            no_contact(-self.approach_dir)
        } else if wrench.fresh() {
            let m = ToolMotion {
                stiffness: self.stiffness.estimate(),
                ..motion()
            };
            self.contact
                .update(&wrench.wrench, r, &m, &terms.tip.position, dt)
        } else {
            let k = self.stiffness.estimate();
            // The friction the stage holds cancelled, at full scale (it cancels a share c).
            let c = self.params.friction_compensation;
            let friction = (c > 0.0).then(|| self.friction_cancelled / c);
            self.contact
                .ride_through(&terms.tip.position, k, -self.approach_dir, friction)
        }
    }

    /// The force loop's gains for `Φ` in the current state.
    fn gains(&self, phi: f64) -> ForceGains {
        let ramp = self.task.state == TaskState::Ramp;
        let k = self.stiffness.estimate();
        force_gains(&self.params, phi, ramp, k, self.probe.contact_changed())
    }

    /// A stiffness probe under way stops (a state change, a pause); the estimate stays.
    pub(super) fn end_probe(&mut self) {
        if self.probe.probing() {
            self.stiffness.abandon();
        }
        self.probe.reset();
    }

    /// The references of the state, with a stiffness probe's bump on the force reference.
    fn references(
        &mut self,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> References {
        let inputs = ReferenceInputs {
            params: &self.params,
            approach_dir: &self.approach_dir,
            depth_stiffness: self.stiffness.depth_stiffness(),
            t,
            dt,
            tip,
            contact,
            planned_velocity: self
                .camera
                .as_ref()
                .map_or_else(Vector3::zeros, |c| c.events(t).planned_velocity),
        };
        let mut refs = references(&mut self.task, self.guidance.as_mut(), &inputs);
        if refs.force_active {
            refs.lambda_ref += self.params.force * self.probe.offset(t).0;
        }
        refs
    }

    /// The hybrid law: `u_m + u_f` with `λ_cmd` of (3.19) while the force loop is on
    /// (SPEC (S.2), (S.3)); position control `u_m` alone otherwise, the integral emptied.
    #[allow(clippy::too_many_arguments)]
    fn hybrid_law(
        &mut self,
        t: f64,
        dt: f64,
        refs: &References,
        terms: &Terms,
        contact: &ContactEstimate,
        normal: &NormalTerms,
        gains: &ForceGains,
    ) -> Command {
        let p = &self.params;
        let lambda_ref = refs.lambda_ref;
        if !refs.force_active {
            self.force_loop.reset();
            self.surface_motion.reset();
            let mut u = motion_control(&p.gains, &refs.motion, &terms.tip);
            // The approach is damped along its direction as the contact will be. Not with a
            // model trusted only to a fraction: there the switch from the damped approach to
            // force control dropped a 10 % light Panda's touch below the loss level, and it
            // bounced between `ramp` and `lost` for 2 s. Nor the re-approach after a loss.
            let trusted = p.joint_monitor.model_uncertainty == 0.0;
            let guarded = self.task.state == TaskState::Approach && trusted;
            if let (true, Some(d)) = (guarded, refs.motion.velocity.try_normalize(1e-9)) {
                let extra = guarded_damping(&p.gains, p.kdn_contact, &d, &refs.motion, &terms.tip);
                for i in 0..3 {
                    u[i] += extra[i];
                }
            }
            return Command {
                u,
                lambda_ref,
                lambda_cmd: 0.0,
            };
        }
        let lambda_cmd = self
            .force_loop
            .command(p, gains, lambda_ref, contact.lambda, dt);
        let n = contact.normal;
        let u_m = hybrid_motion(
            p.normal_law,
            &p.gains,
            &refs.motion,
            &terms.tip,
            &n,
            &contact.normal_rate,
        );
        // K_dn damps the tip's motion into the surface, not the surface's own under it.
        let tip_normal_velocity = n.dot(&terms.tip.velocity);
        let tangential_speed = (terms.tip.velocity - n * tip_normal_velocity).norm();
        // Not with a contact that may have changed since k̂ was measured: a surface that
        // softens sinks the tip while λ̇/k̂ reads a fifth of it.
        let k = self
            .stiffness
            .estimate()
            .filter(|_| !self.probe.contact_changed());
        let surface = self.surface_motion.update(
            tip_normal_velocity,
            tangential_speed,
            contact.lambda,
            k,
            dt,
        );
        let normal_velocity = tip_normal_velocity - surface;
        let ff = self.normal_feedforward(t);
        let u_f = hybrid_force(
            &normal.m_t,
            normal.phi,
            lambda_cmd,
            gains.kdn,
            normal_velocity,
            ff,
        );
        Command {
            u: u_m + u_f,
            lambda_ref,
            lambda_cmd,
        }
    }

    /// The normal motion the force reference's change needs: a stiffness probe's bump, or the
    /// smoothstep ramp (none before a stiffness estimate exists, while paused, or outside both).
    fn normal_feedforward(&self, t: f64) -> NormalFeedforward {
        let (Some(k), None) = (self.stiffness.estimate(), &self.task.pause) else {
            return NormalFeedforward::default();
        };
        if self.probe.probing() {
            let (_, rate, accel) = self.probe.offset(t);
            let force = self.params.force;
            return normal_feedforward(force * rate, force * accel, k);
        }
        if self.task.state != TaskState::Ramp {
            return NormalFeedforward::default();
        }
        let (_, rate, accel) = self.task.ramp.force(self.task.ramp_time(t));
        normal_feedforward(rate, accel, k)
    }

    /// The inner loop (S.1), with a redundant arm's posture task in the null space.
    fn inner_loop(
        &self,
        terms: &Terms,
        u: &Vector6<f64>,
        q: &JointVector,
        qd: &JointVector,
    ) -> InnerLoop {
        let arm = ArmDynamics {
            dof: self.model.dof(),
            jacobian: &terms.arm.jacobian,
            mass_matrix: &terms.arm.mass,
            mass_cholesky: &terms.chol,
            gram: terms.gram.as_ref(),
            bias: &terms.arm.bias,
            jdot_qd: &terms.arm.jdot_qd,
        };
        let posture = if arm.dof > 6 {
            let p = &self.params.posture;
            let target = &self.task.posture_target;
            posture_torque(
                &terms.arm.mass,
                q,
                qd,
                target,
                p.stiffness,
                p.damping,
                arm.dof,
            )
        } else {
            JointVector::zeros()
        };
        let p = &self.params;
        feedback_linearisation(&arm, u, &posture, terms.sigma_min, p.sigma_threshold)
    }

    /// A model trusted only to a fraction is completed by the disturbance observer: it learns
    /// (not once failed: the safe stop runs on the corrected model) and `τ −= d̂`.
    fn cancel_disturbance(
        &mut self,
        t: f64,
        dt: f64,
        tau: JointVector,
        normal: &NormalTerms,
    ) -> JointVector {
        let on = self.params.joint_monitor.model_uncertainty > 0.0 && self.joints.observer_on();
        if !on {
            return tau;
        }
        if self.task.state != TaskState::Failed && self.joints.warmed_up(t) {
            let pressing = self.pressing().then_some(normal);
            self.disturbance.learn(self.joints.residual(), pressing, dt);
        }
        tau - self.disturbance.estimate()
    }

    /// The safety limits (the first exceeded stops the task; torques clamped), then the guard
    /// that never lets a NaN reach the motors: the last safe torque is kept and the task stops.
    fn limit(
        &mut self,
        t: f64,
        mut tau: JointVector,
        qd: &JointVector,
        tip: &TipState,
        lambda: f64,
    ) -> JointVector {
        let inputs = LimitInputs {
            dof: self.model.dof(),
            qd,
            tip_velocity: &tip.velocity,
            lambda,
            lambda_d: self.params.force,
        };
        if let Some(reason) = check_limits(&self.params.safety, &mut tau, &inputs) {
            self.fail(t, reason);
        }
        if !tau.iter().all(|v| v.is_finite()) {
            tau = self.output.tau;
            self.fail(t, FailureReason::NonFiniteCommand);
        }
        tau
    }

    /// The observers' prediction with the torque actually applied and the measured contact
    /// force.
    fn predict(
        &mut self,
        terms: &Terms,
        tau: &JointVector,
        qd: &JointVector,
        contact: &ContactEstimate,
        dt: f64,
    ) {
        // Only once a stiffness estimate is taken: making contact is where the raw reading's
        // lead matters most. Steered by the running fit, a UR5's bouncing first touch at
        // 1e5 N/m read as 200 N/m and the scheduled gains pressed 8.7 N for 1.7 N; and the
        // first ramp's fit, its travel from the observer's velocity, read stiff contacts 30 %
        // soft (k̂ off by more than 20 % in 41 of the envelope's 400 draws against 23).
        let taken = self
            .stiffness
            .estimate()
            .filter(|_| self.stiffness.is_final());
        let force = self
            .contact
            .observer_force(contact, taken, self.params.force);
        let contact_real = self.task.touching() || contact.force.norm() > FREE_SPACE_FORCE_NOISE_N;
        let jacobian = &terms.arm.jacobian;
        let mut contact_torque = jacobian.fixed_rows::<3>(0).transpose() * force;
        if contact_real {
            let moment = self.contact.predicted_moment();
            contact_torque += jacobian.fixed_rows::<3>(3).transpose() * moment;
        }
        self.joints.predict(&Prediction {
            chol: &terms.chol,
            tau,
            contact_torque: &contact_torque,
            disturbance: self.disturbance.estimate(),
            bias: &terms.arm.bias,
            qd,
            contact_real,
            held_by_surface: self.pressing()
                && held_by_surface(contact, self.contact.sliding(), HOLD_FRACTION),
            dt,
        });
    }

    /// The tick's telemetry. The state reads `Hold` while the motion is paused (a silent F/T)
    /// or tracking is blind.
    #[allow(clippy::too_many_arguments)]
    fn telemetry(
        &self,
        t: f64,
        terms: &Terms,
        refs: &References,
        command: &Command,
        contact: &ContactEstimate,
        normal: &NormalTerms,
        gains: &ForceGains,
        inner: &InnerLoop,
        qd: &JointVector,
    ) -> Telemetry {
        let state = self.task.state;
        let paused = self.task.pause.is_some() && state != TaskState::Failed;
        Telemetry {
            state: if paused || self.blind(t) {
                TaskState::Hold
            } else {
                state
            },
            tip_position: terms.tip.position,
            tip_desired: refs.motion.position,
            lambda_est: contact.lambda,
            lambda_ref: command.lambda_ref,
            lambda_cmd: command.lambda_cmd,
            normal_est: contact.normal,
            sigma_min: terms.sigma_min,
            damped: inner.damped,
            phi: normal.phi,
            moment_residual: contact.moment_residual,
            kf: gains.kf,
            kdn: gains.kdn,
            kpf: gains.kpf,
            stiffness_estimate: self.stiffness.estimate(),
            qd_est: *qd,
            path_progress: self
                .guidance
                .progress()
                .unwrap_or(self.output.telemetry.path_progress),
            tool_pixel: self.frame.tool_pixel.map(|p| [p.x, p.y]),
            target_pixel: self.frame.target_pixel.map(|p| [p.x, p.y]),
            ft_spikes_rejected: self.wrench.spikes_rejected(),
            encoder_glitches: self.joints.glitches(),
            joint_residual: *self.joints.residual(),
            ft_bias_correction: self.contact.bias_correction(),
            stiffness_probes: self.probe.probes(),
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::super::fixtures::{at, controller, params, pose, run};
    use super::*;
    use crate::law::Gains;

    #[test]
    fn in_the_tare_the_arm_holds_still_under_gravity_compensation() {
        let mut c = controller();
        run(&mut c, 0, 100, &Vector3::zeros());
        let out = c.output();
        assert_eq!(out.telemetry.state, TaskState::Tare);
        // At rest at its start, the arm's torque is its gravity load: c + p at q̇ = 0.
        let model = c.model().clone();
        let mut data = visforce_model::Data::new(&model);
        let zero = JointVector::zeros();
        let g = visforce_model::tick_terms(&model, &mut data, &pose(), &zero).bias;
        assert!((out.tau - g).amax() < 1e-6, "{} vs {}", out.tau, g);
        assert_eq!(out.telemetry.lambda_est, 0.0);
        assert_eq!(out.telemetry.tip_desired, out.telemetry.tip_position);
    }

    #[test]
    fn a_torque_beyond_its_limit_stops_the_task_and_is_clamped() {
        let mut p = params();
        p.safety.torque[1] = 1.0; // far below the gravity load of joint 2
        let model = super::super::fixtures::model();
        let mut c = Controller::new(model, p, Box::new(crate::HoldContact)).unwrap();
        c.step(&at(0, &Vector3::zeros())).unwrap();
        assert!(matches!(
            c.failure(),
            Some(FailureReason::TorqueLimit { joint: 2, .. })
        ));
        assert!(c.output().tau[1].abs() <= 1.0);
    }

    #[test]
    fn a_rejected_input_is_answered_in_the_same_tick_with_the_safe_stop() {
        let mut c = controller();
        run(&mut c, 0, 10, &Vector3::zeros());
        let mut bad = at(10, &Vector3::zeros());
        bad.wrench.as_mut().unwrap()[2] = f64::NAN;
        assert!(c.step(&bad).is_err());
        assert_eq!(c.state(), TaskState::Failed);
        let out = c.output();
        assert!(out.tau.iter().all(|v| v.is_finite()));
        assert_eq!(out.telemetry.state, TaskState::Failed);
        // The next good tick goes on from there (the clock moved on with the rejected one).
        assert!(c.step(&at(11, &Vector3::zeros())).is_ok());
    }

    #[test]
    fn the_fixed_gains_are_reported_until_a_stiffness_is_estimated() {
        let mut c = controller();
        run(&mut c, 0, 3, &Vector3::zeros());
        let g = Gains::default();
        let t = c.output().telemetry;
        assert_eq!((t.kf, t.kdn, t.kpf), (g.kf, g.kdn, g.kpf));
        assert!(t.phi > 0.0 && t.sigma_min > 0.0);
    }
}
