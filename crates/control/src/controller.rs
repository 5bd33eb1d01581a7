//! The task controller that would run on the PUMA: one [`Controller::step`] per 1 ms tick,
//! encoder angles and the raw F/T wrench in, joint torques and telemetry out. It sees no
//! simulator truth.

use nalgebra::{Cholesky, Matrix3, Vector3, Vector6, U6};
use visforce_model::{
    crba, nonlinear_effects, point_bias_acceleration, tip_jacobian, AttachedPoint, Data,
    JointVector, Model,
};

use crate::force::{ContactEstimate, ForceSensing, ForceSensingParams};
use crate::joint_monitor::{JointFault, JointMonitor, JointMonitorParams};
use crate::law::{
    feedback_linearisation, hybrid_force, hybrid_motion, motion_control, scheduled_force_gains,
    sigma_min_estimate, ForceGains, ForceSchedule, Gains, MotionReference, NormalFeedforward,
    NormalLaw, TipState,
};
use crate::path::KnownPath;
use crate::probe::{ProbeEvent, ProbeParams, StiffnessProbe};
use crate::recovery::{RecoveryTurns, RECOVERY_SETTLE_S, RECOVERY_TURNS_S};
use crate::safe_stop::{SafeStop, SafeStopStart};
use crate::stiffness::StiffnessEstimator;
use crate::trajectory::WaypointMove;
use crate::velocity::{VelocityEstimator, VelocityMethod};
use crate::vision::guidance::{VisionError, VisionGuidance};
use crate::vision::GreyImage;
use crate::wrench_guard::{
    Availability, SilenceParams, SilenceWatch, WrenchGuard, WrenchGuardParams,
};
use crate::ControlError;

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

/// How the tip is guided along the surface.
#[derive(Debug, Clone)]
pub enum Guidance {
    /// No path: after the ramp, hold the contact point (force control only).
    HoldContact,
    /// The markers' (x, y) are known (SPEC §4, `known_path`).
    KnownPath(KnownPath),
    /// The path is seen by the uncalibrated camera (SPEC §4).
    Vision(Box<VisionGuidance>),
}

/// Desired tool orientation while on the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OrientationMode {
    /// The orientation at the start (SPEC §3 default).
    Constant,
    /// Keep the tool axis along `−n̂`.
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

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            torque: JointVector::new(150.0, 250.0, 120.0, 30.0, 30.0, 30.0),
            joint_speed: 2.0,
            tip_speed: 0.25,
            force_factor: 5.0,
        }
    }
}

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
    /// F/T sensor range: readings at or beyond it are rejected as saturated.
    pub ft_range_force: f64,
    pub ft_range_torque: f64,
    /// Largest accepted control period, s.
    pub max_dt: f64,
    /// Rate limit of the vision tracking reference, m/s² (SPEC §4: ≈ 0.2).
    pub vision_max_accel: f64,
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
}

