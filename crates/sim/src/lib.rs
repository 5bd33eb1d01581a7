//! The workcell simulator (SPEC §1): the PUMA 560 plant with compliant frictionless contact on
//! a plane, cylinder or bump, quantised encoders, a biased noisy F/T sensor, scenarios read
//! from TOML, and a runner that ticks plant, sensors and controller and reports ground-truth
//! metrics (SPEC §6).

pub mod arm;
pub mod bench;
pub mod camera;
pub mod camera_rig;
pub mod catalogue;
pub mod contact;
pub mod engine;
mod error;
pub mod faults;
mod fmt;
pub mod metrics;
pub mod mujoco;
pub mod noise;
mod painter;
pub mod plant;
pub mod record;
pub mod render;
pub mod runner;
pub mod scenario;
pub mod sensors;
pub mod surface;
pub mod sweep;
pub mod targets;
pub mod workcell;

pub use error::SimError;
pub use fmt::fmt_value;
pub use record::{NullSink, Record, Sink, Summary, VecSink};
pub use runner::{Simulation, StepOutcome};
pub use scenario::Scenario;
