//! Shared fixtures for the model's integration tests: models, seeded random states, and
//! finite-difference helpers.
#![allow(dead_code)]

use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use visforce_model::{puma560, JointVector, Model, RigidBody, Tool};

/// Fixed-seed proptest configuration: the same cases on every run.
pub fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x5eed_2000),
        failure_persistence: None,
        ..Config::default()
    }
}

/// The PUMA 560 rigid body (no armature), as SPEC §8's check values assume.
pub fn rigid() -> Model {
    puma560().with_armature(false)
}

/// SPEC §1's stylus: 0.2 kg at (0, 0, 0.07) with a small inertia, tip at (0, 0, 0.15).
pub fn with_stylus(model: Model) -> Model {
    let body = RigidBody::new(
        0.2,
        Vector3::new(0.0, 0.0, 0.07),
        Vector3::new(4e-4, 4e-4, 1e-5),
    );
    model
        .with_tool(Tool::new(body, Vector3::new(0.0, 0.0, 0.15)))
        .expect("valid tool")
}

/// Joint angles uniformly inside the limits of `model`.
pub fn joint_angles(model: &Model) -> impl Strategy<Value = JointVector> {
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    let ranges: Vec<_> = (0..model.dof()).map(|i| lower[i]..upper[i]).collect();
    ranges.prop_map(|v| {
        let mut q = JointVector::zeros();
        q.rows_mut(0, v.len()).copy_from_slice(&v);
        q
    })
}

/// A joint vector with entries in `[-bound, bound]`.
pub fn joint_vector(bound: f64) -> impl Strategy<Value = JointVector> {
    proptest::array::uniform6(-bound..bound).prop_map(|v| {
        let mut q = JointVector::zeros();
        q.fixed_rows_mut::<6>(0).copy_from_slice(&v);
        q
    })
}

/// The rotation vector of a *small* rotation, `vee((R − Rᵀ)/2)`, exact to O(θ³). (An
/// `acos`-based logarithm loses half the digits near the identity, too many for a finite
/// difference.)
pub fn small_rotation_vector(r: &Matrix3<f64>) -> Vector3<f64> {
    Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5
}

/// Largest absolute entry of `a − b`.
pub fn max_abs_diff<const R: usize, const C: usize>(
    a: &nalgebra::SMatrix<f64, R, C>,
    b: &nalgebra::SMatrix<f64, R, C>,
) -> f64 {
    (a - b).abs().max()
}
