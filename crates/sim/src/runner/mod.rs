//! The workcell run as a pipeline (SPEC §1, §6): [`Simulation::step`] advances one control
//! tick — the plant on to the tick under the last torques, the world's scripted changes, the
//! camera rig, the sensors, the controller, the ground truth — pushes its record into a sink and
//! hands the tick to the metrics; [`Simulation::run`] loops over it.

mod setup;
mod step;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::Vector3;
use visforce_control::Controller;
use visforce_model::{Data, JointVector, Model};

pub use step::StepTiming;

use crate::camera_rig::CameraRig;
use crate::contact::KelvinVoigt;
use crate::engine::{check_engine, engine_plant, EnginePlant};
use crate::metrics::{RunEnd, TruePath};
use crate::plant::{Plant, RigidBodyPlant};
use crate::record::{Sink, Summary};
use crate::scenario::{Guidance, Scenario};
use crate::sensors::{Encoders, FtSensor, ToolInertia};
use crate::surface::SurfaceShape;
use crate::workcell::{contact_law_of, CONTROL_DT};
use crate::SimError;
use step::RunState;

/// How long a run goes on once the task is `Done`, s: the tool pressing at the path's end,
/// so that the log shows it settled there.
pub const DONE_LINGER_S: f64 = 0.25;

/// How long a run goes on once the task has `Failed`, s: long enough for the whole safe stop
/// (the force ramp-down and the retract, 0.5 s each at most; SPEC §3) to show in the log and
/// its metrics.
pub const FAILED_LINGER_S: f64 = 1.0;

// The whole safe stop fits in a failed run's linger (checked when compiling).
const _: () = assert!(
    FAILED_LINGER_S
        >= visforce_control::safe_stop::FORCE_RAMP_S + visforce_control::safe_stop::RETRACT_S
);

/// What a [`Simulation::step`] did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepOutcome {
    /// A control tick ran; the run goes on.
    Running,
    /// A control tick ran and ended the run: `Done` for [`DONE_LINGER_S`], `Failed` for
    /// [`FAILED_LINGER_S`], or
    /// `sim.max_duration_s` reached. Further steps do nothing.
    Finished,
    /// The plant diverged on its way to the tick: the run failed, the log's last row says so
    /// (with the last sane state). Further steps do nothing.
    Diverged,
}

/// A ready-to-run workcell, the plant behind [`Plant`] (by default the one `sim.engine`
/// names, [`EnginePlant`]).
pub struct Simulation<P: Plant = EnginePlant> {
    scenario: Scenario,
    plant: P,
    sensor_model: Model,
    sensor_data: Data,
    tool: ToolInertia,
    surface: SurfaceShape,
    law: KelvinVoigt,
    encoders: Encoders,
    ft: FtSensor,
    controller: Controller,
    true_path: TruePath,
    substeps: usize,
    vision: Option<CameraRig>,
    /// The markers on the surface (the camera rig's, kept to rebuild it).
    lifted: Vec<Vector3<f64>>,
    /// Test hook: the plant's state is made NaN after this tick's integration.
    poison_at_tick: Option<u64>,
    run: RunState,
}

impl<P: Plant> std::fmt::Debug for Simulation<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("scenario", &self.scenario.name)
            .finish_non_exhaustive()
    }
}

impl Simulation {
    /// Builds the workcell of `scenario` with the plant of `sim.engine`: checks the engine can
    /// run it and every marker is on the surface and reachable, solves the start pose, and
    /// configures sensors and controller.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        check_engine(scenario)?;
        Self::try_with_plant(scenario, |model, q| engine_plant(scenario, model, q))
    }
}

impl Simulation<RigidBodyPlant> {
    /// As [`Simulation::new`] with the built-in plant whatever `sim.engine` says.
    pub fn builtin(scenario: &Scenario) -> Result<Self, SimError> {
        Self::with_plant(scenario, RigidBodyPlant::new)
    }
}

impl<P: Plant> Simulation<P> {
    /// As [`Simulation::new`], the plant made by `plant` from the arm's model (with the
    /// stylus) and the start pose.
    pub fn with_plant(
        scenario: &Scenario,
        plant: impl FnOnce(Model, JointVector) -> P,
    ) -> Result<Self, SimError> {
        Self::try_with_plant(scenario, |model, q| Ok(plant(model, q)))
    }

