//! A scenario mapped onto the workcell (SPEC §1, §5; its facts in [`crate::workcell`]): the arm,
//! the markers lifted onto the surface and checked reachable, the start pose, the controller's
//! parameters and guidance, and the sensors.

use nalgebra::Vector3;
use visforce_control::{
    Controller, ControllerParams, Guidance as ControlGuidance, KnownPath, PathGuidance,
};
use visforce_model::{ik, Data, JointVector, Model};
use visforce_vision::guidance::{VisionGuidance, VisionParams};

use crate::arm::Arm;
use crate::metrics::TruePath;
use crate::scenario::{Guidance, Scenario, TaskConfig};
use crate::sensors::{FtSensor, FtSensorSpec, ToolInertia};
use crate::surface::{Surface, SurfaceShape};
use crate::workcell::{surface_of, tool_down, MARKER_FROM_TIP};
use crate::SimError;

/// Everything a run starts from, built from a scenario.
pub(super) struct Workcell {
    /// The arm with its tool (hand and stylus): the plant's model.
    pub model: Model,
    pub tool: ToolInertia,
    pub surface: SurfaceShape,
    /// The markers on the surface.
    pub lifted: Vec<Vector3<f64>>,
    /// The start pose: the tip `task.start_height_m` back along the approach from the first
    /// marker, tool down.
    pub q0: JointVector,
    pub controller: Controller,
    pub ft: FtSensor,
    pub true_path: TruePath,
}

/// Builds the workcell of `scenario`: builds the arm of `[robot]`, checks every marker is on the surface and reachable,
/// solves the start pose, and configures sensors and controller.
pub(super) fn workcell(scenario: &Scenario) -> Result<Workcell, SimError> {
    scenario.validate()?;
    let task = &scenario.task;
    let Arm {
        model,
        tool: tool_inertia,
        home,
        search,
    } = Arm::of(&scenario.robot)?;
    let surface = surface_of(scenario);
    let lifted = lift_markers(task, &surface)?;
    check_reachable(&model, &lifted, home.as_ref(), search)?;
    let q0 = start_pose(task, &surface, &model, &lifted, home.as_ref(), search)?;
    let guidance = guidance_of(scenario, &tool_inertia)?;
    let mut params = controller_params(scenario, &tool_inertia);
    params.safety = visforce_control::SafetyLimits::for_model(&model);
    // The controller's own copy of the arm, off by `model_mass_scale` if asked (the plant
    // keeps the true one).
    let believed = match scenario.controller.model_mass_scale {
        1.0 => model.clone(),
        scale => model
            .clone()
            .with_link_masses_scaled(scale)
            .map_err(visforce_control::ControlError::from)?,
    };
    let controller = match guidance {
        Guided::Path(guidance) => Controller::new(believed, params, guidance)?,
        Guided::Camera(camera) => Controller::with_camera(believed, params, *camera)?,
    };
    let ft = ft_sensor_of(scenario);
    let true_path = TruePath::new(&task.markers, &surface).ok_or(SimError::MarkerOffSurface {
        index: 0,
        x: task.markers[0][0],
        y: task.markers[0][1],
    })?;
    Ok(Workcell {
        model,
        tool: tool_inertia,
        surface,
        lifted,
        q0,
        controller,
        ft,
        true_path,
    })
}

/// The markers lifted vertically onto the surface.
fn lift_markers(task: &TaskConfig, surface: &SurfaceShape) -> Result<Vec<Vector3<f64>>, SimError> {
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
    Ok(lifted)
}

