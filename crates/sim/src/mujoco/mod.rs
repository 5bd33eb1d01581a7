//! MuJoCo as a second plant (issue 10): the MJCF of visforce's arm description, and with the
//! `mujoco` feature the plant itself.

mod mjcf;
#[cfg(feature = "mujoco")]
mod plant;

pub use mjcf::{arm_mjcf, ContactSpec, MjcfOptions};
#[cfg(feature = "mujoco")]
pub use plant::{MujocoPlant, CONTACT_IMPEDANCE, TIP_RADIUS_M};
