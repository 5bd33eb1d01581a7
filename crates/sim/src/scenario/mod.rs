//! Scenario configuration of the workcell (SPEC §5): the surface, camera, sensors, task,
//! controller options and run settings, read from TOML.
//!
//! Every section has SPEC defaults, so a scenario file gives only what differs. The four
//! built-in scenarios (`flat`, `sloped`, `curved`, `camera-moved`) are TOML files embedded in
//! the crate; `--set key=value` overrides any key. Loading checks keys, types and ranges and
//! names the offending key; whether the markers are reachable is the simulator's check (it has
//! the robot model). Every numeric key has a documented range, both bounds included, in one
//! table ([`RANGES`]); [`Scenario::to_toml_string_documented`] prints it beside the values.

mod documented;
mod error;
mod keys;
mod range_table;
mod ranges;
mod robot;
mod validate;

#[cfg(test)]
mod tests;

pub use error::ScenarioError;
pub use range_table::{range_of, RANGES};
pub use ranges::KeyRange;
pub use robot::RobotConfig;
pub use visforce_control::{NormalLaw, OrientationMode, VelocityMethod};
/// The controller's own option enums, serialised as the scenario files spell them
/// (`"projected"`/`"paper_w"`, `"observer"`/`"filtered_difference"`, `"constant"`/`"normal"`,
/// `"tip"`/`"paper"`).
pub use visforce_vision::guidance::ToolPoint;

use serde::{Deserialize, Serialize};
use std::path::Path;
use toml::{Table, Value};
use visforce_control::{ControllerParams, Gains};

/// A complete scenario: what the workcell is, what the task asks and how the run is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario {
    /// Short name, e.g. `sloped`.
    pub name: String,
    /// One-line description for reports.
    pub description: String,
    /// Seed of every random stream of the run; the same seed gives a bit-identical log.
    pub seed: u64,
    /// The arm, its base pose and where the sensor and the stylus sit on it.
    pub robot: RobotConfig,
    /// The surface the tool presses on.
    pub surface: SurfaceConfig,
    /// The ceiling camera.
    pub camera: CameraConfig,
    /// The force/torque sensor at the flange.
    pub ft_sensor: FtSensorConfig,
    /// The joint encoders.
    pub encoder: EncoderConfig,
    /// The force-tracking task.
    pub task: TaskConfig,
    /// Controller gains and options.
    pub controller: ControllerConfig,
    /// Simulation settings.
    pub sim: SimConfig,
    /// Log settings.
    pub log: LogConfig,
    /// Injected faults (issue 7's catalogue); all off by default.
    pub faults: FaultsConfig,
}

impl Default for Scenario {
    fn default() -> Self {
        Self {
            name: "custom".to_owned(),
            description: String::new(),
            seed: 1,
            robot: RobotConfig::default(),
            surface: SurfaceConfig::default(),
            camera: CameraConfig::default(),
            ft_sensor: FtSensorConfig::default(),
            encoder: EncoderConfig::default(),
            task: TaskConfig::default(),
            controller: ControllerConfig::default(),
            sim: SimConfig::default(),
            log: LogConfig::default(),
            faults: FaultsConfig::default(),
        }
    }
}

/// The shape of the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SurfaceKind {
    /// A plane of any pose (`"plane"`).
    Plane,
    /// The outside of a circular cylinder with its axis parallel to y_B (`"cylinder"`).
    Cylinder,
    /// A smooth Gaussian bump on a horizontal plane (`"bump"`).
    Bump,
}

