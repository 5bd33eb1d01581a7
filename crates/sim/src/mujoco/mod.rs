//! MuJoCo as a second plant (issue 10): the MJCF of visforce's arm description and its
//! surfaces, and with the `mujoco` feature the plant itself.

mod bodies;
mod hfield;
mod mjcf;
#[cfg(feature = "mujoco")]
mod plant;

pub use bodies::{mujoco_bodies, physical_inertia};
pub use hfield::{HeightField, HFIELD_RESOLUTION_M};
pub use mjcf::{arm_mjcf, BumpGeom, ContactSpec, MjcfOptions, SurfaceGeom, CYLINDER_HALF_LENGTH_M};
#[cfg(feature = "mujoco")]
pub use plant::{MujocoPlant, CONTACT_IMPEDANCE, TIP_RADIUS_M};
