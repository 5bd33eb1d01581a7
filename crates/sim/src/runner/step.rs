//! One control tick of the pipeline: the plant on to the tick, the world's scripted changes,
//! the camera rig, the sensors, the controller, the ground truth, the record and the metrics.

use std::time::Instant;

use nalgebra::{Vector3, Vector6};
use visforce_control::{Gains, Measurement, Output, TaskState};
use visforce_model::{
    forward_kinematics, point_bias_from_frames, point_jacobian_from_frames, AttachedPoint,
    JointVector,
};
use visforce_vision::estimate::EstimateResult;

use super::{Simulation, StepOutcome, DONE_LINGER_S, FAILED_LINGER_S};
use crate::camera_rig::stylus_seen;
use crate::faults::{FaultClock, FaultInjector};
use crate::metrics::{Metrics, TickSample, TruePath};
use crate::plant::{Plant, PointMotion};
use crate::record::{Record, Sink};
use crate::scenario::Scenario;
use crate::sensors::{FlangeMotion, FtSensor};
use crate::surface::Surface;
use crate::workcell::CONTROL_DT;
use crate::SimError;

/// Where a run is: the tick, the timing faults, the fault clock and injector, the metrics.
pub(super) struct RunState {
    pub(super) started: bool,
    /// The index of the next control tick, and the time reached, s.
    pub(super) tick: u64,
    pub(super) t: f64,
    /// The last tick's record and the torques the drives apply until the next.
    pub(super) last: Option<(Record, JointVector)>,
    /// How late the next tick runs (s), and whether it runs at all (timing faults).
    pub(super) late: f64,
    pub(super) runs: bool,
    pub(super) clock: FaultClock,
    pub(super) injector: FaultInjector,
    /// Whether the scripted surface drop has happened (or there is none).
    pub(super) dropped: bool,
    pub(super) base_stiffness: f64,
    pub(super) torque_limits: JointVector,
    pub(super) log_every: u64,
    pub(super) max_ticks: u64,
    pub(super) metrics: Metrics,
    pub(super) diverged: Option<String>,
    /// The camera estimate's angle error when the task was done (SPEC §7's camera target
    /// covers every phase up to there: a knock while the arm lingers after it is no task's).
    pub(super) camera_error_at_done: Option<Option<f64>>,
    pub(super) end: Option<StepOutcome>,
    /// The camera estimate being made off the tick, and when it is delivered, s; whether the
    /// run serves the controller's estimate requests (or leaves them to the caller).
    pub(super) estimate_due: Option<(f64, EstimateResult)>,
    pub(super) serve_estimates: bool,
    /// Where the last step's wall time went.
    pub(super) timing: StepTiming,
}

/// The wall time the last [`Simulation::step`] spent in each part, ns; 0 where the part did
/// not run in that step (`visforce bench` takes their medians over a run).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTiming {
    /// The controller's step.
    pub control_ns: f64,
    /// One plant step (the mean of the tick's substeps).
    pub plant_ns: f64,
    /// Rendering one camera frame (painting it: the render, the lens and the camera faults),
    /// on the camera's thread or in place, reported in the step its frame came back.
    pub render_ns: f64,
    /// The perception of one delivered frame: on the camera's thread, or the controller's
    /// `on_frame` (the mean, if several arrived).
    pub perception_ns: f64,
}

/// What the controller did at a tick: on the true joint angles `q`, its output, the torques
/// the drives apply, the time its step took (ns), and how far a stuck encoder is off (rad).
struct Acted {
    q: JointVector,
    output: Output,
    applied: JointVector,
    control_ns: f64,
    stuck_error: Option<f64>,
}

impl RunState {
    /// A run of `scenario` not yet started, on a surface of stiffness `base_stiffness`, by an
    /// arm of `dof` joints.
    pub(super) fn new(scenario: &Scenario, base_stiffness: f64, dof: usize) -> Self {
        let faults = &scenario.faults;
        Self {
            started: false,
            tick: 0,
            t: 0.0,
            last: None,
            late: 0.0,
            runs: true,
            clock: FaultClock::new(faults.phase),
            injector: FaultInjector::new(faults, scenario.seed),
            dropped: scenario.surface.drop_m == 0.0,
            base_stiffness,
            torque_limits: JointVector::zeros(),
            log_every: ((1.0 / scenario.log.rate_hz) / CONTROL_DT).round().max(1.0) as u64,
            max_ticks: (scenario.sim.max_duration_s / CONTROL_DT).ceil() as u64,
            metrics: Metrics::new(scenario).with_dof(dof),
            diverged: None,
            camera_error_at_done: None,
            end: None,
            estimate_due: None,
            serve_estimates: true,
            timing: StepTiming::default(),
        }
    }
}

