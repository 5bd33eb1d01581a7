//! Typed errors of the controller: every rejected input names the signal and the value.

use thiserror::Error;
use visforce_model::ModelError;

/// Why a controller tick was refused. After any of these the controller holds the last safe
/// command and moves to [`crate::TaskState::Failed`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// A sensor value is NaN or infinite.
    #[error("{signal}[{index}] is not finite (got {value})")]
    NonFinite {
        signal: &'static str,
        index: usize,
        value: f64,
    },
    /// A sensor value is outside its physical range (a saturated F/T axis, a joint angle outside
    /// the mechanical limits).
    #[error("{signal}[{index}] = {value} is outside its range ±{limit}")]
    OutOfRange {
        signal: &'static str,
        index: usize,
        value: f64,
        limit: f64,
    },
    /// Time stamps must increase by a plausible control period.
    #[error("time stamp {t} s after {previous} s: the step must be in (0, {max_step}] s")]
    BadTimeStep {
        t: f64,
        previous: f64,
        max_step: f64,
    },
    /// The robot model failed (a joint limit, a singular inertia).
    #[error("model: {0}")]
    Model(#[from] ModelError),
    /// A configuration value is invalid.
    #[error("controller parameter {name} = {value}: {requirement}")]
    InvalidParameter {
        name: &'static str,
        value: f64,
        requirement: &'static str,
    },
}