impl ControllerParams {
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
            contact_fraction: 0.1,
            touch_force: 0.25,
            kdn_contact: 200.0,
            force_bandwidth_min: 30.0,
            kpf_max: 8.0,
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
            ft_range_force: 100.0,
            ft_range_torque: 10.0,
            max_dt: 0.01,
            vision_max_accel: 0.2,
            done_tolerance: 3e-4,
            done_settle_s: 1.0,
            safety: SafetyLimits::default(),
            wrench_guard: WrenchGuardParams::default(),
            ft_silence: SilenceParams::default(),
            bias_observer_rate: 0.5,
            joint_monitor: JointMonitorParams::default(),
            sensing: ForceSensingParams {
                tool_mass,
                tool_com,
                tip,
                gravity: Vector3::new(0.0, 0.0, -9.81),
                force_time_constant: 0.005,
                normal_bandwidth: 20.0,
                normal_lead: 0.0,
                normal_min_force: 0.5,
            },
        }
    }

    fn validate(&self) -> Result<(), ControlError> {
        let positive = [
            ("force", self.force),
            ("approach_speed", self.approach_speed),
            ("ramp_s", self.ramp_s),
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
            ("kp", g.kp),
            ("kv", g.kv),
            ("kpo", g.kpo),
            ("kvo", g.kvo),
            ("kf", g.kf),
            ("kdn", g.kdn),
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

/// The motion paused while the F/T is silent.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SensorPause {
    since: f64,
    /// The tip when the pause began (held; tangentially only when pressing).
    position: Vector3<f64>,
    lambda_ref: f64,
    force_active: bool,
}

/// The hybrid force/position task controller.
#[derive(Debug, Clone)]
pub struct Controller {
    model: Model,
    data: Data,
    params: ControllerParams,
    approach_dir: Vector3<f64>,
    guidance: Guidance,
    sensing: ForceSensing,
    velocity: VelocityEstimator,
    stiffness: StiffnessEstimator,
    probe: StiffnessProbe,
    state: TaskState,
    state_since: f64,
    last_t: Option<f64>,
    failure: Option<FailureReason>,
    hold_position: Vector3<f64>,
    start_rotation: Matrix3<f64>,
    ramp_from: f64,
    integral: f64,
    track_elapsed: f64,
    path_cursor: usize,
    lost_since: Option<f64>,
    /// The reaction to a fault, once the task has failed.
    safe_stop: Option<SafeStop>,
    /// The tip position of the last tick whose measurement was valid.
    last_tip: Option<Vector3<f64>>,
    sigma_vector: Vector6<f64>,
    /// The calibration pattern of the current `Calibrate` (vision guidance), and whether it is
    /// the on-surface pass (SPEC §4 (2)) rather than the free-space one.
    pattern: Option<WaypointMove>,
    pattern_on_surface: bool,
    /// Vision tracking reference: position and velocity, rate-limited towards the plan.
    vision_position: Vector3<f64>,
    vision_velocity: Vector3<f64>,
    /// The contact offset `n̂·δ̂` of the last tick (tip to the undeformed surface).
    surface_offset: Vector3<f64>,
    /// When the camera-move recovery's tool turns began, and the turns planned.
    recovery_since: Option<f64>,
    recovery_turns: RecoveryTurns,
    /// The joint angles of the last tick, and scratch for planning motions on the model.
    q: JointVector,
    plan_data: Data,
    /// The last wrench that passed validation (used while holding after a fault).
    last_wrench: Vector6<f64>,
    wrench_guard: WrenchGuard,
    silence: SilenceWatch,
    /// The last contact estimate from a fresh F/T sample and the tip position then.
    last_contact: Option<(ContactEstimate, Vector3<f64>)>,
    /// The motion paused while the F/T is silent.
    pause: Option<SensorPause>,
    joints: JointMonitor,
    /// The bias observer's total correction of the tared Fz so far, N.
    bias_correction: f64,
    output: Output,
}

impl Controller {
    /// A controller for `model` (with its tool attached: the tool's inertia is in the model).
    pub fn new(
        model: Model,
        params: ControllerParams,
        guidance: Guidance,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        let approach_dir = params.approach_dir.normalize();
        let data = Data::new(&model);
        let plan_data = Data::new(&model);
        Ok(Self {
            sensing: ForceSensing::new(params.sensing, -approach_dir),
            velocity: VelocityEstimator::new(params.velocity_method, params.velocity_bandwidth),
            stiffness: StiffnessEstimator::new(),
            probe: StiffnessProbe::new(params.probe),
            model,
            data,
            approach_dir,
            guidance,
            state: TaskState::Tare,
            state_since: 0.0,
            last_t: None,
            failure: None,
            hold_position: Vector3::zeros(),
            start_rotation: Matrix3::identity(),
            ramp_from: 0.0,
            integral: 0.0,
            track_elapsed: 0.0,
            path_cursor: 0,
            lost_since: None,
            safe_stop: None,
            last_tip: None,
            sigma_vector: Vector6::zeros(),
            pattern: None,
            pattern_on_surface: false,
            vision_position: Vector3::zeros(),
            vision_velocity: Vector3::zeros(),
            surface_offset: Vector3::zeros(),
            recovery_since: None,
            recovery_turns: RecoveryTurns::FULL,
            q: JointVector::zeros(),
            plan_data,
            last_wrench: Vector6::zeros(),
            wrench_guard: WrenchGuard::new(params.wrench_guard),
            silence: SilenceWatch::new(params.ft_silence),
            last_contact: None,
            pause: None,
            joints: JointMonitor::new(params.joint_monitor),
            bias_correction: 0.0,
            output: Output {
                tau: JointVector::zeros(),
                telemetry: Telemetry {
                    state: TaskState::Tare,
                    tip_position: Vector3::zeros(),
                    tip_desired: Vector3::zeros(),
                    lambda_est: 0.0,
                    lambda_ref: 0.0,
                    lambda_cmd: 0.0,
                    normal_est: -approach_dir,
                    sigma_min: 0.0,
                    damped: false,
                    phi: 0.0,
                    moment_residual: 0.0,
                    kf: params.gains.kf,
                    kpf: params.gains.kpf,
                    kdn: params.gains.kdn,
                    stiffness_estimate: None,
                    qd_est: JointVector::zeros(),
                    path_progress: 0.0,
                    tool_pixel: None,
                    target_pixel: None,
                    ft_spikes_rejected: 0,
                    encoder_glitches: 0,
                    joint_residual: JointVector::zeros(),
                    ft_bias_correction: 0.0,
                    stiffness_probes: 0,
                },
            },
            params,
        })
    }

    /// The current task state.
    pub fn state(&self) -> TaskState {
        self.state
    }

    /// Why the task failed, once it has.
    pub fn failure(&self) -> Option<&FailureReason> {
        self.failure.as_ref()
    }

    /// The last output (its torque is the last safe command).
    pub fn output(&self) -> &Output {
        &self.output
    }

    /// The configuration.
    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// Replaces the safety limits (e.g. tighter ones near people); they apply from the next tick.
    pub fn set_safety_limits(&mut self, limits: SafetyLimits) {
        self.params.safety = limits;
    }

    /// The vision loop, when the guidance is visual.
    pub fn vision(&self) -> Option<&VisionGuidance> {
        match &self.guidance {
            Guidance::Vision(v) => Some(v),
            _ => None,
        }
    }

    /// The image taken before the arm covers the markers (SPEC §4 Path): builds the marker
    /// map. Returns the number of markers found. A no-op without vision guidance.
    pub fn set_reference_image(&mut self, image: &GreyImage) -> Result<usize, VisionError> {
        match &mut self.guidance {
            Guidance::Vision(v) => v.set_reference_image(image),
            _ => Ok(0),
        }
    }

    /// A camera frame captured at `capture_t` (it arrives a frame later): perception, the
    /// calibration points, the camera-move watch and the visual plan. A frame perception cannot
    /// use is skipped (the plan of the last good frame stays) and its error returned.
    pub fn on_frame(&mut self, image: &GreyImage, capture_t: f64) -> Result<(), VisionError> {
        let tracking = self.state == TaskState::Track;
        let normal = self.output.telemetry.normal_est;
        let offset = self.surface_offset;
        let Guidance::Vision(vision) = &mut self.guidance else {
            return Ok(());
        };
        let result = vision
            .on_frame(image, capture_t, tracking, &normal, &offset)
            .map(|_| ());
        let outcome = vision.last();
        self.output.telemetry.tool_pixel = outcome.tool_pixel.map(|p| [p.x, p.y]);
        self.output.telemetry.target_pixel = outcome.target_pixel.map(|p| [p.x, p.y]);
        result
    }

    /// One control tick. On a rejected input the controller moves to `Failed`, keeps the last
    /// safe torque in [`Self::output`] and returns the error.
    pub fn step(&mut self, input: &Measurement) -> Result<&Output, ControlError> {
        match self.try_step(input) {
            Ok(()) => Ok(&self.output),
            Err(err) => {
                let first_failure = self.state != TaskState::Failed;
                self.fail(input.t, FailureReason::Input(err.clone()));
                // Answer in this very tick: `Failed` accepts any finite joint angles (and the
                // last good wrench), so the hold torque comes from this input where it can.
                if first_failure && self.try_step(input).is_ok() {
                    return Err(err);
                }
                // Otherwise the last safe torque stays; the telemetry says the task has failed.
                self.output.telemetry.state = self.state;
                // Keep the clock moving, so that one late or bad tick does not make every
                // later one look late: `Failed` then computes its hold torque from fresh input.
                if input.t.is_finite() && self.last_t.is_none_or(|prev| input.t > prev) {
                    self.last_t = Some(input.t);
                }
                Err(err)
            }
        }
    }

    /// Stops the task (SPEC §3 `Failed`): the safe stop anchors at the last valid tip position
    /// (the first valid one, for a fault on the first tick), ramps the force down along the last
    /// normal when the tool was pressing and the force sensing is not the fault, and retracts.
    fn fail(&mut self, t: f64, reason: FailureReason) {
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
    fn observe_force_bias(
        &mut self,
        jacobian: &nalgebra::Matrix6<f64>,
        base_rot_flange: &Matrix3<f64>,
        dt: f64,
    ) {
        let rate = self.params.bias_observer_rate;
        if rate <= 0.0 || matches!(self.state, TaskState::Tare | TaskState::Failed) {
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
    fn pressing(&self) -> bool {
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
    fn ride_through_contact(&self, tip: &Vector3<f64>) -> ContactEstimate {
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
    fn answer_silence(&mut self, t: f64, availability: Availability, tip: &Vector3<f64>) {
        match availability {
            Availability::Fresh => {
                if let Some(pause) = self.pause.take() {
                    // Every timed reference continues from where it was paused.
                    self.state_since += t - pause.since;
                    self.vision_position = *tip;
                    self.vision_velocity = Vector3::zeros();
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

    fn enter(&mut self, state: TaskState, t: f64) {
        if state != self.state {
            self.end_probe();
        }
        self.state = state;
        self.state_since = t;
        self.lost_since = None;
    }

    fn validate_input(&self, input: &Measurement) -> Result<f64, ControlError> {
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

    fn try_step(&mut self, input: &Measurement) -> Result<(), ControlError> {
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
        let jacobian = *tip_jacobian(model, data, &q);
        let tip_pose = data.base_from_tip;
        let base_rot_flange = *data.base_from_flange().rotation.matrix();
        let tip = AttachedPoint::tip(model);
        let jdot_qd = point_bias_acceleration(model, data, &q, &qd, &tip);
        let mass = *crba(model, data, &q);
        let bias = nonlinear_effects(model, data, &q, &qd);
        let chol = Cholesky::<f64, U6>::new(mass)
            .ok_or(visforce_model::ModelError::InertiaNotPositiveDefinite)?;
        // The model residual: a joint that does not move as its torque says stops the task.
        if self.velocity.method() == VelocityMethod::Observer {
            let omega = self.velocity.bandwidth();
            if let Some(fault) = self
                .joints
                .update(t, dt, self.velocity.innovation(), &mass, omega)
            {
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
        let sigma_min = sigma_min_estimate(&jacobian, &mut self.sigma_vector, 2);
        if let Guidance::Vision(vision) = &mut self.guidance {
            let flange = self.data.base_from_frame[visforce_model::NJ];
            let marker =
                flange.translation.vector + base_rot_flange * vision.params().marker_in_flange;
            vision.record_kinematics(t, &tip_state.position, &marker);
        }

        self.last_tip = Some(tip_state.position);
        if first_tick {
            self.hold_position = tip_state.position;
            self.start_rotation = tip_state.rotation;
            self.state_since = t;
        }

        // Force sensing: tare in free space, then the contact estimate.
        let contact = if self.state == TaskState::Tare {
            if fresh && t - self.state_since >= 0.5 * self.params.tare_s {
                self.sensing.add_tare_sample(&wrench, &base_rot_flange);
            }
            ContactEstimate {
                force: Vector3::zeros(),
                normal: -self.approach_dir,
                normal_rate: Vector3::zeros(),
                lambda: 0.0,
                moment_residual: 0.0,
            }
        } else if fresh {
            let c = self
                .sensing
                .update(&wrench, &base_rot_flange, &Vector3::zeros(), dt);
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

        let inner = feedback_linearisation(
            &jacobian,
            &mass,
            &bias,
            &jdot_qd,
            &u,
            sigma_min,
            self.params.sigma_threshold,
        );
        let mut tau = inner.tau;

        self.check_safety(t, &mut tau, &qd, &tip_state, contact.lambda);
        if !tau.iter().all(|v| v.is_finite()) {
            // Never let a NaN reach the motors: keep the last safe torque and stop the task.
            tau = self.output.tau;
            self.fail(t, FailureReason::NonFiniteCommand);
        }
        // Observer prediction with the torque actually applied and the measured contact force.
        let contact_torque = jacobian.fixed_rows::<3>(0).transpose() * contact.force;
        let qdd_pred = chol.solve(&(tau + contact_torque - bias));
        if qdd_pred.iter().all(|v| v.is_finite()) {
            self.velocity.predict(&qdd_pred, dt);
            self.joints
                .reckon(&qd, &qdd_pred, self.velocity.bandwidth(), dt);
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
                tool_pixel: self.output.telemetry.tool_pixel,
                target_pixel: self.output.telemetry.target_pixel,
                ft_spikes_rejected: self.wrench_guard.rejected(),
                encoder_glitches: self.joints.glitches(),
                joint_residual: *self.joints.residual(),
                ft_bias_correction: self.bias_correction,
                stiffness_probes: self.probe.probes(),
            },
        };
        if let Guidance::KnownPath(path) = &self.guidance {
            let mut cursor = self.path_cursor;
            self.output.telemetry.path_progress =
                path.sample(self.track_elapsed, &mut cursor).arc_length;
        }
        Ok(())
    }

    fn force_gains(&self, phi: f64) -> ForceGains {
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
    fn end_probe(&mut self) {
        if self.probe.probing() {
            self.stiffness.abandon();
        }
        self.probe.reset();
    }

    /// Normal-motion feed-forward of the smoothstep force ramp and of a stiffness probe's
    /// bump: `v_ref = −λ̇_ref/k̂`, `a_ref = −λ̈_ref/k̂` (none before a stiffness estimate exists
    /// or outside both).
    fn ramp_feedforward(&self, t: f64) -> NormalFeedforward {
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

    /// State transitions of SPEC §3.
    fn transitions(&mut self, t: f64, dt: f64, tip: &TipState, contact: &ContactEstimate) {
        let lambda_d = self.params.force;
        let elapsed = t - self.state_since;
        match self.state {
            TaskState::Tare => {
                if elapsed >= self.params.tare_s {
                    self.sensing.finish_tare();
                    self.hold_position = tip.position;
                    if let Guidance::Vision(_) = &self.guidance {
                        self.start_free_space_pass(t, &tip.position);
                    } else {
                        self.enter(TaskState::Approach, t);
                    }
                }
            }
            TaskState::Calibrate => {
                if self.pattern_on_surface && self.contact_lost(t, tip, contact) {
                    // The on-surface pass is abandoned; the free-space estimate stays.
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        vision.set_collecting(false);
                    }
                    return;
                }
                if self.take_camera_move() {
                    if !self.pattern_on_surface {
                        self.start_free_space_pass(t, &tip.position);
                        return;
                    }
                    // The surface points are void; the pattern is traced on to its end, back
                    // at its start, where the recovery re-estimates the camera.
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        vision.set_collecting(false);
                    }
                }
                let done = self
                    .pattern
                    .as_ref()
                    .is_none_or(|m| elapsed >= m.duration() + 0.1);
                let moved = self.vision().is_some_and(VisionGuidance::camera_moved);
                if done && self.pattern_on_surface && moved {
                    self.enter_recovery(t, &tip.position);
                } else if done {
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        if self.pattern_on_surface {
                            // A failed refinement keeps the free-space estimate.
                            let _ = vision.refine_calibration();
                            self.vision_position = tip.position;
                            self.vision_velocity = Vector3::zeros();
                            self.enter(TaskState::Track, t);
                        } else {
                            match vision.finish_calibration(&self.hold_position, &self.approach_dir)
                            {
                                Ok(_) => self.enter(TaskState::Approach, t),
                                Err(err) => self.fail(t, FailureReason::Vision(err)),
                            }
                        }
                    }
                }
            }
            TaskState::Approach | TaskState::Lost => {
                if self.state == TaskState::Approach && self.take_camera_move() {
                    // Back up to the start and calibrate again (moving away is always safe).
                    self.start_free_space_pass(t, &tip.position);
                    return;
                }
                if self.state == TaskState::Approach && contact.lambda > self.params.touch_force {
                    self.stiffness
                        .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                }
                let threshold =
                    (self.params.contact_fraction * lambda_d).max(self.params.touch_force);
                if contact.lambda > threshold {
                    self.ramp_from = contact.lambda;
                    self.integral = 0.0;
                    self.hold_position = tip.position;
                    self.enter(TaskState::Ramp, t);
                } else if self.state == TaskState::Lost && elapsed > self.params.lost_timeout_s {
                    self.fail(t, FailureReason::ContactNotRegained { after_s: elapsed });
                }
            }
            TaskState::Ramp | TaskState::Track | TaskState::Done => {
                if self.contact_lost(t, tip, contact) {
                    return;
                }
                if self.state != TaskState::Ramp {
                    match self.probe.update(t, (lambda_d - contact.lambda) / lambda_d) {
                        ProbeEvent::Start => self.stiffness.restart(),
                        ProbeEvent::Finish => self.stiffness.finish(),
                        ProbeEvent::None => {}
                    }
                    if self.probe.probing() {
                        self.stiffness
                            .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                    }
                }
                if self.state == TaskState::Ramp {
                    self.stiffness
                        .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                    if elapsed >= self.params.ramp_s {
                        self.stiffness.finish();
                        self.vision_position = tip.position;
                        self.vision_velocity = Vector3::zeros();
                        match &mut self.guidance {
                            // The on-surface camera pass, once, before the first tracking.
                            Guidance::Vision(vision) if !self.pattern_on_surface => {
                                self.pattern_on_surface = true;
                                if vision.camera_moved() {
                                    // The free-space points are void: the pass is left out,
                                    // and tracking's move check recovers here at once.
                                    self.enter(TaskState::Track, t);
                                } else {
                                    self.pattern = Some(surface_pattern(
                                        &tip.position,
                                        &contact.normal,
                                        vision.params(),
                                    ));
                                    vision.resume_collecting();
                                    self.enter(TaskState::Calibrate, t);
                                }
                            }
                            _ => self.enter(TaskState::Track, t),
                        }
                    }
                }
                if self.state == TaskState::Track {
                    if let Guidance::KnownPath(path) = &self.guidance {
                        let mut cursor = self.path_cursor;
                        let sample = path.sample(self.track_elapsed, &mut cursor);
                        let end = path.markers()[path.markers().len() - 1];
                        let close = (tip.position.xy() - end).norm() < self.params.done_tolerance;
                        let settled =
                            self.track_elapsed > path.duration() + self.params.done_settle_s;
                        if sample.finished && (close || settled) {
                            self.enter(TaskState::Done, t);
                        }
                    } else if let Guidance::Vision(vision) = &self.guidance {
                        if vision.finished() {
                            self.hold_position = tip.position;
                            self.enter(TaskState::Done, t);
                        } else if vision.camera_moved() {
                            self.enter_recovery(t, &tip.position);
                        }
                    } else {
                        self.enter(TaskState::Done, t);
                    }
                }
            }
            TaskState::Hold => {
                if self.contact_lost(t, tip, contact) {
                    // The recovery starts again once contact is back and tracking resumes.
                    self.recovery_since = None;
                    return;
                }
                self.recover_from_camera_move(t, elapsed, tip, contact);
            }
            TaskState::Failed => {}
        }
    }

    /// The loss test of SPEC §3 on a state that presses on the surface: λ below the loss level
    /// for `lost_delay_s` → `Lost` (returns true). The level is below half the one that started
    /// force control, so that the first instants of a ramp begun there cannot read as a loss.
    fn contact_lost(&mut self, t: f64, tip: &TipState, contact: &ContactEstimate) -> bool {
        let lambda_d = self.params.force;
        let entry = (self.params.contact_fraction * lambda_d).max(self.params.touch_force);
        let lost_level = (self.params.lost_fraction * lambda_d).min(0.5 * entry);
        if contact.lambda >= lost_level {
            self.lost_since = None;
            return false;
        }
        let since = *self.lost_since.get_or_insert(t);
        if t - since <= self.params.lost_delay_s {
            return false;
        }
        self.hold_position = tip.position;
        self.enter(TaskState::Lost, t);
        true
    }

    /// Starts the free-space calibration pass (SPEC §4 (1)) from `from`, by way of its start
    /// `hold_position`: after the tare, and again after a camera move before contact (the
    /// points collected so far are void).
    fn start_free_space_pass(&mut self, t: f64, from: &Vector3<f64>) {
        if let Guidance::Vision(vision) = &mut self.guidance {
            self.pattern = Some(calibration_pattern(
                from,
                &self.hold_position,
                &self.approach_dir,
                vision.params(),
            ));
            vision.set_collecting(true);
            self.enter(TaskState::Calibrate, t);
        }
    }

    /// Whether the camera moved since this was last asked (the move is then answered).
    fn take_camera_move(&mut self) -> bool {
        match &mut self.guidance {
            Guidance::Vision(vision) => vision.take_move(),
            _ => false,
        }
    }

    /// Stops on the surface at `tip` to recover from a camera move (SPEC §4).
    fn enter_recovery(&mut self, t: f64, tip: &Vector3<f64>) {
        self.take_camera_move();
        self.hold_position = *tip;
        self.recovery_since = None;
        self.enter(TaskState::Hold, t);
    }

    /// Whether tracking stands still because no frame has shown the markers for longer than a
    /// plan may age (SPEC §3 `Hold`, vision lost: the view blocked, frames missing): the plan
    /// has gone stale, the tool presses where it stopped, and the state is reported as `Hold`.
    fn blind(&self, t: f64) -> bool {
        self.state == TaskState::Track && self.vision().is_some_and(|v| v.blind(t))
    }

    /// Hold after a camera move (SPEC §4): settle, then turn the tool about its tip while the
    /// tool marker's images are collected, re-estimate the camera and re-measure the markers,
    /// and resume tracking from where the tool stopped — on the surface throughout.
    fn recover_from_camera_move(
        &mut self,
        t: f64,
        elapsed: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) {
        let Guidance::Vision(vision) = &mut self.guidance else {
            return;
        };
        match self.recovery_since {
            None if elapsed >= RECOVERY_SETTLE_S => {
                // A move while settling is answered by this (re)start.
                vision.take_move();
                let surface_point = tip.position + self.surface_offset;
                // The turns are planned on the model first: near the wrist singularity they
                // are made smaller, or refused before any joint limit trips.
                let joint_speed = self.params.safety.joint_speed;
                let planned =
                    RecoveryTurns::plan(&self.model, &mut self.plan_data, &self.q, joint_speed)
                        .and_then(|turns| {
                            vision.begin_recovery(&surface_point, &contact.normal)?;
                            Ok(turns)
                        });
                match planned {
                    Ok(turns) => {
                        self.recovery_turns = turns;
                        self.recovery_since = Some(t);
                    }
                    Err(err) => self.fail(t, FailureReason::Vision(err)),
                }
            }
            Some(since) if t - since >= RECOVERY_TURNS_S + 0.2 => {
                self.recovery_since = None;
                if vision.take_move() {
                    // The camera moved again during the turns: their points are void; settle
                    // and turn again.
                    self.state_since = t;
                    return;
                }
                match vision.finish_recovery() {
                    Ok(_) => {
                        self.vision_position = tip.position;
                        self.vision_velocity = Vector3::zeros();
                        self.enter(TaskState::Track, t);
                    }
                    Err(err) => self.fail(t, FailureReason::Vision(err)),
                }
            }
            _ => {}
        }
    }

    /// The motion reference, the force reference and whether the force loop is active.
    fn reference(
        &mut self,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> (MotionReference, f64, bool) {
        let rotation = self.desired_rotation(&contact.normal);
        let hold = |position: Vector3<f64>| MotionReference {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            rotation,
        };
        let elapsed = t - self.state_since;
        let lambda_d = self.params.force;
        let n = contact.normal;
        // The tip sits δ inside a compliant surface; aim it so that its projection along the
        // normal onto the undeformed surface — where the path is drawn — lies on the path:
        // shift the target by −n_xy·δ̂ with δ̂ = λ̂/k̂ from the approach's stiffness estimate.
        let depth = self
            .stiffness
            .estimate()
            .map_or(0.0, |k| (contact.lambda / k).clamp(0.0, 0.01));
        let shift = nalgebra::Vector2::new(n.x, n.y) * depth;
        self.surface_offset = n * depth;
        let on_plane =
            |xy: nalgebra::Vector2<f64>| lift_to_tangent_plane(xy - shift, &tip.position, &n);
        let here = |xy: nalgebra::Vector2<f64>| lift_to_tangent_plane(xy, &tip.position, &n);
        if let (Some(pause), false) = (&self.pause, self.state == TaskState::Failed) {
            // The F/T is silent: everything stops where it is; on the surface the normal is
            // left to the force loop (riding on the model), the force reference kept.
            let position = if pause.force_active {
                pause.position + n * n.dot(&(tip.position - pause.position))
            } else {
                pause.position
            };
            return (hold(position), pause.lambda_ref, pause.force_active);
        }
        match self.state {
            TaskState::Tare => (hold(self.hold_position), 0.0, false),
            TaskState::Calibrate => match &self.pattern {
                Some(pattern) if self.pattern_on_surface => {
                    // Traced on the surface under force control: the pattern's points lifted
                    // onto the measured tangent plane, the normal left to the force loop.
                    let s = pattern.sample(elapsed);
                    let onto = |v: Vector3<f64>| v - n * n.dot(&v);
                    let mut r = hold(tip.position + onto(s.position - tip.position));
                    r.velocity = onto(s.velocity);
                    r.acceleration = onto(s.acceleration);
                    (self.clamp_error(r, tip), lambda_d, true)
                }
                Some(pattern) => {
                    let s = pattern.sample(elapsed);
                    let mut r = hold(s.position);
                    r.velocity = s.velocity;
                    r.acceleration = s.acceleration;
                    (r, 0.0, false)
                }
                None => (hold(self.hold_position), 0.0, false),
            },
            TaskState::Approach => {
                let mut r = hold(
                    self.hold_position + self.approach_dir * (self.params.approach_speed * elapsed),
                );
                r.velocity = self.approach_dir * self.params.approach_speed;
                (r, 0.0, false)
            }
            TaskState::Lost => {
                let dir = -n;
                let mut r = hold(self.hold_position + dir * (self.params.approach_speed * elapsed));
                r.velocity = dir * self.params.approach_speed;
                (r, 0.0, false)
            }
            TaskState::Ramp => {
                let x = (elapsed / self.params.ramp_s).clamp(0.0, 1.0);
                let smooth = x * x * (3.0 - 2.0 * x);
                let lambda_ref = self.ramp_from + (lambda_d - self.ramp_from) * smooth;
                let anchor = match &self.guidance {
                    Guidance::KnownPath(path) => {
                        let mut cursor = self.path_cursor;
                        on_plane(path.sample(self.track_elapsed, &mut cursor).position)
                    }
                    Guidance::HoldContact | Guidance::Vision(_) => here(self.hold_position.xy()),
                };
                (hold(anchor), lambda_ref, true)
            }
            TaskState::Track => {
                let reference = match &self.guidance {
                    Guidance::KnownPath(path) => {
                        self.track_elapsed += dt;
                        let s = path.sample(self.track_elapsed, &mut self.path_cursor);
                        let mut r = hold(on_plane(s.position));
                        r.velocity = lift_vector(s.velocity, &n);
                        r.acceleration = lift_vector(s.acceleration, &n);
                        r
                    }
                    Guidance::HoldContact => hold(here(self.hold_position.xy())),
                    Guidance::Vision(vision) => {
                        // The plan holds for a frame; the reference approaches it at
                        // `max_accel` (SPEC §4: ≈ 0.2 m/s²) and is integrated to a position.
                        let planned = vision.velocity_at(t);
                        let planned = planned - n * n.dot(&planned);
                        let change = planned - self.vision_velocity;
                        let limit = self.params.vision_max_accel * dt;
                        let step = if change.norm() > limit {
                            change * (limit / change.norm())
                        } else {
                            change
                        };
                        let accel = step / dt;
                        self.vision_velocity += step;
                        self.vision_position += self.vision_velocity * dt;
                        // Keep the reference on the measured tangent plane through the tip.
                        let offset = self.vision_position - tip.position;
                        self.vision_position -= n * n.dot(&offset);
                        let mut r = hold(self.vision_position);
                        r.velocity = self.vision_velocity;
                        r.acceleration = accel - n * n.dot(&accel);
                        r
                    }
                };
                let reference = self.clamp_error(reference, tip);
                if matches!(self.guidance, Guidance::Vision(_)) {
                    self.vision_position = reference.position;
                }
                (reference, lambda_d, true)
            }
            TaskState::Done => {
                let anchor = match &self.guidance {
                    Guidance::KnownPath(path) => {
                        let m = path.markers();
                        on_plane(m[m.len() - 1])
                    }
                    Guidance::HoldContact | Guidance::Vision(_) => here(self.hold_position.xy()),
                };
                (hold(anchor), lambda_d, true)
            }
            TaskState::Hold => {
                let mut r = hold(here(self.hold_position.xy()));
                if let Some(since) = self.recovery_since {
                    r.rotation = self.recovery_turns.rotation(t - since) * r.rotation;
                }
                (r, lambda_d, true)
            }
            TaskState::Failed => {
                let stop = self.safe_stop.get_or_insert_with(|| {
                    SafeStop::new(SafeStopStart {
                        t,
                        anchor: None,
                        normal: n,
                        lambda_ref: 0.0,
                        pressing: false,
                        trust_force: false,
                    })
                });
                let c = stop.command(t, &tip.position);
                let mut r = hold(c.position);
                r.velocity = c.velocity;
                r.acceleration = c.acceleration;
                (r, c.lambda_ref, c.force_active)
            }
        }
    }

    fn clamp_error(&self, mut reference: MotionReference, tip: &TipState) -> MotionReference {
        let error = reference.position - tip.position;
        let limit = self.params.max_position_error;
        if error.norm() > limit {
            reference.position = tip.position + error * (limit / error.norm());
        }
        reference
    }

    fn desired_rotation(&self, normal: &Vector3<f64>) -> Matrix3<f64> {
        match self.params.orientation {
            OrientationMode::Constant => self.start_rotation,
            OrientationMode::AlignNormal => {
                // The smallest rotation taking the start tool axis onto −n̂.
                let axis = self.start_rotation.column(2).into_owned();
                let target = -normal;
                match nalgebra::Rotation3::rotation_between(&axis, &target) {
                    Some(r) => r.matrix() * self.start_rotation,
                    None => self.start_rotation,
                }
            }
        }
    }

    fn check_safety(
        &mut self,
        t: f64,
        tau: &mut JointVector,
        qd: &JointVector,
        tip: &TipState,
        lambda: f64,
    ) {
        let limits = self.params.safety;
        let mut reason = None;
        for i in 0..tau.len() {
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

/// `(x, y)` lifted onto the plane through `p` with normal `n`: `z = p_z − (n_x Δx + n_y Δy)/n_z`.
fn lift_to_tangent_plane(
    xy: nalgebra::Vector2<f64>,
    p: &Vector3<f64>,
    n: &Vector3<f64>,
) -> Vector3<f64> {
    let nz = if n.z.abs() < 1e-3 {
        1e-3f64.copysign(n.z)
    } else {
        n.z
    };
    let z = p.z - (n.x * (xy.x - p.x) + n.y * (xy.y - p.y)) / nz;
    Vector3::new(xy.x, xy.y, z)
}

/// A horizontal `(v_x, v_y)` lifted into the tangent plane with normal `n`.
fn lift_vector(v: nalgebra::Vector2<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    let nz = if n.z.abs() < 1e-3 {
        1e-3f64.copysign(n.z)
    } else {
        n.z
    };
    Vector3::new(v.x, v.y, -(n.x * v.x + n.y * v.y) / nz)
}

/// The free-space calibration pattern (SPEC §4 (1)): from `from` to `start` (when they
/// differ: a pass started again after a camera move), then from `start` away from the surface
/// (against the approach direction) by `pattern_lift_m`, a square of half size
/// `pattern_half_size_m` in the plane across the approach, again `layer_gap_m` further away,
/// and back to `start`. Moving away from the surface is always safe; the first layer is lifted
/// because a 10 cm square at the start height would meet a 20° slope.
fn calibration_pattern(
    from: &Vector3<f64>,
    start: &Vector3<f64>,
    approach_dir: &Vector3<f64>,
    params: &crate::vision::guidance::VisionParams,
) -> WaypointMove {
    let up = -approach_dir;
    let e1 = {
        let guess = if up.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (guess - up * up.dot(&guess)).normalize()
    };
    let e2 = up.cross(&e1);
    let h = params.pattern_half_size_m;
    let corners = [
        e1 * h + e2 * h,
        -e1 * h + e2 * h,
        -e1 * h - e2 * h,
        e1 * h - e2 * h,
        e1 * h + e2 * h,
    ];
    let mut points = vec![*from];
    if (from - start).norm() > 1e-6 {
        points.push(*start);
    }
    for lift in [
        params.pattern_lift_m,
        params.pattern_lift_m + params.layer_gap_m,
    ] {
        let centre = start + up * lift;
        points.push(centre);
        points.extend(corners.iter().map(|c| centre + c));
        points.push(centre);
    }
    points.push(*start);
    WaypointMove::new(&points, params.pattern_speed_m_s, 0.3)
}

/// The on-surface calibration pattern (SPEC §4 (2), the paper's procedure): a square of half
/// size `0.8·pattern_half_size_m` around `start` in the tangent plane of `normal`, traced at
/// 1.5 cm/s under force control (the force metric includes it), and back to `start`.
fn surface_pattern(
    start: &Vector3<f64>,
    normal: &Vector3<f64>,
    params: &crate::vision::guidance::VisionParams,
) -> WaypointMove {
    let e1 = {
        let guess = if normal.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (guess - normal * normal.dot(&guess)).normalize()
    };
    let e2 = normal.cross(&e1);
    let h = 0.8 * params.pattern_half_size_m;
    let points = [
        *start,
        start + e1 * h,
        start + e1 * h + e2 * h,
        start - e1 * h + e2 * h,
        start - e1 * h - e2 * h,
        start + e1 * h - e2 * h,
        start + e1 * h,
        *start,
    ];
    WaypointMove::new(&points, 0.015, 0.5)
}
