//! The built-in PUMA 560 (SPEC §8: Corke & Armstrong-Hélouvry 1994 consensus parameters).

use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;

use crate::{Dh, Link, Model, RigidBody};

/// Gravity used by the built-in model, m/s² in the base frame (z up).
pub const GRAVITY: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// Actuator torque limits of the PUMA 560, N·m (the controller's safety limits since issue 7).
pub const PUMA560_EFFORT: [f64; 6] = [150.0, 250.0, 120.0, 30.0, 30.0, 30.0];

/// Joint speed limit of every PUMA 560 joint, rad/s.
pub const PUMA560_VELOCITY: f64 = 2.0;

/// The PUMA 560 of SPEC §8, armature on, no tool.
pub fn puma560() -> Model {
    Model::from_dh(puma560_links(), GRAVITY).expect("the built-in PUMA 560 parameters are valid")
}

/// The six links of SPEC §8's table.
pub fn puma560_links() -> [Link; 6] {
    let deg = |x: f64| x.to_radians();
    let mut joint = 0;
    let mut link = |a, d, alpha, qmin, qmax, m, r: [f64; 3], i: [f64; 3], armature| {
        joint += 1;
        Link {
            dh: Dh { a, d, alpha },
            body: RigidBody::new(m, Vector3::from(r), Vector3::from(i)),
            q_min: deg(qmin),
            q_max: deg(qmax),
            effort: PUMA560_EFFORT[joint - 1],
            velocity: PUMA560_VELOCITY,
            armature,
        }
    };
    [
        link(
            0.0,
            0.67183,
            FRAC_PI_2,
            -160.0,
            160.0,
            0.0,
            [0.0, 0.0, 0.0],
            [0.0, 0.35, 0.0],
            0.78403,
        ),
        link(
            0.4318,
            0.0,
            0.0,
            -45.0,
            225.0,
            17.4,
            [-0.3638, 0.006, 0.2275],
            [0.13, 0.524, 0.539],
            2.32481,
        ),
        link(
            0.0203,
            0.15005,
            -FRAC_PI_2,
            -225.0,
            45.0,
            4.8,
            [-0.0203, -0.0141, 0.070],
            [0.066, 0.086, 0.0125],
            0.57687,
        ),
        link(
            0.0,
            0.4318,
            FRAC_PI_2,
            -110.0,
            170.0,
            0.82,
            [0.0, 0.019, 0.0],
            [0.0018, 0.0013, 0.0018],
            0.19079,
        ),
        link(
            0.0,
            0.0,
            -FRAC_PI_2,
            -100.0,
            100.0,
            0.34,
            [0.0, 0.0, 0.0],
            [0.0003, 0.0004, 0.0003],
            0.17071,
        ),
        link(
            0.0,
            0.0,
            0.0,
            -266.0,
            266.0,
            0.09,
            [0.0, 0.0, 0.032],
            [0.00015, 0.00015, 0.00004],
            0.19406,
        ),
    ]
}
