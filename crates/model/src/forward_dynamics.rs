//! Forward dynamics by CRBA and Cholesky, and the task-space inverse inertia.

use nalgebra::{Cholesky, Const, Matrix6};

use crate::{crba, nonlinear_effects, tip_jacobian, Data, JointVector, Model, ModelError, MAX_DOF};

/// Forward dynamics `q̈ = D⁻¹(τ − c − p)` with `D` from CRBA and its Cholesky factor — the
/// cross-check of [`crate::aba`]. Result in `data.ddq`.
pub fn forward_dynamics_cholesky<'a>(
    model: &Model,
    data: &'a mut Data,
    q: &JointVector,
    qd: &JointVector,
    tau: &JointVector,
) -> Result<&'a JointVector, ModelError> {
    let bias = nonlinear_effects(model, data, q, qd);
    let chol = mass_matrix_cholesky(model, data, q)?;
    data.ddq = chol.solve(&(tau - bias));
    Ok(&data.ddq)
}

/// Cholesky factor of `D(q)` (runs CRBA); fails when `D` is not positive definite.
pub fn mass_matrix_cholesky(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
) -> Result<Cholesky<f64, Const<MAX_DOF>>, ModelError> {
    let mass = *crba(model, data, q);
    Cholesky::new(mass).ok_or(ModelError::InertiaNotPositiveDefinite)
}

/// Inverse task-space inertia of the tool tip `Λ⁻¹ = J D⁻¹ Jᵀ` — SPEC §2 (`Φ = G Λ⁻¹ Gᵀ`).
pub fn inverse_task_inertia(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
) -> Result<Matrix6<f64>, ModelError> {
    let chol = mass_matrix_cholesky(model, data, q)?;
    let jacobian = *tip_jacobian(model, data, q);
    Ok(jacobian * chol.solve(&jacobian.transpose()))
}
