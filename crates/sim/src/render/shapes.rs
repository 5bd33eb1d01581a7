//! The objects of a frame in camera coordinates, as the sets of sample rays that hit them:
//! the marker disk's conic, the stylus cylinder and the tool marker sphere, each with the range
//! of `x̃` a row of samples can hit it in.

use nalgebra::{Matrix3, Vector3};

/// A marker disk in camera coordinates, as the cone of rays that hit it.
///
/// The ray `t·d`, `d = (x̃, ỹ, 1)`, meets the plane `n·p = k` (`k = n·c`) at `t = k/(n·d)`, and
/// the hit is inside the disk when `|t d − c|² ≤ r²`. Multiplied by `(n·d)²/k²` that is the
/// quadratic form `dᵀ Q d ≤ 0`, `Q = I − (n cᵀ + c nᵀ)/k + (|c|² − r²) n nᵀ/k²` (the disk's
/// ellipse in the image, exactly), with `t > 0` as `k (n·d) > 0`.
pub(super) struct Disk {
    /// `Q` (symmetric).
    pub(super) conic: Matrix3<f64>,
    /// `k·n`: a ray is in front when `k n·d > 0`.
    pub(super) front: Vector3<f64>,
}

impl Disk {
    /// `None` for a disk edge-on to the camera (`k = 0`: no area in the image).
    pub(super) fn new(center: &Vector3<f64>, normal: &Vector3<f64>, radius: f64) -> Option<Self> {
        let k = normal.dot(center);
        if k == 0.0 || !k.is_finite() {
            return None;
        }
        let cross = normal * center.transpose() + center * normal.transpose();
        let conic = Matrix3::identity() - cross / k
            + normal * normal.transpose() * ((center.norm_squared() - radius * radius) / (k * k));
        Some(Self {
            conic,
            front: normal * k,
        })
    }

    /// Whether the ray through normalised image point `(x, y)` meets the disk.
    #[inline(always)]
    pub(super) fn hit(&self, x: f64, y: f64) -> bool {
        let q = &self.conic;
        let form =
            x * (q.m11 * x + 2.0 * (q.m12 * y + q.m13)) + y * (q.m22 * y + 2.0 * q.m23) + q.m33;
        form <= 0.0 && self.front.x * x + self.front.y * y + self.front.z > 0.0
    }

    /// The `x̃` that hit the disk on the row `ỹ = y`, as one closed interval: where the
    /// conic's quadratic in `x̃`, `q₁₁x̃² + 2(q₁₂ỹ + q₁₃)x̃ + (q₂₂ỹ² + 2q₂₃ỹ + q₃₃)`, is ≤ 0,
    /// with the ray in front across it. `None` when the row is not such an interval (a disk
    /// straddling the camera plane, seen as a hyperbola, or in front only in part): then
    /// [`Self::hit`] decides sample by sample.
    pub(super) fn row(&self, y: f64) -> Option<Interval> {
        let q = &self.conic;
        let (a, b, c) = (
            q.m11,
            2.0 * (q.m12 * y + q.m13),
            q.m22 * y * y + 2.0 * q.m23 * y + q.m33,
        );
        if !(a > 0.0 && b.is_finite() && c.is_finite()) {
            return None;
        }
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return Some(Interval::EMPTY);
        }
        let root = disc.sqrt();
        let (lo, hi) = ((-b - root) / (2.0 * a), (-b + root) / (2.0 * a));
        let front = |x: f64| self.front.x * x + self.front.y * y + self.front.z > 0.0;
        (front(lo) && front(hi)).then_some(Interval { lo, hi })
    }
}

/// The stylus in camera coordinates: a finite cylinder (convex, with flat end caps).
pub(super) struct Cylinder {
    /// Unit axis from the tip towards the top.
    pub(super) axis: Vector3<f64>,
    /// `tip·axis` and the length: the body spans `axis·p ∈ [tip_axial, tip_axial + length]`.
    pub(super) tip_axial: f64,
    pub(super) length: f64,
    /// The tip with its axial part removed (`a⊥`) and `a⊥·a⊥ − r²`.
    pub(super) tip_perp: Vector3<f64>,
    pub(super) tip_perp_c: f64,
}

impl Cylinder {
    /// The cylinder of `radius` from `tip` along the unit `axis` for `length` (camera frame).
    pub(super) fn new(tip: &Vector3<f64>, axis: &Vector3<f64>, length: f64, radius: f64) -> Self {
        let tip_perp = tip - axis * tip.dot(axis);
        Self {
            axis: *axis,
            tip_axial: tip.dot(axis),
            length,
            tip_perp,
            tip_perp_c: tip_perp.norm_squared() - radius * radius,
        }
    }

