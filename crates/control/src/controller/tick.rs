//! One control tick (SPEC §3): sensing, the task transitions, the hybrid law (S.1)–(S.3), the
//! safety checks and the observers.

use super::*;

/// A contact force estimate below this in free space is taken for the sensor's noise by the
/// dead reckoning of a frozen encoder, N (3σ of the filtered estimate with SPEC's sensor).
const FREE_SPACE_FORCE_NOISE: f64 = 0.1;

/// Time constant of the disturbance observer of a model trusted only to a fraction, s.
const DISTURBANCE_TIME_CONSTANT: f64 = 0.1;

impl Controller {
    pub(super) fn try_step(&mut self, input: &Measurement) -> Result<(), ControlError> {
        let dt = self.validate_input(input)?;
        let availability = self.silence.update(input.t, input.wrench.is_some());
        let fresh = availability == Availability::Fresh;
        let wrench_ok = input.wrench.iter().flatten().enumerate().all(|(i, v)| {
            let limit = if i < 3 {
                self.params.ft_range_force
            } else {
                self.params.ft_range_torque
            };
            v.is_finite() && v.abs() < limit
        });
        // A reading that jumped implausibly is held back for a tick (a spike is then dropped).
        let wrench = match input.wrench {
            Some(w) if wrench_ok => *self.wrench_guard.screen(&w).reading(),
            _ => self.last_wrench,
        };
        self.last_wrench = wrench;
        let t = input.t;
        // The first tick with a valid measurement (a fault may have rejected earlier ones).
        let first_tick = self.last_tip.is_none();
        self.last_t = Some(t);

        // A joint reading that jumped for a tick takes the observer's prediction instead.
        let predicted = self.velocity.predicted(dt);
        let q = self.joints.screen(t, &input.q, predicted.as_ref());
        self.q = q;
        if self.state != TaskState::Failed {
            self.model.check_joint_limits(&q)?;
        }
        let (_, qd) = self.velocity.correct(&q, dt);
        let model = &self.model;
        let data = &mut self.data;
        // The tip's J and J̇q̇, D(q) and c + p from one kinematics pass.
        let TickTerms {
            jacobian,
            jdot_qd,
            mass,
            bias,
        } = tick_terms(model, data, &q, &qd);
        let tip_pose = data.base_from_tip;
        let base_rot_flange = *data.base_from_flange().rotation.matrix();
        let chol = SpdFactor::<MAX_DOF>::new(&mass)
            .ok_or(visforce_model::ModelError::InertiaNotPositiveDefinite)?;
        // The model residual: a joint that does not move as its torque says stops the task.
        if self.velocity.method() == VelocityMethod::Observer {
            let omega = self.velocity.bandwidth();
            if let Some(fault) = self.joints.update(
                t,
                dt,
                self.velocity.innovation(),
                &mass,
                omega,
                &self.output.tau,
                &self.disturbance,
            ) {
                self.fail(t, FailureReason::Joint(fault));
            }
            if fresh && self.joints.warmed_up(t) && self.sensing.bias().is_some() {
                self.observe_force_bias(&jacobian, &base_rot_flange, dt);
            }
        }
        let twist = jacobian * qd;
        let tip_state = TipState {
            position: tip_pose.translation.vector,
            rotation: *tip_pose.rotation.matrix(),
            velocity: Vector3::new(twist[0], twist[1], twist[2]),
            angular_velocity: Vector3::new(twist[3], twist[4], twist[5]),
        };
        let TaskGram {
            sigma_min,
            factor: gram,
        } = task_gram(&jacobian, &mut self.sigma_vector, 2);
        if let Some(vision) = self.guidance.vision_mut() {
            let flange = self.data.flange_pose;
            let marker =
                flange.translation.vector + base_rot_flange * vision.params().marker_in_flange;
            vision.record_kinematics(t, &tip_state.position, &marker);
        }

        self.last_tip = Some(tip_state.position);
        if first_tick {
            self.posture_target = self.params.posture.target.unwrap_or(q);
            self.hold_position = tip_state.position;
            self.start_rotation = tip_state.rotation;
            self.state_since = t;
        }

        // Force sensing: tare in free space, then the contact estimate.
        let contact = if self.state == TaskState::Tare {
            if fresh && t - self.state_since >= 0.5 * self.params.tare_s {
                let motion = self.tool_motion(&jacobian, &chol, &jdot_qd, &twist, &base_rot_flange);
                self.sensing
                    .add_tare_sample(&wrench, &base_rot_flange, &motion);
            }
            ContactEstimate {
                force: Vector3::zeros(),
                normal: -self.approach_dir,
                normal_rate: Vector3::zeros(),
                lambda: 0.0,
                moment_residual: 0.0,
            }
        } else if fresh {
            let motion = self.tool_motion(&jacobian, &chol, &jdot_qd, &twist, &base_rot_flange);
            let c = self.sensing.update(&wrench, &base_rot_flange, &motion, dt);
            self.last_contact = Some((c, tip_state.position));
            c
        } else {
            self.ride_through_contact(&tip_state.position)
        };
        self.answer_silence(t, availability, &tip_state.position);

        if self.pause.is_none() {
            self.transitions(t, dt, &tip_state, &contact);
        }

        // Normal-direction quantities for the hybrid law: Mᵀ = J D⁻¹ J_vᵀ n, Φ = n·J_v D⁻¹ J_vᵀ n.
        let n = contact.normal;
        let jv_t_n = jacobian.fixed_rows::<3>(0).transpose() * n;
        let w = chol.solve(&jv_t_n);
        let m_t = jacobian * w;
        let phi = jv_t_n.dot(&w).max(1e-9);
        let ForceGains { kf, kdn, kpf } = self.force_gains(phi);

        if self.pause.is_some() {
            self.end_probe();
        }
        let (reference, mut lambda_ref, force_active) = self.reference(t, dt, &tip_state, &contact);
        if force_active {
            lambda_ref += self.params.force * self.probe.offset(t).0;
        }
        let normal_velocity = n.dot(&tip_state.velocity);
        let mut lambda_cmd = 0.0;
        let u = if force_active {
            // λ_cmd = λ_d + K_f ∫(λ_d − λ) dt with anti-windup — paper (3.19). The integrand is
            // clamped too: the integral trims small steady errors; a large one (a surface that
            // jumped towards the tool) is undone by the contact itself through the dynamics, and
            // integrating it would wind the loop up into an undershoot.
            let limit = self.params.integral_limit * self.params.force;
            let band = self.params.integral_error_band * self.params.force;
            if kf > 0.0 {
                let error = (lambda_ref - contact.lambda).clamp(-band, band);
                self.integral = (self.integral + error * dt).clamp(-limit / kf, limit / kf);
            }
            // λ_cmd gains K_pf(λ_d − λ), an addition to the paper like K_dn: on a soft contact
            // the integral alone is too slow to follow a change of the surface.
            let band = self.params.proportional_error_band * self.params.force;
            let error = (lambda_ref - contact.lambda).clamp(-band, band);
            lambda_cmd = lambda_ref + kpf * error + kf * self.integral;
            hybrid_motion(
                self.params.normal_law,
                &self.params.gains,
                &reference,
                &tip_state,
                &n,
                &contact.normal_rate,
            ) + hybrid_force(
                &m_t,
                phi,
                lambda_cmd,
                kdn,
                normal_velocity,
                self.ramp_feedforward(t),
            )
        } else {
            self.integral = 0.0;
            motion_control(&self.params.gains, &reference, &tip_state)
        };

        let arm = ArmDynamics {
            dof: self.model.dof(),
            jacobian: &jacobian,
            mass_matrix: &mass,
            mass_cholesky: &chol,
            gram: gram.as_ref(),
            bias: &bias,
            jdot_qd: &jdot_qd,
        };
        let posture = if arm.dof > 6 {
            let p = &self.params.posture;
            posture_torque(
                &mass,
                &q,
                &qd,
                &self.posture_target,
                p.stiffness,
                p.damping,
                arm.dof,
            )
        } else {
            JointVector::zeros()
        };
        let inner =
            feedback_linearisation(&arm, &u, &posture, sigma_min, self.params.sigma_threshold);
        let mut tau = inner.tau;
        // A model trusted only to a fraction is completed by a disturbance observer: `d̂`
        // integrates the residual the model leaves, the observer predicts with it and the law
        // cancels it, `τ −= d̂`. While pressing, the part of the residual a normal force at the
        // tip would explain, `J_vᵀn (nᵀJ_v D⁻¹ τ_r)/Φ`, is the contact estimate's error, not the
        // model's, and is left out.
        let disturbance_on = self.params.joint_monitor.model_uncertainty > 0.0
            && self.velocity.method() == VelocityMethod::Observer;
        // Failed, it stops learning but still cancels what it learnt: the safe stop runs on
        // the corrected model.
        if disturbance_on {
            if self.state != TaskState::Failed && self.joints.warmed_up(t) {
                let mut residual = *self.joints.residual();
                if self.pressing() {
                    let normal_force = w.dot(&residual) / phi;
                    residual -= jv_t_n * normal_force;
                }
                self.disturbance += residual * (dt / DISTURBANCE_TIME_CONSTANT);
            }
            tau -= self.disturbance;
        }

        self.check_safety(t, &mut tau, &qd, &tip_state, contact.lambda);
        if !tau.iter().all(|v| v.is_finite()) {
            // Never let a NaN reach the motors: keep the last safe torque and stop the task.
            tau = self.output.tau;
            self.fail(t, FailureReason::NonFiniteCommand);
        }
        // Observer prediction with the torque actually applied and the measured contact force.
        let contact_torque = jacobian.fixed_rows::<3>(0).transpose() * contact.force;
        let qdd_pred = chol.solve(&(tau + contact_torque + self.disturbance - bias));
        if qdd_pred.iter().all(|v| v.is_finite()) {
            self.last_qdd = qdd_pred;
            self.velocity.predict(&qdd_pred, dt);
            // The dead reckoning of a frozen reading integrates twice: in free space a force
            // within the sensor's noise (3σ) is noise, which would walk a light wrist joint's
            // reckoning off its reading (the Panda's), so it is left out there.
            let touching = matches!(
                self.state,
                TaskState::Ramp
                    | TaskState::Track
                    | TaskState::Done
                    | TaskState::Lost
                    | TaskState::Hold
            );
            let qdd_reckoned = if touching || contact.force.norm() > FREE_SPACE_FORCE_NOISE {
                qdd_pred
            } else {
                chol.solve(&(tau - bias))
            };
            self.joints
                .reckon(&qd, &qdd_reckoned, self.velocity.bandwidth(), dt);
        }

        self.output = Output {
            tau,
            telemetry: Telemetry {
                state: if (self.pause.is_some() && self.state != TaskState::Failed) || self.blind(t)
                {
                    TaskState::Hold
                } else {
                    self.state
                },
                tip_position: tip_state.position,
                tip_desired: reference.position,
                lambda_est: contact.lambda,
                lambda_ref,
                lambda_cmd,
                normal_est: n,
                sigma_min,
                damped: inner.damped,
                phi,
                moment_residual: contact.moment_residual,
                kf,
                kdn,
                kpf,
                stiffness_estimate: self.stiffness.estimate(),
                qd_est: qd,
                path_progress: self.output.telemetry.path_progress,
                tool_pixel: self.frame.tool_pixel.map(|p| [p.x, p.y]),
                target_pixel: self.frame.target_pixel.map(|p| [p.x, p.y]),
                ft_spikes_rejected: self.wrench_guard.rejected(),
                encoder_glitches: self.joints.glitches(),
                joint_residual: *self.joints.residual(),
                ft_bias_correction: self.bias_correction,
                stiffness_probes: self.probe.probes(),
            },
        };
        if let Some(progress) = self.guidance.progress() {
            self.output.telemetry.path_progress = progress;
        }
        Ok(())
    }

