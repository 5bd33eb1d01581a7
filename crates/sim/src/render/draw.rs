//! Drawing the objects into the frame before noise: the pixel box an object can touch, the
//! sample grid, and the markers, per pixel the share of its `s×s` sample rays that hit them
//! (the tool is in `tool.rs`).

use std::sync::OnceLock;

use nalgebra::Vector3;
use visforce_vision::CameraPose;

use super::shapes::{Disk, Interval};
use super::{MarkerDisk, Renderer, MAX_SUPERSAMPLING};

/// Rim points used to bound a projected disk or cylinder cap.
const RIM_POINTS: usize = 16;
/// Bounding boxes are grown by this many pixels.
const BOX_MARGIN_PX: f64 = 1.0;
/// Points closer than this to the camera plane (`z_c`, m) count as behind it.
const MIN_DEPTH_M: f64 = 1e-9;

/// An inclusive pixel rectangle.
#[derive(Debug, Clone, Copy)]
pub(super) struct PixelBox {
    pub(super) x0: usize,
    pub(super) x1: usize,
    pub(super) y0: usize,
    pub(super) y1: usize,
}

/// Where to put the samples of one pixel and how to step from pixel to pixel, in normalised
/// camera coordinates `x̃ = (u − u₀)·s/f`.
pub(super) struct SampleGrid {
    pub(super) n: usize,
    /// Sub-pixel offsets from the pixel centre, px: `(i + ½)/n − ½`.
    pub(super) offsets: [f64; MAX_SUPERSAMPLING],
    /// Normalised units per pixel, `s/f`.
    pub(super) scale: f64,
    pub(super) u0: f64,
    pub(super) v0: f64,
}

impl SampleGrid {
    pub(super) fn x(&self, pixel: usize, i: usize) -> f64 {
        (pixel as f64 - self.u0 + self.offsets[i]) * self.scale
    }

    /// `x̃` of sample column `g = pixel·n + i` of the row: [`Self::x`]`(pixel, i)`, the same bits.
    pub(super) fn column_x(&self, g: i64) -> f64 {
        let n = self.n as i64;
        self.x((g / n) as usize, (g % n) as usize)
    }

    pub(super) fn y(&self, pixel: usize, j: usize) -> f64 {
        (pixel as f64 - self.v0 + self.offsets[j]) * self.scale
    }

    pub(super) fn samples(&self) -> f64 {
        (self.n * self.n) as f64
    }

    /// How many of pixel `pixel`'s `n` sample columns have `span.lo ≤ x̃ ≤ span.hi`.
    #[cfg(test)]
    pub(super) fn count_within(&self, pixel: usize, span: &Interval) -> usize {
        self.count_in(pixel, self.columns(span))
    }

    /// The sample columns of the whole row inside `span`, numbered `g = pixel·n + i` across
    /// the image: `x̃_g = ((g + ½)/n − ½ − u₀)·scale`, so `g = (x̃/scale + u₀ + ½)·n − ½`.
    /// `None` when no column can be inside.
    pub(super) fn columns(&self, span: &Interval) -> Option<(i64, i64)> {
        if span.is_empty() {
            return None;
        }
        let n = self.n as f64;
        let index = |x: f64| (x / self.scale + self.u0 + 0.5) * n - 0.5;
        let (lo, hi) = (index(span.lo), index(span.hi));
        if lo.is_nan() || hi.is_nan() {
            return None;
        }
        // Far beyond any image (and ±∞) saturate; the counts only need the order.
        let (first, last) = (ceil_i64(lo), floor_i64(hi));
        (first <= last).then_some((first, last))
    }

    /// How many of pixel `pixel`'s sample columns fall in `columns` (from [`Self::columns`]):
    /// integer arithmetic only.
    pub(super) fn count_in(&self, pixel: usize, columns: Option<(i64, i64)>) -> usize {
        let Some((first, last)) = columns else {
            return 0;
        };
        let n = self.n as i64;
        let start = pixel as i64 * n;
        let (lo, hi) = (first.max(start), last.min(start + n - 1));
        if hi >= lo {
            (hi - lo + 1) as usize
        } else {
            0
        }
    }
}

