//! Ground-truth metrics (SPEC §6), accumulated tick by tick from simulator truth: the true
//! path and running statistics, the accumulator ([`Metrics`]) and the [`Summary`] it
//! produces.

mod accumulator;
mod summary;

pub use accumulator::{Metrics, RunEnd, TickSample};
pub use summary::{GainReport, Summary};

use nalgebra::Vector3;

use crate::surface::{Surface, SurfaceShape};

/// The true path: the markers' (x, y) polyline lifted vertically onto the undeformed surface,
/// sampled every 0.1 mm (a curve on the surface, never a chord through it).
#[derive(Debug, Clone)]
pub struct TruePath {
    points: Vec<Vector3<f64>>,
    /// The longest segment, m: a segment lies within this of its first point.
    longest: f64,
    cursor: usize,
}

impl TruePath {
    /// Samples the lifted polyline; `None` if a sample is not above the surface.
    pub fn new(markers: &[[f64; 2]], surface: &SurfaceShape) -> Option<Self> {
        let mut points = Vec::new();
        for w in markers.windows(2) {
            let (a, b) = (w[0], w[1]);
            let length = ((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt();
            let n = ((length / 1e-4).ceil() as usize).max(1);
            for k in 0..n {
                let u = k as f64 / n as f64;
                let (x, y) = (a[0] + (b[0] - a[0]) * u, a[1] + (b[1] - a[1]) * u);
                points.push(Vector3::new(x, y, surface.height_at(x, y)?));
            }
        }
        let last = markers[markers.len() - 1];
        points.push(Vector3::new(
            last[0],
            last[1],
            surface.height_at(last[0], last[1])?,
        ));
        let longest = points
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .fold(0.0, f64::max);
        Some(Self {
            points,
            longest,
            cursor: 0,
        })
    }

    /// The sampled points.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// The segments searched from `cursor`: from 50 behind to 2000 ahead (0.2 m of path).
    fn window(&self) -> std::ops::Range<usize> {
        let last = self.points.len() - 1;
        let lo = self.cursor.saturating_sub(50);
        let hi = (self.cursor + 2000).min(last);
        lo..hi.max(lo + 1).min(last)
    }

    /// Distance from `p` to segment `j`.
    fn segment_distance(&self, j: usize, p: &Vector3<f64>) -> f64 {
        let (a, b) = (self.points[j], self.points[j + 1]);
        let ab = b - a;
        let u = ((p - a).dot(&ab) / ab.norm_squared().max(1e-30)).clamp(0.0, 1.0);
        (a + ab * u - p).norm()
    }

    /// Distance from `p` to the path, searching a window that moves forward with the tip; the
    /// cursor moves to the first nearest segment.
    ///
    /// The same answer as trying every segment of the window ([`Self::distance_exhaustive`]),
    /// with most of them skipped: segment `j + i` lies within `(i + 1)·longest` of point `j`,
    /// so while `|p − a_j| − (i + 1)·longest` exceeds a distance already found, it cannot be
    /// nearer (nor equally near, so the first nearest is kept).
    pub fn distance(&mut self, p: &Vector3<f64>) -> f64 {
        // Kept between a skipped segment's bound and the distance found, m: far above the
        // rounding of the norms (≈ 1e-16 of |p|, hence the scale).
        let margin = 1e-9 * p.norm().max(1.0);
        let window = self.window();
        if window.is_empty() {
            return f64::INFINITY;
        }
        let here = self.cursor.clamp(window.start, window.end - 1);
        let found = (here.saturating_sub(1).max(window.start)..(here + 2).min(window.end))
            .map(|j| self.segment_distance(j, p))
            .fold(f64::INFINITY, f64::min);
        let mut best = (f64::INFINITY, self.cursor);
        let mut j = window.start;
        while j < window.end {
            let ahead = (self.points[j] - p).norm() - found - margin;
            if self.longest > 0.0 && ahead >= self.longest {
                j = j
                    .saturating_add((ahead / self.longest) as usize)
                    .min(window.end);
                continue;
            }
            let d = self.segment_distance(j, p);
            if d < best.0 {
                best = (d, j);
            }
            j += 1;
        }
        self.cursor = best.1;
        best.0
    }

    /// [`Self::distance`] by trying every segment of the window (the reference it is tested
    /// against).
    #[cfg(test)]
    fn distance_exhaustive(&mut self, p: &Vector3<f64>) -> f64 {
        let mut best = (f64::INFINITY, self.cursor);
        for j in self.window() {
            let d = self.segment_distance(j, p);
            if d < best.0 {
                best = (d, j);
            }
        }
        self.cursor = best.1;
        best.0
    }
}

/// Running RMS and maximum of a signal.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Stat {
    sum_sq: f64,
    sum: f64,
    max: f64,
    count: u64,
}

impl Stat {
    /// Takes one value `x`.
    pub fn add(&mut self, x: f64) {
        self.sum_sq += x * x;
        self.sum += x;
        self.max = self.max.max(x.abs());
        self.count += 1;
    }
    /// `√(Σx²/n)`; `None` before the first value.
    pub fn rms(&self) -> Option<f64> {
        (self.count > 0).then(|| (self.sum_sq / self.count as f64).sqrt())
    }
    /// `Σx/n`; `None` before the first value.
    pub fn mean(&self) -> Option<f64> {
        (self.count > 0).then(|| self.sum / self.count as f64)
    }
    /// `max |x|`; `None` before the first value.
    pub fn max(&self) -> Option<f64> {
        (self.count > 0).then_some(self.max)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::Cylinder;

    #[test]
    fn true_path_lies_on_the_cylinder_and_distance_is_zero_on_it() {
        let surface = SurfaceShape::Cylinder(Cylinder {
            axis_point: Vector3::new(0.6, 0.0, -0.1),
            radius: 0.3,
        });
        let markers = [[0.48, 0.0], [0.60, 0.04], [0.72, 0.08]];
        let mut path = TruePath::new(&markers, &surface).unwrap();
        for p in path.points().to_vec().iter().step_by(97) {
            assert!(surface.signed_distance(p).abs() < 1e-12);
            assert!(path.distance(p) < 1e-12);
        }
        // 1 mm beside the path, in the surface, is 1 mm away.
        // At x = 0.60 the cylinder's top is flat: the offset's component across the path counts.
        let off = Vector3::new(0.60, 0.04 + 1e-3, 0.2);
        let mut fresh = TruePath::new(&markers, &surface).unwrap();
        let d = fresh.distance(&off);
        assert!(
            (d - 1e-3 * (0.12 / 0.12f64.hypot(0.04))).abs() < 2e-6,
            "{d}"
        );
    }

    #[test]
    fn pruned_search_finds_what_trying_every_segment_finds() {
        use rand::{Rng, SeedableRng};
        // A path that doubles back on itself, on a cylinder: the pruning must not skip the
        // nearer return leg.
        let surface = SurfaceShape::Cylinder(Cylinder {
            axis_point: Vector3::new(0.6, 0.0, -0.1),
            radius: 0.3,
        });
        let markers = [[0.48, 0.0], [0.60, 0.04], [0.50, 0.045], [0.72, 0.08]];
        let mut pruned = TruePath::new(&markers, &surface).unwrap();
        let mut exhaustive = pruned.clone();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let points = pruned.points().to_vec();
        // Walk along the path with jitter, with now and then a jump forward or back.
        let mut k = 0usize;
        for step in 0..3000 {
            k = if step % 200 == 199 {
                rng.random_range(0..points.len())
            } else {
                (k + rng.random_range(0..4)).min(points.len() - 1)
            };
            let jitter = Vector3::new(
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-3e-3..3e-3),
                rng.random_range(-1e-3..1e-3),
            );
            let p = points[k] + jitter;
            let (a, b) = (pruned.distance(&p), exhaustive.distance_exhaustive(&p));
            assert_eq!(a.to_bits(), b.to_bits(), "step {step}: {a} against {b}");
            assert_eq!(pruned.cursor, exhaustive.cursor, "step {step}");
        }
    }

    #[test]
    fn stat_rms_and_max() {
        let mut s = Stat::default();
        for x in [3.0, -4.0] {
            s.add(x);
        }
        assert!((s.rms().unwrap() - (12.5f64).sqrt()).abs() < 1e-12);
        assert_eq!(s.max(), Some(4.0));
        assert_eq!(Stat::default().rms(), None);
    }
}