    /// The ray parameter where `t·d` enters the cylinder: the span inside the infinite
    /// cylinder, `|t d⊥ − a⊥|² ≤ r²`, meets the slab between the end planes. `None` for a miss
    /// or a camera inside the body.
    #[inline(always)]
    pub(super) fn hit(&self, d: &Vector3<f64>) -> Option<f64> {
        let d_axial = self.axis.dot(d);
        let a = d.norm_squared() - d_axial * d_axial;
        let b = d.dot(&self.tip_perp);
        let disc = b * b - a * self.tip_perp_c;
        if disc < 0.0 {
            return None;
        }
        let (side_in, side_out) = if a > 1e-300 {
            let (root, inv) = (disc.sqrt(), 1.0 / a);
            ((b - root) * inv, (b + root) * inv)
        } else if self.tip_perp_c <= 0.0 {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            return None;
        };
        let (slab_in, slab_out) = if d_axial != 0.0 {
            let inv = 1.0 / d_axial;
            let t0 = self.tip_axial * inv;
            let t1 = (self.tip_axial + self.length) * inv;
            (t0.min(t1), t0.max(t1))
        } else if (-self.length..=0.0).contains(&self.tip_axial) {
            (f64::NEG_INFINITY, f64::INFINITY)
        } else {
            return None;
        };
        let t_in = side_in.max(slab_in);
        (t_in > 0.0 && t_in <= side_out.min(slab_out)).then_some(t_in)
    }

    /// A range of `x̃` holding every hit on the row `ỹ = y`: where the infinite cylinder's
    /// discriminant `(d·a⊥)² − (|d|² − (d·w)²)(a⊥·a⊥ − r²)` is non-negative.
    pub(super) fn x_range(&self, y: f64) -> Interval {
        let (a, w, c) = (&self.tip_perp, &self.axis, self.tip_perp_c);
        let (p, q) = (a.x, a.y * y + a.z);
        let s = w.y * y + w.z;
        Interval::non_negative(
            p * p - c * (1.0 - w.x * w.x),
            2.0 * (p * q + c * w.x * s),
            q * q - c * (y * y + 1.0 - s * s),
        )
    }
}

/// A closed range of `x̃` (empty when `lo > hi`): the samples of a row that hit, or may.
#[derive(Debug, Clone, Copy)]
pub(super) struct Interval {
    pub(super) lo: f64,
    pub(super) hi: f64,
}

impl Interval {
    pub(super) const EMPTY: Interval = Interval {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
    };
    pub(super) const ALL: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// A range holding `{x : a x² + b x + c ≥ 0}`: the roots' span, slightly widened, for
    /// `a < 0`; everything when the set is unbounded or the coefficients are not finite.
    pub(super) fn non_negative(a: f64, b: f64, c: f64) -> Self {
        if !(a < 0.0 && b.is_finite() && c.is_finite()) {
            return Self::ALL;
        }
        let disc = b * b - 4.0 * a * c;
        if disc < 0.0 {
            return Self::EMPTY;
        }
        let root = disc.sqrt();
        let (r1, r2) = ((-b + root) / (2.0 * a), (-b - root) / (2.0 * a));
        let slack = 1e-9 * (r1.abs() + r2.abs()) + 1e-12;
        Interval {
            lo: r1.min(r2) - slack,
            hi: r1.max(r2) + slack,
        }
    }

    pub(super) fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    #[cfg(test)]
    pub(super) fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }
}

/// The tool marker in camera coordinates: a sphere seen from outside.
pub(super) struct Sphere {
    pub(super) center: Vector3<f64>,
    /// `|c|² − ρ²` (> 0: the camera is outside).
    pub(super) c: f64,
}

impl Sphere {
    /// `Some(b, disc)` when `t·d` meets the sphere in front of the camera; the hit is at
    /// `t = (b − √disc)/|d|²`, computed only when a depth comparison needs it.
    #[inline(always)]
    pub(super) fn hit(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let b = d.dot(&self.center);
        let disc = b * b - d.norm_squared() * self.c;
        (b > 0.0 && disc >= 0.0).then_some((b, disc))
    }

    pub(super) fn depth(d: &Vector3<f64>, (b, disc): (f64, f64)) -> f64 {
        (b - disc.sqrt()) / d.norm_squared()
    }