    /// As [`Self::with_plant`], for a plant that may fail to build.
    pub fn try_with_plant(
        scenario: &Scenario,
        plant: impl FnOnce(Model, JointVector) -> Result<P, SimError>,
    ) -> Result<Self, SimError> {
        let cell = setup::workcell(scenario)?;
        let law = contact_law_of(scenario);
        let run = RunState::new(scenario, law.stiffness, cell.model.dof());
        // The frames are perceived beside the control loop by a copy of the controller's
        // perception (the controller gets their blobs).
        let vision = (scenario.task.guidance == Guidance::Vision).then(|| {
            let perception = cell.controller.perception().cloned();
            CameraRig::new(scenario, &cell.surface, &cell.lifted, perception)
        });
        Ok(Self {
            scenario: scenario.clone(),
            plant: plant(cell.model.clone(), cell.q0)?,
            sensor_data: Data::new(&cell.model),
            sensor_model: cell.model,
            tool: cell.tool,
            law,
            encoders: Encoders {
                resolution: scenario.encoder.resolution_rad,
            },
            ft: cell.ft,
            controller: cell.controller,
            true_path: cell.true_path,
            substeps: (scenario.sim.plant_rate_hz * CONTROL_DT).round() as usize,
            vision,
            lifted: cell.lifted,
            surface: cell.surface,
            poison_at_tick: None,
            run,
        })
    }

    /// Test hook (fault injection): after control tick `tick` the plant's state is poisoned
    /// with a NaN, as a diverging integrator would leave it. The run must stop at once with a
    /// "simulator diverged" failure; scenario ranges keep real runs from getting there.
    #[doc(hidden)]
    pub fn poison_plant_after_tick(&mut self, tick: u64) {
        self.poison_at_tick = Some(tick);
    }

    /// Test hook: before the first step, rebuilds the camera rig with its frames painted on a
    /// thread of their own or in place (`threaded`), and perceived there or by the controller
    /// (`perceive_on_rig`) — every way gives the same run.
    #[doc(hidden)]
    pub fn set_camera_mode(&mut self, threaded: bool, perceive_on_rig: bool) {
        if self.vision.is_none() || self.run.started {
            return;
        }
        let perception = self
            .controller
            .perception()
            .cloned()
            .filter(|_| perceive_on_rig);
        self.vision = Some(CameraRig::with_painting_thread(
            &self.scenario,
            &self.surface,
            &self.lifted,
            perception,
            threaded,
        ));
    }

    /// Test hook (fault injection): the camera is knocked again `delay_s` after its scripted
    /// move (`camera.move_*`), by the same turn — e.g. during the recovery from the first.
    #[doc(hidden)]
    pub fn move_camera_again(&mut self, delay_s: f64) {
        if let Some(rig) = &mut self.vision {
            rig.camera_mut().move_again(delay_s, &self.scenario.camera);
        }
    }

    /// Where the last [`Self::step`] spent its wall time (control, plant, render, perception).
    pub fn last_timing(&self) -> StepTiming {
        self.run.timing
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The plant's model of the arm (with its tool): the true arm the controller drives.
    pub fn plant_model(&self) -> &Model {
        &self.sensor_model
    }

    /// The controller, to change what a scenario cannot set (tests, tools scripting a run).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
    }

    /// Whether the run serves the controller's camera-estimate requests (the default: solved at
    /// once, installed `controller.estimate_latency_s` later). Off, the caller serves them
    /// between steps through [`Self::controller_mut`] — as a worker thread would on a robot.
    pub fn serve_estimates(&mut self, on: bool) {
        self.run.serve_estimates = on;
    }

    /// Number of joints of the simulated arm.
    pub fn dof(&self) -> usize {
        self.sensor_model.dof()
    }

    /// The scenario being run.
    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The undeformed surface (for plots).
    pub fn surface(&self) -> &SurfaceShape {
        &self.surface
    }

    /// The true path samples (for plots).
    pub fn true_path(&self) -> &[Vector3<f64>] {
        self.true_path.points()
    }

    /// The time reached, s: the last control tick's.
    pub fn time(&self) -> f64 {
        self.run.t
    }

    /// Runs to completion, failure, `sim.max_duration_s` or `interrupt`. `progress` is called
    /// every 0.1 s of simulated time with the time reached.
    pub fn run(
        &mut self,
        sink: &mut dyn Sink,
        progress: &mut dyn FnMut(f64),
        interrupt: &AtomicBool,
    ) -> Result<Summary, SimError> {
        let wall = Instant::now();
        let mut interrupted = false;
        loop {
            let outcome = self.step(sink)?;
            if outcome == StepOutcome::Diverged {
                break;
            }
            if (self.run.tick - 1).is_multiple_of(100) {
                progress(self.run.t);
            }
            if interrupt.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            if outcome == StepOutcome::Finished {
                break;
            }
        }
        progress(self.run.t);
        Ok(self.summary(wall.elapsed().as_secs_f64(), interrupted))
    }