impl Renderer {
    pub(super) fn draw_marker(
        &mut self,
        pose: &CameraPose,
        marker: &MarkerDisk,
        grid: &SampleGrid,
    ) {
        let radius = 0.5 * self.config.marker_diameter_m;
        let normal = pose.rotation * marker.normal;
        let norm = normal.norm();
        let center = pose.to_camera(&marker.center);
        let finite = center.iter().all(|v| v.is_finite());
        if !(radius > 0.0 && radius.is_finite() && norm > 0.0 && norm.is_finite() && finite) {
            return;
        }
        let normal = normal / norm;
        let Some(bbox) = self.disk_box(&center, &normal, radius) else {
            return;
        };
        let Some(disk) = Disk::new(&center, &normal, radius) else {
            return;
        };
        let level = self.config.marker_level as f32;
        self.mark_dirty(&bbox);
        let w = self.intrinsics.width;
        // Per sample row of the current pixel row, the sample columns that hit (outer
        // `None`: ask each sample).
        let mut rows = [None; MAX_SUPERSAMPLING];
        for py in bbox.y0..=bbox.y1 {
            let mut any = false;
            for (j, row) in rows.iter_mut().enumerate().take(grid.n) {
                *row = disk.row(grid.y(py, j)).map(|span| grid.columns(&span));
                any |= !matches!(row, Some(None));
            }
            if !any {
                continue;
            }
            for px in bbox.x0..=bbox.x1 {
                let mut inside = 0usize;
                for (j, row) in rows.iter().enumerate().take(grid.n) {
                    inside += match row {
                        Some(columns) => grid.count_in(px, *columns),
                        None => {
                            let y = grid.y(py, j);
                            (0..grid.n).filter(|&i| disk.hit(grid.x(px, i), y)).count()
                        }
                    };
                }
                if inside > 0 {
                    let coverage = (inside as f64 / grid.samples()) as f32;
                    let p = &mut self.accum[py * w + px];
                    *p += coverage * (level - *p);
                }
            }
        }
    }

    /// The pixels a disk (camera frame; unit normal) can touch: the box of the projected rim
    /// polygon circumscribing the disk, plus a margin. `None` when the disk is behind the camera
    /// or off the image; the whole image when it straddles the camera plane.
    pub(super) fn disk_box(
        &self,
        center: &Vector3<f64>,
        normal: &Vector3<f64>,
        radius: f64,
    ) -> Option<PixelBox> {
        self.points_box(rim_points(center, normal, radius))
    }

    /// The pixels a cylinder (camera frame; unit axis from `tip` to `top`) can touch: the box
    /// of both end caps' rim polygons, whose convex hull holds it (either end may be off the
    /// image while the body crosses it).
    pub(super) fn cylinder_box(
        &self,
        tip: &Vector3<f64>,
        top: &Vector3<f64>,
        axis: &Vector3<f64>,
        radius: f64,
    ) -> Option<PixelBox> {
        self.points_box(rim_points(tip, axis, radius).chain(rim_points(top, axis, radius)))
    }

    /// The pixels a sphere (camera frame) can touch: the box of its bounding cube's corners.
    pub(super) fn sphere_box(&self, center: &Vector3<f64>, radius: f64) -> Option<PixelBox> {
        let points = (0..8).map(|i| {
            let corner = |bit: usize| if i & bit != 0 { radius } else { -radius };
            center + Vector3::new(corner(1), corner(2), corner(4))
        });
        self.points_box(points)
    }

    /// The pixel box of the projections of points (camera frame) whose convex hull holds the
    /// object: exact for a hull in front of the camera, since a perspective projection keeps
    /// convexity.
    fn points_box(&self, points: impl Iterator<Item = Vector3<f64>>) -> Option<PixelBox> {
        let k = &self.intrinsics;
        let (w, h) = (k.width, k.height);
        if w == 0 || h == 0 {
            return None;
        }
        let to_px = k.focal_m / k.pixel_m;
        let (mut umin, mut umax, mut vmin, mut vmax) = (
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::INFINITY,
            f64::NEG_INFINITY,
        );
        let (mut front, mut behind) = (0usize, 0usize);
        for p in points {
            if !p.iter().all(|v| v.is_finite()) {
                return None;
            }
            if p.z <= MIN_DEPTH_M {
                behind += 1;
                continue;
            }
            front += 1;
            let u = k.u0 + to_px * p.x / p.z;
            let v = k.v0 + to_px * p.y / p.z;
            umin = umin.min(u);
            umax = umax.max(u);
            vmin = vmin.min(v);
            vmax = vmax.max(v);
        }
        if front == 0 {
            return None;
        }
        if behind > 0 {
            return Some(PixelBox {
                x0: 0,
                x1: w - 1,
                y0: 0,
                y1: h - 1,
            });
        }
        let range = |lo: f64, hi: f64, n: usize| -> Option<(usize, usize)> {
            let lo = (lo - BOX_MARGIN_PX).floor();
            let hi = (hi + BOX_MARGIN_PX).ceil();
            if !(lo.is_finite() && hi.is_finite()) || hi < 0.0 || lo > (n - 1) as f64 {
                return None;
            }
            Some((lo.max(0.0) as usize, hi.min((n - 1) as f64) as usize))
        };
        let (x0, x1) = range(umin, umax, w)?;
        let (y0, y1) = range(vmin, vmax, h)?;
        Some(PixelBox { x0, x1, y0, y1 })
    }

