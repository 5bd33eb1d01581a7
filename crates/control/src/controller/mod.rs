//! The task controller that would run on the PUMA: one [`Controller::step`] per 1 ms tick,
//! encoder angles and the raw F/T wrench in, joint torques and telemetry out. It sees no
//! simulator truth.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::{
    tick_terms, Data, JointVector, Model, SpdFactor, TaskJacobian, TickTerms, MAX_DOF,
};

use crate::force::{ContactEstimate, ForceSensing, ForceSensingParams, ToolMotion};
use crate::guidance::{DoneCriteria, Guidance};
use crate::joint_monitor::{JointFault, JointMonitor, JointMonitorParams};
use crate::law::{
    feedback_linearisation, hybrid_force, hybrid_motion, motion_control, posture_torque,
    scheduled_force_gains, task_gram, ArmDynamics, ForceGains, ForceSchedule, Gains,
    MotionReference, NormalFeedforward, NormalLaw, TaskGram, TipState,
};
use crate::probe::{ProbeEvent, ProbeParams, StiffnessProbe};
use crate::recovery::RecoveryTurns;
use crate::safe_stop::{SafeStop, SafeStopStart};
use crate::stiffness::StiffnessEstimator;
use crate::trajectory::WaypointMove;
use crate::velocity::{VelocityEstimator, VelocityMethod};
use crate::vision::estimate::{EstimateRequest, EstimateResult};
use crate::vision::guidance::{FrameOutcome, VisionError, VisionGuidance};
use crate::vision::perception::{Blob, Perception, PerceptionError};
use crate::vision::GreyImage;
use crate::wrench_guard::{
    Availability, SilenceParams, SilenceWatch, WrenchGuard, WrenchGuardParams,
};
use crate::ControlError;

mod faults;
mod io;
mod machine;
mod params;
mod patterns;
mod reference;
mod tick;
mod transitions;
mod types;

pub use io::{Measurement, Output, Telemetry};
pub use params::{ControllerParams, PostureParams};
pub use types::{FailureReason, OrientationMode, SafetyLimits, TaskState};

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
#[derive(Debug)]
pub struct Controller {
    model: Model,
    data: Data,
    params: ControllerParams,
    approach_dir: Vector3<f64>,
    guidance: Box<dyn Guidance>,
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
    lost_since: Option<f64>,
    /// The reaction to a fault, once the task has failed.
    safe_stop: Option<SafeStop>,
    /// The tip position of the last tick whose measurement was valid.
    last_tip: Option<Vector3<f64>>,
    sigma_vector: Vector6<f64>,
    /// A redundant arm's posture `q₀` (the first tick's configuration unless configured).
    posture_target: JointVector,
    /// The calibration pattern of the current `Calibrate` (vision guidance), and whether it is
    /// the on-surface pass (SPEC §4 (2)) rather than the free-space one.
    pattern: Option<WaypointMove>,
    pattern_on_surface: bool,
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
    /// The last tick's predicted joint accelerations (for the tool's inertial load).
    last_qdd: JointVector,
    /// The model error a model trusted only to a fraction has been found to make, N·m.
    disturbance: JointVector,
    wrench_guard: WrenchGuard,
    silence: SilenceWatch,
    /// The last contact estimate from a fresh F/T sample and the tip position then.
    last_contact: Option<(ContactEstimate, Vector3<f64>)>,
    /// The motion paused while the F/T is silent.
    pause: Option<SensorPause>,
    joints: JointMonitor,
    /// The bias observer's total correction of the tared Fz so far, N.
    bias_correction: f64,
    /// What the latest camera frame showed.
    frame: FrameOutcome,
    output: Output,
}

/// The shortest tare of a model trusted only to a fraction, s: ten time constants of its
/// disturbance observer.
pub const UNCERTAIN_MODEL_TARE_S: f64 = 1.0;