/// The surface (SPEC §1): its shape, pose and contact model. Unknown to the controller.
///
/// Geometry, in the base frame B, by `kind` (`c = center_m`):
///
/// - `plane`: the plane through the pivot `(c[0], c[1], height_m)` with outward normal
///   `n = (sin θ sin φ, −sin θ cos φ, cos θ)`, θ = `tilt_deg`, φ = `tilt_axis_deg`: +z turned
///   by θ about the horizontal axis `(cos φ, sin φ, 0)`, right hand. Uses `height_m`, `c[0]`,
///   `c[1]`, `tilt_deg`, `tilt_axis_deg`.
/// - `cylinder`: the outside of the cylinder of radius `radius_m` whose axis is parallel to
///   y_B and passes through `c`, so its top line is at `z = c[2] + radius_m`. Uses `c`
///   (`c[1]` only picks a point of the axis) and `radius_m`.
/// - `bump`: the height field `z = height_m + bump_height_m · exp(−r² / (2 bump_width_m²))`,
///   `r` the horizontal distance from `(c[0], c[1])` (`bump_width_m` is the Gaussian's σ;
///   a negative `bump_height_m` makes a dent). Uses `height_m`, `c[0]`, `c[1]`,
///   `bump_height_m`, `bump_width_m`.
///
/// So `height_m` is the height of the plane's pivot or of the bump's base plane
/// (`--set surface.height_m=0.25` raises either), and `center_m[2]` is used by the cylinder
/// only; the built-in planes keep it equal to `height_m` so that the file reads naturally.
/// Keys a kind does not use are still checked finite. Contact (all kinds):
/// `f_n = max(0, k·δ + b·δ̇)` for penetration `δ > 0` along `n`, none otherwise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SurfaceConfig {
    /// The shape.
    pub kind: SurfaceKind,
    /// Height (m) of a plane's pivot or a bump's base plane.
    pub height_m: f64,
    /// Plane pivot (x, y) / cylinder axis point / bump centre (x, y), m.
    pub center_m: [f64; 3],
    /// Plane: angle (deg) of the normal from +z.
    pub tilt_deg: f64,
    /// Plane: direction (deg from +x, about +z) of the horizontal axis the normal turns about.
    pub tilt_axis_deg: f64,
    /// Cylinder radius, m.
    pub radius_m: f64,
    /// Bump: height of the Gaussian's peak above its base plane, m.
    pub bump_height_m: f64,
    /// Bump: σ of the Gaussian, m.
    pub bump_width_m: f64,
    /// Contact stiffness k, N/m (foam 5e3, metal with stylus compliance 5e4).
    pub stiffness_n_per_m: f64,
    /// Contact damping b, N·s/m (foam 30, metal 100).
    pub damping_ns_per_m: f64,
    /// Coulomb friction coefficient μ (0: frictionless, as SPEC assumes).
    pub friction: f64,
    /// At this time (s) the whole surface drops by `drop_m` (0: never) — a lost-contact test.
    pub drop_at_s: f64,
    /// How far the surface drops, m (downwards, −z); 0 or less: no drop. Validated as
    /// `|drop_m| ≤ 0.05`, so that a signed drop (towards the tool) can come without a new key.
    pub drop_m: f64,
}

impl Default for SurfaceConfig {
    fn default() -> Self {
        Self {
            kind: SurfaceKind::Plane,
            height_m: 0.20,
            center_m: [0.60, 0.025, 0.20],
            tilt_deg: 0.0,
            tilt_axis_deg: 0.0,
            radius_m: 0.30,
            bump_height_m: 0.02,
            bump_width_m: 0.05,
            stiffness_n_per_m: 5e3,
            damping_ns_per_m: 30.0,
            friction: 0.0,
            drop_at_s: 0.0,
            drop_m: 0.0,
        }
    }
}

/// The axis a camera move turns the camera about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MoveAxis {
    /// The camera's optical axis z_C (`"optical"`).
    Optical,
    /// The vertical through the optical centre (`"vertical"`).
    Vertical,
}