    /// A range of `x̃` holding every hit on the row `ỹ = y`: where `(d·m)² − |d|² c ≥ 0`.
    pub(super) fn x_range(&self, y: f64) -> Interval {
        let m = &self.center;
        let t = m.y * y + m.z;
        Interval::non_negative(
            m.x * m.x - self.c,
            2.0 * m.x * t,
            t * t - self.c * (y * y + 1.0),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Gaussian;

    /// A disk 0.5–3 m in front of the camera, facing anywhere, 2–50 mm in radius.
    fn random_disk(g: &mut Gaussian) -> (Vector3<f64>, Vector3<f64>, f64) {
        let center = Vector3::new(
            g.uniform(-0.3, 0.3),
            g.uniform(-0.3, 0.3),
            g.uniform(0.5, 3.0),
        );
        let normal = Vector3::new(g.sample(), g.sample(), g.sample()).normalize();
        (center, normal, g.uniform(0.002, 0.05))
    }

    #[test]
    fn the_disk_conic_agrees_with_intersecting_the_ray_and_the_plane() {
        let mut g = Gaussian::new(21, 0);
        let mut agree = 0;
        for _ in 0..200 {
            let (center, normal, radius) = random_disk(&mut g);
            let disk = Disk::new(&center, &normal, radius).unwrap();
            for _ in 0..50 {
                let aim = center + Vector3::new(g.sample(), g.sample(), g.sample()) * radius;
                let (x, y) = (aim.x / aim.z, aim.y / aim.z);
                let d = Vector3::new(x, y, 1.0);
                let t = normal.dot(&center) / normal.dot(&d);
                let direct = t > 0.0 && (d * t - center).norm() <= radius;
                let margin = ((d * t - center).norm() - radius).abs() / radius;
                if margin > 1e-9 {
                    assert_eq!(
                        disk.hit(x, y),
                        direct,
                        "disk {center:?} {normal:?} ray ({x}, {y})"
                    );
                    agree += 1;
                }
            }
        }
        assert!(agree > 9_000);
    }

    #[test]
    fn the_disk_row_interval_holds_exactly_the_hits() {
        let mut g = Gaussian::new(23, 0);
        let (mut rows, mut inside) = (0, 0);
        for _ in 0..200 {
            let (center, normal, radius) = random_disk(&mut g);
            let disk = Disk::new(&center, &normal, radius).unwrap();
            let (cx, cy) = (center.x / center.z, center.y / center.z);
            let reach = 2.0 * radius / center.z;
            for _ in 0..20 {
                let y = cy + g.uniform(-reach, reach);
                let Some(span) = disk.row(y) else { continue };
                rows += 1;
                for k in 0..50 {
                    let x = cx + reach * (f64::from(k) / 25.0 - 1.0);
                    let near_edge = (x - span.lo).abs().min((x - span.hi).abs()) < 1e-12;
                    if !near_edge {
                        assert_eq!(span.contains(x), disk.hit(x, y), "row {y}, x {x}");
                        inside += span.contains(x) as usize;
                    }
                }
            }
        }
        assert!(
            rows > 3_000 && inside > 10_000,
            "{rows} rows, {inside} hits"
        );
    }

    #[test]
    fn the_cylinder_hit_is_where_the_ray_enters_the_body() {
        let mut g = Gaussian::new(22, 0);
        let (mut hits, mut misses) = (0, 0);
        for _ in 0..200 {
            let tip = Vector3::new(
                g.uniform(-0.3, 0.3),
                g.uniform(-0.3, 0.3),
                g.uniform(1.0, 3.0),
            );
            let axis = Vector3::new(g.sample(), g.sample(), g.sample()).normalize();
            let (length, radius) = (g.uniform(0.02, 0.3), g.uniform(0.002, 0.02));
            let body = Cylinder::new(&tip, &axis, length, radius);
            let inside = |p: Vector3<f64>| {
                let h = (p - tip).dot(&axis);
                (0.0..=length).contains(&h) && (p - tip - axis * h).norm() <= radius
            };
            for _ in 0..50 {
                let aim = tip
                    + axis * g.uniform(-0.2, 1.2) * length
                    + Vector3::new(g.sample(), g.sample(), g.sample()) * radius;
                let d = Vector3::new(aim.x / aim.z, aim.y / aim.z, 1.0);
                let step = 1e-6 / d.norm();
                match body.hit(&d) {
                    Some(t) => {
                        assert!(
                            !inside(d * (t - step)) && inside(d * (t + step)),
                            "entry at {t}"
                        );
                        hits += 1;
                    }
                    None => {
                        // March along the ray through the body's depth range.
                        let (near, far) = (tip.z - 0.5, tip.z + 0.5);
                        let crossed = (0..20_000)
                            .map(|i| near + (far - near) * f64::from(i) / 20_000.0)
                            .any(|z| inside(d * z));
                        assert!(!crossed, "missed a body the ray crosses");
                        misses += 1;
                    }
                }
            }
        }
        assert!(
            hits > 1_000 && misses > 1_000,
            "{hits} hits, {misses} misses"
        );
    }
}