    pub(super) fn mark_dirty(&mut self, bbox: &PixelBox) {
        for span in &mut self.dirty[bbox.y0..=bbox.y1] {
            span.include(bbox.x0, bbox.x1);
        }
    }
}

/// The [`RIM_POINTS`] corners of the polygon circumscribing a disk (camera frame; unit normal).
fn rim_points(
    center: &Vector3<f64>,
    normal: &Vector3<f64>,
    radius: f64,
) -> impl Iterator<Item = Vector3<f64>> + Clone {
    let e1 = normal.cross(&Vector3::x());
    let e1 = if e1.norm_squared() > 1e-6 {
        e1
    } else {
        normal.cross(&Vector3::y())
    };
    let e1 = e1.normalize();
    let e2 = normal.cross(&e1);
    let rim = radius / (std::f64::consts::PI / RIM_POINTS as f64).cos();
    let center = *center;
    rim_directions()
        .iter()
        .map(move |&(s, c)| center + (e1 * c + e2 * s) * rim)
}

/// `⌈x⌉` without a call (the x86-64 baseline has no rounding instruction, and `f64::ceil`
/// becomes a libm call): exact for every `x` that fits, saturating beyond (and at ±∞); NaN
/// gives 0.
fn ceil_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) < x {
        t.saturating_add(1)
    } else {
        t
    }
}

/// `⌊x⌋` as [`ceil_i64`] does `⌈x⌉`.
fn floor_i64(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// `(sin, cos)` of the [`RIM_POINTS`] rim directions, `2πi/RIM_POINTS`: computed once.
fn rim_directions() -> &'static [(f64, f64); RIM_POINTS] {
    static RIM: OnceLock<[(f64, f64); RIM_POINTS]> = OnceLock::new();
    RIM.get_or_init(|| {
        std::array::from_fn(|i| (std::f64::consts::TAU * i as f64 / RIM_POINTS as f64).sin_cos())
    })
}

pub(super) fn union(a: PixelBox, b: PixelBox) -> PixelBox {
    PixelBox {
        x0: a.x0.min(b.x0),
        x1: a.x1.max(b.x1),
        y0: a.y0.min(b.y0),
        y1: a.y1.max(b.y1),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Gaussian;

    #[test]
    fn integer_floor_and_ceil_agree_with_the_library() {
        let mut g = Gaussian::new(32, 0);
        let mut values: Vec<f64> = (0..10_000).map(|_| g.uniform(-1e6, 1e6)).collect();
        values.extend([
            0.0,
            -0.0,
            1.0,
            -1.0,
            0.5,
            -0.5,
            2.0f64.powi(52) + 1.0,
            -(2.0f64.powi(53)),
        ]);
        values.extend((0..100).map(|i| f64::from(i) - 50.0));
        for x in values {
            assert_eq!(floor_i64(x), x.floor() as i64, "⌊{x}⌋");
            assert_eq!(ceil_i64(x), x.ceil() as i64, "⌈{x}⌉");
        }
        assert_eq!(floor_i64(f64::INFINITY), i64::MAX);
        assert_eq!(ceil_i64(f64::NEG_INFINITY), i64::MIN);
        assert_eq!(floor_i64(1e300), i64::MAX);
        assert_eq!(ceil_i64(-1e300), i64::MIN);
    }

    #[test]
    fn counting_the_samples_in_a_span_agrees_with_visiting_them() {
        let mut g = Gaussian::new(31, 0);
        for n in [1, 3, 8] {
            let mut offsets = [0.0; MAX_SUPERSAMPLING];
            for (i, o) in offsets.iter_mut().enumerate().take(n) {
                *o = (i as f64 + 0.5) / n as f64 - 0.5;
            }
            let grid = SampleGrid {
                n,
                offsets,
                scale: 1.0 / 1600.0,
                u0: 127.5,
                v0: 127.5,
            };
            for _ in 0..2000 {
                let px = g.uniform(0.0, 255.0) as usize;
                let centre = grid.x(px, 0) + g.uniform(-2.0, 2.0) * grid.scale;
                let half = g.uniform(0.0, 1.5) * grid.scale;
                let span = Interval {
                    lo: centre - half,
                    hi: centre + half,
                };
                let visited = (0..n).filter(|&i| span.contains(grid.x(px, i))).count();
                assert_eq!(grid.count_within(px, &span), visited, "n {n}, px {px}");
            }
            assert_eq!(grid.count_within(10, &Interval::EMPTY), 0);
            let nan = Interval {
                lo: f64::NAN,
                hi: 1.0,
            };
            assert_eq!(grid.columns(&nan), None);
            assert_eq!(grid.count_within(10, &Interval::ALL), n);
        }
    }
}