/// The ceiling camera's pose and its scripted move (SPEC §1; intrinsics are fixed there).
///
/// `R_BC = Rz(yaw)·Ry(tilt)·Rx(π)`, optical centre `C = T − (h / cos tilt)·z_C` with `T` =
/// `target_m`, `h` = `height_m`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// The point T the optical axis passes through, m in B.
    pub target_m: [f64; 3],
    /// Height h of the optical centre above T, m.
    pub height_m: f64,
    /// Tilt of the optical axis from straight down, deg.
    pub tilt_deg: f64,
    /// Yaw about +z_B, deg.
    pub yaw_deg: f64,
    /// Time of the camera move, s from the start of the run.
    pub move_at_s: f64,
    /// Angle of the camera move, deg (0: the camera does not move).
    pub move_deg: f64,
    /// Axis of the camera move.
    pub move_axis: MoveAxis,
    /// How far the move also shifts the optical centre, m, along the camera's x axis (0: a
    /// pure turn about the centre, which the vision loop follows at once; a knock that shifts
    /// the mount takes the full recovery).
    pub move_shift_m: f64,
    /// Radial lens distortion k1 on normalised image coordinates, `x̃_d = x̃ (1 + k₁ |x̃|²)`
    /// (0: ideal pinhole; pincushion only, in [0, 2]).
    pub distortion_k1: f64,
    /// Gaussian blur σ of the frames, px (0: sharp).
    pub blur_px: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            target_m: [0.60, 0.025, 0.20],
            height_m: 2.0,
            tilt_deg: 15.0,
            yaw_deg: 0.0,
            move_at_s: 0.0,
            move_deg: 0.0,
            move_axis: MoveAxis::Optical,
            move_shift_m: 0.0,
            distortion_k1: 0.0,
            blur_px: 0.0,
        }
    }
}

/// The flange force/torque sensor's error model (SPEC §1): reading = true wrench + bias +
/// white noise, quantised, saturated.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FtSensorConfig {
    /// σ of the force noise per axis, N.
    pub noise_n: f64,
    /// σ of the torque noise per axis, N·m.
    pub torque_noise_nm: f64,
    /// Constant force bias per axis, N (unknown to the controller).
    pub bias_n: f64,
    /// Constant torque bias per axis, N·m (unknown to the controller).
    pub bias_nm: f64,
    /// Quantisation step of the force channels, N.
    pub resolution_n: f64,
    /// Force saturation, ± N.
    pub saturation_n: f64,
    /// Torque saturation, ± N·m.
    pub saturation_nm: f64,
}

impl Default for FtSensorConfig {
    fn default() -> Self {
        Self {
            noise_n: 0.05,
            torque_noise_nm: 0.002,
            bias_n: 0.5,
            bias_nm: 0.02,
            resolution_n: 1.0 / 160.0,
            saturation_n: 100.0,
            saturation_nm: 10.0,
        }
    }
}

/// The joint encoders.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EncoderConfig {
    /// Joint angle per count, rad (6e-6: a 20-bit encoder; ≈ 1e-4: the original PUMA).
    pub resolution_rad: f64,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self {
            resolution_rad: 6e-6,
        }
    }
}

/// Where the motion reference comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Guidance {
    /// Image-based planning from the camera (SPEC §4, `"vision"`).
    Vision,
    /// The markers' (x, y) are given to the controller; the surface is not (`"known_path"`).
    KnownPath,
}

/// The force-tracking task (SPEC §3 task states, §4 planner).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TaskConfig {
    /// Desired contact force λ_d, N.
    pub force_n: f64,
    /// Least tangential speed V_min, m/s.
    pub vmin_m_s: f64,
    /// Greatest tangential speed V_max, m/s.
    pub vmax_m_s: f64,
    /// Direction of the guarded approach in B (need not be unit).
    pub approach_dir: [f64; 3],
    /// Speed of the guarded approach, m/s.
    pub approach_speed_m_s: f64,
    /// Start: the tip this high above the first marker, m.
    pub start_height_m: f64,
    /// Duration of the smoothstep force ramp, s.
    pub ramp_s: f64,
    /// How far the first ramp slides out and back to find the normal under friction, m (0:
    /// no slide, SPEC's ramp alone).
    pub ramp_slide_m: f64,
    /// Force control takes over from the approach at this fraction of λ_d (or at the touch
    /// force, 0.25 N, if that is higher).
    pub contact_fraction: f64,
    /// Rate limit of the motion reference, m/s².
    pub max_accel_m_s2: f64,
    /// Where the motion reference comes from.
    pub guidance: Guidance,
    /// The path's markers, (x, y) in B, m, visited in order; z comes from the surface.
    pub markers: Vec<[f64; 2]>,
}