/// Every marker reachable with the tool down (continuation from the previous solution,
/// restarts if that fails).
fn check_reachable(
    model: &Model,
    lifted: &[Vector3<f64>],
    home: Option<&JointVector>,
    search: ik::Preference,
) -> Result<(), SimError> {
    let down = tool_down();
    let mut data = Data::new(model);
    let mut previous: Option<JointVector> = home.copied();
    for (index, p) in lifted.iter().enumerate() {
        let solution = previous
            .and_then(|seed| ik::solve_from(model, &mut data, p, &down, &seed))
            .or_else(|| ik::solve_preferring(model, p, &down, search));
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
    Ok(())
}

/// The start pose, `task.start_height_m` back from the first marker along the approach, tool
/// down; the approach from it must meet the surface within 5 cm past the marker.
fn start_pose(
    task: &TaskConfig,
    surface: &SurfaceShape,
    model: &Model,
    lifted: &[Vector3<f64>],
    home: Option<&JointVector>,
    search: ik::Preference,
) -> Result<JointVector, SimError> {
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
    home.and_then(|seed| ik::solve_from(model, &mut Data::new(model), &start, &tool_down(), seed))
        .or_else(|| ik::solve_preferring(model, &start, &tool_down(), search))
        .ok_or(SimError::UnreachableStart {
            start: start.into(),
        })
}

/// What guides the controller: a known path, or the camera loop (SPEC §4).
enum Guided {
    Path(Box<dyn ControlGuidance>),
    Camera(Box<VisionGuidance>),
}

/// The controller's motion reference: the known path, or the vision loop (SPEC §4).
fn guidance_of(scenario: &Scenario, tool: &ToolInertia) -> Result<Guided, SimError> {
    let task = &scenario.task;
    Ok(match task.guidance {
        Guidance::KnownPath => Guided::Path(Box::new(PathGuidance::new(KnownPath::new(
            &task.markers,
            1e-3,
            task.vmax_m_s,
            task.max_accel_m_s2,
        )?))),
        Guidance::Vision => {
            let mut params = VisionParams {
                marker_in_flange: tool.tip - MARKER_FROM_TIP,
                tool_point: scenario.controller.tool_point,
                ..VisionParams::default()
            };
            params.planner.v_min = task.vmin_m_s;
            params.planner.v_max = task.vmax_m_s;
            let vision = VisionGuidance::new(params).map_err(|_| SimError::Unsupported {
                key: "task.guidance",
                value: "\"vision\"".into(),
                reason: "the vision loop could not be set up for the camera",
            })?;
            Guided::Camera(Box::new(vision))
        }
    })
}

/// The controller's parameters: the task, the `[controller]` gains and options, the sensor
/// ranges and the tool's mass properties.
fn controller_params(scenario: &Scenario, tool: &ToolInertia) -> ControllerParams {
    let (task, c) = (&scenario.task, &scenario.controller);
    let mut params = ControllerParams::new(task.force_n, tool.mass, tool.com, tool.tip);
    params.gains = c.gains;
    params.gain_schedule = c.gain_schedule;
    params.force_bandwidth_min = c.force_bandwidth_min;
    params.kpf_max = c.kpf_max;
    params.sensing.normal_lead = c.normal_lead_s;
    params.approach_dir = Vector3::from(task.approach_dir).normalize();
    params.approach_speed = task.approach_speed_m_s;
    params.ramp_s = task.ramp_s;
    params.ramp_slide.distance_m = task.ramp_slide_m;
    params.contact_fraction = task.contact_fraction;
    params.friction_compensation = c.friction_compensation;
    params.normal_law = c.normal_law;
    params.velocity_method = c.velocity_estimator;
    params.orientation = c.orientation;
    params.ft_range_force = scenario.ft_sensor.saturation_n;
    params.joint_monitor.count_rad = scenario.encoder.resolution_rad;
    params.joint_monitor.model_uncertainty = c.model_uncertainty;
    params.vision_max_accel = task.max_accel_m_s2;
    params.ft_range_torque = scenario.ft_sensor.saturation_nm;
    params
}

/// The F/T sensor of `[ft_sensor]`, seeded by the scenario.
fn ft_sensor_of(scenario: &Scenario) -> FtSensor {
    let f = &scenario.ft_sensor;
    FtSensor::new(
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
    )
}
