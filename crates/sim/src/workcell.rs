//! The workcell's facts (SPEC §1), below everything that simulates it: the control and frame
//! periods, the stylus and its marker, the tool-down orientation, a scenario's surface and
//! contact law, the frames' rendering. The arm, the camera rig, the engines and the runner take
//! them from here; nothing here imports them.

use nalgebra::{Matrix3, Vector3};
use visforce_model::{RigidBody, Tool};

use crate::contact::KelvinVoigt;
use crate::render::RenderConfig;
use crate::scenario::{Scenario, SurfaceKind};
use crate::sensors::ToolInertia;
use crate::surface::{Bump, Cylinder, Plane, SurfaceShape};

/// The controller's tick, s (SPEC §1: 1 kHz).
pub const CONTROL_DT: f64 = 1e-3;

/// The camera's frame period, s (SPEC §1: 30 Hz).
pub const FRAME_DT: f64 = 1.0 / 30.0;

/// The tool marker, from the stylus tip back up the stylus (tip frame), m: SPEC §1's
/// `t_mark = (0, 0, 0.05)` in the PUMA's flange, 0.10 m above the 0.15 m stylus's tip. Every
/// arm carries the same stylus, so the camera sees the same tool whatever holds it.
pub const MARKER_FROM_TIP: Vector3<f64> = Vector3::new(0.0, 0.0, 0.10);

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

/// The surface's contact law (SPEC §1: Kelvin–Voigt with Coulomb friction).
pub fn contact_law_of(scenario: &Scenario) -> KelvinVoigt {
    KelvinVoigt {
        stiffness: scenario.surface.stiffness_n_per_m,
        damping: scenario.surface.damping_ns_per_m,
        friction: scenario.surface.friction,
    }
}