/// The S-path of SPEC §5 (0.277 m, turns ≤ 17°): (x, y) in B, m, in order. The default
/// markers, and those of `flat`, `sloped` and `camera-moved`.
pub const S_PATH: [[f64; 2]; 9] = [
    [0.52, -0.10],
    [0.55, -0.075],
    [0.58, -0.05],
    [0.60, -0.02],
    [0.61, 0.01],
    [0.62, 0.04],
    [0.64, 0.07],
    [0.66, 0.095],
    [0.68, 0.12],
];

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            force_n: 2.942,
            vmin_m_s: 0.01,
            vmax_m_s: 0.02,
            approach_dir: [0.0, 0.0, -1.0],
            approach_speed_m_s: 0.002,
            start_height_m: 0.02,
            ramp_s: 1.0,
            ramp_slide_m: 5e-3,
            contact_fraction: 0.1,
            max_accel_m_s2: 0.2,
            guidance: Guidance::Vision,
            markers: S_PATH.to_vec(),
        }
    }
}

/// Controller gains and options (SPEC §3).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// The gains K_p, K_v, K_po, K_vo, K_f, K_dn, K_pf ([`Gains`]), written as the section's
    /// own keys: `controller.kp`, …, `controller.kpf`.
    #[serde(flatten)]
    pub gains: Gains,
    /// The point the camera guidance servoes.
    pub tool_point: ToolPoint,
    /// The form of the motion law's normal handling.
    pub normal_law: NormalLaw,
    /// The q̇ estimator.
    pub velocity_estimator: VelocityMethod,
    /// The desired orientation.
    pub orientation: OrientationMode,
    /// Schedule K_dn, K_f and K_pf by pole placement from Φ and the estimated stiffness.
    pub gain_schedule: bool,
    /// Lowest force-loop bandwidth the schedule places, rad/s (reached with K_pf on soft
    /// contacts; 0: the contact's own).
    pub force_bandwidth_min: f64,
    /// Cap on the scheduled K_pf.
    pub kpf_max: f64,
    /// The camera estimate is made off the control tick and delivered this long after its
    /// request, s (a worker thread's time; issue 8).
    pub estimate_latency_s: f64,
    /// Lead of the estimated normal, `n̂ + lead·ṅ`, s (SPEC §3 suggests `2/ω_c` = 0.1 s on
    /// curved surfaces; 0: none).
    pub normal_lead_s: f64,
    /// The controller's model has every link's mass and inertia scaled by this (the plant
    /// keeps the true arm): 1 is an exact model, 1.1 one 10 % heavy.
    pub model_mass_scale: f64,
    /// How far the controller may take its model to be off, as a fraction of each joint's
    /// commanded torque (0: the model is exact; e.g. 0.15 with `model_mass_scale` ±10 %).
    /// Above 0: a disturbance observer learns and cancels the model's error, the fault limits
    /// of the model residual widen by that fraction of the torque, the dead reckoning of
    /// frozen encoders and the F/T bias observer are off, and the tare lasts at least 1 s.
    pub model_uncertainty: f64,
    /// How much of the friction the tip meets the joint torques cancel (0: none, 1: all).
    pub friction_compensation: f64,
}

impl Default for ControllerConfig {
    /// The gains are the control crate's SPEC §3 starting gains ([`Gains::default`]).
    fn default() -> Self {
        Self {
            gains: Gains::default(),
            tool_point: ToolPoint::Tip,
            normal_law: NormalLaw::Projected,
            velocity_estimator: VelocityMethod::Observer,
            orientation: OrientationMode::Constant,
            gain_schedule: true,
            force_bandwidth_min: ControllerParams::FORCE_BANDWIDTH_MIN,
            kpf_max: ControllerParams::KPF_MAX,
            estimate_latency_s: 0.05,
            normal_lead_s: 0.0,
            model_mass_scale: 1.0,
            model_uncertainty: 0.0,
            friction_compensation: 1.0,
        }
    }
}

