//! The surfaces the tool slides on (unknown to the controller): signed distance, outward
//! normal, curvature and height, for a plane of any pose, a cylinder and a Gaussian bump.

use nalgebra::{Rotation3, Unit, Vector3};

/// Geometry of a rigid surface in the base frame. "Outward" points from the material towards
/// the robot.
pub trait Surface {
    /// Signed distance of `p` from the undeformed surface, positive outside, m.
    fn signed_distance(&self, p: &Vector3<f64>) -> f64;
    /// Outward unit normal at the surface point nearest `p`.
    fn normal(&self, p: &Vector3<f64>) -> Vector3<f64>;
    /// Largest principal curvature at the nearest point, 1/m (0 for a plane).
    fn curvature(&self, p: &Vector3<f64>) -> f64;
    /// Height `z` of the surface above `(x, y)`, if the vertical through it meets the surface.
    fn height_at(&self, x: f64, y: f64) -> Option<f64>;
    /// `p` projected onto the surface along the normal.
    fn project(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p - self.normal(p) * self.signed_distance(p)
    }
}

/// A plane through `point` with unit normal `normal`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub point: Vector3<f64>,
    pub normal: Vector3<f64>,
}

impl Plane {
    /// The plane through `point` whose normal is `+z` turned by `tilt` rad about the horizontal
    /// axis at `tilt_axis` rad from `+x` (right hand) — SPEC §5 `sloped`.
    pub fn tilted(point: Vector3<f64>, tilt: f64, tilt_axis: f64) -> Self {
        let axis = Unit::new_normalize(Vector3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0));
        let normal = Rotation3::from_axis_angle(&axis, tilt) * Vector3::z();
        Self { point, normal }
    }
}

impl Surface for Plane {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.point).dot(&self.normal)
    }
    fn normal(&self, _p: &Vector3<f64>) -> Vector3<f64> {
        self.normal
    }
    fn curvature(&self, _p: &Vector3<f64>) -> f64 {
        0.0
    }
    fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let n = self.normal;
        (n.z.abs() > 1e-9)
            .then(|| self.point.z - (n.x * (x - self.point.x) + n.y * (y - self.point.y)) / n.z)
    }
}

/// A solid cylinder of `radius` whose axis is parallel to `y` through `axis_point` (SPEC §5
/// `curved`: the tool slides on its top).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cylinder {
    pub axis_point: Vector3<f64>,
    pub radius: f64,
}

impl Cylinder {
    fn radial(&self, p: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(p.x - self.axis_point.x, 0.0, p.z - self.axis_point.z)
    }
}

impl Surface for Cylinder {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.radial(p).norm() - self.radius
    }
    fn normal(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.radial(p)
            .try_normalize(1e-12)
            .unwrap_or_else(Vector3::z)
    }
    fn curvature(&self, _p: &Vector3<f64>) -> f64 {
        1.0 / self.radius
    }
    fn height_at(&self, x: f64, _y: f64) -> Option<f64> {
        let dx = x - self.axis_point.x;
        let h2 = self.radius * self.radius - dx * dx;
        (h2 >= 0.0).then(|| self.axis_point.z + h2.sqrt())
    }
}

/// A Gaussian bump `z = base + h·exp(−ρ²/2w²)` centred at `(cx, cy)` on a horizontal plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bump {
    pub center_xy: [f64; 2],
    pub base: f64,
    pub height: f64,
    pub width: f64,
}

impl Bump {
    /// Height and gradient `(f, f_x, f_y)` at `(x, y)`.
    fn graph(&self, x: f64, y: f64) -> (f64, f64, f64) {
        let (dx, dy) = (x - self.center_xy[0], y - self.center_xy[1]);
        let w2 = self.width * self.width;
        let g = self.height * (-(dx * dx + dy * dy) / (2.0 * w2)).exp();
        (self.base + g, -g * dx / w2, -g * dy / w2)
    }
}

impl Surface for Bump {
    /// First-order distance `(z − f)/√(1 + |∇f|²)`: exact to O(δ²κ), ample for sub-mm contact.
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let (f, fx, fy) = self.graph(p.x, p.y);
        (p.z - f) / (1.0 + fx * fx + fy * fy).sqrt()
    }
    fn normal(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (_, fx, fy) = self.graph(p.x, p.y);
        Vector3::new(-fx, -fy, 1.0).normalize()
    }
    fn curvature(&self, p: &Vector3<f64>) -> f64 {
        // Curvature of the graph along the radial direction, by central differences.
        let h = 1e-4;
        let (dx, dy) = (p.x - self.center_xy[0], p.y - self.center_xy[1]);
        let rho = (dx * dx + dy * dy).sqrt();
        let (ux, uy) = if rho > 1e-9 {
            (dx / rho, dy / rho)
        } else {
            (1.0, 0.0)
        };
        let f = |s: f64| self.graph(p.x + ux * s, p.y + uy * s).0;
        let (fm, f0, fp) = (f(-h), f(0.0), f(h));
        let d1 = (fp - fm) / (2.0 * h);
        let d2 = (fp - 2.0 * f0 + fm) / (h * h);
        d2.abs() / (1.0 + d1 * d1).powf(1.5)
    }
    fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        Some(self.graph(x, y).0)
    }
}

/// The built-in surfaces, dispatched without trait objects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SurfaceShape {
    Plane(Plane),
    Cylinder(Cylinder),
    Bump(Bump),
}

