//! The answers to faults: the safe stop, the F/T bias observer, riding through a silent
//! F/T, and the safety limits.

use super::*;

impl Controller {
    /// Stops the task (SPEC §3 `Failed`): the safe stop anchors at the last valid tip position
    /// (the first valid one, for a fault on the first tick), ramps the force down along the last
    /// normal when the tool was pressing and the force sensing is not the fault, and retracts.
    pub(super) fn fail(&mut self, t: f64, reason: FailureReason) {
        if self.state == TaskState::Failed {
            return;
        }
        let pressing = self.pressing();
        let telemetry = &self.output.telemetry;
        let trust_force = !matches!(reason, FailureReason::ForceSensorSilent { .. })
            && !matches!(
                reason,
                FailureReason::Input(ControlError::NonFinite {
                    signal: "wrench",
                    ..
                }) | FailureReason::Input(ControlError::OutOfRange {
                    signal: "wrench",
                    ..
                })
            );
        self.safe_stop = Some(SafeStop::new(SafeStopStart {
            t,
            anchor: self.last_tip,
            normal: telemetry.normal_est,
            lambda_ref: telemetry.lambda_ref.max(0.0),
            pressing,
            trust_force,
        }));
        self.enter(TaskState::Failed, t);
        self.failure = Some(reason);
    }

    /// The bias observer: an error `ε` in the tared Fz (a drifting sensor) puts `−g ε` into
    /// the model residual, `g = J_vᵀ R z` the joint torques of a unit force along the tool axis,
    /// so `ε̂ = −g·τ_r / |g|²`; the tare follows it with time constant `1/bias_observer_rate`.
    pub(super) fn observe_force_bias(
        &mut self,
        jacobian: &visforce_model::TaskJacobian,
        base_rot_flange: &Matrix3<f64>,
        dt: f64,
    ) {
        let rate = self.params.bias_observer_rate;
        // A model trusted only to a fraction cannot tell a drifting sensor from its own error
        // (a 10 % heavy arm's residual read as 3 N of sensor drift): no observer then.
        let trusted = self.params.joint_monitor.model_uncertainty == 0.0;
        if rate <= 0.0 || !trusted || matches!(self.state, TaskState::Tare | TaskState::Failed) {
            return;
        }
        let axis = base_rot_flange.column(2).into_owned();
        let g = jacobian.fixed_rows::<3>(0).transpose() * axis;
        let g2 = g.norm_squared();
        if g2 < 1e-6 {
            return;
        }
        // A drift is slow and small; larger residuals are transients or faults, which the
        // joint monitor judges.
        let error = (-g.dot(self.joints.residual()) / g2).clamp(-0.5, 0.5);
        let step = error * (rate * dt).min(1.0);
        self.sensing
            .adjust_force_bias(&Vector3::new(0.0, 0.0, step));
        self.bias_correction += step;
    }

    /// Whether the tool is on (or being pressed towards) the surface.
    pub(super) fn pressing(&self) -> bool {
        match self.state {
            TaskState::Ramp
            | TaskState::Track
            | TaskState::Done
            | TaskState::Hold
            | TaskState::Lost => true,
            TaskState::Calibrate => self.pattern_on_surface,
            TaskState::Tare | TaskState::Approach | TaskState::Failed => {
                self.output.telemetry.lambda_est > self.params.touch_force
            }
        }
    }

    /// The contact while the F/T is silent: the last estimate, its λ moved by the stiffness
    /// estimate times the tip's travel into the surface since, `λ ≈ λ₀ + k̂ (−n̂·Δp)`.
    pub(super) fn ride_through_contact(&self, tip: &Vector3<f64>) -> ContactEstimate {
        let Some((mut c, at)) = self.last_contact else {
            return ContactEstimate {
                force: Vector3::zeros(),
                normal: -self.approach_dir,
                normal_rate: Vector3::zeros(),
                lambda: 0.0,
                moment_residual: 0.0,
            };
        };
        if let (Some(k), true) = (self.stiffness.estimate(), c.lambda > 0.0) {
            let lambda = (c.lambda - k * c.normal.dot(&(tip - at))).max(0.0);
            c.force = c.normal * lambda;
            c.lambda = lambda;
        }
        c.normal_rate = Vector3::zeros();
        c
    }

    /// The answer to a silent F/T (issue 7): ride through, pause the motion, stop; a fresh
    /// sample resumes the paused task where it stopped.
    pub(super) fn answer_silence(
        &mut self,
        t: f64,
        availability: Availability,
        tip: &Vector3<f64>,
    ) {
        match availability {
            Availability::Fresh => {
                if let Some(pause) = self.pause.take() {
                    // Every timed reference continues from where it was paused.
                    self.state_since += t - pause.since;
                    self.guidance.restart(tip);
                    self.lost_since = None;
                }
            }
            Availability::RideThrough => {}
            Availability::Pause => {
                if self.pause.is_none() && self.state != TaskState::Failed {
                    self.pause = Some(SensorPause {
                        since: t,
                        position: *tip,
                        lambda_ref: self.output.telemetry.lambda_ref,
                        force_active: self.pressing() && self.state != TaskState::Lost,
                    });
                }
            }
            Availability::Silent(after_s) => {
                self.pause = None;
                self.fail(t, FailureReason::ForceSensorSilent { after_s });
            }
        }
    }

    pub(super) fn check_safety(
        &mut self,
        t: f64,
        tau: &mut JointVector,
        qd: &JointVector,
        tip: &TipState,
        lambda: f64,
    ) {
        let limits = self.params.safety;
        let mut reason = None;
        for i in 0..self.model.dof() {
            if tau[i].abs() > limits.torque[i] {
                reason.get_or_insert(FailureReason::TorqueLimit {
                    joint: i + 1,
                    value: tau[i],
                    limit: limits.torque[i],
                });
                tau[i] = tau[i].clamp(-limits.torque[i], limits.torque[i]);
            }
            if qd[i].abs() > limits.joint_speed {
                reason.get_or_insert(FailureReason::JointSpeedLimit {
                    joint: i + 1,
                    value: qd[i],
                    limit: limits.joint_speed,
                });
            }
        }
        let speed = tip.velocity.norm();
        if speed > limits.tip_speed {
            reason.get_or_insert(FailureReason::TipSpeedLimit {
                value: speed,
                limit: limits.tip_speed,
            });
        }
        let force_limit = limits.force_factor * self.params.force;
        if lambda > force_limit {
            reason.get_or_insert(FailureReason::ForceLimit {
                value: lambda,
                limit: force_limit,
            });
        }
        if let Some(reason) = reason {
            self.fail(t, reason);
        }
    }
}