/// The physics engine of the plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Engine {
    /// visforce's own rigid-body plant and Kelvin–Voigt contact (`"builtin"`).
    Builtin,
    /// MuJoCo 3.17.0 (`"mujoco"`; a build with the `mujoco` feature, plane surfaces so far).
    Mujoco,
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// The run stops (task not completed) after this long, s.
    pub max_duration_s: f64,
    /// Plant integration rate, Hz: ≥ 2000 and a multiple of the 1 kHz control rate.
    pub plant_rate_hz: f64,
    /// The plant's physics engine; the controller, camera, sensors and metrics are the same.
    pub engine: Engine,
    /// Paint and perceive the camera's frames on a thread of their own, beside the control
    /// loop (where the machine has a second core); `false`: in place. The same results to the
    /// bit either way.
    pub camera_thread: bool,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            max_duration_s: 120.0,
            plant_rate_hz: 2000.0,
            engine: Engine::Builtin,
            camera_thread: true,
        }
    }
}

/// Log settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogConfig {
    /// Rows per second of `log.csv`, Hz, at most the 1 kHz control rate.
    pub rate_hz: f64,
}

impl Default for LogConfig {
    fn default() -> Self {
        Self { rate_hz: 100.0 }
    }
}

/// The task state a fault's time counts from (`faults.phase`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultPhase {
    /// From the start of the run (`"run"`).
    Run,
    /// From the first entry into that state.
    Tare,
    Calibrate,
    Approach,
    Ramp,
    Track,
    Hold,
    Lost,
    Done,
}

/// Faults injected into the workcell (issue 7's catalogue). Every one is off by default.
///
/// Every `*_at_s` here, and `surface.drop_at_s` and `camera.move_at_s`, is measured from the
/// start of the run, or, when `phase` names a task state, from the controller's first entry into
/// that state, so that a fault lands in the same phase whatever the arm, plant or seed (a fault
/// whose phase is never reached never happens).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FaultsConfig {
    /// What the fault times count from.
    pub phase: FaultPhase,
    /// The F/T delivers no new sample from this time, s, for `ft_dropout_s` s (0: never).
    pub ft_dropout_at_s: f64,
    pub ft_dropout_s: f64,
    /// One F/T sample at this time, s, has `ft_spike_n` N added on every force axis (0: none).
    pub ft_spike_at_s: f64,
    pub ft_spike_n: f64,
    /// The F/T's Fz bias drifts at this rate from the start of the run, N/s.
    pub ft_drift_n_per_s: f64,
    /// One tick's reading of joint `encoder_glitch_joint` (1–6; 0: none) jumps by
    /// `encoder_glitch_rad` at this time, s.
    pub encoder_glitch_at_s: f64,
    pub encoder_glitch_joint: u64,
    pub encoder_glitch_rad: f64,
    /// The reading of joint `encoder_stuck_joint` (1–6; 0: none) freezes at this time, s.
    pub encoder_stuck_at_s: f64,
    pub encoder_stuck_joint: u64,
    /// The fraction of camera frames that never arrives (seeded).
    pub frame_drop_rate: f64,
    /// Extra capture-to-delivery delay of every frame, s.
    pub frame_latency_s: f64,
    /// The view is blocked (a uniform frame) from this time, s, for `occlusion_s` s (0: never).
    pub occlusion_at_s: f64,
    pub occlusion_s: f64,
    /// From this time, s, the image brightness is multiplied by `lighting_gain` (1: unchanged).
    pub lighting_at_s: f64,
    pub lighting_gain: f64,
    /// That many extra dark specks at random places in every frame.
    pub spurious_blobs: u64,
    /// The controller runs up to this late each tick (uniform, seeded), s.
    pub tick_jitter_s: f64,
    /// The fraction of control ticks that never run (seeded; the last torque is held).
    pub missed_tick_rate: f64,
    /// The plant's actuators saturate at this multiple of the controller's safety torque
    /// limits (0: they do not saturate).
    pub torque_limit_scale: f64,
    /// From this time, s, the surface stiffness (and damping) changes by `stiffness_factor`
    /// (1: unchanged), ramped over `stiffness_ramp_s` s.
    pub stiffness_step_at_s: f64,
    pub stiffness_factor: f64,
    pub stiffness_ramp_s: f64,
}