impl<P: Plant> Simulation<P> {
    /// Advances one control tick: the plant runs on to it under the last tick's torques, then
    /// the world's scripted changes, the camera, the sensors and the controller run at it, and
    /// its record goes to `sink` (every `log.rate_hz`). The first step first shows the sink
    /// the camera's reference frame.
    pub fn step(&mut self, sink: &mut dyn Sink) -> Result<StepOutcome, SimError> {
        if let Some(end) = self.run.end {
            return Ok(end);
        }
        self.run.timing = StepTiming::default();
        if !self.run.started {
            self.start(sink)?;
        } else if self.advance_plant(sink)? {
            self.run.end = Some(StepOutcome::Diverged);
            return Ok(StepOutcome::Diverged);
        }
        let tick = self.run.tick;
        let t = tick as f64 * CONTROL_DT;
        self.run.t = t;
        self.change_world(t);
        self.camera(t, sink)?;
        let acted = self.sense_and_act(t);
        let record = self.truth(t, &acted);
        if tick.is_multiple_of(self.run.log_every) {
            sink.record(&record)?;
        }
        if self.run.camera_error_at_done.is_none() && self.run.metrics.done_since().is_some() {
            self.run.camera_error_at_done = Some(self.camera_error_deg(t));
        }
        let metrics = &self.run.metrics;
        let stop = metrics.done_since().is_some_and(|s| t - s >= DONE_LINGER_S)
            || metrics
                .failed_since()
                .is_some_and(|s| t - s >= FAILED_LINGER_S)
            || tick >= self.run.max_ticks;
        self.run.last = Some((record, acted.applied));
        self.run.tick += 1;
        if stop {
            self.run.end = Some(StepOutcome::Finished);
            return Ok(StepOutcome::Finished);
        }
        Ok(StepOutcome::Running)
    }

    /// The camera rig at `t`: the frames that have arrived go to the controller and the sink,
    /// then the next frame is captured if it is due.
    fn camera(&mut self, t: f64, sink: &mut dyn Sink) -> std::io::Result<()> {
        let Some(rig) = self.vision.as_mut() else {
            return Ok(());
        };
        let controller = &mut self.controller;
        let (mut perceived, mut perception_ns) = (0u32, 0.0);
        rig.deliver(t, |arrival| {
            let started = Instant::now();
            let capture_t = arrival.capture_t;
            let refused = match arrival.perceived {
                // Perceived on the camera's thread: the controller takes the blobs.
                Some(found) => controller.on_perceived(found, capture_t),
                None => controller.on_frame(arrival.image, capture_t),
            }
            .err();
            perception_ns += started.elapsed().as_nanos() as f64;
            perceived += 1;
            sink.frame(capture_t, arrival.image).map(|()| refused)
        })?;
        if perceived > 0 {
            self.run.timing.perception_ns = perception_ns / f64::from(perceived);
        }
        // Perceived on the camera's thread: its time, not the hand-over's.
        if let Some(ns) = rig.take_perceive_ns() {
            self.run.timing.perception_ns = ns;
        }
        if rig.due(t) {
            let (base_from_tip, _) = self.plant.tip();
            let tool = stylus_seen(&base_from_tip);
            rig.capture(t, &tool, &self.run.clock);
        }
        // Painted here or on the rig's thread: the time of the last frame back this tick.
        if let Some(ns) = rig.take_paint_ns() {
            self.run.timing.render_ns = ns;
        }
        Ok(())
    }

