//! Minimal spatial (Plücker) algebra in the base frame: vectors are `(angular; linear)` with
//! moments and linear velocities taken about the base origin (Featherstone's notation).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

use crate::RigidBody;

/// `[v]×`, the cross-product matrix.
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

pub(crate) fn angular(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

pub(crate) fn linear(v: &Vector6<f64>) -> Vector3<f64> {
    Vector3::new(v[3], v[4], v[5])
}

pub(crate) fn join(angular: &Vector3<f64>, linear: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(
        angular.x, angular.y, angular.z, linear.x, linear.y, linear.z,
    )
}

/// Motion cross product `v ×ₘ m = (ω × ω'; ω × v' + v₀ × ω')`.
pub(crate) fn cross_motion(v: &Vector6<f64>, m: &Vector6<f64>) -> Vector6<f64> {
    let (w, v0) = (angular(v), linear(v));
    let (w2, v2) = (angular(m), linear(m));
    join(&w.cross(&w2), &(w.cross(&v2) + v0.cross(&w2)))
}

/// Force cross product `v ×* f = (ω × n + v₀ × f; ω × f)`.
pub(crate) fn cross_force(v: &Vector6<f64>, f: &Vector6<f64>) -> Vector6<f64> {
    let (w, v0) = (angular(v), linear(v));
    let (n, f_lin) = (angular(f), linear(f));
    join(&(w.cross(&n) + v0.cross(&f_lin)), &w.cross(&f_lin))
}

/// Inertial parameters about the base origin: mass `m`, first moment `h = m c` and rotational
/// inertia `I_O` (all base-frame). Combining bodies is plain addition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OriginInertia {
    pub mass: f64,
    pub first_moment: Vector3<f64>,
    pub rotational: Matrix3<f64>,
}

impl OriginInertia {
    pub const ZERO: OriginInertia = OriginInertia {
        mass: 0.0,
        first_moment: Vector3::new(0.0, 0.0, 0.0),
        rotational: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// `body` (given in a frame with rotation `rot` and origin `pos` in the base) about the base
    /// origin: `c = pos + R r`, `I_O = R I_c Rᵀ + m(|c|² 1 − c cᵀ)` (parallel axes, SPEC §8),
    /// computed on the upper triangle (`I_O` is symmetric) and mirrored.
    pub fn from_body(body: &RigidBody, rot: &Matrix3<f64>, pos: &Vector3<f64>) -> Self {
        let m = body.mass;
        let c = pos + rot * body.com;
        // A = R I_c; (R I_c Rᵀ)ᵢⱼ = Aᵢ·Rⱼ, rows i ≤ j.
        let a = rot * body.inertia_com;
        let row = |i: usize, j: usize| {
            a[(i, 0)] * rot[(j, 0)] + a[(i, 1)] * rot[(j, 1)] + a[(i, 2)] * rot[(j, 2)]
        };
        let (cx, cy, cz) = (c.x, c.y, c.z);
        let xy = row(0, 1) - m * cx * cy;
        let xz = row(0, 2) - m * cx * cz;
        let yz = row(1, 2) - m * cy * cz;
        Self {
            mass: m,
            first_moment: c * m,
            rotational: Matrix3::new(
                row(0, 0) + m * (cy * cy + cz * cz),
                xy,
                xz,
                xy,
                row(1, 1) + m * (cx * cx + cz * cz),
                yz,
                xz,
                yz,
                row(2, 2) + m * (cx * cx + cy * cy),
            ),
        }
    }

    pub fn add(&mut self, other: &OriginInertia) {
        self.mass += other.mass;
        self.first_moment += other.first_moment;
        self.rotational += other.rotational;
    }

    /// Spatial momentum `(H_O; l) = (I_O ω + h × v₀; m v₀ + ω × h)` of velocity `v = (ω; v₀)`.
    pub fn momentum(&self, v: &Vector6<f64>) -> Vector6<f64> {
        let (w, v0) = (angular(v), linear(v));
        let h = self.first_moment;
        join(
            &(self.rotational * w + h.cross(&v0)),
            &(v0 * self.mass + w.cross(&h)),
        )
    }

    /// Writes the 6×6 spatial inertia `[[I_O, [h]×], [[h]×ᵀ, m 1]]` into `m` (every entry: no
    /// temporary to copy, as ABA fills its articulated inertias from it).
    pub fn write_matrix(&self, m: &mut Matrix6<f64>) {
        let hx = skew(&self.first_moment);
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rotational);
        m.fixed_view_mut::<3, 3>(0, 3).copy_from(&hx);
        m.fixed_view_mut::<3, 3>(3, 0).copy_from(&hx.transpose());
        m.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(Matrix3::identity() * self.mass));
    }
}

/// Unit twist of revolute joint `i` about the axis `z` through `o`: `(z; o × z)`.
pub(crate) fn joint_motion_axis(z: &Vector3<f64>, o: &Vector3<f64>) -> Vector6<f64> {
    join(z, &o.cross(z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Vector3};

    /// `Σ mₖ(|p|² 1 − p pᵀ)` of point masses at base-frame points `p`.
    fn points_about_origin(points: &[(f64, Vector3<f64>)]) -> Matrix3<f64> {
        points.iter().fold(Matrix3::zeros(), |acc, (m, p)| {
            acc + (Matrix3::identity() * p.norm_squared() - p * p.transpose()) * *m
        })
    }

    #[test]
    fn from_body_is_the_point_masses_inertia_about_the_base_origin() {
        // Four point masses in a link frame; the body is their mass, centre and inertia.
        let local = [
            (0.7, Vector3::new(0.1, -0.2, 0.05)),
            (1.3, Vector3::new(-0.15, 0.1, 0.3)),
            (0.4, Vector3::new(0.2, 0.25, -0.1)),
            (0.9, Vector3::new(0.0, -0.05, -0.2)),
        ];
        let mass: f64 = local.iter().map(|(m, _)| m).sum();
        let com = local.iter().fold(Vector3::zeros(), |a, (m, p)| a + p * *m) / mass;
        let about_com: Vec<_> = local.iter().map(|(m, p)| (*m, p - com)).collect();
        let body = RigidBody {
            mass,
            com,
            inertia_com: points_about_origin(&about_com),
        };
        let rot = *Rotation3::from_euler_angles(0.4, -1.1, 2.3).matrix();
        let pos = Vector3::new(0.5, -0.3, 0.8);
        let inertia = OriginInertia::from_body(&body, &rot, &pos);
        let world: Vec<_> = local.iter().map(|(m, p)| (*m, pos + rot * p)).collect();
        let expected = points_about_origin(&world);
        assert!(
            (inertia.rotational - expected).amax() < 1e-14,
            "{inertia:?}"
        );
        assert_eq!(inertia.rotational, inertia.rotational.transpose());
        let moment = world.iter().fold(Vector3::zeros(), |a, (m, p)| a + p * *m);
        assert!((inertia.first_moment - moment).amax() < 1e-14);
        assert_eq!(inertia.mass, mass);
    }
}