impl Default for FaultsConfig {
    fn default() -> Self {
        Self {
            phase: FaultPhase::Run,
            ft_dropout_at_s: 0.0,
            ft_dropout_s: 0.0,
            ft_spike_at_s: 0.0,
            ft_spike_n: 0.0,
            ft_drift_n_per_s: 0.0,
            encoder_glitch_at_s: 0.0,
            encoder_glitch_joint: 0,
            encoder_glitch_rad: 0.0,
            encoder_stuck_at_s: 0.0,
            encoder_stuck_joint: 0,
            frame_drop_rate: 0.0,
            frame_latency_s: 0.0,
            occlusion_at_s: 0.0,
            occlusion_s: 0.0,
            lighting_at_s: 0.0,
            lighting_gain: 1.0,
            spurious_blobs: 0,
            tick_jitter_s: 0.0,
            missed_tick_rate: 0.0,
            torque_limit_scale: 0.0,
            stiffness_step_at_s: 0.0,
            stiffness_factor: 1.0,
            stiffness_ramp_s: 0.5,
        }
    }
}

/// The built-in scenarios, in the order of SPEC §5.
const BUILTINS: [(&str, &str); 4] = [
    ("flat", include_str!("../../scenarios/flat.toml")),
    ("sloped", include_str!("../../scenarios/sloped.toml")),
    ("curved", include_str!("../../scenarios/curved.toml")),
    (
        "camera-moved",
        include_str!("../../scenarios/camera-moved.toml"),
    ),
];

const BUILTIN_NAMES: [&str; 4] = [BUILTINS[0].0, BUILTINS[1].0, BUILTINS[2].0, BUILTINS[3].0];

/// The sections of a scenario, borrowed, in file order. Serialised apart from the top-level
/// keys because the seed, a `u64`, has no TOML form above `i64::MAX`.
#[derive(Serialize)]
struct Sections<'a> {
    robot: &'a RobotConfig,
    surface: &'a SurfaceConfig,
    camera: &'a CameraConfig,
    ft_sensor: &'a FtSensorConfig,
    encoder: &'a EncoderConfig,
    task: &'a TaskConfig,
    controller: &'a ControllerConfig,
    sim: &'a SimConfig,
    log: &'a LogConfig,
    faults: &'a FaultsConfig,
}

impl<'a> Sections<'a> {
    fn of(scenario: &'a Scenario) -> Self {
        Self {
            robot: &scenario.robot,
            surface: &scenario.surface,
            camera: &scenario.camera,
            ft_sensor: &scenario.ft_sensor,
            encoder: &scenario.encoder,
            task: &scenario.task,
            controller: &scenario.controller,
            sim: &scenario.sim,
            log: &scenario.log,
            faults: &scenario.faults,
        }
    }
}

