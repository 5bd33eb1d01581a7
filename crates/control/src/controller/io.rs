//! What the controller takes in and gives out each tick, and the input's validation.

use super::*;

/// One tick's sensor input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time stamp, s (monotonic).
    pub t: f64,
    /// Joint angles from the encoders, rad.
    pub q: JointVector,
    /// Raw F/T reading in the flange frame: force N, then torque N·m; `None` when no new
    /// sample arrived this tick (the driver flagged it missing).
    pub wrench: Option<Vector6<f64>>,
}

/// What the controller reports every tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub state: TaskState,
    /// Tip position from the encoders, and the desired tip position.
    pub tip_position: Vector3<f64>,
    pub tip_desired: Vector3<f64>,
    /// λ estimate, the force reference λ_d(t) (ramped), and the command λ_cmd of (3.19).
    pub lambda_est: f64,
    pub lambda_ref: f64,
    pub lambda_cmd: f64,
    pub normal_est: Vector3<f64>,
    pub sigma_min: f64,
    /// Damped least squares in use this tick.
    pub damped: bool,
    /// Φ = GΛ⁻¹Gᵀ, the inverse effective mass along the normal.
    pub phi: f64,
    pub moment_residual: f64,
    /// Force-loop gains in use.
    pub kf: f64,
    pub kdn: f64,
    pub kpf: f64,
    /// Surface stiffness estimated since the first touch (final after the first ramp), N/m.
    pub stiffness_estimate: Option<f64>,
    pub qd_est: JointVector,
    /// Arc length covered along the known path, m.
    pub path_progress: f64,
    /// The tool point's image and the look-ahead target, px (vision guidance, latest frame).
    pub tool_pixel: Option<[f64; 2]>,
    pub target_pixel: Option<[f64; 2]>,
    /// F/T readings rejected as spikes so far.
    pub ft_spikes_rejected: u32,
    /// Encoder readings replaced as glitches so far.
    pub encoder_glitches: u32,
    /// The model residual: unexplained joint torque, low-passed, N·m.
    pub joint_residual: JointVector,
    /// The bias observer's correction of the tared Fz so far, N.
    pub ft_bias_correction: f64,
    /// Stiffness probes started so far (after changes of the contact).
    pub stiffness_probes: u32,
}

/// Torques and telemetry of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub tau: JointVector,
    pub telemetry: Telemetry,
}

impl Controller {
    pub(super) fn validate_input(&self, input: &Measurement) -> Result<f64, ControlError> {
        if !input.t.is_finite() {
            return Err(ControlError::NonFinite {
                signal: "t",
                index: 0,
                value: input.t,
            });
        }
        let dt = match self.last_t {
            None => 1e-3,
            Some(prev) => {
                let dt = input.t - prev;
                if !(dt > 0.0 && dt <= self.params.max_dt) {
                    return Err(ControlError::BadTimeStep {
                        t: input.t,
                        previous: prev,
                        max_step: self.params.max_dt,
                    });
                }
                dt
            }
        };
        if self.state == TaskState::Failed {
            // Holding after a fault: any finite joint angles will do, and a bad wrench is
            // replaced by the last good one (see `try_step`).
            Model::check_finite("q", &input.q)?;
            return Ok(dt);
        }
        // The limits are checked on the screened reading (a one-tick glitch is no violation).
        Model::check_finite("q", &input.q)?;
        for (index, value) in input.wrench.iter().flatten().enumerate() {
            if !value.is_finite() {
                return Err(ControlError::NonFinite {
                    signal: "wrench",
                    index,
                    value: *value,
                });
            }
            let limit = if index < 3 {
                self.params.ft_range_force
            } else {
                self.params.ft_range_torque
            };
            if value.abs() >= limit {
                return Err(ControlError::OutOfRange {
                    signal: "wrench",
                    index,
                    value: *value,
                    limit,
                });
            }
        }
        Ok(dt)
    }
}
