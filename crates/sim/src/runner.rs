//! The workcell run: plant, sensors and controller ticked at their rates, records pushed into a
//! sink, ground-truth metrics accumulated (SPEC §1, §6).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use nalgebra::{Matrix3, Vector3};
use visforce_control::vision::guidance::{
    ToolPoint as VisionToolPoint, VisionGuidance, VisionParams,
};
use visforce_control::{
    Controller, ControllerParams, Gains, Guidance as ControlGuidance, KnownPath, Measurement,
    NormalLaw as ControlNormalLaw, OrientationMode as ControlOrientation, TaskState,
    VelocityMethod,
};
use visforce_model::{
    point_bias_acceleration, point_jacobian, puma560, AttachedPoint, Data, JointVector, Model,
    RigidBody, Tool,
};

use crate::camera_rig::CameraRig;
use crate::contact::KelvinVoigt;
use crate::faults::{FaultClock, FaultInjector};
use crate::ik;
use crate::metrics::{Stat, TruePath};
use crate::plant::Plant;
use crate::record::{GainReport, Record, Sink, Summary};
use crate::render::{RenderConfig, ToolGeometry};
use crate::scenario::{
    Guidance, NormalLaw, OrientationMode, Scenario, SurfaceKind, ToolPoint, VelocityEstimator,
};
use crate::sensors::{Encoders, FlangeMotion, FtSensor, FtSensorSpec, ToolInertia};
use crate::surface::{Bump, Cylinder, Plane, Surface, SurfaceShape};
use crate::SimError;

/// The controller's tick, s (SPEC §1: 1 kHz).
pub const CONTROL_DT: f64 = 1e-3;

/// The camera's frame period, s (SPEC §1: 30 Hz).
pub const FRAME_DT: f64 = 1.0 / 30.0;

/// The tool marker in the flange frame (SPEC §1 `t_mark`), m.
pub const MARKER_IN_FLANGE: Vector3<f64> = Vector3::new(0.0, 0.0, 0.05);

/// The stylus of SPEC §1: 0.2 kg at (0, 0, 0.07) m, a thin rod's inertia, tip at (0, 0, 0.15).
pub fn stylus() -> (ToolInertia, Tool) {
    let inertia = ToolInertia {
        mass: 0.2,
        com: Vector3::new(0.0, 0.0, 0.07),
        inertia_com: Matrix3::from_diagonal(&Vector3::new(3.75e-4, 3.75e-4, 1e-5)),
        tip: Vector3::new(0.0, 0.0, 0.15),
    };
    let tool = Tool::new(
        RigidBody {
            mass: inertia.mass,
            com: inertia.com,
            inertia_com: inertia.inertia_com,
        },
        inertia.tip,
    );
    (inertia, tool)
}

/// Tool pointing down: tip frame x along `x_B`, z along `−z_B`.
pub fn tool_down() -> Matrix3<f64> {
    Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)
}

/// The surface of a scenario.
pub fn surface_of(scenario: &Scenario) -> SurfaceShape {
    let s = &scenario.surface;
    let c = Vector3::from(s.center_m);
    match s.kind {
        SurfaceKind::Plane => SurfaceShape::Plane(Plane::tilted(
            Vector3::new(c.x, c.y, s.height_m),
            s.tilt_deg.to_radians(),
            s.tilt_axis_deg.to_radians(),
        )),
        SurfaceKind::Cylinder => SurfaceShape::Cylinder(Cylinder {
            axis_point: c,
            radius: s.radius_m,
        }),
        SurfaceKind::Bump => SurfaceShape::Bump(Bump {
            center_xy: [c.x, c.y],
            base: s.height_m,
            height: s.bump_height_m,
            width: s.bump_width_m,
        }),
    }
}

/// The frames of the workcell: SPEC §4's defaults, with the stylus body a grey close to the
/// table's (a matt, light stylus) so that it hides what is under it without itself reading as a
/// dark path marker.
pub fn render_config() -> RenderConfig {
    RenderConfig {
        tool_level: 125.0,
        ..RenderConfig::default()
    }
}

