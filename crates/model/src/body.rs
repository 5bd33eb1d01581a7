//! Rigid-body inertial parameters and the operations on them (combination, parallel axis).

use nalgebra::{IsometryMatrix3, Matrix3, Vector3};

use crate::ModelError;

/// Mass, centre of mass and rotational inertia about the centre of mass, all in one body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidBody {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the body frame, m.
    pub com: Vector3<f64>,
    /// Rotational inertia about the centre of mass, body-frame axes, kg·m².
    pub inertia_com: Matrix3<f64>,
}

impl RigidBody {
    /// A body with diagonal inertia `(ixx, iyy, izz)` about its centre of mass.
    pub fn new(mass: f64, com: Vector3<f64>, diagonal_inertia: Vector3<f64>) -> Self {
        Self {
            mass,
            com,
            inertia_com: Matrix3::from_diagonal(&diagonal_inertia),
        }
    }

    /// A point mass at `com`.
    pub fn point_mass(mass: f64, com: Vector3<f64>) -> Self {
        Self::new(mass, com, Vector3::zeros())
    }

    /// The body of zero mass and inertia.
    pub fn zero() -> Self {
        Self::point_mass(0.0, Vector3::zeros())
    }

    /// Rotational inertia about the frame origin: `I_O = I_c + m (|c|² 1 − c cᵀ)` (parallel axis).
    pub fn inertia_about_origin(&self) -> Matrix3<f64> {
        let c = self.com;
        self.inertia_com + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * self.mass
    }

    /// The same body described in another frame: `pose` is this body's frame in the new one,
    /// so `c' = R c + p` and `I_c' = R I_c Rᵀ`.
    pub fn transformed(&self, pose: &IsometryMatrix3<f64>) -> RigidBody {
        let rot = pose.rotation.matrix();
        RigidBody {
            mass: self.mass,
            com: rot * self.com + pose.translation.vector,
            inertia_com: rot * self.inertia_com * rot.transpose(),
        }
    }

    /// The single body equivalent to `self` and `other` rigidly joined (both in the same frame).
    pub fn combined(&self, other: &RigidBody) -> RigidBody {
        let mass = self.mass + other.mass;
        if mass <= 0.0 {
            return RigidBody::zero();
        }
        let com = (self.com * self.mass + other.com * other.mass) / mass;
        let shift = |b: &RigidBody| {
            let d = b.com - com;
            b.inertia_com + (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * b.mass
        };
        RigidBody {
            mass,
            com,
            inertia_com: shift(self) + shift(other),
        }
    }

    /// Checks the physical requirements: finite values, `m ≥ 0`, a symmetric positive
    /// semi-definite inertia. The triangle inequality of principal moments is deliberately not
    /// required: lumped link inertias such as the PUMA's link 1 `(0, 0.35, 0)` violate it.
    pub fn validate(&self, body: &str) -> Result<(), ModelError> {
        let invalid = |field, value, requirement| ModelError::InvalidParameter {
            body: body.to_string(),
            field,
            value,
            requirement,
        };
        if !(self.mass.is_finite() && self.mass >= 0.0) {
            return Err(invalid("mass", self.mass, "must be finite and >= 0 kg"));
        }
        if let Some(v) = self.com.iter().find(|v| !v.is_finite()) {
            return Err(invalid("com", *v, "must be finite"));
        }
        if let Some(v) = self.inertia_com.iter().find(|v| !v.is_finite()) {
            return Err(invalid("inertia", *v, "must be finite"));
        }
        let asym = (self.inertia_com - self.inertia_com.transpose())
            .abs()
            .max();
        if asym > 1e-12 {
            return Err(invalid("inertia", asym, "must be symmetric"));
        }
        let eig = self.inertia_com.symmetric_eigenvalues();
        let tol = 1e-12 * (1.0 + eig.abs().max());
        if let Some(v) = eig.iter().find(|v| **v < -tol) {
            return Err(invalid("inertia", *v, "principal moments must be >= 0"));
        }
        Ok(())
    }
}