    /// The sensors read at `t` (through the injected faults), the controller's step on them
    /// (unless the tick is missed), and the torques the drives apply.
    fn sense_and_act(&mut self, t: f64) -> Acted {
        let q = self.plant.state().q;
        let reading = self.encoders.read(&q);
        let offset = self.run.injector.ft_offset(&self.run.clock, t, CONTROL_DT);
        // Read every tick, delivered or not, so that the noise stream does not depend on
        // the faults.
        let wrench = self.read_wrench(&offset);
        let run = &mut self.run;
        let measurement = Measurement {
            t: t + run.late,
            q: run.injector.encoders(&run.clock, t, CONTROL_DT, &reading),
            wrench: run.injector.ft_delivers(&run.clock, t).then_some(wrench),
        };
        let stuck_error = run
            .injector
            .stuck()
            .map(|(joint, frozen)| (q[joint] - frozen).abs());
        let started = Instant::now();
        let output = if run.runs {
            match self.controller.step(&measurement) {
                Ok(out) => *out,
                Err(_) => *self.controller.output(),
            }
        } else {
            // A missed tick: the drive holds the last torque.
            *self.controller.output()
        };
        let control_ns = started.elapsed().as_nanos() as f64;
        run.timing.control_ns = control_ns;
        // The camera estimate, off the tick: solved now (deterministic), delivered after
        // `controller.estimate_latency_s`, as a worker thread would hand it over.
        let serve = run.serve_estimates;
        if let Some(request) = serve.then(|| self.controller.estimate_request()).flatten() {
            let latency = self.scenario.controller.estimate_latency_s;
            // On every core the run has (the others' in a suite): the run waits for it, and
            // the result is the same on any number.
            let threads = if crate::camera_rig::cores_taken() {
                1
            } else {
                std::thread::available_parallelism().map_or(1, |n| n.get())
            };
            run.estimate_due = Some((t + latency, request.solve_on(threads)));
        }
        if run
            .estimate_due
            .as_ref()
            .is_some_and(|(due, _)| t + 1e-9 >= *due)
        {
            if let Some((_, result)) = run.estimate_due.take() {
                self.controller.install_estimate(result);
            }
        }
        let applied = run.injector.actuators(&output.tau, &run.torque_limits);
        if run.clock.origin().is_none() {
            run.clock.observe(t, output.telemetry.state);
            let at = run.clock.time_of(self.scenario.camera.move_at_s);
            if let (Some(at), Some(rig)) = (at, &mut self.vision) {
                rig.camera_mut().set_move_time(at);
            }
        }
        Acted {
            q,
            output,
            applied,
            control_ns,
            stuck_error,
        }
    }

    /// The ground truth at `t` after the controller `acted`: the tick's record, also handed to
    /// the metrics with what the record rounds.
    fn truth(&mut self, t: f64, acted: &Acted) -> Record {
        let (output, telemetry) = (&acted.output, &acted.output.telemetry);
        let state = telemetry.state;
        let (tip_pose, tip_v) = self.plant.tip();
        let tip = tip_pose.translation.vector;
        let contact = self
            .plant
            .contact_at(&self.surface, &self.law, &tip, &tip_v);
        let path_error = (state == TaskState::Track)
            .then(|| self.true_path.distance(&self.surface.project(&tip)));
        self.run.metrics.tick(&TickSample {
            t,
            state,
            lambda_true: contact.normal_force,
            path_error_m: path_error,
            penetration_m: contact.penetration.max(0.0),
            sigma_min: telemetry.sigma_min,
            damped: telemetry.damped,
            moment_residual: telemetry.moment_residual,
            joint_residual: telemetry.joint_residual,
            gains: Gains {
                kf: telemetry.kf,
                kdn: telemetry.kdn,
                kpf: telemetry.kpf,
                ..self.controller.params().gains
            },
            control_ns: acted.control_ns,
            actuator_saturated: acted.applied != output.tau,
            encoder_stuck_error_rad: acted.stuck_error,
        });
        Record {
            t,
            state,
            q: acted.q,
            tau: output.tau,
            tip,
            tip_desired: telemetry.tip_desired,
            lambda_true: contact.normal_force,
            lambda_est: telemetry.lambda_est,
            lambda_d: telemetry.lambda_ref,
            n_est: telemetry.normal_est,
            n_true: contact.normal,
            tool_uv: telemetry.tool_pixel,
            target_uv: telemetry.target_pixel,
            sigma_min: telemetry.sigma_min,
            penetration_mm: contact.penetration.max(0.0) * 1e3,
            path_error_mm: path_error.map(|d| d * 1e3),
            k_est: telemetry.stiffness_estimate,
            k_true: self.law.stiffness,
        }
    }

    /// Before the first tick: the limits the drives enforce, the camera's reference frame
    /// (taken before the arm covers the markers) to the sink and the controller, and the
    /// camera move held off while its phase is not known. A reference frame the controller
    /// makes no marker map of ends the run before it starts ([`SimError::ReferenceImage`]);
    /// the sink has seen the frame.
    fn start(&mut self, sink: &mut dyn Sink) -> Result<(), SimError> {
        self.run.started = true;
        self.run.torque_limits = self.controller.params().safety.torque;
        if let Some(rig) = &mut self.vision {
            let reference = rig.reference_frame();
            sink.reference_frame(reference)?;
            if let Err(cause) = self.controller.set_reference_image(reference) {
                return Err(SimError::ReferenceImage {
                    markers: self.scenario.task.markers.len(),
                    cause,
                });
            }
            if self.run.clock.origin().is_none() {
                rig.camera_mut().set_move_time(f64::INFINITY);
            }
        }
        Ok(())
    }