impl Controller {
    /// A controller for `model` (with its tool attached: the tool's inertia is in the model).
    pub fn new(
        model: Model,
        mut params: ControllerParams,
        guidance: Box<dyn Guidance>,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        if params.joint_monitor.model_uncertainty > 0.0 {
            // A model that is off sags the arm until the disturbance observer has learnt its
            // error: the tare waits for that (its samples are its second half).
            params.tare_s = params.tare_s.max(UNCERTAIN_MODEL_TARE_S);
        }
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
            lost_since: None,
            safe_stop: None,
            last_tip: None,
            sigma_vector: Vector6::zeros(),
            posture_target: JointVector::zeros(),
            pattern: None,
            pattern_on_surface: false,
            surface_offset: Vector3::zeros(),
            recovery_since: None,
            recovery_turns: RecoveryTurns::FULL,
            q: JointVector::zeros(),
            plan_data,
            last_wrench: Vector6::zeros(),
            last_qdd: JointVector::zeros(),
            disturbance: JointVector::zeros(),
            wrench_guard: WrenchGuard::new(params.wrench_guard),
            silence: SilenceWatch::new(params.ft_silence),
            last_contact: None,
            pause: None,
            joints: JointMonitor::new(params.joint_monitor),
            bias_correction: 0.0,
            frame: FrameOutcome::default(),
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

    /// The controller's model of the arm (which may differ from the plant's).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Moves the posture the null-space task of a redundant arm holds (the first tick's
    /// configuration unless [`PostureParams::target`] set one), before or during a run: the
    /// arm turns towards it through its self-motion, the tip unaffected. No effect on a
    /// 6-joint arm. A target that is not finite or outside the joint limits is refused.
    pub fn set_posture_target(&mut self, q: JointVector) -> Result<(), ControlError> {
        self.model.check_joint_limits(&q)?;
        self.params.posture.target = Some(q);
        self.posture_target = q;
        Ok(())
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
        self.guidance.vision()
    }

    /// The camera estimate to make off the tick, handed out once (issue 8): serve it with
    /// [`EstimateRequest::solve`] on another thread (or later) and give the result to
    /// [`Self::install_estimate`]. Until then the task waits safely — holding the end of the
    /// free-space pattern, or pressing where it stopped — and fails after
    /// `estimate_timeout_s`.
    pub fn estimate_request(&mut self) -> Option<&EstimateRequest> {
        self.guidance.vision_mut()?.take_request()
    }

    /// Installs a served camera estimate (between ticks); returns whether it was taken — one
    /// for a request withdrawn since (the camera moved) is discarded.
    pub fn install_estimate(&mut self, result: EstimateResult) -> bool {
        let (start, dir) = (self.hold_position, self.approach_dir);
        self.guidance
            .vision_mut()
            .is_some_and(|v| v.install_estimate(result, &start, &dir))
    }

    /// The image taken before the arm covers the markers (SPEC §4 Path): builds the marker
    /// map. Returns the number of markers found. A no-op without vision guidance.
    pub fn set_reference_image(&mut self, image: &GreyImage) -> Result<usize, VisionError> {
        match self.guidance.vision_mut() {
            Some(v) => v.set_reference_image(image),
            None => Ok(0),
        }
    }

    /// A camera frame captured at `capture_t` (it arrives a frame later): perception, the
    /// calibration points, the camera-move watch and the visual plan. Returns what the frame
    /// showed (the next tick's telemetry carries its tool and target pixels). A frame
    /// perception cannot use is skipped (the plan of the last good frame stays) and its error
    /// returned. Without a camera loop, a no-op.
    pub fn on_frame(
        &mut self,
        image: &GreyImage,
        capture_t: f64,
    ) -> Result<FrameOutcome, VisionError> {
        self.frame_with(|vision, tracking, normal, offset| {
            vision.on_frame(image, capture_t, tracking, normal, offset)
        })
    }

    /// What perception found in the frame captured at `capture_t`, perception having run
    /// outside the controller on a copy of [`Self::perception`] (every frame, in capture
    /// order) — or why it refused the frame: the rest of [`Self::on_frame`]. The same results
    /// as handing the controller the image.
    pub fn on_perceived(
        &mut self,
        perceived: Result<&[Blob], PerceptionError>,
        capture_t: f64,
    ) -> Result<FrameOutcome, VisionError> {
        self.frame_with(|vision, tracking, normal, offset| {
            vision.on_perceived(perceived, capture_t, tracking, normal, offset)
        })
    }

    /// A frame through the vision loop: `process` gets it with whether the task tracks, the
    /// normal estimate and the surface offset; the outcome is kept for the telemetry.
    fn frame_with(
        &mut self,
        process: impl for<'v> FnOnce(
            &'v mut VisionGuidance,
            bool,
            &Vector3<f64>,
            &Vector3<f64>,
        ) -> Result<&'v FrameOutcome, VisionError>,
    ) -> Result<FrameOutcome, VisionError> {
        let tracking = self.state == TaskState::Track;
        let normal = self.output.telemetry.normal_est;
        let offset = self.surface_offset;
        let Some(vision) = self.guidance.vision_mut() else {
            return Ok(FrameOutcome::default());
        };
        let result = process(vision, tracking, &normal, &offset).copied();
        self.frame = *vision.last();
        result
    }

    /// The controller's frame perception (`None` without a camera loop), to copy and run
    /// beside the control loop — a camera thread — feeding [`Self::on_perceived`].
    pub fn perception(&self) -> Option<&Perception> {
        self.guidance.vision().map(VisionGuidance::perception)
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
}
