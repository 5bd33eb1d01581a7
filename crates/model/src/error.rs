//! Typed errors of the model crate: each carries the offending value and what was required.

use thiserror::Error;

/// Everything that can go wrong when building a model or evaluating it on user data.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    /// A joint coordinate lies outside the joint's range (joints numbered from 1, as on the robot).
    #[error("joint {joint}: {value} rad is outside its limits [{min}, {max}] rad")]
    JointOutOfLimit {
        joint: usize,
        value: f64,
        min: f64,
        max: f64,
    },
    /// An input vector holds a NaN or an infinity.
    #[error("{signal}[{index}] is not finite (got {value})")]
    NonFinite {
        signal: &'static str,
        index: usize,
        value: f64,
    },
    /// A model parameter violates a physical requirement (negative mass, non-PSD inertia, …).
    #[error("{body}: {field} = {value} is invalid: {requirement}")]
    InvalidParameter {
        body: String,
        field: &'static str,
        value: f64,
        requirement: &'static str,
    },
    /// The joint-space inertia lost positive definiteness (a model with massless, armature-free
    /// chains can do this; the PUMA with its armature cannot).
    #[error("joint-space inertia is not positive definite")]
    InertiaNotPositiveDefinite,
    /// A chain with no joints or more than [`crate::MAX_DOF`].
    #[error("a chain of {joints} movable joints is not supported (1 to {max})")]
    DegreesOfFreedom { joints: usize, max: usize },
}
