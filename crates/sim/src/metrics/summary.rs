//! The [`Summary`] of a run (SPEC §6): what `summary.json` holds.

use serde::{Serialize, Serializer};
use visforce_control::{Gains, TaskState};

use crate::camera_rig::FramesRejected;
use crate::scenario::Guidance;

/// The gains reported in the summary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct GainReport {
    /// `K_p`, `K_v`, `K_po`, `K_vo` as configured, and `K_f`, `K_dn` and `K_pf` in use at the
    /// end of the ramp (scheduled or fixed); in JSON the report's own keys (`kp`, …, `kpf`).
    #[serde(flatten)]
    pub in_use: Gains,
    /// Whether `K_dn`, `K_f` and `K_pf` were scheduled (`controller.gain_schedule`).
    pub scheduled: bool,
    /// Stiffness estimate at the end of the run, N/m.
    pub stiffness_estimate_n_per_m: Option<f64>,
}

/// Metrics of one run (SPEC §6); `None` where a quantity does not apply (vision-only fields
/// without the camera (known-path guidance), path metrics when tracking never started).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub seed: u64,
    /// `"vision"` or `"known_path"` in JSON.
    pub guidance: Guidance,
    pub completed: bool,
    /// The task state the run ended in (`"failed"` after a divergence), by its log name.
    #[serde(serialize_with = "state_name")]
    pub final_state: TaskState,
    /// The desired contact force λ_d, N (the force metrics' percentages are of it).
    pub lambda_d_n: f64,
    pub force_rms_n: Option<f64>,
    pub force_rms_pct: Option<f64>,
    pub force_max_pct: Option<f64>,
    /// Peak of the true force over the first ramp and the 0.5 s after it, % of λ_d.
    pub ramp_peak_pct: Option<f64>,
    pub path_rms_mm: Option<f64>,
    pub path_max_mm: Option<f64>,
    pub contact_losses: u32,
    pub lost_time_s: f64,
    pub first_contact_s: Option<f64>,
    /// The camera estimate's angle to the true camera, deg, when the task was done (at the
    /// run's end if it never was): a knock while the arm lingers in `Done` guides nothing.
    pub camera_angle_error_deg: Option<f64>,
    pub reprojection_rms_px: Option<f64>,
    pub recalibrations: u32,
    /// Time spent in `Hold` (the camera-move recovery, and tracking paused without a view of
    /// the markers: excluded from the path metric), s.
    pub recalibration_s: f64,
    /// Camera frames that never arrived (`faults.frame_drop_rate`).
    pub frames_dropped: u32,
    /// Force bumps that re-measured the surface stiffness after a change of the contact.
    pub stiffness_probes: u32,
    /// Camera frames the controller refused, by reason (a blocked view, perception).
    pub frames_rejected: FramesRejected,
    pub penetration_mm: Option<f64>,
    pub min_jacobian_sigma: f64,
    /// Time the inner loop spent in damped least squares (σ_min(J) below its threshold), s.
    pub damped_least_squares_s: f64,
    /// Largest moment not explained by a point contact at the tip while in contact, N·m
    /// (SPEC §3's consistency check: large means the contact is not at the tip).
    pub max_moment_residual_nm: f64,
    /// F/T readings the controller rejected as spikes.
    pub ft_spikes_rejected: u32,
    /// Encoder readings the controller replaced as glitches.
    pub encoder_glitches: u32,
    /// Largest model residual per joint after the first 0.1 s (unexplained torque, N·m): how
    /// far the run stayed from the controller's joint-fault limits.
    pub max_joint_residual_nm: Vec<f64>,
    /// Where the plant's arm differs from the scenario's (MuJoCo: a non-physical link inertia
    /// made physical); empty on the built-in plant.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub plant_notes: Vec<String>,
    /// The largest true contact force of the whole run, N (the force metric's window aside:
    /// what a fault or a safe stop pressed with).
    pub peak_force_n: f64,
    /// The origin of the fault times (`faults.phase`: the first entry into that state, or 0),
    /// once reached, s.
    pub faults_origin_s: Option<f64>,
    /// When the task entered `failed`, s.
    pub failed_at_s: Option<f64>,
    /// Injected stuck encoder (`faults.encoder_stuck_*`): when the true joint had moved 50
    /// counts from its frozen reading, s.
    pub encoder_stuck_moved_s: Option<f64>,
    /// Injected actuator limit (`faults.torque_limit_scale`): when an actuator first
    /// saturated, s.
    pub actuator_saturated_s: Option<f64>,
    pub mean_speed_mm_s: Option<f64>,
    pub tracking_s: Option<f64>,
    pub control_tick_ns: f64,
    pub duration_s: f64,
    pub wall_s: f64,
    pub realtime_factor: f64,
    pub interrupted: bool,
    pub failure_reason: Option<String>,
    pub gains: GainReport,
}

/// A task state as its log name ([`TaskState::as_str`]).
fn state_name<S: Serializer>(state: &TaskState, serializer: S) -> Result<S::Ok, S::Error> {
    serializer.serialize_str(state.as_str())
}

impl Guidance {
    /// The scenario's and the summary's name: `"vision"` or `"known_path"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Guidance::Vision => "vision",
            Guidance::KnownPath => "known_path",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn guidance_and_final_state_serialize_as_their_names() {
        for (guidance, name) in [
            (Guidance::Vision, "vision"),
            (Guidance::KnownPath, "known_path"),
        ] {
            assert_eq!(serde_json::to_value(guidance).unwrap(), name);
            assert_eq!(guidance.as_str(), name);
        }
        for state in [
            TaskState::Tare,
            TaskState::Calibrate,
            TaskState::Approach,
            TaskState::Ramp,
            TaskState::Track,
            TaskState::Done,
            TaskState::Lost,
            TaskState::Hold,
            TaskState::Failed,
        ] {
            let mut serializer = serde_json::Serializer::new(Vec::new());
            state_name(&state, &mut serializer).unwrap();
            let json = String::from_utf8(serializer.into_inner()).unwrap();
            assert_eq!(json, format!("\"{}\"", state.as_str()));
        }
    }
}
