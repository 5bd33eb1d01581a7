//! The table of every numeric scenario key's range ([`RANGES`]) and its lookups ([`range_of`]
//! for a concrete path, `ranges_of_key` for a key and its components); the range type is
//! `ranges.rs`'s.

use super::ranges::{closed, left_open, open, right_open, KeyRange};
use super::robot::NUMBER_LISTS;

/// Controller gains: a stiff, fast loop is still below 1e4 (K_p = 1e4 s⁻² is 16 Hz).
const GAIN_MAX: f64 = 1e4;
/// The longest run, s, and the latest scripted event (an hour).
const HOUR_S: f64 = 3600.0;

/// Every numeric key with its range, in file order. Physically motivated: a table-top workcell
/// in reach of a PUMA 560 (SPEC §1), a ceiling camera, a 6-axis F/T sensor, force-tracking
/// speeds of centimetres per second.
pub const RANGES: &[KeyRange] = &[
    closed(
        "seed",
        0.0,
        i64::MAX as f64,
        "",
        "an integer; TOML integers stop at 2^63 − 1",
    ),
    // [robot]
    closed(
        "robot.armature[*]",
        0.0,
        10.0,
        "kg·m²",
        "one per movable joint; empty: the built-in's",
    ),
    closed(
        "robot.home_deg[*]",
        -720.0,
        720.0,
        "deg",
        "one per movable joint, inside its limits; empty: the built-in's",
    ),
    closed("robot.base_xyz_m[0]", -2.0, 2.0, "m", ""),
    closed("robot.base_xyz_m[1]", -2.0, 2.0, "m", ""),
    closed("robot.base_xyz_m[2]", -2.0, 2.0, "m", ""),
    closed(
        "robot.base_rpy_deg[0]",
        -180.0,
        180.0,
        "deg",
        "roll about x",
    ),
    closed(
        "robot.base_rpy_deg[1]",
        -180.0,
        180.0,
        "deg",
        "pitch about y",
    ),
    closed("robot.base_rpy_deg[2]", -180.0, 180.0, "deg", "yaw about z"),
    // [surface]
    closed(
        "surface.height_m",
        -0.5,
        1.0,
        "m",
        "base-frame z of the plane's pivot or the bump's base plane",
    ),
    closed("surface.center_m[0]", 0.2, 1.0, "m", "x"),
    closed("surface.center_m[1]", -0.6, 0.6, "m", "y"),
    closed(
        "surface.center_m[2]",
        -2.5,
        1.0,
        "m",
        "z (the cylinder's axis may lie below the table)",
    ),
    closed(
        "surface.tilt_deg",
        -60.0,
        60.0,
        "deg",
        "steeper planes are beyond a tool that points down",
    ),
    closed("surface.tilt_axis_deg", -360.0, 360.0, "deg", ""),
    closed("surface.radius_m", 0.05, 2.0, "m", ""),
    closed("surface.bump_height_m", -0.1, 0.1, "m", "negative: a dent"),
    closed("surface.bump_width_m", 0.01, 0.5, "m", "the Gaussian's σ"),
    closed(
        "surface.stiffness_n_per_m",
        1e2,
        1e6,
        "N/m",
        "soft foam to steel behind a stylus",
    ),
    closed("surface.damping_ns_per_m", 0.0, 1e4, "N·s/m", ""),
    closed("surface.friction", 0.0, 2.0, "", "Coulomb μ"),
    closed("surface.drop_at_s", 0.0, HOUR_S, "s", ""),
    closed(
        "surface.drop_m",
        -0.005,
        0.05,
        "m",
        "along the surface normal: + away from the tool, − towards it; 0: none",
    ),
    // [camera]
    closed("camera.target_m[0]", 0.0, 1.5, "m", "x"),
    closed("camera.target_m[1]", -1.0, 1.0, "m", "y"),
    closed("camera.target_m[2]", -0.5, 1.0, "m", "z"),
    closed(
        "camera.height_m",
        0.5,
        5.0,
        "m",
        "above camera.target_m, clear of the arm",
    ),
    open("camera.tilt_deg", -80.0, 80.0, "deg", ""),
    closed("camera.yaw_deg", -360.0, 360.0, "deg", ""),
    closed("camera.move_at_s", 0.0, HOUR_S, "s", ""),
    closed("camera.move_deg", -90.0, 90.0, "deg", "0: no move"),
    closed(
        "camera.move_shift_m",
        -0.2,
        0.2,
        "m",
        "along the camera's x; 0: a pure turn",
    ),
    closed(
        "camera.distortion_k1",
        0.0,
        2.0,
        "",
        "pincushion; barrel distortion (k1 < 0) is not modelled",
    ),
    closed("camera.blur_px", 0.0, 5.0, "px", "Gaussian σ"),
    // [ft_sensor]
    closed("ft_sensor.noise_n", 0.0, 10.0, "N", "σ per axis"),
    closed("ft_sensor.torque_noise_nm", 0.0, 1.0, "N·m", "σ per axis"),
    closed("ft_sensor.bias_n", 0.0, 100.0, "N", ""),
    closed("ft_sensor.bias_nm", 0.0, 10.0, "N·m", ""),
    closed("ft_sensor.resolution_n", 0.0, 1.0, "N", "0: not quantised"),
    left_open("ft_sensor.saturation_n", 0.0, 2000.0, "N", ""),
    left_open("ft_sensor.saturation_nm", 0.0, 200.0, "N·m", ""),
    // [encoder]
    right_open(
        "encoder.resolution_rad",
        0.0,
        0.01,
        "rad",
        "per count; 0: exact",
    ),
    // [task]
    left_open("task.force_n", 0.0, 50.0, "N", ""),
    left_open("task.vmin_m_s", 0.0, 0.1, "m/s", ""),
    left_open("task.vmax_m_s", 0.0, 0.1, "m/s", "at least task.vmin_m_s"),
    closed(
        "task.approach_dir[0]",
        -1.0,
        1.0,
        "",
        "x; the direction is normalised, not all components ≈ 0",
    ),
    closed("task.approach_dir[1]", -1.0, 1.0, "", "y"),
    closed("task.approach_dir[2]", -1.0, 1.0, "", "z"),
    left_open("task.approach_speed_m_s", 0.0, 0.05, "m/s", ""),
    closed(
        "task.start_height_m",
        0.0,
        1.0,
        "m",
        "reachability is checked by the simulator",
    ),
    left_open("task.ramp_s", 0.0, 60.0, "s", ""),
    closed(
        "task.ramp_slide_m",
        0.0,
        0.02,
        "m",
        "0: no slide (SPEC's ramp alone)",
    ),
    closed(
        "task.contact_fraction",
        0.0,
        1.0,
        "",
        "of λ_d; force control takes over there or at 0.25 N",
    ),
    left_open("task.max_accel_m_s2", 0.0, 10.0, "m/s²", ""),
    closed(
        "task.markers[*][0]",
        0.4,
        0.8,
        "m",
        "x of each marker: SPEC §1's path box x ∈ [0.48, 0.72] widened by 8 cm",
    ),
    closed(
        "task.markers[*][1]",
        -0.3,
        0.35,
        "m",
        "y of each marker: SPEC §1's y ∈ [−0.20, 0.25] widened by 10 cm",
    ),
    // [controller]
    closed("controller.kp", 0.0, GAIN_MAX, "s⁻²", ""),
    closed("controller.kv", 0.0, GAIN_MAX, "s⁻¹", ""),
    closed("controller.kpo", 0.0, GAIN_MAX, "s⁻²", ""),
    closed("controller.kvo", 0.0, GAIN_MAX, "s⁻¹", ""),
    closed("controller.kf", 0.0, GAIN_MAX, "s⁻¹", ""),
    closed("controller.kdn", 0.0, GAIN_MAX, "s⁻¹", "0: the paper's law"),
    closed("controller.kpf", 0.0, 20.0, "", "0: the paper's law"),
    closed(
        "controller.force_bandwidth_min",
        0.0,
        40.0,
        "rad/s",
        "0: the contact's own",
    ),
    closed("controller.kpf_max", 0.0, 20.0, "", ""),
    closed(
        "controller.model_mass_scale",
        0.5,
        2.0,
        "",
        "the controller's link masses over the plant's; 1: exact",
    ),
    closed(
        "controller.model_uncertainty",
        0.0,
        0.5,
        "",
        "fraction of each joint's torque the model may be off by; 0: exact",
    ),
    closed(
        "controller.friction_compensation",
        0.0,
        1.0,
        "",
        "0: none; 1: all of the estimated friction",
    ),
    closed(
        "controller.normal_lead_s",
        0.0,
        0.5,
        "s",
        "SPEC §3 suggests 2/ω_c = 0.1 on curved surfaces",
    ),
    closed(
        "controller.estimate_latency_s",
        0.0,
        1.5,
        "s",
        "under the controller's 2 s estimate timeout",
    ),
    // [sim]
    left_open("sim.max_duration_s", 0.0, HOUR_S, "s", ""),
    closed(
        "sim.plant_rate_hz",
        2000.0,
        20000.0,
        "Hz",
        "a multiple of the 1000 Hz control rate",
    ),
    // [log]
    left_open(
        "log.rate_hz",
        0.0,
        1000.0,
        "Hz",
        "at most the 1000 Hz control rate",
    ),
    // [faults]
    closed(
        "faults.ft_dropout_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.ft_dropout_s", 0.0, 10.0, "s", "0: no dropout"),
    closed(
        "faults.ft_spike_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed(
        "faults.ft_spike_n",
        0.0,
        1600.0,
        "N",
        "0: no spike; at most 0.8 × ft_sensor.saturation_n",
    ),
    closed("faults.ft_drift_n_per_s", -1.0, 1.0, "N/s", "on Fz"),
    closed(
        "faults.encoder_glitch_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.encoder_glitch_joint", 0.0, 6.0, "", "1–6; 0: none"),
    closed("faults.encoder_glitch_rad", -1.0, 1.0, "rad", ""),
    closed(
        "faults.encoder_stuck_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.encoder_stuck_joint", 0.0, 6.0, "", "1–6; 0: none"),
    right_open("faults.frame_drop_rate", 0.0, 1.0, "", "seeded"),
    closed(
        "faults.frame_latency_s",
        0.0,
        0.5,
        "s",
        "on top of the one-frame latency",
    ),
    closed(
        "faults.occlusion_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.occlusion_s", 0.0, 60.0, "s", "0: none"),
    closed(
        "faults.lighting_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.lighting_gain", 0.5, 2.0, "", "1: unchanged"),
    closed("faults.spurious_blobs", 0.0, 50.0, "", "per frame"),
    closed(
        "faults.tick_jitter_s",
        0.0,
        5e-4,
        "s",
        "late by up to this, uniform",
    ),
    closed("faults.missed_tick_rate", 0.0, 0.5, "", "seeded"),
    closed(
        "faults.torque_limit_scale",
        0.0,
        10.0,
        "",
        "× the safety torque limits; 0: no actuator saturation",
    ),
    closed(
        "faults.stiffness_step_at_s",
        0.0,
        HOUR_S,
        "s",
        "from faults.phase",
    ),
    closed("faults.stiffness_factor", 0.2, 5.0, "", "1: unchanged"),
    closed("faults.stiffness_ramp_s", 0.0, 10.0, "s", ""),
];

