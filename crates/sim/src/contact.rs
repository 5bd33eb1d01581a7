//! Compliant frictionless contact (SPEC §1): Kelvin–Voigt along the normal, no adhesion, no
//! force before touching; optional regularised Coulomb friction (not in the paper).

use nalgebra::Vector3;

use crate::surface::Surface;

/// Contact law parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KelvinVoigt {
    /// Stiffness `k`, N/m.
    pub stiffness: f64,
    /// Damping `b`, N·s/m.
    pub damping: f64,
    /// Coulomb friction coefficient μ (0: frictionless).
    pub friction: f64,
}

/// The contact at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// Force of the surface on the tool tip, base frame, N.
    pub force: Vector3<f64>,
    /// Normal force magnitude `f_n ≥ 0`, N.
    pub normal_force: f64,
    /// Penetration `δ = −signed distance` (negative: not touching), m.
    pub penetration: f64,
    /// Outward normal at the contact.
    pub normal: Vector3<f64>,
}

impl KelvinVoigt {
    /// `f_n = max(0, kδ + bδ̇)` for `δ > 0`, else 0, with `δ̇ = −n·v` (SPEC §1).
    pub fn evaluate(
        &self,
        surface: &impl Surface,
        tip: &Vector3<f64>,
        tip_velocity: &Vector3<f64>,
    ) -> ContactState {
        let penetration = -surface.signed_distance(tip);
        let normal = surface.normal(tip);
        if penetration <= 0.0 {
            return ContactState {
                force: Vector3::zeros(),
                normal_force: 0.0,
                penetration,
                normal,
            };
        }
        let rate = -normal.dot(tip_velocity);
        let normal_force = (self.stiffness * penetration + self.damping * rate).max(0.0);
        let mut force = normal * normal_force;
        if self.friction > 0.0 {
            let tangential = tip_velocity - normal * normal.dot(tip_velocity);
            // Regularised below 0.1 mm/s so that the force is continuous through sticking.
            let eps = 1e-4;
            let scale = (tangential.norm_squared() + eps * eps).sqrt();
            force -= tangential * (self.friction * normal_force / scale);
        }
        ContactState {
            force,
            normal_force,
            penetration,
            normal,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::Plane;

    #[test]
    fn no_force_before_touching_and_no_adhesion_when_leaving_fast() {
        let plane = Plane {
            point: Vector3::zeros(),
            normal: Vector3::z(),
        };
        let law = KelvinVoigt {
            stiffness: 5e3,
            damping: 30.0,
            friction: 0.0,
        };
        let above = law.evaluate(&plane, &Vector3::new(0.0, 0.0, 1e-6), &Vector3::zeros());
        assert_eq!(above.normal_force, 0.0);
        let pressing = law.evaluate(
            &plane,
            &Vector3::new(0.0, 0.0, -1e-3),
            &Vector3::new(0.0, 0.0, -0.01),
        );
        assert!((pressing.normal_force - (5.0 + 0.3)).abs() < 1e-12);
        let leaving = law.evaluate(
            &plane,
            &Vector3::new(0.0, 0.0, -1e-4),
            &Vector3::new(0.0, 0.0, 0.1),
        );
        assert_eq!(leaving.normal_force, 0.0, "kδ + bδ̇ < 0 must not pull");
    }

    #[test]
    fn friction_opposes_sliding_and_is_bounded_by_mu_fn() {
        let plane = Plane {
            point: Vector3::zeros(),
            normal: Vector3::z(),
        };
        let law = KelvinVoigt {
            stiffness: 5e3,
            damping: 0.0,
            friction: 0.2,
        };
        let c = law.evaluate(
            &plane,
            &Vector3::new(0.0, 0.0, -1e-3),
            &Vector3::new(0.02, 0.0, 0.0),
        );
        assert!(c.force.x < 0.0 && (-c.force.x) <= 0.2 * c.normal_force);
    }
}
