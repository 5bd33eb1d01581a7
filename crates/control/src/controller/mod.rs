//! The task controller that would run on the PUMA: one [`Controller::step`] per 1 ms tick,
//! encoder angles and the raw F/T wrench in, joint torques and telemetry out. It sees no
//! simulator truth.

use nalgebra::Vector3;
use visforce_model::{JointVector, Model};

use crate::chatter::ChatterWatch;
use crate::guidance::{CameraGuidance, Guidance};
use crate::probe::StiffnessProbe;
use crate::stiffness::StiffnessEstimator;
use crate::ControlError;
use visforce_vision::estimate::{EstimateRequest, EstimateResult};
use visforce_vision::guidance::{FrameOutcome, VisionError, VisionGuidance};
use visforce_vision::perception::{Blob, Perception, PerceptionError};
use visforce_vision::GreyImage;

mod camera_move;
mod contact;
mod disturbance;
mod events;
mod faults;
mod force_loop;
mod friction;
mod io;
mod joint_input;
mod limits;
mod machine;
mod params;
mod patterns;
mod ramp;
mod reference;
mod surface_motion;
mod task;
mod terms;
mod tick;
mod transitions;
mod types;
mod wrench_input;

pub use io::{Measurement, Output, Telemetry};
pub use params::{ControllerParams, PostureParams};
pub use ramp::RampSlideParams;
pub use types::{FailureReason, OrientationMode, SafetyLimits, TaskState};

use contact::ContactSensing;
use disturbance::DisturbanceObserver;
use force_loop::ForceLoop;
use io::InputCheck;
use joint_input::JointInput;
use surface_motion::SurfaceMotion;
use task::Task;
use terms::ModelTerms;
use wrench_input::WrenchInput;

/// The hybrid force/position task controller: the stages of one tick (SPEC §3), each owning
/// its state, and the task's record.
#[derive(Debug)]
pub struct Controller {
    model: Model,
    params: ControllerParams,
    approach_dir: Vector3<f64>,
    guidance: Box<dyn Guidance>,
    /// The uncalibrated camera's loop (SPEC §4), when the guidance is visual: told what the
    /// task does ([`VisionAction`]), read for what it saw (its events).
    camera: Option<Box<VisionGuidance>>,
    /// The input's validation and its clock.
    input: InputCheck,
    /// The F/T's silence watch, spike screen and last good reading.
    wrench: WrenchInput,
    /// The encoder screen, velocity observer and model residual.
    joints: JointInput,
    /// The model's workspace for the tick's terms.
    terms: ModelTerms,
    /// The tare, the contact force, the normal and λ.
    contact: ContactSensing,
    /// The surface stiffness fit, and the probe after a change of the contact.
    stiffness: StiffnessEstimator,
    probe: StiffnessProbe,
    /// The force beating on a surface stiffer than the estimate.
    chatter: ChatterWatch,
    /// The state and what it remembers.
    task: Task,
    /// The integral of (3.19).
    force_loop: ForceLoop,
    /// The surface's normal motion under the tip, which `K_dn` leaves undamped.
    surface_motion: SurfaceMotion,
    /// The push that breaks a stuck tip away.
    /// The friction force the torques cancel (tick.rs, `cancel_friction`), N.
    friction_cancelled: Vector3<f64>,
    /// The model error of a model trusted only to a fraction.
    disturbance: DisturbanceObserver,
    /// What the latest camera frame showed.
    frame: FrameOutcome,
    output: Output,
}

/// The shortest tare of a model trusted only to a fraction, s: ten time constants of its
/// disturbance observer.
pub const UNCERTAIN_MODEL_TARE_S: f64 = 1.0;

impl Controller {
    /// A controller for `model` (with its tool attached: the tool's inertia is in the model)
    /// following `guidance`.
    pub fn new(
        model: Model,
        params: ControllerParams,
        guidance: Box<dyn Guidance>,
    ) -> Result<Self, ControlError> {
        Self::build(model, params, guidance, None)
    }

    /// A controller for `model` guided by the uncalibrated camera (SPEC §4): the task runs
    /// the calibration passes and the camera-move recovery through `camera`, and tracks its
    /// plan. Feed it the frames ([`Self::on_frame`] or [`Self::on_perceived`]), the
    /// reference image and the estimates served off the tick ([`Self::estimate_request`]).
    pub fn with_camera(
        model: Model,
        params: ControllerParams,
        camera: VisionGuidance,
    ) -> Result<Self, ControlError> {
        let guidance = Box::new(CameraGuidance::default());
        Self::build(model, params, guidance, Some(Box::new(camera)))
    }

