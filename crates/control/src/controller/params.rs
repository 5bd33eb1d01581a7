//! The controller's configuration (SPEC §3 defaults) and its validation.

use nalgebra::Vector3;
use visforce_model::{JointVector, GRAVITY};

use super::{OrientationMode, RampSlideParams, SafetyLimits};
use crate::force::ForceSensingParams;
use crate::joint_monitor::JointMonitorParams;
use crate::law::{Gains, NormalLaw};
use crate::probe::ProbeParams;
use crate::velocity::VelocityMethod;
use crate::wrench_guard::{SilenceParams, WrenchGuardParams};
use crate::ControlError;

/// Everything the controller is configured with.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerParams {
    pub gains: Gains,
    /// Schedule `K_f`, `K_dn` by pole placement from Φ and the stiffness estimated since the
    /// first touch (the fixed `gains` apply until an estimate exists).
    pub gain_schedule: bool,
    /// Desired contact force λ_d, N.
    pub force: f64,
    /// Approach direction (base frame, normalised internally) and speed, m/s.
    pub approach_dir: Vector3<f64>,
    pub approach_speed: f64,
    /// Duration of the smoothstep force ramp, s.
    pub ramp_s: f64,
    /// The slide that opens the first ramp and finds the normal under friction.
    pub ramp_slide: RampSlideParams,
    /// Contact detection and loss thresholds as fractions of λ_d, and the loss delay, s. The
    /// loss level is `min(lost_fraction·λ_d, ½·entry)` with the entry level below — with the
    /// defaults 0.05 λ_d, under SPEC's 0.1 λ_d because force control starts as low as 0.1 λ_d.
    /// Force control takes over at `max(contact_fraction·λ_d, touch_force)` — earlier than the
    /// paper's hand-made contact, so that a stiff surface cannot bounce the tool off.
    pub contact_fraction: f64,
    /// Force at which the surface counts as touched: the stiffness fit starts, N.
    pub touch_force: f64,
    /// Normal damping used from contact until the stiffness estimate exists (gain schedule on):
    /// high enough to meet a 1e5 N/m surface at the approach speed without a bounce.
    pub kdn_contact: f64,
    /// Caps on the scheduled normal damping `K_dn`, 1/s: while the force ramps up (meeting a
    /// stiff surface without a bounce needs more damping), and after (the cap keeps the
    /// encoder noise fed through `K_dn` in bounds).
    pub kdn_max_contact: f64,
    pub kdn_max: f64,
    /// How much of the tangential contact force the F/T measures while pressing the joint
    /// torques cancel (0: none, the tangential loop meets friction as a disturbance; 1: all).
    pub friction_compensation: f64,
    /// Lowest force-loop bandwidth the schedule places with the proportional force term on a
    /// soft contact, rad/s (0: the paper's integral loop alone), and the cap on that term.
    pub force_bandwidth_min: f64,
    pub kpf_max: f64,
    /// The stiffness probe after a change of the contact while tracking.
    pub probe: ProbeParams,
    pub lost_fraction: f64,
    pub lost_delay_s: f64,
    /// Give up re-approaching after this long, s.
    pub lost_timeout_s: f64,
    /// Free-space hold before the approach; the tare averages its second half, s.
    pub tare_s: f64,
    pub normal_law: NormalLaw,
    pub orientation: OrientationMode,
    pub velocity_method: VelocityMethod,
    pub velocity_bandwidth: f64,
    /// Below this `σ_min(J)` the inner loop uses damped least squares.
    pub sigma_threshold: f64,
    /// Anti-windup: `|K_f ∫(λ_d − λ)| ≤ integral_limit·λ_d`.
    pub integral_limit: f64,
    /// The integrand `λ_d − λ` is clamped to `±integral_error_band·λ_d`.
    pub integral_error_band: f64,
    /// The error of the proportional force term is clamped to `±proportional_error_band·λ_d`.
    pub proportional_error_band: f64,
    /// `|p_d − p|` is clamped to this, m.
    pub max_position_error: f64,
    /// The deepest penetration `δ̂ = λ̂/k̂` the references allow for when they aim the tip
    /// at the undeformed surface, m (30 mm: SPEC §7's envelope sinks 20 N into 1000 N/m by
    /// 20 mm).
    pub max_penetration_m: f64,
    /// F/T sensor range: readings at or beyond it are rejected as saturated.
    pub ft_range_force: f64,
    pub ft_range_torque: f64,
    /// Largest accepted control period, s.
    pub max_dt: f64,
    /// Rate limit of the vision tracking reference, m/s² (SPEC §4: ≈ 0.2).
    pub vision_max_accel: f64,
    /// The camera estimate requested after a pass must arrive within this, s, or the task
    /// fails (the arm waits safely meanwhile: in free space, or pressing where it stopped).
    pub estimate_timeout_s: f64,
    /// Done when the path is finished and the tip is within this of the last marker (x, y), m,
    /// or `done_settle_s` after the end of the path.
    pub done_tolerance: f64,
    pub done_settle_s: f64,
    pub safety: SafetyLimits,
    pub sensing: ForceSensingParams,
    /// The screen of the raw F/T readings for implausible jumps (spikes).
    pub wrench_guard: WrenchGuardParams,
    /// How long the F/T may stay silent: ride-through, pause, stop.
    pub ft_silence: SilenceParams,
    /// Rate of the F/T bias observer (Fz, from the model residual), 1/s; 0 keeps the tare.
    pub bias_observer_rate: f64,
    /// Encoder screening and the model-residual fault detection.
    pub joint_monitor: JointMonitorParams,
    /// A redundant arm's posture task (issue 9): `τ₀ = D(K_p(q₀ − q) − K_d q̇)`, acting only in
    /// the null space of the tip task.
    pub posture: PostureParams,
}