    /// The angle between the controller's camera estimate and the true camera at `t`, deg.
    pub(super) fn camera_error_deg(&self, t: f64) -> Option<f64> {
        let estimate = self.controller.vision()?.estimate()?;
        let truth = self.vision.as_ref()?.camera().pose_at(t);
        Some(estimate.pose.rotation_error_deg(&truth))
    }

    /// The summary of the run so far (SPEC §6), `wall_s` of wall time taken (what
    /// [`Self::run`] returns; for a run stepped by hand).
    pub fn summary(&self, wall_s: f64, interrupted: bool) -> Summary {
        let t = self.run.t;
        let vision = self.controller.vision();
        let telemetry = &self.controller.output().telemetry;
        let mut summary = self.run.metrics.finish(RunEnd {
            duration_s: t,
            wall_s,
            interrupted,
            diverged: self.run.diverged.clone(),
            final_state: self.controller.state(),
            controller_failure: self.controller.failure().map(|r| r.to_string()),
            stiffness_probes: telemetry.stiffness_probes,
            ft_spikes_rejected: telemetry.ft_spikes_rejected,
            encoder_glitches: telemetry.encoder_glitches,
            stiffness_estimate: telemetry.stiffness_estimate,
            camera_angle_error_deg: self
                .run
                .camera_error_at_done
                .unwrap_or_else(|| self.camera_error_deg(t)),
            reprojection_rms_px: vision
                .and_then(|v| v.estimate())
                .map(|e| e.reprojection_rms_px),
            recalibrations: vision.map_or(0, |v| v.recalibrations()),
            frames_dropped: self.vision.as_ref().map_or(0, |rig| rig.dropped()),
            frames_rejected: self
                .vision
                .as_ref()
                .map(|rig| rig.rejected())
                .unwrap_or_default(),
            faults_origin_s: self.run.clock.origin(),
            path_length_m: self
                .true_path
                .points()
                .windows(2)
                .map(|w| (w[1] - w[0]).norm())
                .sum(),
        });
        summary.plant_notes = self.plant.notes();
        summary
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::IsometryMatrix3;
    use visforce_control::TaskState;
    use visforce_vision::GreyImage;

    use super::*;
    use crate::contact::ContactState;
    use crate::plant::JointState;
    use crate::record::Record;

    /// Keeps the records and counts the frames, the reference image among them.
    #[derive(Default)]
    struct Collect {
        records: Vec<Record>,
        frames: usize,
    }

    impl Sink for Collect {
        fn record(&mut self, record: &Record) -> std::io::Result<()> {
            self.records.push(*record);
            Ok(())
        }
        fn frame(&mut self, _capture_t: f64, _image: &GreyImage) -> std::io::Result<()> {
            self.frames += 1;
            Ok(())
        }
        fn reference_frame(&mut self, _image: &GreyImage) -> std::io::Result<()> {
            self.frames += 1;
            Ok(())
        }
    }

    /// `flat` with the camera loop, cut to 0.4 s.
    fn short(overrides: &[&str]) -> Scenario {
        let mut scenario = Scenario::builtin("flat").unwrap();
        scenario.set("sim.max_duration_s=0.4").unwrap();
        for o in overrides {
            scenario.set(o).unwrap();
        }
        scenario
    }

    /// The engine check of `engine.rs` runs before anything is built.
    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn a_build_without_mujoco_refuses_a_mujoco_scenario() {
        assert!(Simulation::new(&short(&["sim.engine=mujoco"])).is_err());
    }

    fn run_all<P: Plant>(sim: &mut Simulation<P>) -> (Summary, Collect) {
        let mut sink = Collect::default();
        let summary = sim
            .run(&mut sink, &mut |_| {}, &AtomicBool::new(false))
            .unwrap();
        (summary, sink)
    }

    #[test]
    fn a_reference_image_without_the_markers_ends_the_run_before_its_first_tick() {
        use visforce_vision::perception::PerceptionError;
        use visforce_vision::VisionError;
        // The camera looks away from the path: its reference image shows no marker.
        let scenario = short(&["camera.target_m=[1.5, 1, 0.2]"]);
        let mut sim = Simulation::new(&scenario).unwrap();
        let mut sink = Collect::default();
        let error = sim.step(&mut sink).unwrap_err();
        let SimError::ReferenceImage { markers, cause } = &error else {
            panic!("{error}");
        };
        assert_eq!(*markers, scenario.task.markers.len());
        assert_eq!(
            *cause,
            VisionError::Perception(PerceptionError::TooFewMarkers {
                found: 0,
                required: 2
            })
        );
        assert!(error.is_input_error());
        assert!(
            error.to_string().contains("0 path marker(s) found"),
            "{error}"
        );
        // The sink saw the reference image, and nothing else.
        assert_eq!((sink.frames, sink.records.len()), (1, 0));
    }

    #[test]
    fn stepping_by_hand_logs_what_run_logs_and_a_finished_run_stays_finished() {
        let scenario = short(&[]);
        let (expected, by_run) = run_all(&mut Simulation::new(&scenario).unwrap());
        let mut sim = Simulation::new(&scenario).unwrap();
        let mut sink = Collect::default();
        let mut steps = 0;
        while sim.step(&mut sink).unwrap() == StepOutcome::Running {
            steps += 1;
        }
        assert_eq!(steps, 400, "ticks 0 to 399 run on, tick 400 ends the run");
        assert_eq!(sink.records, by_run.records);
        assert_eq!(sink.frames, by_run.frames);
        assert!(sink.frames >= 12, "{} frames", sink.frames);
        let (t, logged) = (sim.time(), sink.records.len());
        assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Finished);
        assert_eq!((sim.time(), sink.records.len()), (t, logged));
        let summary = sim.summary(expected.wall_s, false);
        assert_eq!(
            Summary {
                control_tick_ns: 0.0,
                realtime_factor: 0.0,
                ..summary
            },
            Summary {
                control_tick_ns: 0.0,
                realtime_factor: 0.0,
                ..expected
            }
        );
    }

