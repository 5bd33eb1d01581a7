//! Errors of building or running a simulation.

use thiserror::Error;
use visforce_control::ControlError;
use visforce_model::urdf::UrdfError;
use visforce_vision::VisionError;

use crate::fmt::fmt_value;
use crate::scenario::ScenarioError;

/// Why a simulation could not be built (bad input: nothing is written) or did not finish.
#[derive(Debug, Error)]
pub enum SimError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// A marker is not above the surface (the vertical through it misses the surface).
    #[error("task.markers[{index}] = ({}, {}): not above the surface", fmt_value(*x), fmt_value(*y))]
    MarkerOffSurface { index: usize, x: f64, y: f64 },
    /// A marker cannot be reached with the tool pointing down inside the joint limits.
    #[error("task.markers[{index}] = ({}, {}, z = {}): not reachable with the tool pointing down within the joint limits", fmt_value(*x), fmt_value(*y), fmt_value(*z))]
    UnreachableMarker {
        index: usize,
        x: f64,
        y: f64,
        z: f64,
    },
    /// The start pose above the first marker is not reachable.
    #[error("start pose {} (task.start_height_m above task.markers[0]): not reachable within the joint limits", show_point(start))]
    UnreachableStart { start: [f64; 3] },
    /// The approach ray from the start does not meet the surface near the first marker.
    #[error("task.approach_dir = {}: the approach from the start does not meet the surface within {} m", show_point(dir), fmt_value(*range_m))]
    SurfaceNotReached { dir: [f64; 3], range_m: f64 },
    /// The start point (back from the first marker along the approach) is not above the surface.
    #[error("task.start_height_m = {} back along task.approach_dir = {}: the start is not above the surface", fmt_value(*height), show_point(dir))]
    StartInsideSurface { height: f64, dir: [f64; 3] },
    /// An option that exists in the scenario format but not yet in the simulator.
    #[error("{key} = {value}: {reason}")]
    Unsupported {
        key: &'static str,
        value: String,
        reason: &'static str,
    },
    /// The `[robot]` section names an arm that cannot be built.
    #[error("{key} = {value}: {reason}")]
    Robot {
        key: &'static str,
        value: String,
        reason: String,
    },
    /// The URDF file of `robot.model` is not a usable arm.
    #[error("robot.model: {0}")]
    Urdf(#[from] UrdfError),
    /// The engine of `sim.engine` could not build the plant.
    #[error("sim.engine: {reason}")]
    Engine { reason: String },
    /// The controller refused its configuration.
    #[error("controller: {0}")]
    Control(#[from] ControlError),
    /// The camera's reference image (taken before the arm covers the markers, before the
    /// first tick) gave the controller no marker map: what perception found in it instead.
    #[error(
        "camera reference image of the {markers} markers of task.markers: no marker map: {cause}"
    )]
    ReferenceImage {
        /// The markers of the scenario.
        markers: usize,
        /// Why the controller made no map of the image (e.g. too few path markers found).
        cause: VisionError,
    },
    /// The record sink failed (disk full, closed pipe).
    #[error("writing the log: {0}")]
    Sink(#[from] std::io::Error),
}

/// `[0.6, 0.025, 0.22]` with at most 6 significant digits per number.
fn show_point(p: &[f64; 3]) -> String {
    format!(
        "[{}, {}, {}]",
        fmt_value(p[0]),
        fmt_value(p[1]),
        fmt_value(p[2])
    )
}

impl SimError {
    /// Whether the error is the user's input (exit code 2, nothing written).
    pub fn is_input_error(&self) -> bool {
        !matches!(self, SimError::Sink(_))
    }
}
