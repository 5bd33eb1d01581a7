//! The `[robot]` section: which arm holds the stylus, where its base stands, where the F/T
//! sensor and the stylus sit on it, and the values URDF does not carry (motor inertia, a home
//! configuration).

use serde::{Deserialize, Serialize};

/// The arm of a scenario (issue 9). The PUMA 560 is the paper's; `ur5` and `panda` are built
/// in from `example-robot-data` 6.0.0; anything else is a path to a URDF file.
///
/// The stylus (SPEC §1) is held at `tip_link` with that link's orientation, pointing along its
/// +z; the F/T sensor sits at `sensor_link` and measures everything beyond it (for the Panda,
/// the hand and the stylus). The base frame of the chain's root is placed at `base_xyz_m`,
/// turned by `base_rpy_deg` (URDF's fixed-axis roll, pitch, yaw) in the workcell frame B.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    /// `"puma560"` (default), `"ur5"`, `"panda"`, or the path of a URDF file (relative paths
    /// from the working directory).
    pub model: String,
    /// The link that holds the stylus; empty: the built-in's (`flange`, `tool0`,
    /// `panda_hand_tcp`) or a file's only leaf link.
    pub tip_link: String,
    /// The link the F/T sensor is mounted on, between the last joint and `tip_link`; empty:
    /// the built-in's (`flange`, `tool0`, `panda_link8`, whatever `tip_link` says) or
    /// `tip_link` for a file.
    pub sensor_link: String,
    /// Reflected motor inertia per movable joint, kg·m², in chain order; empty: the
    /// built-in's (the PUMA's per-joint values of SPEC §8; 0.1 on every joint of the UR5 and
    /// the Panda, MuJoCo Menagerie's value) or none for a file (URDF has no motor inertia).
    pub armature: Vec<f64>,
    /// The configuration the start pose is solved from, deg per movable joint; empty: the
    /// built-in's home, for the PUMA the search of SPEC §5 for the largest joint-limit margin,
    /// for a file the best-conditioned tip Jacobian among seeded IK solutions clear of the
    /// limits. With 7 joints it also picks the posture the null-space task holds.
    pub home_deg: Vec<f64>,
    /// Position of the root link's frame in B, m.
    pub base_xyz_m: [f64; 3],
    /// Orientation of the root link's frame in B: roll, pitch, yaw about the fixed x, y, z
    /// axes, deg (`R = Rz(yaw)·Ry(pitch)·Rx(roll)`, as URDF writes it).
    pub base_rpy_deg: [f64; 3],
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            model: "puma560".to_owned(),
            tip_link: String::new(),
            sensor_link: String::new(),
            armature: Vec::new(),
            home_deg: Vec::new(),
            base_xyz_m: [0.0; 3],
            base_rpy_deg: [0.0; 3],
        }
    }
}

/// The keys whose value is a list of numbers of any length (checked element by element, with
/// the range of `key[*]`).
pub(super) const NUMBER_LISTS: [&str; 2] = ["robot.armature", "robot.home_deg"];