/// The posture task of a redundant (7-joint) arm; unused on a 6-joint arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PostureParams {
    /// `K_p = ω²`, 1/s².
    pub stiffness: f64,
    /// `K_d = 2ζω`, 1/s.
    pub damping: f64,
    /// The posture `q₀`, rad; `None` holds the configuration of the first tick.
    pub target: Option<JointVector>,
}

impl Default for PostureParams {
    /// ω = 6 rad/s, critically damped: a 0.3 rad offset settles to 1 % in about 1.1 s.
    fn default() -> Self {
        Self {
            stiffness: 36.0,
            damping: 12.0,
            target: None,
        }
    }
}

impl ControllerParams {
    /// Default floor of the force loop's bandwidth on soft contacts, rad/s, and the cap on the
    /// proportional force gain that reaches it.
    pub const FORCE_BANDWIDTH_MIN: f64 = 30.0;
    pub const KPF_MAX: f64 = 8.0;

    /// SPEC §3 defaults for a tool of `tool_mass` kg at `tool_com`, tip at `tip` (flange
    /// frame), pressing with `force` N.
    pub fn new(force: f64, tool_mass: f64, tool_com: Vector3<f64>, tip: Vector3<f64>) -> Self {
        Self {
            gains: Gains::default(),
            gain_schedule: true,
            force,
            approach_dir: -Vector3::z(),
            approach_speed: 0.002,
            ramp_s: 1.0,
            ramp_slide: RampSlideParams::default(),
            contact_fraction: 0.1,
            touch_force: 0.25,
            kdn_contact: 200.0,
            kdn_max_contact: 250.0,
            friction_compensation: 1.0,
            kdn_max: 100.0,
            force_bandwidth_min: Self::FORCE_BANDWIDTH_MIN,
            kpf_max: Self::KPF_MAX,
            probe: ProbeParams::default(),
            lost_fraction: 0.1,
            lost_delay_s: 0.02,
            lost_timeout_s: 5.0,
            tare_s: 0.3,
            normal_law: NormalLaw::Projected,
            orientation: OrientationMode::Constant,
            velocity_method: VelocityMethod::Observer,
            velocity_bandwidth: 100.0,
            sigma_threshold: 0.03,
            integral_limit: 1.0,
            integral_error_band: 0.15,
            proportional_error_band: 0.5,
            max_position_error: 0.005,
            max_penetration_m: 0.03,
            ft_range_force: 100.0,
            ft_range_torque: 10.0,
            max_dt: 0.01,
            vision_max_accel: 0.2,
            estimate_timeout_s: 2.0,
            done_tolerance: 3e-4,
            done_settle_s: 1.0,
            safety: SafetyLimits::default(),
            wrench_guard: WrenchGuardParams::default(),
            ft_silence: SilenceParams::default(),
            bias_observer_rate: 0.5,
            joint_monitor: JointMonitorParams::default(),
            posture: PostureParams::default(),
            sensing: ForceSensingParams {
                tool_mass,
                tool_com,
                tip,
                gravity: GRAVITY,
                force_time_constant: 0.005,
                normal_bandwidth: 20.0,
                normal_lead: 0.0,
                normal_min_force: 0.5,
                slide_min_speed: 3e-3,
                friction_time_s: 1.0,
            },
        }
    }