/// A ready-to-run workcell.
pub struct Simulation {
    scenario: Scenario,
    plant: Plant,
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
    /// Test hook: the plant's state is made NaN after this tick's integration.
    poison_at_tick: Option<u64>,
}

impl std::fmt::Debug for Simulation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Simulation")
            .field("scenario", &self.scenario.name)
            .finish_non_exhaustive()
    }
}

impl Simulation {
    /// Builds the workcell of `scenario`: checks every marker is on the surface and reachable,
    /// solves the start pose, and configures sensors and controller.
    pub fn new(scenario: &Scenario) -> Result<Self, SimError> {
        scenario.validate()?;
        let task = &scenario.task;
        let (tool_inertia, tool) = stylus();
        let model = puma560()
            .with_tool(tool)
            .map_err(visforce_control::ControlError::from)?;
        let surface = surface_of(scenario);

        // Markers on the surface, each reachable with the tool down (continuation from the
        // previous solution, restarts if that fails).
        let mut lifted = Vec::with_capacity(task.markers.len());
        for (index, m) in task.markers.iter().enumerate() {
            let z = surface
                .height_at(m[0], m[1])
                .ok_or(SimError::MarkerOffSurface {
                    index,
                    x: m[0],
                    y: m[1],
                })?;
            lifted.push(Vector3::new(m[0], m[1], z));
        }
        let down = tool_down();
        let mut data = Data::new(&model);
        let mut previous: Option<JointVector> = None;
        for (index, p) in lifted.iter().enumerate() {
            let solution = previous
                .and_then(|seed| ik::solve_from(&model, &mut data, p, &down, &seed))
                .or_else(|| ik::solve(&model, p, &down));
            match solution {
                Some(q) => previous = Some(q),
                None => {
                    return Err(SimError::UnreachableMarker {
                        index,
                        x: p.x,
                        y: p.y,
                        z: p.z,
                    })
                }
            }
        }

        let dir = Vector3::from(task.approach_dir).normalize();
        let start = lifted[0] - dir * task.start_height_m;
        if surface.signed_distance(&start) <= 0.0 {
            return Err(SimError::StartInsideSurface {
                height: task.start_height_m,
                dir: task.approach_dir,
            });
        }
        let range = task.start_height_m + 0.05;
        let reaches = (0..=((range / 5e-4) as usize))
            .any(|k| surface.signed_distance(&(start + dir * (k as f64 * 5e-4))) <= 0.0);
        if !reaches {
            return Err(SimError::SurfaceNotReached {
                dir: task.approach_dir,
                range_m: range,
            });
        }
        let q0 = ik::solve(&model, &start, &down).ok_or(SimError::UnreachableStart {
            start: start.into(),
        })?;

        let guidance = match task.guidance {
            Guidance::KnownPath => ControlGuidance::KnownPath(KnownPath::new(
                &task.markers,
                1e-3,
                task.vmax_m_s,
                task.max_accel_m_s2,
            )?),
            Guidance::Vision => {
                let mut params = VisionParams {
                    marker_in_flange: MARKER_IN_FLANGE,
                    tool_point: match scenario.controller.tool_point {
                        ToolPoint::Tip => VisionToolPoint::Tip,
                        ToolPoint::Paper => VisionToolPoint::Marker,
                    },
                    ..VisionParams::default()
                };
                params.planner.v_min = task.vmin_m_s;
                params.planner.v_max = task.vmax_m_s;
                let vision = VisionGuidance::new(params).map_err(|_| SimError::Unsupported {
                    key: "task.guidance",
                    value: "\"vision\"".into(),
                    reason: "the vision loop could not be set up for the camera",
                })?;
                ControlGuidance::Vision(Box::new(vision))
            }
        };
        let c = &scenario.controller;
        let mut params = ControllerParams::new(
            task.force_n,
            tool_inertia.mass,
            tool_inertia.com,
            tool_inertia.tip,
        );
        params.gains = Gains {
            kp: c.kp,
            kv: c.kv,
            kpo: c.kpo,
            kvo: c.kvo,
            kf: c.kf,
            kdn: c.kdn,
            kpf: c.kpf,
        };
        params.gain_schedule = c.gain_schedule;
        params.force_bandwidth_min = c.force_bandwidth_min;
        params.kpf_max = c.kpf_max;
        params.approach_dir = dir;
        params.approach_speed = task.approach_speed_m_s;
        params.ramp_s = task.ramp_s;
        params.normal_law = match c.normal_law {
            NormalLaw::Projected => ControlNormalLaw::Projected,
            NormalLaw::PaperW => ControlNormalLaw::PaperW,
        };
        params.velocity_method = match c.velocity_estimator {
            VelocityEstimator::Observer => VelocityMethod::Observer,
            VelocityEstimator::FilteredDifference => VelocityMethod::FilteredDifference,
        };
        params.orientation = match c.orientation {
            OrientationMode::Constant => ControlOrientation::Constant,
            OrientationMode::Normal => ControlOrientation::AlignNormal,
        };
        params.ft_range_force = scenario.ft_sensor.saturation_n;
        params.joint_monitor.count_rad = scenario.encoder.resolution_rad;
        params.vision_max_accel = task.max_accel_m_s2;
        params.ft_range_torque = scenario.ft_sensor.saturation_nm;
        let controller = Controller::new(model.clone(), params, guidance)?;

        let f = &scenario.ft_sensor;
        let ft = FtSensor::new(
            FtSensorSpec {
                bias_force: f.bias_n,
                bias_torque: f.bias_nm,
                noise_force: f.noise_n,
                noise_torque: f.torque_noise_nm,
                resolution_force: f.resolution_n,
                saturation_force: f.saturation_n,
                saturation_torque: f.saturation_nm,
            },
            scenario.seed,
        );
        let true_path =
            TruePath::new(&task.markers, &surface).ok_or(SimError::MarkerOffSurface {
                index: 0,
                x: task.markers[0][0],
                y: task.markers[0][1],
            })?;
        Ok(Self {
            scenario: scenario.clone(),
            plant: Plant::new(model.clone(), q0),
            sensor_data: Data::new(&model),
            sensor_model: model,
            tool: tool_inertia,
            law: KelvinVoigt {
                stiffness: scenario.surface.stiffness_n_per_m,
                damping: scenario.surface.damping_ns_per_m,
                friction: scenario.surface.friction,
            },
            surface,
            encoders: Encoders {
                resolution: scenario.encoder.resolution_rad,
            },
            ft,
            controller,
            true_path,
            substeps: (scenario.sim.plant_rate_hz * CONTROL_DT).round() as usize,
            vision: (task.guidance == Guidance::Vision)
                .then(|| CameraRig::new(scenario, &surface, &lifted)),
            poison_at_tick: None,
        })
    }

