//! The task states, failure reasons, guidance and safety limits.

use visforce_model::JointVector;

use crate::joint_monitor::JointFault;
use crate::ControlError;
use visforce_vision::guidance::CalibrationPass;
use visforce_vision::guidance::VisionError;

/// The task states of SPEC §3.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskState {
    /// Holding still in free space while the F/T bias is measured.
    Tare,
    /// The camera pass in free space (vision guidance): a pattern traced at two heights while
    /// the tool marker's images are collected, then the camera estimate.
    Calibrate,
    /// Guarded move along the approach direction until `λ > 0.3 λ_d`.
    Approach,
    /// Force reference from the measured λ to λ_d along a smoothstep.
    Ramp,
    /// Sliding along the path under force control.
    Track,
    /// Last marker reached; holding position and force.
    Done,
    /// Contact lost: tangential motion frozen, pushing along the last normal.
    Lost,
    /// Motion paused on the surface: the camera moved and is being re-estimated (SPEC §4).
    /// Also what the telemetry reports while a motion is paused in another state: tracking
    /// without a view of the markers, a silent F/T.
    Hold,
    /// A safety limit or a fault stopped the task: force ramped down, position held.
    Failed,
}

impl TaskState {
    /// A short lower-case name (logs, CSV).
    pub fn as_str(self) -> &'static str {
        match self {
            TaskState::Tare => "tare",
            TaskState::Calibrate => "calibrate",
            TaskState::Approach => "approach",
            TaskState::Ramp => "ramp",
            TaskState::Track => "track",
            TaskState::Done => "done",
            TaskState::Lost => "lost",
            TaskState::Hold => "hold",
            TaskState::Failed => "failed",
        }
    }
}

/// Why the task stopped in [`TaskState::Failed`].
#[derive(Debug, Clone, PartialEq)]
pub enum FailureReason {
    /// `|τᵢ|` exceeded its limit (joint numbered from 1).
    TorqueLimit {
        joint: usize,
        value: f64,
        limit: f64,
    },
    /// `|q̇ᵢ|` exceeded its limit.
    JointSpeedLimit {
        joint: usize,
        value: f64,
        limit: f64,
    },
    /// The tip moved faster than allowed.
    TipSpeedLimit { value: f64, limit: f64 },
    /// The contact force exceeded its limit.
    ForceLimit { value: f64, limit: f64 },
    /// Contact was not regained within the timeout.
    ContactNotRegained { after_s: f64 },
    /// An input was rejected.
    Input(ControlError),
    /// The vision loop failed (no camera estimate, no path in the image).
    Vision(VisionError),
    /// The camera estimate requested after a pass was not delivered in time, s.
    EstimateTimeout { pass: CalibrationPass, after_s: f64 },
    /// The law produced a non-finite torque (an internal fault); the last safe torque is held.
    NonFiniteCommand,
    /// The F/T delivered no new sample for this long, s.
    ForceSensorSilent { after_s: f64 },
    /// The model residual found a joint fault (a stuck encoder, an actuator that did not
    /// deliver).
    Joint(JointFault),
}

impl std::fmt::Display for FailureReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FailureReason::TorqueLimit {
                joint,
                value,
                limit,
            } => {
                write!(
                    f,
                    "joint {joint} torque {value:.2} N·m exceeds the limit {limit:.2} N·m"
                )
            }
            FailureReason::JointSpeedLimit {
                joint,
                value,
                limit,
            } => {
                write!(
                    f,
                    "joint {joint} speed {value:.3} rad/s exceeds the limit {limit:.3} rad/s"
                )
            }
            FailureReason::TipSpeedLimit { value, limit } => {
                write!(
                    f,
                    "tip speed {value:.3} m/s exceeds the limit {limit:.3} m/s"
                )
            }
            FailureReason::ForceLimit { value, limit } => {
                write!(
                    f,
                    "contact force {value:.2} N exceeds the limit {limit:.2} N"
                )
            }
            FailureReason::ContactNotRegained { after_s } => {
                write!(f, "contact not regained after {after_s:.1} s")
            }
            FailureReason::Input(err) => write!(f, "input rejected: {err}"),
            FailureReason::Vision(err) => write!(f, "vision: {err}"),
            FailureReason::EstimateTimeout { pass, after_s } => write!(
                f,
                "the camera estimate after the {pass} was not delivered within {after_s:.2} s"
            ),
            FailureReason::Joint(fault) => write!(f, "{fault}"),
            FailureReason::ForceSensorSilent { after_s } => {
                write!(f, "F/T sensor silent: no new sample for {after_s:.2} s")
            }
            FailureReason::NonFiniteCommand => {
                write!(f, "non-finite torque command (internal fault)")
            }
        }
    }
}

/// Desired tool orientation while on the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum OrientationMode {
    /// The orientation at the start (SPEC §3 default).
    Constant,
    /// Keep the tool axis along `−n̂` (`"normal"` in a scenario file).
    #[cfg_attr(feature = "serde", serde(rename = "normal"))]
    AlignNormal,
}

/// Safety limits (SPEC §3): exceeding any stops the task.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyLimits {
    pub torque: JointVector,
    pub joint_speed: f64,
    pub tip_speed: f64,
    /// Force limit as a multiple of λ_d.
    pub force_factor: f64,
}

impl SafetyLimits {
    /// The defaults with the torque and joint-speed limits of `model` (its actuators' effort
    /// limits; the slowest joint's speed limit).
    pub fn for_model(model: &visforce_model::Model) -> Self {
        let speed = model
            .velocity_limits()
            .iter()
            .take(model.dof())
            .fold(f64::INFINITY, |a, &b| a.min(b));
        Self {
            torque: *model.effort_limits(),
            joint_speed: speed,
            ..Self::default()
        }
    }
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            torque: JointVector::from_column_slice(&[150.0, 250.0, 120.0, 30.0, 30.0, 30.0, 0.0]),
            joint_speed: 2.0,
            tip_speed: 0.25,
            force_factor: 5.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_limits_of_a_model_are_its_actuators_and_its_slowest_joint() {
        let model = visforce_model::puma560();
        let limits = SafetyLimits::for_model(&model);
        assert_eq!(limits.torque, *model.effort_limits());
        let slowest = model
            .velocity_limits()
            .iter()
            .take(6)
            .fold(f64::INFINITY, |a, &b| a.min(b));
        assert_eq!(limits.joint_speed, slowest);
        assert_eq!(limits.tip_speed, SafetyLimits::default().tip_speed);
    }

    #[test]
    fn a_failure_says_what_went_over_which_limit() {
        let text = FailureReason::TorqueLimit {
            joint: 2,
            value: -260.0,
            limit: 250.0,
        }
        .to_string();
        assert_eq!(
            text,
            "joint 2 torque -260.00 N·m exceeds the limit 250.00 N·m"
        );
        let text = FailureReason::ForceSensorSilent { after_s: 0.5 }.to_string();
        assert_eq!(text, "F/T sensor silent: no new sample for 0.50 s");
        assert_eq!(TaskState::Failed.as_str(), "failed");
    }
}
