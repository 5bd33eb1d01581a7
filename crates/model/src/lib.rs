//! The robot model of visforce: an immutable [`Model`] of a serial arm of up to [`MAX_DOF`]
//! revolute joints, each a fixed placement and an axis ([`Chain`], as URDF writes it; the
//! PUMA 560 of SPEC §8 is built in from its DH table), a preallocated [`Data`] workspace, and
//! allocation-free rigid-body algorithms on fixed-size `nalgebra` types:
//!
//! | algorithm | function |
//! |---|---|
//! | forward kinematics (all frames, flange, tip) | [`forward_kinematics`] |
//! | geometric Jacobian of an attached point | [`point_jacobian`], [`tip_jacobian`] |
//! | acceleration bias `J̇q̇` | [`point_bias_acceleration`] |
//! | inverse dynamics (RNEA) | [`rnea`], [`gravity_torque`], [`coriolis_torque`], [`nonlinear_effects`] |
//! | joint-space inertia (CRBA) | [`crba`] |
//! | forward dynamics | [`aba`], [`forward_dynamics_cholesky`] |
//! | task space `Λ⁻¹ = J D⁻¹ Jᵀ` | [`inverse_task_inertia`] |
//! | energy (for checks) | [`kinetic_energy`], [`potential_energy`] |
//!
//! and, outside the tick, the tip's inverse kinematics ([`ik`]; it allocates its workspace)
//! with the orientation error it shares with the control law ([`orientation_error`]).
//!
//! ```
//! use visforce_model::{puma560, rnea, Data, JointVector};
//! let model = puma560().with_armature(false);
//! let mut data = Data::new(&model);
//! let zero = JointVector::zeros();
//! let tau = rnea(&model, &mut data, &zero, &zero, &zero);
//! assert!((tau[1] - 37.4837).abs() < 1e-4); // SPEC §8 check value
//! ```

mod aba;
mod body;
mod chain;
mod crba;
mod data;
mod energy;
mod error;
mod forward_dynamics;
pub mod ik;
mod jacobian;
mod kinematics;
mod model;
mod puma560;
mod rnea;
mod robots;
mod rotation;
mod spatial;
mod spd;
mod terms;
mod trig;
pub mod urdf;

pub use aba::{aba, aba_from_frames};
pub use body::RigidBody;
pub use chain::{Chain, Joint, JointLimits};
pub use crba::crba;
pub use data::Data;
pub use energy::{kinetic_energy, potential_energy};
pub use error::ModelError;
pub use forward_dynamics::{forward_dynamics_cholesky, inverse_task_inertia, mass_matrix_cholesky};
pub use jacobian::{
    joint_rates_for_twist, point_bias_acceleration, point_bias_from_frames, point_jacobian,
    point_jacobian_from_frames, tip_jacobian, AttachedPoint,
};
pub use kinematics::forward_kinematics;
pub use model::{Dh, JointMatrix, JointVector, Link, Model, TaskJacobian, Tool, MAX_DOF, NJ};
pub use puma560::{puma560, puma560_links, GRAVITY, PUMA560_EFFORT, PUMA560_VELOCITY};
pub use rnea::{coriolis_torque, gravity_torque, nonlinear_effects, rnea};
pub use robots::{panda, ur5, BuiltinRobot, MENAGERIE_ARMATURE, PANDA_URDF, UR5_URDF};
pub use rotation::{orientation_error, rotation_log};
pub use spd::SpdFactor;
pub use terms::{tick_terms, TickTerms};