impl SurfaceShape {
    /// The same surface moved rigidly by `d` (base frame, m).
    pub fn translated(&self, d: &Vector3<f64>) -> SurfaceShape {
        match *self {
            SurfaceShape::Plane(mut s) => {
                s.point += d;
                SurfaceShape::Plane(s)
            }
            SurfaceShape::Cylinder(mut s) => {
                s.axis_point += d;
                SurfaceShape::Cylinder(s)
            }
            SurfaceShape::Bump(mut s) => {
                s.center_xy[0] += d.x;
                s.center_xy[1] += d.y;
                s.base += d.z;
                SurfaceShape::Bump(s)
            }
        }
    }
}

impl Surface for SurfaceShape {
    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            SurfaceShape::Plane(s) => s.signed_distance(p),
            SurfaceShape::Cylinder(s) => s.signed_distance(p),
            SurfaceShape::Bump(s) => s.signed_distance(p),
        }
    }
    fn normal(&self, p: &Vector3<f64>) -> Vector3<f64> {
        match self {
            SurfaceShape::Plane(s) => s.normal(p),
            SurfaceShape::Cylinder(s) => s.normal(p),
            SurfaceShape::Bump(s) => s.normal(p),
        }
    }
    fn curvature(&self, p: &Vector3<f64>) -> f64 {
        match self {
            SurfaceShape::Plane(s) => s.curvature(p),
            SurfaceShape::Cylinder(s) => s.curvature(p),
            SurfaceShape::Bump(s) => s.curvature(p),
        }
    }
    fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        match self {
            SurfaceShape::Plane(s) => s.height_at(x, y),
            SurfaceShape::Cylinder(s) => s.height_at(x, y),
            SurfaceShape::Bump(s) => s.height_at(x, y),
        }
    }
}

#[cfg(test)]
mod translation_tests {
    use super::*;

    #[test]
    fn a_translated_surface_moves_every_point_by_the_offset() {
        let shapes = [
            SurfaceShape::Plane(Plane::tilted(Vector3::new(0.6, 0.0, 0.2), 0.35, 0.5)),
            SurfaceShape::Cylinder(Cylinder {
                axis_point: Vector3::new(0.6, 0.0, -0.1),
                radius: 0.3,
            }),
            SurfaceShape::Bump(Bump {
                center_xy: [0.6, 0.0],
                base: 0.2,
                height: 0.02,
                width: 0.05,
            }),
        ];
        let d = Vector3::new(0.003, -0.002, 0.004);
        for shape in shapes {
            let moved = shape.translated(&d);
            for p in [
                Vector3::new(0.6, 0.01, 0.25),
                Vector3::new(0.55, -0.03, 0.21),
            ] {
                let before = shape.signed_distance(&p);
                let after = moved.signed_distance(&(p + d));
                assert!(
                    (before - after).abs() < 1e-12,
                    "{shape:?}: {before} vs {after}"
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sloped_plane_normal_is_20_degrees_from_vertical_towards_minus_y_rotated() {
        let plane = Plane::tilted(
            Vector3::new(0.6, 0.025, 0.2),
            20f64.to_radians(),
            30f64.to_radians(),
        );
        assert!((plane.normal.z - 20f64.to_radians().cos()).abs() < 1e-12);
        // Rotating +z about a = (cos30, sin30, 0) tilts it towards a × z = (sin30, −cos30, 0).
        let lean = Vector3::new(plane.normal.x, plane.normal.y, 0.0).normalize();
        assert!((lean - Vector3::new(0.5, -(3f64.sqrt()) / 2.0, 0.0)).norm() < 1e-12);
        // Height and signed distance agree.
        let z = plane.height_at(0.55, -0.05).unwrap();
        assert!(plane.signed_distance(&Vector3::new(0.55, -0.05, z)).abs() < 1e-15);
    }

    #[test]
    fn cylinder_top_is_at_0_20_and_normals_are_radial() {
        let c = Cylinder {
            axis_point: Vector3::new(0.6, 0.0, -0.1),
            radius: 0.3,
        };
        assert!((c.height_at(0.6, 0.05).unwrap() - 0.2).abs() < 1e-15);
        let p = Vector3::new(0.72, 0.08, c.height_at(0.72, 0.08).unwrap());
        assert!(c.signed_distance(&p).abs() < 1e-15);
        let slope = (c.normal(&p).x / c.normal(&p).z).atan().to_degrees();
        assert!((slope - 23.58).abs() < 0.01, "{slope}");
    }

    #[test]
    fn bump_distance_and_normal_match_finite_differences() {
        let b = Bump {
            center_xy: [0.6, 0.0],
            base: 0.2,
            height: 0.02,
            width: 0.05,
        };
        let p = Vector3::new(0.63, 0.01, 0.0);
        let z = b.height_at(p.x, p.y).unwrap();
        let h = 1e-6;
        let fx =
            (b.height_at(p.x + h, p.y).unwrap() - b.height_at(p.x - h, p.y).unwrap()) / (2.0 * h);
        let fy =
            (b.height_at(p.x, p.y + h).unwrap() - b.height_at(p.x, p.y - h).unwrap()) / (2.0 * h);
        let expected = Vector3::new(-fx, -fy, 1.0).normalize();
        assert!((b.normal(&Vector3::new(p.x, p.y, z)) - expected).norm() < 1e-8);
        // 1 mm along the normal is 1 mm of signed distance (to first order).
        let out = Vector3::new(p.x, p.y, z) + expected * 1e-3;
        assert!((b.signed_distance(&out) - 1e-3).abs() < 1e-6);
    }
}
