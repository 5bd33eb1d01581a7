//! Ground-truth metrics (SPEC §6), accumulated tick by tick from simulator truth: the true
//! path and running statistics, the accumulator ([`Metrics`]) and the [`Summary`] it
//! produces.

mod accumulator;
mod summary;

pub use accumulator::{ForceGains, Metrics, RunEnd, TickSample};
pub use summary::{GainReport, Summary};

use nalgebra::Vector3;

use crate::surface::{Surface, SurfaceShape};

/// The true path: the markers' (x, y) polyline lifted vertically onto the undeformed surface,
/// sampled every 0.1 mm (a curve on the surface, never a chord through it).
#[derive(Debug, Clone)]
pub struct TruePath {
    points: Vec<Vector3<f64>>,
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
        Some(Self { points, cursor: 0 })
    }

    /// The sampled points.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// Distance from `p` to the path, searching a window that moves forward with the tip.
    pub fn distance(&mut self, p: &Vector3<f64>) -> f64 {
        let lo = self.cursor.saturating_sub(50);
        let hi = (self.cursor + 2000).min(self.points.len() - 1);
        let mut best = (f64::INFINITY, self.cursor);
        for j in lo..hi.max(lo + 1).min(self.points.len() - 1) {
            let (a, b) = (self.points[j], self.points[j + 1]);
            let ab = b - a;
            let u = ((p - a).dot(&ab) / ab.norm_squared().max(1e-30)).clamp(0.0, 1.0);
            let d = (a + ab * u - p).norm();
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