    pub(super) fn force_gains(&self, phi: f64) -> ForceGains {
        let g = &self.params.gains;
        // Making contact may use the damping a stiff surface needs to be met without a bounce;
        // while tracking, the cap keeps encoder noise through K_dn in bounds.
        let kdn_max = if self.state == TaskState::Ramp {
            250.0
        } else {
            100.0
        };
        let fixed = |kdn| ForceGains {
            kf: g.kf,
            kdn,
            kpf: g.kpf,
        };
        let doubt = if self.probe.softer_in_doubt() {
            self.params.probe.doubt_factor
        } else {
            1.0
        };
        match (self.params.gain_schedule, self.stiffness.estimate()) {
            (true, Some(k)) => scheduled_force_gains(
                phi,
                k * doubt,
                0.0,
                ForceSchedule {
                    kdn_max,
                    omega_min: self.params.force_bandwidth_min,
                    kpf_max: self.params.kpf_max,
                },
            ),
            (true, None) if self.state == TaskState::Ramp => fixed(self.params.kdn_contact),
            _ => fixed(g.kdn),
        }
    }

    /// A stiffness probe under way stops (a state change, a pause); the estimate stays.
    pub(super) fn end_probe(&mut self) {
        if self.probe.probing() {
            self.stiffness.abandon();
        }
        self.probe.reset();
    }