    fn build(
        model: Model,
        mut params: ControllerParams,
        guidance: Box<dyn Guidance>,
        camera: Option<Box<VisionGuidance>>,
    ) -> Result<Self, ControlError> {
        params.validate()?;
        if params.joint_monitor.model_uncertainty > 0.0 {
            // A model that is off sags the arm until the disturbance observer has learnt its
            // error: the tare waits for that (its samples are its second half).
            params.tare_s = params.tare_s.max(UNCERTAIN_MODEL_TARE_S);
        }
        let approach_dir = params.approach_dir.normalize();
        Ok(Self {
            input: InputCheck::default(),
            wrench: WrenchInput::new(&params),
            joints: JointInput::new(&params),
            terms: ModelTerms::new(&model),
            contact: ContactSensing::new(params.sensing, -approach_dir),
            stiffness: StiffnessEstimator::new(),
            probe: StiffnessProbe::new(params.probe),
            chatter: ChatterWatch::new(),
            task: Task::new(&model),
            force_loop: ForceLoop::default(),
            surface_motion: SurfaceMotion::default(),
            friction_cancelled: Vector3::zeros(),
            disturbance: DisturbanceObserver::default(),
            frame: FrameOutcome::default(),
            output: Output {
                tau: JointVector::zeros(),
                telemetry: Telemetry::initial(-approach_dir, &params.gains),
            },
            model,
            approach_dir,
            guidance,
            camera,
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
        self.task.posture_target = q;
        Ok(())
    }

    /// The current task state.
    pub fn state(&self) -> TaskState {
        self.task.state
    }

    /// Why the task failed, once it has.
    pub fn failure(&self) -> Option<&FailureReason> {
        self.task.failure.as_ref()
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
        self.camera.as_deref()
    }

    /// The camera estimate to make off the tick, handed out once (issue 8): serve it with
    /// [`EstimateRequest::solve`] on another thread (or later) and give the result to
    /// [`Self::install_estimate`]. Until then the task waits safely — holding the end of the
    /// free-space pattern, or pressing where it stopped — and fails after
    /// `estimate_timeout_s`.
    pub fn estimate_request(&mut self) -> Option<&EstimateRequest> {
        self.camera.as_mut()?.take_request()
    }

    /// Installs a served camera estimate (between ticks); returns whether it was taken — one
    /// for a request withdrawn since (the camera moved) is discarded.
    pub fn install_estimate(&mut self, result: EstimateResult) -> bool {
        let (start, dir) = (self.task.hold_position, self.approach_dir);
        self.camera
            .as_mut()
            .is_some_and(|v| v.install_estimate(result, &start, &dir))
    }

    /// The image taken before the arm covers the markers (SPEC §4 Path): builds the marker
    /// map. Returns the number of markers found. A no-op without vision guidance.
    pub fn set_reference_image(&mut self, image: &GreyImage) -> Result<usize, VisionError> {
        match self.camera.as_mut() {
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
        let tracking = self.task.state == TaskState::Track;
        let normal = self.output.telemetry.normal_est;
        let offset = self.task.surface_offset;
        let Some(vision) = self.camera.as_mut() else {
            return Ok(FrameOutcome::default());
        };
        let result = process(vision, tracking, &normal, &offset).copied();
        self.frame = *vision.last();
        result
    }

    /// The controller's frame perception (`None` without a camera loop), to copy and run
    /// beside the control loop — a camera thread — feeding [`Self::on_perceived`].
    pub fn perception(&self) -> Option<&Perception> {
        self.camera.as_deref().map(VisionGuidance::perception)
    }

    /// One control tick. On a rejected input the controller moves to `Failed`, keeps the last
    /// safe torque in [`Self::output`] and returns the error.
    pub fn step(&mut self, input: &Measurement) -> Result<&Output, ControlError> {
        match self.try_step(input) {
            Ok(()) => Ok(&self.output),
            Err(err) => {
                let first_failure = self.task.state != TaskState::Failed;
                self.fail(input.t, FailureReason::Input(err.clone()));
                // Answer in this very tick: `Failed` accepts any finite joint angles (and the
                // last good wrench), so the hold torque comes from this input where it can.
                if first_failure && self.try_step(input).is_ok() {
                    return Err(err);
                }
                // Otherwise the last safe torque stays; the telemetry says the task has failed.
                self.output.telemetry.state = self.task.state;
                self.input.pass(input.t);
                Err(err)
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod fixtures;

#[cfg(test)]
mod tests {
    use super::fixtures::{at, controller, pose, run};
    use super::*;

    #[test]
    fn a_new_controller_refuses_a_bad_parameter_by_name() {
        let mut p = fixtures::params();
        p.force = -1.0;
        let err = Controller::new(fixtures::model(), p, Box::new(crate::HoldContact)).unwrap_err();
        assert!(matches!(
            err,
            ControlError::InvalidParameter { name: "force", .. }
        ));
    }

    #[test]
    fn a_posture_target_outside_the_limits_is_refused() {
        let mut c = controller();
        let mut q = pose();
        q[1] = 100.0;
        assert!(c.set_posture_target(q).is_err());
        assert!(c.set_posture_target(pose()).is_ok());
        assert_eq!(c.params().posture.target, Some(pose()));
    }

    #[test]
    fn without_a_camera_loop_the_vision_calls_are_no_ops() {
        let mut c = controller();
        assert!(c.vision().is_none() && c.perception().is_none());
        assert!(c.estimate_request().is_none());
        let image = GreyImage::new(4, 4);
        assert_eq!(c.set_reference_image(&image), Ok(0));
        assert_eq!(c.on_frame(&image, 0.0), Ok(FrameOutcome::default()));
        run(&mut c, 0, 2, &nalgebra::Vector3::zeros());
        assert_eq!(c.state(), TaskState::Tare);
        assert!(c.step(&at(2, &nalgebra::Vector3::zeros())).is_ok());
    }

    #[test]
    fn an_uncertain_model_tares_for_at_least_a_second() {
        let mut p = fixtures::params();
        p.joint_monitor.model_uncertainty = 0.1;
        let c = Controller::new(fixtures::model(), p, Box::new(crate::HoldContact)).unwrap();
        assert_eq!(c.params().tare_s, UNCERTAIN_MODEL_TARE_S);
    }
}