/// The entry for one concrete numeric path (`surface.center_m[1]`, `task.markers[4][0]`), if
/// any: list indices (an index followed by another) match `[*]`.
pub fn range_of(path: &str) -> Option<&'static KeyRange> {
    let pattern = list_pattern(path);
    RANGES.iter().find(|r| r.key == pattern)
}

/// The entries of a key and its components: `surface.center_m` gives the three
/// `surface.center_m[i]`, `task.markers` the two `task.markers[*][i]`.
pub(super) fn ranges_of_key(key: &str) -> impl Iterator<Item = &'static KeyRange> + '_ {
    RANGES.iter().filter(move |r| {
        r.key == key
            || r.key
                .strip_prefix(key)
                .is_some_and(|rest| rest.starts_with('['))
    })
}

/// `task.markers[4][0]` → `task.markers[*][0]`: an index followed by another index is a list
/// position.
fn list_pattern(path: &str) -> String {
    if let Some(list) = NUMBER_LISTS.iter().find(|list| {
        path.strip_prefix(**list)
            .is_some_and(|i| i.starts_with('['))
    }) {
        return format!("{list}[*]");
    }
    let mut out = String::with_capacity(path.len());
    let mut rest = path;
    while let Some(open) = rest.find('[') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find(']') else {
            out.push_str(&rest[open..]);
            return out;
        };
        let index = &rest[open..=open + close];
        let after = &rest[open + close + 1..];
        if after.starts_with('[') {
            out.push_str("[*]");
        } else {
            out.push_str(index);
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_range_has_two_finite_ordered_bounds() {
        for r in RANGES {
            assert!(r.min.is_finite() && r.max.is_finite(), "{}", r.key);
            assert!(r.min < r.max, "{}: {} ≥ {}", r.key, r.min, r.max);
        }
    }

    #[test]
    fn keys_are_unique() {
        for (i, r) in RANGES.iter().enumerate() {
            assert!(
                RANGES[i + 1..].iter().all(|s| s.key != r.key),
                "{} twice",
                r.key
            );
        }
    }

    #[test]
    fn interval_and_comment_use_short_numbers() {
        let Some(k) = range_of("surface.stiffness_n_per_m") else {
            panic!("no stiffness range");
        };
        assert_eq!(k.interval(), "[100, 1e6]");
        assert!(
            k.comment().starts_with("N/m, in [100, 1e6]"),
            "{}",
            k.comment()
        );
        assert!(k.requirement().starts_with("in [100, 1e6] N/m"));
        let Some(e) = range_of("encoder.resolution_rad") else {
            panic!("no encoder range");
        };
        assert_eq!(e.interval(), "[0, 0.01)");
    }

    #[test]
    fn list_positions_match_the_star_and_vector_components_match_themselves() {
        assert_eq!(list_pattern("task.markers[12][1]"), "task.markers[*][1]");
        assert_eq!(list_pattern("surface.center_m[2]"), "surface.center_m[2]");
        assert_eq!(list_pattern("log.rate_hz"), "log.rate_hz");
        assert_eq!(list_pattern("a[1"), "a[1");
        assert!(range_of("task.markers[3][0]").is_some());
        assert!(range_of("task.markers[0]").is_none());
        assert_eq!(ranges_of_key("surface.center_m").count(), 3);
        assert_eq!(ranges_of_key("task.markers").count(), 2);
        assert_eq!(ranges_of_key("camera.height_m").count(), 1);
        assert_eq!(ranges_of_key("camera.height").count(), 0);
    }
}