    /// Normal-motion feed-forward of the smoothstep force ramp and of a stiffness probe's
    /// bump: `v_ref = −λ̇_ref/k̂`, `a_ref = −λ̈_ref/k̂` (none before a stiffness estimate exists
    /// or outside both).
    pub(super) fn ramp_feedforward(&self, t: f64) -> NormalFeedforward {
        if let (true, Some(k), None) =
            (self.probe.probing(), self.stiffness.estimate(), &self.pause)
        {
            let (_, rate, accel) = self.probe.offset(t);
            return NormalFeedforward {
                velocity: -self.params.force * rate / k,
                acceleration: -self.params.force * accel / k,
            };
        }
        let (TaskState::Ramp, Some(k), None) = (self.state, self.stiffness.estimate(), &self.pause)
        else {
            return NormalFeedforward::default();
        };
        let duration = self.params.ramp_s;
        let x = ((t - self.state_since) / duration).clamp(0.0, 1.0);
        let span = self.params.force - self.ramp_from;
        let rate = span * (6.0 * x - 6.0 * x * x) / duration;
        let accel = span * (6.0 - 12.0 * x) / (duration * duration);
        NormalFeedforward {
            velocity: -rate / k,
            acceleration: -accel / k,
        }
    }
}

impl Controller {
    /// How the tool's centre of mass accelerates, from the last tick's predicted `q̈` (the
    /// plant is still under that torque when the reading is taken, and the prediction holds
    /// the filtered contact force) plus the observer's unexplained acceleration `D⁻¹ τ_r`: `a_c = a_tip + α × r + ω × (ω × r)` with
    /// `(a_tip; α) = J q̈ + J̇q̇` and `r` from the tip to the centre of mass.
    ///
    /// The admittance is left at zero: with the contact force already in `q̈`, the estimate
    /// converges to the exact solve `(I − m A)⁻¹(…)` of [`ForceSensing::update`] over a few
    /// ticks, without its amplification of the sensor's tick-to-tick noise (which on the
    /// Panda, whose 0.76 kg hand hangs beyond the sensor, raised false encoder alarms).
    fn tool_motion(
        &self,
        jacobian: &TaskJacobian,
        chol: &SpdFactor<MAX_DOF>,
        jdot_qd: &Vector6<f64>,
        twist: &Vector6<f64>,
        base_rot_flange: &Matrix3<f64>,
    ) -> ToolMotion {
        let sensing = &self.params.sensing;
        let r = base_rot_flange * (sensing.tool_com - sensing.tip);
        // The model's prediction corrected by what the observer saw it miss (the residual
        // torque through D⁻¹): an arm held back by something the model does not know does not
        // shake its tool.
        let mut qdd = self.last_qdd;
        if self.velocity.method() == VelocityMethod::Observer {
            qdd += chol.solve(self.joints.residual());
        }
        let a = jacobian * qdd + jdot_qd;
        let (a_tip, alpha) = (a.fixed_rows::<3>(0), a.fixed_rows::<3>(3));
        let omega = twist.fixed_rows::<3>(3);
        ToolMotion {
            acceleration: a_tip + alpha.cross(&r) + omega.cross(&omega.cross(&r)),
            admittance: Matrix3::zeros(),
        }
    }
}