impl Scenario {
    /// The names of the built-in scenarios: `flat`, `sloped`, `curved`, `camera-moved`.
    pub fn builtin_names() -> &'static [&'static str] {
        &BUILTIN_NAMES
    }

    /// The TOML text of a built-in scenario, `None` for an unknown name.
    pub fn builtin_toml(name: &str) -> Option<&'static str> {
        BUILTINS
            .iter()
            .find(|(builtin, _)| *builtin == name)
            .map(|(_, text)| *text)
    }

    /// A built-in scenario by name; `UnknownScenario` lists the available names.
    pub fn builtin(name: &str) -> Result<Self, ScenarioError> {
        let text = Self::builtin_toml(name).ok_or_else(|| unknown_scenario(name))?;
        Self::from_toml(text, &format!("built-in scenario {name}"))
    }

    /// A built-in scenario if `spec` names one, otherwise the `.toml` file at path `spec`.
    ///
    /// A `spec` that is no built-in, has no extension or path separator and is no existing
    /// file gives `UnknownScenario`; a file that cannot be read gives `Read`.
    pub fn load(spec: &str) -> Result<Self, ScenarioError> {
        if Self::builtin_toml(spec).is_some() {
            return Self::builtin(spec);
        }
        let path = Path::new(spec);
        let looks_like_path =
            path.extension().is_some() || spec.contains(['/', '\\']) || path.exists();
        if !looks_like_path {
            return Err(unknown_scenario(spec));
        }
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::Read {
            path: spec.to_owned(),
            message: e.to_string(),
        })?;
        Self::from_toml(&text, spec)
    }

    /// Parses a scenario from TOML text, checks keys and types, fills absent keys with the
    /// defaults and validates the result. `origin` (usually the file name) starts every error.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let table: Table = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_owned(),
            message: keys::describe_toml_error(&e, text),
        })?;
        Self::from_table(table, origin)
    }

    /// Overrides one key from a `--set key=value` assignment, e.g. `surface.tilt_deg=25`,
    /// `task.guidance=vision`, `task.approach_dir=[0,0,-1]` or `seed=5`.
    ///
    /// The value is TOML (a bare word that is not TOML is taken as a string); integers are
    /// accepted for numbers. The key must exist, and the changed scenario must validate; on
    /// any error `self` is unchanged. Errors have origin `--set`.
    pub fn set(&mut self, assignment: &str) -> Result<(), ScenarioError> {
        const ORIGIN: &str = "--set";
        let (key, text) = assignment
            .split_once('=')
            .ok_or_else(|| ScenarioError::Parse {
                origin: ORIGIN.to_owned(),
                message: format!("expected key=value, got `{}`", keys::shorten(assignment)),
            })?;
        let (key, text) = (key.trim(), text.trim());
        let value = keys::parse_value(key, text, ORIGIN)?;
        let mut table = self.to_table(ORIGIN)?;
        keys::replace(&mut table, key, value, ORIGIN)?;
        *self = Self::from_table(table, ORIGIN)?;
        Ok(())
    }

    /// The complete scenario as TOML, every key written; `from_toml` reads it back exactly.
    pub fn to_toml_string(&self) -> String {
        let mut out = format!(
            "name = {}\ndescription = {}\nseed = {}\n\n",
            Value::String(self.name.clone()),
            Value::String(self.description.clone()),
            self.seed
        );
        match toml::to_string(&Sections::of(self)) {
            Ok(sections) => out.push_str(&sections),
            // Cannot happen with these field types; written so that reading the text back fails
            // with a message rather than silently taking defaults.
            Err(e) => out.push_str(&format!(
                "serialization_error = {}\n",
                Value::String(e.to_string())
            )),
        }
        out
    }

    /// Checks every number finite and in its range of [`RANGES`], then the rules between keys
    /// (`task.vmax_m_s ≥ task.vmin_m_s`, a non-zero `task.approach_dir`, 2 to 1000 markers (32
    /// with vision), consecutive markers ≥ 1 mm apart and, with vision guidance, any two ≥ 16
    /// mm (two marker diameters) apart, a plant rate that is a multiple of 1000 Hz); errors
    /// have the origin `scenario NAME`. Whether the markers are reachable is checked by the
    /// simulator.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        self.validate_in(&format!("scenario {}", self.name))
    }

    fn validate_in(&self, origin: &str) -> Result<(), ScenarioError> {
        validate::check(self, origin)
    }

    /// The scenario as a TOML table with every key.
    fn to_table(&self, origin: &str) -> Result<Table, ScenarioError> {
        let mut table = Table::try_from(Sections::of(self)).map_err(|e| ScenarioError::Parse {
            origin: origin.to_owned(),
            message: e.to_string(),
        })?;
        let seed =
            i64::try_from(self.seed).map_err(|_| validate::seed_out_of_range(self, origin))?;
        table.insert("name".to_owned(), Value::String(self.name.clone()));
        table.insert(
            "description".to_owned(),
            Value::String(self.description.clone()),
        );
        table.insert("seed".to_owned(), Value::Integer(seed));
        Ok(table)
    }

    /// Checks `table` against the defaults' keys and types, then deserialises and validates.
    fn from_table(mut table: Table, origin: &str) -> Result<Self, ScenarioError> {
        let reference = Self::default().to_table(origin)?;
        keys::check_table(&mut table, &reference, origin)?;
        let scenario: Self = Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ScenarioError::Parse {
                origin: origin.to_owned(),
                message: keys::one_line(e.message()),
            })?;
        scenario.validate_in(origin)?;
        Ok(scenario)
    }
}

fn unknown_scenario(name: &str) -> ScenarioError {
    ScenarioError::UnknownScenario {
        name: name.to_owned(),
        available: BUILTIN_NAMES.join(", "),
    }
}