    /// Test hook (fault injection): after control tick `tick` the plant's state is poisoned
    /// with a NaN, as a diverging integrator would leave it. The run must stop at once with a
    /// "simulator diverged" failure; scenario ranges keep real runs from getting there.
    #[doc(hidden)]
    pub fn poison_plant_after_tick(&mut self, tick: u64) {
        self.poison_at_tick = Some(tick);
    }

    /// Test hook (fault injection): the camera is knocked again `delay_s` after its scripted
    /// move (`camera.move_*`), by the same turn — e.g. during the recovery from the first.
    #[doc(hidden)]
    pub fn move_camera_again(&mut self, delay_s: f64) {
        if let Some(rig) = &mut self.vision {
            rig.camera_mut().move_again(delay_s, &self.scenario.camera);
        }
    }

    /// The controller, to change what a scenario cannot set (tests, tools scripting a run).
    pub fn controller_mut(&mut self) -> &mut Controller {
        &mut self.controller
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

    /// The angle between the controller's camera estimate and the true camera at `t`, deg.
    fn camera_error_deg(&self, t: f64) -> Option<f64> {
        let estimate = self.controller.vision()?.estimate()?;
        let truth = self.vision.as_ref()?.camera().pose_at(t);
        Some(estimate.pose.rotation_error_deg(&truth))
    }

    /// The F/T reading of the current plant state, with `offset` (an injected drift or spike)
    /// added inside the sensor.
    fn read_wrench(&mut self, offset: &nalgebra::Vector6<f64>) -> nalgebra::Vector6<f64> {
        let model = &self.sensor_model;
        let data = &mut self.sensor_data;
        let (q, qd, qdd) = (self.plant.q, self.plant.qd, self.plant.qdd);
        let com = AttachedPoint::on_flange(self.tool.com);
        let j = *point_jacobian(model, data, &q, &com);
        let rotation = *data.base_from_flange().rotation.matrix();
        let tip_jv = {
            let tip = AttachedPoint::on_flange(self.tool.tip);
            let jt = *point_jacobian(model, data, &q, &tip);
            (
                data.base_from_tip.translation.vector,
                jt.fixed_rows::<3>(0) * qd,
            )
        };
        let bias = point_bias_acceleration(model, data, &q, &qd, &com);
        let a = j * qdd + bias;
        let w = j * qd;
        let motion = FlangeMotion {
            rotation,
            com_acceleration: Vector3::new(a[0], a[1], a[2]),
            angular_velocity: Vector3::new(w[3], w[4], w[5]),
            angular_acceleration: Vector3::new(a[3], a[4], a[5]),
        };
        let contact = self.law.evaluate(&self.surface, &tip_jv.0, &tip_jv.1);
        let wrench = FtSensor::true_wrench(&self.tool, &motion, model.gravity(), &contact.force);
        self.ft.read_offset(&wrench, offset)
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
        let lambda_d = self.scenario.task.force_n;
        let log_every = ((1.0 / self.scenario.log.rate_hz) / CONTROL_DT)
            .round()
            .max(1.0) as u64;
        let max_ticks = (self.scenario.sim.max_duration_s / CONTROL_DT).ceil() as u64;
        let mut force = Stat::default();
        let mut path = Stat::default();
        let mut penetration = Stat::default();
        let mut first_contact: Option<f64> = None;
        let mut in_contact = false;
        let mut losses = 0u32;
        let mut lost_time = 0.0;
        let mut hold_time = 0.0;
        let mut sigma_min = f64::INFINITY;
        let mut damped_ticks = 0u64;
        let mut moment_residual: f64 = 0.0;
        let mut ramp_peak: Option<f64> = None;
        let mut ramp_end: Option<f64> = None;
        let mut ramp_seen = false;
        let mut track_time = 0.0;
        let mut done_since: Option<f64> = None;
        let mut failed_since: Option<f64> = None;
        let mut tick_ns = 0.0;
        let mut gains_at_ramp_end: Option<(f64, f64, f64)> = None;
        let mut interrupted = false;
        let mut diverged: Option<String> = None;
        let mut max_residual = [0.0_f64; 6];
        let mut peak_force = 0.0_f64;
        let mut tick: u64 = 0;
        let mut t;
        if let Some(rig) = &mut self.vision {
            let reference = rig.reference_frame();
            let _ = self.controller.set_reference_image(reference);
            sink.frame(-1.0, reference)?;
        }
        let faults = self.scenario.faults.clone();
        let mut clock = FaultClock::new(faults.phase);
        let camera_move_at = self.scenario.camera.move_at_s;
        if let (Some(rig), None) = (&mut self.vision, clock.origin()) {
            rig.camera_mut().set_move_time(f64::INFINITY);
        }
        let surface_config = &self.scenario.surface;
        let (drop_at, drop_m) = (surface_config.drop_at_s, surface_config.drop_m);
        let mut dropped = drop_m == 0.0;
        let mut injector = FaultInjector::new(&faults, self.scenario.seed);
        let base_stiffness = self.law.stiffness;
        let torque_limits = self.controller.params().safety.torque;
        let count = self.scenario.encoder.resolution_rad.max(1e-9);
        let mut stuck_moved: Option<f64> = None;
        let mut saturated_at: Option<f64> = None;
        // This tick's timing: how late the controller runs, and whether it runs at all.
        let (mut late, mut runs) = (0.0, true);
        loop {
            t = tick as f64 * CONTROL_DT;
            self.law.stiffness = base_stiffness * injector.stiffness_factor(&clock, t);
            if !dropped && clock.reached(t, drop_at) {
                // The surface jumps along its normal at the first marker: + away from the tool.
                dropped = true;
                let first = self.true_path.points()[0];
                let n = self.surface.normal(&first);
                self.surface = self.surface.translated(&(-n * drop_m));
                if let Some(path) = TruePath::new(&self.scenario.task.markers, &self.surface) {
                    self.true_path = path;
                }
            }
            if let Some(rig) = self.vision.as_mut() {
                // Deliver the frames that have arrived, then capture the next when it is due.
                while let Some((capture_t, frame)) = rig.arrived(t) {
                    let refused = self.controller.on_frame(frame, capture_t).err();
                    sink.frame(capture_t, frame)?;
                    rig.delivered(refused.as_ref());
                }
            }
            if let Some(rig) = self.vision.as_mut().filter(|rig| rig.due(t)) {
                let (tip_pose, _) = self.plant.tip();
                let rot = *tip_pose.rotation.matrix();
                let tip = tip_pose.translation.vector;
                let flange = tip - rot * self.tool.tip;
                let marker = flange + rot * MARKER_IN_FLANGE;
                // The stylus is drawn from the tip up to the marker, which crowns it: seen from
                // the ceiling the marker is the tool's top (the arm above it is not drawn).
                rig.capture(
                    t,
                    &ToolGeometry {
                        tip,
                        top: marker,
                        marker,
                    },
                    &clock,
                );
            }
            let reading = self.encoders.read(&self.plant.q);
            let offset = injector.ft_offset(&clock, t, CONTROL_DT);
            // Read every tick, delivered or not, so that the noise stream does not depend on
            // the faults.
            let wrench = self.read_wrench(&offset);
            let measurement = Measurement {
                t: t + late,
                q: injector.encoders(&clock, t, CONTROL_DT, &reading),
                wrench: injector.ft_delivers(&clock, t).then_some(wrench),
            };
            if let (Some((joint, frozen)), None) = (injector.stuck(), stuck_moved) {
                if (self.plant.q[joint] - frozen).abs() >= 50.0 * count {
                    stuck_moved = Some(t);
                }
            }
            let started = Instant::now();
            let output = if runs {
                match self.controller.step(&measurement) {
                    Ok(out) => *out,
                    Err(_) => *self.controller.output(),
                }
            } else {
                // A missed tick: the drive holds the last torque.
                *self.controller.output()
            };
            tick_ns += started.elapsed().as_nanos() as f64;
            let applied = injector.actuators(&output.tau, &torque_limits);
            if applied != output.tau {
                saturated_at.get_or_insert(t);
            }
            let telemetry = output.telemetry;
            let state = telemetry.state;
            if clock.origin().is_none() {
                clock.observe(t, state);
                if let (Some(at), Some(rig)) = (clock.time_of(camera_move_at), &mut self.vision) {
                    rig.camera_mut().set_move_time(at);
                }
            }
            sigma_min = sigma_min.min(telemetry.sigma_min);
            if t >= 0.1 && state != TaskState::Failed {
                for (m, r) in max_residual.iter_mut().zip(telemetry.joint_residual.iter()) {
                    *m = m.max(r.abs());
                }
            }
            if telemetry.damped {
                damped_ticks += 1;
            }
            if !matches!(state, TaskState::Tare | TaskState::Approach) {
                moment_residual = moment_residual.max(telemetry.moment_residual);
            }

            // Ground truth at this instant.
            let (tip_pose, tip_v) = self.plant.tip();
            let tip = tip_pose.translation.vector;
            let contact = self.law.evaluate(&self.surface, &tip, &tip_v);
            let lambda_true = contact.normal_force;
            peak_force = peak_force.max(lambda_true);
            if state == TaskState::Ramp && ramp_end.is_none() {
                ramp_peak = Some(ramp_peak.unwrap_or(0.0).max(lambda_true));
            }
            // The first ramp ends when the controller leaves it for anything but a loss
            // (tracking, or the on-surface camera pass, which the force metric includes).
            if ramp_end.is_none()
                && ramp_seen
                && !matches!(state, TaskState::Ramp | TaskState::Lost)
            {
                ramp_end = Some(t);
                gains_at_ramp_end = Some((telemetry.kf, telemetry.kdn, telemetry.kpf));
            }
            ramp_seen |= state == TaskState::Ramp;
            if let Some(end) = ramp_end {
                if t - end <= 0.5 {
                    ramp_peak = Some(ramp_peak.unwrap_or(0.0).max(lambda_true));
                }
            }
            let force_window =
                ramp_end.is_some() && done_since.is_none() && state != TaskState::Failed;
            if force_window {
                force.add(lambda_true - lambda_d);
            }
            let mut path_error = None;
            if state == TaskState::Track {
                let on_surface = self.surface.project(&tip);
                let d = self.true_path.distance(&on_surface);
                path.add(d);
                penetration.add(contact.penetration.max(0.0));
                path_error = Some(d * 1e3);
                track_time += CONTROL_DT;
            }
            if state == TaskState::Lost {
                lost_time += CONTROL_DT;
            }
            if state == TaskState::Hold {
                hold_time += CONTROL_DT;
            }
            let record = Record {
                t,
                state,
                q: self.plant.q,
                tau: output.tau,
                tip,
                tip_desired: telemetry.tip_desired,
                lambda_true,
                lambda_est: telemetry.lambda_est,
                lambda_d: telemetry.lambda_ref,
                n_est: telemetry.normal_est,
                n_true: contact.normal,
                tool_uv: telemetry.tool_pixel,
                target_uv: telemetry.target_pixel,
                sigma_min: telemetry.sigma_min,
                penetration_mm: contact.penetration.max(0.0) * 1e3,
                path_error_mm: path_error,
                k_est: telemetry.stiffness_estimate,
                k_true: self.law.stiffness,
            };
            if tick.is_multiple_of(log_every) {
                sink.record(&record)?;
            }
            if tick.is_multiple_of(100) {
                progress(t);
            }
            match state {
                TaskState::Done => {
                    done_since.get_or_insert(t);
                }
                TaskState::Failed => {
                    failed_since.get_or_insert(t);
                }
                _ => {}
            }
            let stop = done_since.is_some_and(|s| t - s >= 0.25)
                || failed_since.is_some_and(|s| t - s >= 1.0)
                || tick >= max_ticks;
            if interrupt.load(Ordering::Relaxed) {
                interrupted = true;
                break;
            }
            if stop {
                break;
            }
            // The next tick runs `late_next` late: the plant runs on to it with this torque.
            let (late_next, runs_next) = injector.next_tick();
            let plant_dt = (CONTROL_DT + late_next - late) / self.substeps as f64;
            (late, runs) = (late_next, runs_next);
            for _ in 0..self.substeps {
                self.plant
                    .step(&applied, &self.surface, &self.law, plant_dt);
                if self.poison_at_tick == Some(tick) {
                    self.plant.qd[0] = f64::NAN;
                }
                if let Some(why) = self.plant.divergence() {
                    diverged = Some(format!(
                        "simulator diverged at t = {:.3} s: {why}",
                        t + plant_dt
                    ));
                    break;
                }
                let touching = self.plant.contact().normal_force > 0.0;
                if touching && first_contact.is_none() {
                    first_contact = Some(t);
                }
                if first_contact.is_some() && in_contact && !touching {
                    losses += 1;
                }
                in_contact = touching;
            }
            if diverged.is_some() {
                // The run ends here; the log's last row says so, with the last sane state.
                sink.record(&Record {
                    t: t + CONTROL_DT,
                    state: TaskState::Failed,
                    ..record
                })?;
                t += CONTROL_DT;
                break;
            }
            tick += 1;
        }
        progress(t);
        let wall_s = wall.elapsed().as_secs_f64();
        let pct = |x: Option<f64>| x.map(|v| 100.0 * v / lambda_d);
        let final_state = self.controller.state();
        let (kf, kdn, kpf) = gains_at_ramp_end.unwrap_or((
            self.scenario.controller.kf,
            self.scenario.controller.kdn,
            self.scenario.controller.kpf,
        ));
        let c = &self.scenario.controller;
        let path_length: f64 = self
            .true_path
            .points()
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum();
        Ok(Summary {
            scenario: self.scenario.name.clone(),
            seed: self.scenario.seed,
            guidance: self.scenario.task.guidance,
            completed: final_state == TaskState::Done && diverged.is_none(),
            final_state: if diverged.is_some() {
                TaskState::Failed
            } else {
                final_state
            },
            force_rms_n: force.rms(),
            force_rms_pct: pct(force.rms()),
            force_max_pct: pct(force.max()),
            ramp_peak_pct: pct(ramp_peak),
            path_rms_mm: path.rms().map(|v| v * 1e3),
            path_max_mm: path.max().map(|v| v * 1e3),
            contact_losses: losses,
            lost_time_s: lost_time,
            first_contact_s: first_contact,
            camera_angle_error_deg: self.camera_error_deg(t),
            reprojection_rms_px: self
                .controller
                .vision()
                .and_then(|v| v.estimate())
                .map(|e| e.reprojection_rms_px),
            recalibrations: self.controller.vision().map_or(0, |v| v.recalibrations()),
            recalibration_s: hold_time,
            frames_dropped: self.vision.as_ref().map_or(0, |rig| rig.dropped()),
            stiffness_probes: self.controller.output().telemetry.stiffness_probes,
            frames_rejected: self
                .vision
                .as_ref()
                .map(|rig| rig.rejected())
                .unwrap_or_default(),
            penetration_mm: penetration.mean().map(|v| v * 1e3),
            min_jacobian_sigma: sigma_min,
            damped_least_squares_s: damped_ticks as f64 * CONTROL_DT,
            max_moment_residual_nm: moment_residual,
            ft_spikes_rejected: self.controller.output().telemetry.ft_spikes_rejected,
            encoder_glitches: self.controller.output().telemetry.encoder_glitches,
            max_joint_residual_nm: max_residual,
            peak_force_n: peak_force,
            faults_origin_s: clock.origin(),
            failed_at_s: failed_since,
            encoder_stuck_moved_s: stuck_moved,
            actuator_saturated_s: saturated_at,
            mean_speed_mm_s: (final_state == TaskState::Done && track_time > 0.0)
                .then(|| path_length / track_time * 1e3),
            tracking_s: (track_time > 0.0).then_some(track_time),
            control_tick_ns: tick_ns / (tick + 1) as f64,
            duration_s: t,
            wall_s,
            realtime_factor: t / wall_s.max(1e-9),
            interrupted,
            failure_reason: diverged
                .clone()
                .or_else(|| self.controller.failure().map(|r| r.to_string()))
                .or_else(|| {
                    (final_state != TaskState::Done && !interrupted).then(|| {
                        format!(
                            "sim.max_duration_s = {} reached in state {}",
                            self.scenario.sim.max_duration_s,
                            final_state.as_str()
                        )
                    })
                }),
            gains: GainReport {
                kp: c.kp,
                kv: c.kv,
                kpo: c.kpo,
                kvo: c.kvo,
                kf,
                kdn,
                kpf,
                scheduled: c.gain_schedule,
                stiffness_estimate_n_per_m: self.controller.output().telemetry.stiffness_estimate,
            },
        })
    }
}
