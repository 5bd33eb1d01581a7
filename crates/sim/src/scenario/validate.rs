//! Range checks of a parsed scenario. Reachability of the markers is the simulator's check.

use super::{Scenario, ScenarioError, SurfaceKind};
use toml::{Table, Value};

/// The error for a seed with no TOML form (TOML integers are signed 64-bit).
pub(super) fn seed_out_of_range(scenario: &Scenario, origin: &str) -> ScenarioError {
    ScenarioError::Invalid {
        origin: origin.to_owned(),
        key: "seed".to_owned(),
        value: scenario.seed.to_string(),
        requirement: format!("≤ {} (a TOML integer)", i64::MAX),
    }
}

/// Checks every number finite and every range the simulator relies on.
pub(super) fn check(scenario: &Scenario, origin: &str) -> Result<(), ScenarioError> {
    let table = scenario.to_table(origin)?;
    all_finite(&table, "", origin)?;
    let rules = Rules { origin };

    let surface = &scenario.surface;
    rules.positive("surface.stiffness_n_per_m", surface.stiffness_n_per_m)?;
    rules.non_negative("surface.damping_ns_per_m", surface.damping_ns_per_m)?;
    rules.non_negative("surface.friction", surface.friction)?;
    rules.non_negative("surface.drop_at_s", surface.drop_at_s)?;
    rules.non_negative("camera.blur_px", scenario.camera.blur_px)?;
    rules.non_negative("surface.drop_m", surface.drop_m)?;
    match surface.kind {
        SurfaceKind::Plane => {}
        SurfaceKind::Cylinder => rules.positive("surface.radius_m", surface.radius_m)?,
        SurfaceKind::Bump => rules.positive("surface.bump_width_m", surface.bump_width_m)?,
    }

    let camera = &scenario.camera;
    rules.positive("camera.height_m", camera.height_m)?;
    rules.require(
        "camera.tilt_deg",
        camera.tilt_deg,
        camera.tilt_deg.abs() < 80.0,
        "within (−80, 80)",
    )?;
    rules.non_negative("camera.move_at_s", camera.move_at_s)?;

    let ft = &scenario.ft_sensor;
    rules.non_negative("ft_sensor.noise_n", ft.noise_n)?;
    rules.non_negative("ft_sensor.torque_noise_nm", ft.torque_noise_nm)?;
    rules.non_negative("ft_sensor.bias_n", ft.bias_n)?;
    rules.non_negative("ft_sensor.bias_nm", ft.bias_nm)?;
    rules.non_negative("ft_sensor.resolution_n", ft.resolution_n)?;
    rules.positive("ft_sensor.saturation_n", ft.saturation_n)?;
    rules.positive("ft_sensor.saturation_nm", ft.saturation_nm)?;

    let resolution = scenario.encoder.resolution_rad;
    rules.require(
        "encoder.resolution_rad",
        resolution,
        (0.0..0.01).contains(&resolution),
        "≥ 0 and < 0.01",
    )?;

    let task = &scenario.task;
    rules.positive("task.force_n", task.force_n)?;
    rules.positive("task.vmin_m_s", task.vmin_m_s)?;
    rules.require(
        "task.vmax_m_s",
        task.vmax_m_s,
        task.vmax_m_s >= task.vmin_m_s,
        &format!("≥ task.vmin_m_s = {}", task.vmin_m_s),
    )?;
    // The simulator normalises the direction; a vector this short has no direction to keep.
    let largest = task
        .approach_dir
        .iter()
        .fold(0.0_f64, |m, c| m.max(c.abs()));
    if largest <= 1e-9 {
        return Err(ScenarioError::Invalid {
            origin: origin.to_owned(),
            key: "task.approach_dir".to_owned(),
            value: format!("{:?}", task.approach_dir),
            requirement: "a non-zero vector (largest component > 1e-9)".to_owned(),
        });
    }
    rules.positive("task.approach_speed_m_s", task.approach_speed_m_s)?;
    rules.non_negative("task.start_height_m", task.start_height_m)?;
    rules.positive("task.ramp_s", task.ramp_s)?;
    rules.positive("task.max_accel_m_s2", task.max_accel_m_s2)?;
    if task.markers.len() < 2 {
        return Err(ScenarioError::Invalid {
            origin: origin.to_owned(),
            key: "task.markers".to_owned(),
            value: format!("{} marker(s)", task.markers.len()),
            requirement: "at least 2 markers".to_owned(),
        });
    }

    let controller = &scenario.controller;
    for (key, gain) in [
        ("controller.kp", controller.kp),
        ("controller.kv", controller.kv),
        ("controller.kpo", controller.kpo),
        ("controller.kvo", controller.kvo),
        ("controller.kf", controller.kf),
        ("controller.kdn", controller.kdn),
    ] {
        rules.non_negative(key, gain)?;
    }

    rules.positive("sim.max_duration_s", scenario.sim.max_duration_s)?;
    let plant_rate = scenario.sim.plant_rate_hz;
    rules.require(
        "sim.plant_rate_hz",
        plant_rate,
        plant_rate >= 2000.0 && plant_rate % 1000.0 == 0.0,
        "≥ 2000 and a multiple of the 1000 Hz control rate",
    )?;
    let log_rate = scenario.log.rate_hz;
    rules.require(
        "log.rate_hz",
        log_rate,
        log_rate > 0.0 && log_rate <= 1000.0,
        "in (0, 1000] (at most the control rate)",
    )
}

/// Every float of the table, arrays included, is finite.
fn all_finite(table: &Table, prefix: &str, origin: &str) -> Result<(), ScenarioError> {
    for (name, value) in table {
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        finite_value(value, &key, origin)?;
    }
    Ok(())
}

fn finite_value(value: &Value, key: &str, origin: &str) -> Result<(), ScenarioError> {
    match value {
        Value::Float(x) if !x.is_finite() => Err(ScenarioError::NonFinite {
            origin: origin.to_owned(),
            key: key.to_owned(),
        }),
        Value::Table(inner) => all_finite(inner, key, origin),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, item)| finite_value(item, &format!("{key}[{i}]"), origin)),
        _ => Ok(()),
    }
}

struct Rules<'a> {
    origin: &'a str,
}

impl Rules<'_> {
    fn require(
        &self,
        key: &str,
        value: f64,
        ok: bool,
        requirement: &str,
    ) -> Result<(), ScenarioError> {
        if ok {
            return Ok(());
        }
        Err(ScenarioError::Invalid {
            origin: self.origin.to_owned(),
            key: key.to_owned(),
            value: value.to_string(),
            requirement: requirement.to_owned(),
        })
    }

    fn positive(&self, key: &str, value: f64) -> Result<(), ScenarioError> {
        self.require(key, value, value > 0.0, "> 0")
    }

    fn non_negative(&self, key: &str, value: f64) -> Result<(), ScenarioError> {
        self.require(key, value, value >= 0.0, "≥ 0")
    }
}