    /// The force at which force control takes over from the approach (SPEC §3: `λ > 0.3 λ_d`,
    /// here earlier): `max(contact_fraction·λ_d, touch_force)`, N.
    pub fn entry_force(&self) -> f64 {
        (self.contact_fraction * self.force).max(self.touch_force)
    }

    pub(super) fn validate(&self) -> Result<(), ControlError> {
        let positive = [
            ("force", self.force),
            ("approach_speed", self.approach_speed),
            ("ramp_s", self.ramp_s),
            ("ramp_slide.duration_s", self.ramp_slide.duration_s),
            ("ramp_slide.force_fraction", self.ramp_slide.force_fraction),
            ("ramp_slide.press_s", self.ramp_slide.press_s),
            ("velocity_bandwidth", self.velocity_bandwidth),
            ("max_dt", self.max_dt),
            ("tare_s", self.tare_s),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "must be finite and > 0",
                });
            }
        }
        let g = &self.gains;
        for (name, value) in [
            ("ramp_slide.distance_m", self.ramp_slide.distance_m),
            ("kp", g.kp),
            ("kv", g.kv),
            ("kpo", g.kpo),
            ("kvo", g.kvo),
            ("kf", g.kf),
            ("kdn", g.kdn),
            (
                "joint_monitor.model_uncertainty",
                self.joint_monitor.model_uncertainty,
            ),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "must be finite and >= 0",
                });
            }
        }
        let c = self.friction_compensation;
        if !(0.0..=1.0).contains(&c) {
            return Err(ControlError::InvalidParameter {
                name: "friction_compensation",
                value: c,
                requirement: "must be in [0, 1]",
            });
        }
        let sensing = &self.sensing;
        for (name, value) in [
            ("sensing.slide_min_speed", sensing.slide_min_speed),
            ("sensing.friction_time_s", sensing.friction_time_s),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "must be finite and >= 0",
                });
            }
        }
        let norm = self.approach_dir.norm();
        if !norm.is_finite() || norm <= 1e-9 {
            return Err(ControlError::InvalidParameter {
                name: "approach_dir",
                value: norm,
                requirement: "must be a non-zero vector",
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    #[test]
    fn the_defaults_are_valid_and_enter_force_control_at_the_larger_level() {
        let p = params();
        assert_eq!(p.validate(), Ok(()));
        // 10 % of 2.942 N is above the 0.25 N touch level: the fraction's level.
        assert!(0.1 * p.force > p.touch_force);
        assert_eq!(p.entry_force(), 0.1 * p.force);
        let mut light = p.clone();
        light.force = 1.0;
        assert_eq!(light.entry_force(), light.touch_force);
    }

    #[test]
    fn a_bad_parameter_is_refused_by_name() {
        type Spoil = fn(&mut ControllerParams);
        let cases: [(&str, Spoil); 8] = [
            ("force", |p| p.force = 0.0),
            ("max_dt", |p| p.max_dt = f64::NAN),
            ("kf", |p| p.gains.kf = -1.0),
            ("joint_monitor.model_uncertainty", |p| {
                p.joint_monitor.model_uncertainty = f64::INFINITY
            }),
            ("approach_dir", |p| p.approach_dir = Vector3::zeros()),
            ("friction_compensation", |p| p.friction_compensation = 1.5),
            ("sensing.slide_min_speed", |p| {
                p.sensing.slide_min_speed = f64::NAN
            }),
            ("sensing.friction_time_s", |p| {
                p.sensing.friction_time_s = -1.0
            }),
        ];
        for (name, spoil) in cases {
            let mut p = params();
            spoil(&mut p);
            assert!(
                matches!(p.validate(), Err(ControlError::InvalidParameter { name: n, .. }) if n == name),
                "{name}: {:?}",
                p.validate()
            );
        }
    }
}