    /// The built-in plant behind a wrapper that counts its steps.
    struct Counting(RigidBodyPlant, usize);

    impl Plant for Counting {
        fn state(&self) -> JointState {
            self.0.state()
        }
        fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
            self.0.tip()
        }
        fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64) {
            self.1 += 1;
            self.0.step(tau, surface, law, dt);
        }
        fn contact(&self) -> &ContactState {
            self.0.contact()
        }
        fn divergence(&self) -> Option<String> {
            self.0.divergence()
        }
        fn poison(&mut self) {
            self.0.poison();
        }
    }

    #[test]
    fn another_plant_stands_in_through_the_trait() {
        // `Counting` offers no flange point motion: the runner computes the F/T model's
        // kinematics from its own model, and must get what the built-in plant's shared frames
        // give, on every arm.
        for robot in ["puma560", "ur5", "panda"] {
            let model = format!("robot.model={robot}");
            let scenario = short(&["task.guidance=known_path", &model]);
            let (_, builtin) = run_all(&mut Simulation::new(&scenario).unwrap());
            let mut sim =
                Simulation::with_plant(&scenario, |m, q| Counting(RigidBodyPlant::new(m, q), 0))
                    .unwrap();
            let (summary, counted) = run_all(&mut sim);
            assert_eq!(counted.records, builtin.records, "{robot}");
            let substeps = (scenario.sim.plant_rate_hz * CONTROL_DT).round() as usize;
            // 401 ticks, the plant run on between each two.
            assert_eq!(sim.plant.1, 400 * substeps);
            assert_eq!(summary.duration_s, 0.4);
        }
    }

    #[test]
    fn a_diverged_plant_ends_the_run_before_the_next_tick() {
        let scenario = short(&["task.guidance=known_path", "log.rate_hz=1000"]);
        let mut sim = Simulation::new(&scenario).unwrap();
        sim.poison_plant_after_tick(5);
        let mut sink = Collect::default();
        for _ in 0..=5 {
            assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Running);
        }
        assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Diverged);
        assert_eq!(sim.step(&mut sink).unwrap(), StepOutcome::Diverged);
        let last = sink.records.last().unwrap();
        assert_eq!(sink.records.len(), 7);
        assert_eq!(
            (last.t, last.state),
            (0.005 + CONTROL_DT, TaskState::Failed)
        );
        assert_eq!(last.q, sink.records[5].q, "the last sane state");
        let summary = sim.summary(1.0, false);
        assert_eq!(summary.final_state, TaskState::Failed);
        assert!(summary
            .failure_reason
            .unwrap()
            .starts_with("simulator diverged at t = 0.005"));
    }
}