    /// Runs the plant on from the last tick to the next under the last tick's torques, in
    /// `sim.plant_rate_hz` steps (the next tick `late` by the timing faults). `true` if it
    /// diverged: the run ends, with a last record saying so.
    fn advance_plant(&mut self, sink: &mut dyn Sink) -> Result<bool, SimError> {
        let run = &mut self.run;
        let Some((record, applied)) = run.last else {
            return Ok(false);
        };
        let (t, last_tick) = (run.t, run.tick - 1);
        // The next tick runs `late_next` late: the plant runs on to it with this torque.
        let (late_next, runs_next) = run.injector.next_tick();
        let plant_dt = (CONTROL_DT + late_next - run.late) / self.substeps as f64;
        (run.late, run.runs) = (late_next, runs_next);
        let started = Instant::now();
        for _ in 0..self.substeps {
            self.plant
                .step(&applied, &self.surface, &self.law, plant_dt);
            if self.poison_at_tick == Some(last_tick) {
                self.plant.poison();
            }
            if let Some(why) = self.plant.divergence() {
                run.diverged = Some(format!(
                    "simulator diverged at t = {:.3} s: {why}",
                    t + plant_dt
                ));
                break;
            }
            run.metrics
                .contact(t, self.plant.contact().normal_force > 0.0);
        }
        run.timing.plant_ns = started.elapsed().as_nanos() as f64 / self.substeps as f64;
        if run.diverged.is_none() {
            return Ok(false);
        }
        // The run ends here; the log's last row says so, with the last sane state.
        run.t = t + CONTROL_DT;
        sink.record(&Record {
            t: run.t,
            state: TaskState::Failed,
            ..record
        })?;
        Ok(true)
    }

    /// The world's scripted changes at `t`: the surface's stiffness (`faults.stiffness_*`)
    /// and its drop (`surface.drop_*`).
    fn change_world(&mut self, t: f64) {
        let run = &mut self.run;
        self.law.stiffness = run.base_stiffness * run.injector.stiffness_factor(&run.clock, t);
        if !run.dropped && run.clock.reached(t, self.scenario.surface.drop_at_s) {
            // The surface jumps along its normal at the first marker: + away from the tool.
            run.dropped = true;
            let first = self.true_path.points()[0];
            let n = self.surface.normal(&first);
            let shift = -n * self.scenario.surface.drop_m;
            self.surface = self.surface.translated(&shift);
            // The markers are painted on it: the camera sees them move too.
            if let Some(rig) = &mut self.vision {
                rig.move_surface(shift);
            }
            if let Some(path) = TruePath::new(&self.scenario.task.markers, &self.surface) {
                self.true_path = path;
            }
        }
    }

    /// The F/T reading of the current plant state, with `offset` (an injected drift or spike)
    /// added inside the sensor.
    fn read_wrench(&mut self, offset: &Vector6<f64>) -> Vector6<f64> {
        if let Some(wrench) = self.plant.ft_wrench() {
            return self.ft.read_offset(&wrench, offset);
        }
        let state = self.plant.state();
        let (q, qd, qdd) = (state.q, state.qd, state.qdd);
        // The tip as the plant has it (its kinematics are shared with its next step), the
        // centre of mass from the plant's frames when it offers them.
        let (tip_pose, tip_v) = self.plant.tip();
        let tip_jv = (tip_pose.translation.vector, tip_v);
        let PointMotion {
            jacobian: j,
            bias,
            flange_rotation: rotation,
        } = match self.plant.flange_point_motion(&self.tool.com) {
            Some(motion) => motion,
            None => {
                let (model, data) = (&self.sensor_model, &mut self.sensor_data);
                forward_kinematics(model, data, &q);
                let com = AttachedPoint::on_flange(model, self.tool.com);
                PointMotion {
                    jacobian: *point_jacobian_from_frames(model, data, &com),
                    bias: point_bias_from_frames(model, data, &qd, &com),
                    flange_rotation: *data.base_from_flange().rotation.matrix(),
                }
            }
        };
        let a = j * qdd + bias;
        let w = j * qd;
        let motion = FlangeMotion {
            rotation,
            com_acceleration: Vector3::new(a[0], a[1], a[2]),
            angular_velocity: Vector3::new(w[3], w[4], w[5]),
            angular_acceleration: Vector3::new(a[3], a[4], a[5]),
        };
        let contact = self
            .plant
            .contact_at(&self.surface, &self.law, &tip_jv.0, &tip_jv.1);
        let gravity = self.sensor_model.gravity();
        let wrench = FtSensor::true_wrench(&self.tool, &motion, gravity, &contact.force);
        self.ft.read_offset(&wrench, offset)
    }
}
