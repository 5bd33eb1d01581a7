//! The ceiling camera's 8-bit frames (SPEC §1 Camera, §4 Images): a noisy constant background,
//! dark flat marker disks on the surface, the stylus and its bright spherical marker, drawn by
//! supersampled ray casting (perspective-correct and anti-aliased), optionally blurred, then
//! camera noise, clamped and rounded to `u8`.
//!
//! Each sample ray leaves the optical centre along `(x̃, ỹ, 1)` in camera coordinates, i.e.
//! along `Rᵀ·(x̃, ỹ, 1)` in the base frame, with `x̃ = (u − u₀)·s/f` (SPEC §4). The objects are
//! moved into camera coordinates once per frame (`p_c = R p_b + S`, (4.30)) so that the
//! per-sample work is a few multiply-adds; the geometry is the same.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};
use visforce_control::vision::{CameraIntrinsics, CameraPose, GreyImage};

use crate::noise::Gaussian;

/// Supersampling is clamped to `1..=MAX_SUPERSAMPLING` per axis (a fixed-size stack table).
const MAX_SUPERSAMPLING: usize = 32;
/// Rim points used to bound a projected disk or cylinder cap.
const RIM_POINTS: usize = 16;
/// Bounding boxes are grown by this many pixels.
const BOX_MARGIN_PX: f64 = 1.0;
/// Points closer than this to the camera plane (`z_c`, m) count as behind it.
const MIN_DEPTH_M: f64 = 1e-9;

/// Diameter of a path marker, m (8 mm, SPEC §4 Path): the renderer's default, and the unit of
/// the closest spacing of markers the scenario check allows with vision guidance.
pub const MARKER_DIAMETER_M: f64 = 0.008;

/// What the rendered frame looks like (SPEC §4 Images). Grey levels are 0–255.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RenderConfig {
    /// Background grey level (the table top).
    pub background: f64,
    /// Camera noise σ, grey levels, added to every pixel after the objects and the blur.
    pub background_noise: f64,
    /// Grey level of the path markers (dark dots, SPEC §4 Path).
    pub marker_level: f64,
    /// Path marker diameter, m (8 mm, SPEC §4 Path).
    pub marker_diameter_m: f64,
    /// Grey level of the tool marker (bright, SPEC §1 Tool).
    pub tool_marker_level: f64,
    /// Tool marker (a sphere) diameter, m.
    pub tool_marker_diameter_m: f64,
    /// Grey level of the stylus body.
    pub tool_level: f64,
    /// Stylus radius, m.
    pub tool_radius_m: f64,
    /// Gaussian blur σ, px, applied before the noise; 0 turns it off.
    pub blur_sigma_px: f64,
    /// Samples per pixel along each axis (`s` gives `s×s` samples), clamped to 1–32.
    pub supersampling: usize,
}

impl Default for RenderConfig {
    /// Mid-grey table, σ = 2 grey levels of camera noise, 8 mm dark markers, a 12 mm bright
    /// tool marker on a 10 mm stylus, no blur, 8×8 samples per pixel: an 8 mm marker is
    /// only 3 px across at 2 m, and 4×4 samples leave up to 3 % error in its area and 0.045 px in
    /// its centroid, 8×8 1.4 % and 0.022 px (SPEC §4 Images).
    fn default() -> Self {
        Self {
            background: 150.0,
            background_noise: 2.0,
            marker_level: 40.0,
            marker_diameter_m: MARKER_DIAMETER_M,
            tool_marker_level: 250.0,
            tool_marker_diameter_m: 0.012,
            tool_level: 90.0,
            tool_radius_m: 0.005,
            blur_sigma_px: 0.0,
            supersampling: 8,
        }
    }
}

/// A path marker (SPEC §4 Path): a flat disk of diameter `marker_diameter_m` on the surface,
/// seen from either side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerDisk {
    /// Centre, base frame, m.
    pub center: Vector3<f64>,
    /// Normal of the disk's plane, base frame (any non-zero length).
    pub normal: Vector3<f64>,
}

/// The tool as the camera sees it (SPEC §1 Tool), base frame: a cylinder (the stylus, with
/// flat end caps) from `tip` up to `top` of radius `tool_radius_m`, and the bright spherical
/// marker centred at `marker`.
///
/// With SPEC §1's geometry (marker 5 cm below the flange on the stylus) a `top` at the flange
/// buries the 12 mm sphere in the 10 mm stylus: from the default camera only ≈ 29 % of it shows
/// and its blob centroid moves ≈ 1.1 px. `top = marker` shows the whole sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolGeometry {
    /// The stylus tip, base frame, m.
    pub tip: Vector3<f64>,
    /// The other end of the stylus, base frame, m.
    pub top: Vector3<f64>,
    /// The tool marker's centre, base frame, m.
    pub marker: Vector3<f64>,
}

/// An inclusive pixel rectangle.
#[derive(Debug, Clone, Copy)]
struct PixelBox {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

/// An inclusive run of columns in one row; empty when `lo > hi`.
#[derive(Debug, Clone, Copy)]
struct Span {
    lo: usize,
    hi: usize,
}

impl Span {
    const EMPTY: Span = Span {
        lo: usize::MAX,
        hi: 0,
    };

    fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    fn include(&mut self, lo: usize, hi: usize) {
        self.lo = self.lo.min(lo);
        self.hi = self.hi.max(hi);
    }
}

/// Where to put the samples of one pixel and how to step from pixel to pixel, in normalised
/// camera coordinates `x̃ = (u − u₀)·s/f`.
struct SampleGrid {
    n: usize,
    /// Sub-pixel offsets from the pixel centre, px: `(i + ½)/n − ½`.
    offsets: [f64; MAX_SUPERSAMPLING],
    /// Normalised units per pixel, `s/f`.
    scale: f64,
    u0: f64,
    v0: f64,
}

impl SampleGrid {
    fn x(&self, pixel: usize, i: usize) -> f64 {
        (pixel as f64 - self.u0 + self.offsets[i]) * self.scale
    }

    fn y(&self, pixel: usize, j: usize) -> f64 {
        (pixel as f64 - self.v0 + self.offsets[j]) * self.scale
    }

    fn samples(&self) -> f64 {
        (self.n * self.n) as f64
    }
}

/// A marker disk in camera coordinates, as the cone of rays that hit it.
///
/// The ray `t·d`, `d = (x̃, ỹ, 1)`, meets the plane `n·p = k` (`k = n·c`) at `t = k/(n·d)`, and
/// the hit is inside the disk when `|t d − c|² ≤ r²`. Multiplied by `(n·d)²/k²` that is the
/// quadratic form `dᵀ Q d ≤ 0`, `Q = I − (n cᵀ + c nᵀ)/k + (|c|² − r²) n nᵀ/k²` (the disk's
/// ellipse in the image, exactly), with `t > 0` as `k (n·d) > 0`.
struct Disk {
    /// `Q` (symmetric).
    conic: Matrix3<f64>,
    /// `k·n`: a ray is in front when `k n·d > 0`.
    front: Vector3<f64>,
}

impl Disk {
    /// `None` for a disk edge-on to the camera (`k = 0`: no area in the image).
    fn new(center: &Vector3<f64>, normal: &Vector3<f64>, radius: f64) -> Option<Self> {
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
    fn hit(&self, x: f64, y: f64) -> bool {
        let q = &self.conic;
        let form =
            x * (q.m11 * x + 2.0 * (q.m12 * y + q.m13)) + y * (q.m22 * y + 2.0 * q.m23) + q.m33;
        form <= 0.0 && self.front.x * x + self.front.y * y + self.front.z > 0.0
    }
}

/// The stylus in camera coordinates: a finite cylinder (convex, with flat end caps).
struct Cylinder {
    /// Unit axis from the tip towards the top.
    axis: Vector3<f64>,
    /// `tip·axis` and the length: the body spans `axis·p ∈ [tip_axial, tip_axial + length]`.
    tip_axial: f64,
    length: f64,
    /// The tip with its axial part removed (`a⊥`) and `a⊥·a⊥ − r²`.
    tip_perp: Vector3<f64>,
    tip_perp_c: f64,
}

impl Cylinder {
    /// The ray parameter where `t·d` enters the cylinder: the span inside the infinite
    /// cylinder, `|t d⊥ − a⊥|² ≤ r²`, meets the slab between the end planes. `None` for a miss
    /// or a camera inside the body.
    fn hit(&self, d: &Vector3<f64>) -> Option<f64> {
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
    fn x_range(&self, y: f64) -> Interval {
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

/// A closed range of `x̃` (empty when `lo > hi`), used to skip samples that cannot hit.
#[derive(Debug, Clone, Copy)]
struct Interval {
    lo: f64,
    hi: f64,
}

impl Interval {
    const EMPTY: Interval = Interval {
        lo: f64::INFINITY,
        hi: f64::NEG_INFINITY,
    };
    const ALL: Interval = Interval {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// A range holding `{x : a x² + b x + c ≥ 0}`: the roots' span, slightly widened, for
    /// `a < 0`; everything when the set is unbounded or the coefficients are not finite.
    fn non_negative(a: f64, b: f64, c: f64) -> Self {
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

    fn hull(self, other: Interval) -> Interval {
        Interval {
            lo: self.lo.min(other.lo),
            hi: self.hi.max(other.hi),
        }
    }

    fn is_empty(&self) -> bool {
        self.lo > self.hi
    }

    fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    fn overlaps(&self, other: &Interval) -> bool {
        self.lo <= other.hi && other.lo <= self.hi
    }
}

/// The tool marker in camera coordinates: a sphere seen from outside.
struct Sphere {
    center: Vector3<f64>,
    /// `|c|² − ρ²` (> 0: the camera is outside).
    c: f64,
}

impl Sphere {
    /// `Some(b, disc)` when `t·d` meets the sphere in front of the camera; the hit is at
    /// `t = (b − √disc)/|d|²`, computed only when a depth comparison needs it.
    fn hit(&self, d: &Vector3<f64>) -> Option<(f64, f64)> {
        let b = d.dot(&self.center);
        let disc = b * b - d.norm_squared() * self.c;
        (b > 0.0 && disc >= 0.0).then_some((b, disc))
    }

    fn depth(d: &Vector3<f64>, (b, disc): (f64, f64)) -> f64 {
        (b - disc.sqrt()) / d.norm_squared()
    }

    /// A range of `x̃` holding every hit on the row `ỹ = y`: where `(d·m)² − |d|² c ≥ 0`.
    fn x_range(&self, y: f64) -> Interval {
        let m = &self.center;
        let t = m.y * y + m.z;
        Interval::non_negative(
            m.x * m.x - self.c,
            2.0 * m.x * t,
            t * t - self.c * (y * y + 1.0),
        )
    }
}

/// The frame renderer (SPEC §4 Images): configuration, intrinsics and preallocated workspace,
/// so that [`Renderer::render`] does not allocate.
#[derive(Debug, Clone)]
pub struct Renderer {
    config: RenderConfig,
    intrinsics: CameraIntrinsics,
    /// The frame before noise, grey levels.
    accum: Vec<f32>,
    /// The horizontally blurred frame (empty without blur).
    blur_tmp: Vec<f32>,
    /// Normalised blur kernel of `2·radius + 1` taps (empty without blur).
    kernel: Vec<f32>,
    /// Per row, the columns an object may have touched this frame.
    dirty: Vec<Span>,
    /// Per row, the columns the blur's vertical pass must write.
    dirty_blur: Vec<Span>,
    normal: NormalTable,
}

impl Renderer {
    /// A renderer for `intrinsics` (SPEC §1 Camera) with `config` (SPEC §4 Images); allocates
    /// every buffer a frame needs. Out-of-range settings are made harmless: non-finite or
    /// negative sizes hide that object, a non-finite or non-positive blur σ or noise σ turns it
    /// off, and the blur radius is limited to the image size.
    pub fn new(config: RenderConfig, intrinsics: CameraIntrinsics) -> Self {
        let n = intrinsics.width.saturating_mul(intrinsics.height);
        let sigma = config.blur_sigma_px;
        let max_radius = intrinsics.width.max(intrinsics.height);
        let radius = if sigma.is_finite() && sigma > 0.0 {
            ((3.0 * sigma).ceil() as usize).min(max_radius)
        } else {
            0
        };
        let kernel = if radius > 0 {
            let taps: Vec<f64> = (0..=2 * radius)
                .map(|i| {
                    let x = i as f64 - radius as f64;
                    (-0.5 * (x / sigma).powi(2)).exp()
                })
                .collect();
            let sum: f64 = taps.iter().sum();
            taps.iter().map(|k| (k / sum) as f32).collect()
        } else {
            Vec::new()
        };
        Self {
            config,
            intrinsics,
            accum: vec![0.0; n],
            blur_tmp: if radius > 0 { vec![0.0; n] } else { Vec::new() },
            kernel,
            dirty: vec![Span::EMPTY; intrinsics.height],
            dirty_blur: if radius > 0 {
                vec![Span::EMPTY; intrinsics.height]
            } else {
                Vec::new()
            },
            normal: NormalTable::new(),
        }
    }

    /// The configuration in use.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// The intrinsics in use.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// Renders one frame (SPEC §4 Images) seen from `pose` (SPEC §1 Camera, `p_c = R p_b + S`)
    /// into `out`: background, `markers` (painted in order), then the tool's body and marker
    /// (nearest hit per sample), each anti-aliased by `s×s` samples per pixel; then the blur,
    /// then `background_noise`·N(0, 1) on every pixel, clamped to 0–255 and rounded. The noise
    /// takes two draws from `noise` per frame (they seed the frame's stream), so a seed fixes
    /// every frame.
    ///
    /// `out` should be `intrinsics.width × height`; another size is replaced by one (the only
    /// allocation). Objects behind the camera, with non-finite geometry or of zero size are
    /// skipped; one that straddles the camera plane is ray-cast over the whole image.
    pub fn render(
        &mut self,
        pose: &CameraPose,
        markers: &[MarkerDisk],
        tool: Option<&ToolGeometry>,
        noise: &mut Gaussian,
        out: &mut GreyImage,
    ) {
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        if out.width() != w || out.height() != h {
            *out = GreyImage::new(w, h);
        }
        self.accum.fill(self.config.background as f32);
        self.dirty.fill(Span::EMPTY);

        let k = &self.intrinsics;
        let scale = k.pixel_m / k.focal_m;
        let pose_ok = pose
            .rotation
            .iter()
            .chain(pose.translation.iter())
            .all(|v| v.is_finite());
        if pose_ok && scale.is_finite() && scale > 0.0 && k.u0.is_finite() && k.v0.is_finite() {
            let n = self.config.supersampling.clamp(1, MAX_SUPERSAMPLING);
            let mut offsets = [0.0; MAX_SUPERSAMPLING];
            for (i, o) in offsets.iter_mut().enumerate().take(n) {
                *o = (i as f64 + 0.5) / n as f64 - 0.5;
            }
            let grid = SampleGrid {
                n,
                offsets,
                scale,
                u0: k.u0,
                v0: k.v0,
            };
            for marker in markers {
                self.draw_marker(pose, marker, &grid);
            }
            if let Some(tool) = tool {
                self.draw_tool(pose, tool, &grid);
            }
        }

        self.blur();
        self.finish(noise, out);
    }

    fn draw_marker(&mut self, pose: &CameraPose, marker: &MarkerDisk, grid: &SampleGrid) {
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
        for py in bbox.y0..=bbox.y1 {
            for px in bbox.x0..=bbox.x1 {
                let mut inside = 0usize;
                for j in 0..grid.n {
                    let y = grid.y(py, j);
                    for i in 0..grid.n {
                        inside += disk.hit(grid.x(px, i), y) as usize;
                    }
                }
                if inside > 0 {
                    let coverage = (inside as f64 / grid.samples()) as f32;
                    let p = &mut self.accum[py * w + px];
                    *p += coverage * (level - *p);
                }
            }
        }
    }

    fn draw_tool(&mut self, pose: &CameraPose, tool: &ToolGeometry, grid: &SampleGrid) {
        let c = &self.config;
        let finite = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        let positive = |v: f64| v > 0.0 && v.is_finite();
        let mut bbox: Option<PixelBox> = None;
        let mut grow = |b: PixelBox| bbox = Some(bbox.map_or(b, |a| union(a, b)));

        let tip = pose.to_camera(&tool.tip);
        let top = pose.to_camera(&tool.top);
        let length = (top - tip).norm();
        let radius = c.tool_radius_m;
        let mut body = None;
        if finite(&tip) && finite(&top) && positive(radius) && positive(length) {
            let axis = (top - tip) / length;
            if let (Some(a), Some(b)) = (
                self.disk_box(&tip, &axis, radius),
                self.disk_box(&top, &axis, radius),
            ) {
                grow(union(a, b));
                let tip_perp = tip - axis * tip.dot(&axis);
                body = Some(Cylinder {
                    axis,
                    tip_axial: tip.dot(&axis),
                    length,
                    tip_perp,
                    tip_perp_c: tip_perp.norm_squared() - radius * radius,
                });
            }
        }

        let center = pose.to_camera(&tool.marker);
        let marker_radius = 0.5 * c.tool_marker_diameter_m;
        let mut ball = None;
        let outside = center.norm_squared() > marker_radius * marker_radius;
        if finite(&center) && positive(marker_radius) && outside {
            if let Some(b) = self.sphere_box(&center, marker_radius) {
                grow(b);
                ball = Some(Sphere {
                    center,
                    c: center.norm_squared() - marker_radius * marker_radius,
                });
            }
        }

        let Some(bbox) = bbox else {
            return;
        };
        let (body_level, marker_level) = (c.tool_level, c.tool_marker_level);
        self.mark_dirty(&bbox);
        let w = self.intrinsics.width;
        // Per sample row of the current pixel row, the x̃ that can hit the body or the ball.
        let mut body_rows = [Interval::EMPTY; MAX_SUPERSAMPLING];
        let mut ball_rows = [Interval::EMPTY; MAX_SUPERSAMPLING];
        let last = grid.n - 1;
        for py in bbox.y0..=bbox.y1 {
            let (mut body_hull, mut ball_hull) = (Interval::EMPTY, Interval::EMPTY);
            for j in 0..grid.n {
                let y = grid.y(py, j);
                body_rows[j] = body.as_ref().map_or(Interval::EMPTY, |b| b.x_range(y));
                ball_rows[j] = ball.as_ref().map_or(Interval::EMPTY, |s| s.x_range(y));
                body_hull = body_hull.hull(body_rows[j]);
                ball_hull = ball_hull.hull(ball_rows[j]);
            }
            let row_hull = body_hull.hull(ball_hull);
            if row_hull.is_empty() {
                continue;
            }
            for px in bbox.x0..=bbox.x1 {
                let span = Interval {
                    lo: grid.x(px, 0),
                    hi: grid.x(px, last),
                };
                if !span.overlaps(&row_hull) {
                    continue;
                }
                // The body's silhouette is convex: when the corner samples all hit it, every
                // sample between them does.
                if let (Some(b), false) = (&body, span.overlaps(&ball_hull)) {
                    let corner = |i, j| b.hit(&Vector3::new(grid.x(px, i), grid.y(py, j), 1.0));
                    let corners = [(0, 0), (last, 0), (0, last), (last, last)];
                    if corners.iter().all(|&(i, j)| corner(i, j).is_some()) {
                        self.accum[py * w + px] = body_level as f32;
                        continue;
                    }
                }
                let (mut hits, mut bright) = (0usize, 0usize);
                for j in 0..grid.n {
                    let (body_row, ball_row) = (body_rows[j], ball_rows[j]);
                    if !span.overlaps(&body_row.hull(ball_row)) {
                        continue;
                    }
                    let y = grid.y(py, j);
                    for i in 0..grid.n {
                        let x = grid.x(px, i);
                        let (may_body, may_ball) = (body_row.contains(x), ball_row.contains(x));
                        if !(may_body || may_ball) {
                            continue;
                        }
                        let d = Vector3::new(x, y, 1.0);
                        let on_ball = ball.as_ref().filter(|_| may_ball).and_then(|s| s.hit(&d));
                        let on_body = body.as_ref().filter(|_| may_body).and_then(|b| b.hit(&d));
                        match (on_body, on_ball) {
                            (None, None) => continue,
                            (Some(t), Some(hit)) if t < Sphere::depth(&d, hit) => {}
                            (_, Some(_)) => bright += 1,
                            (Some(_), None) => {}
                        }
                        hits += 1;
                    }
                }
                if hits > 0 {
                    let total = grid.samples();
                    let sum = bright as f64 * marker_level + (hits - bright) as f64 * body_level;
                    let p = &mut self.accum[py * w + px];
                    *p = (f64::from(*p) * (1.0 - hits as f64 / total) + sum / total) as f32;
                }
            }
        }
    }

    /// The pixels a disk (camera frame; unit normal) can touch: the box of the projected rim
    /// polygon circumscribing the disk, plus a margin. `None` when the disk is behind the camera
    /// or off the image; the whole image when it straddles the camera plane.
    fn disk_box(
        &self,
        center: &Vector3<f64>,
        normal: &Vector3<f64>,
        radius: f64,
    ) -> Option<PixelBox> {
        let e1 = normal.cross(&Vector3::x());
        let e1 = if e1.norm_squared() > 1e-6 {
            e1
        } else {
            normal.cross(&Vector3::y())
        };
        let e1 = e1.normalize();
        let e2 = normal.cross(&e1);
        let rim = radius / (std::f64::consts::PI / RIM_POINTS as f64).cos();
        let points = (0..RIM_POINTS).map(|i| {
            let (s, c) = (std::f64::consts::TAU * i as f64 / RIM_POINTS as f64).sin_cos();
            center + (e1 * c + e2 * s) * rim
        });
        self.points_box(points)
    }

    /// The pixels a sphere (camera frame) can touch: the box of its bounding cube's corners.
    fn sphere_box(&self, center: &Vector3<f64>, radius: f64) -> Option<PixelBox> {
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

    fn mark_dirty(&mut self, bbox: &PixelBox) {
        for span in &mut self.dirty[bbox.y0..=bbox.y1] {
            span.include(bbox.x0, bbox.x1);
        }
    }

    /// Separable Gaussian blur of `accum`, edges replicated. The frame is the constant
    /// background outside the dirty spans, and a normalised blur keeps a constant, so only the
    /// dirty spans grown by the kernel radius are computed.
    fn blur(&mut self) {
        if self.kernel.is_empty() {
            return;
        }
        let (w, h) = (self.intrinsics.width, self.intrinsics.height);
        let r = self.kernel.len() / 2;
        let background = self.config.background as f32;
        self.blur_tmp.fill(background);
        self.dirty_blur.fill(Span::EMPTY);
        for y in 0..h {
            let span = self.dirty[y];
            if span.is_empty() {
                continue;
            }
            let (lo, hi) = (span.lo.saturating_sub(r), (span.hi + r).min(w - 1));
            let row = &self.accum[y * w..(y + 1) * w];
            let tmp = &mut self.blur_tmp[y * w..(y + 1) * w];
            for (x, t) in tmp.iter_mut().enumerate().take(hi + 1).skip(lo) {
                let mut acc = 0.0;
                for (j, kj) in self.kernel.iter().enumerate() {
                    let xs = (x + j).saturating_sub(r).min(w - 1);
                    acc += kj * row[xs];
                }
                *t = acc;
            }
            for span in &mut self.dirty_blur[y.saturating_sub(r)..=(y + r).min(h - 1)] {
                span.include(lo, hi);
            }
        }
        for y in 0..h {
            let span = self.dirty_blur[y];
            if span.is_empty() {
                continue;
            }
            let out = &mut self.accum[y * w..(y + 1) * w];
            for (x, o) in out.iter_mut().enumerate().take(span.hi + 1).skip(span.lo) {
                let mut acc = 0.0;
                for (j, kj) in self.kernel.iter().enumerate() {
                    let ys = (y + j).saturating_sub(r).min(h - 1);
                    acc += kj * self.blur_tmp[ys * w + x];
                }
                *o = acc;
            }
        }
    }

    /// Camera noise on every pixel, then clamp and round to `u8`. Two draws from `noise` seed
    /// a [`SplitMix64`] stream for the frame; each pixel turns 32 of its bits into N(0, 1)
    /// through [`NormalTable`]. (A Box–Muller draw from `noise` per pixel costs ≈ 25 ns, 1.7 ms
    /// a frame; this ≈ 2.5 ns.)
    fn finish(&self, noise: &mut Gaussian, out: &mut GreyImage) {
        let sigma = self.config.background_noise as f32;
        let pixels = out.pixels_mut();
        if !(sigma.is_finite() && sigma > 0.0) {
            for (o, a) in pixels.iter_mut().zip(&self.accum) {
                *o = to_u8(*a);
            }
            return;
        }
        let word = |g: &mut Gaussian| g.uniform(0.0, 4_294_967_296.0) as u64;
        let seed = (word(noise) << 32) | word(noise);
        let mut rng = SplitMix64(seed);
        let mut pairs_out = pixels.chunks_exact_mut(2);
        let mut pairs_in = self.accum.chunks_exact(2);
        for (o, a) in (&mut pairs_out).zip(&mut pairs_in) {
            let bits = rng.next_u64();
            o[0] = to_u8(a[0] + sigma * self.normal.sample(bits as u32));
            o[1] = to_u8(a[1] + sigma * self.normal.sample((bits >> 32) as u32));
        }
        for (o, a) in pairs_out
            .into_remainder()
            .iter_mut()
            .zip(pairs_in.remainder())
        {
            *o = to_u8(a + sigma * self.normal.sample(rng.next_u64() as u32));
        }
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): 64 well-mixed bits per step, a few ns faster than
/// ChaCha8 per pixel; seeded from [`Gaussian`] each frame, so the seed still fixes the frame.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// Standard normal samples from 32 random bits by inverse transform, `z = Φ⁻¹(u)`: the top
/// 12 bits pick one of 4096 equal-probability bins, in which `Φ⁻¹` is interpolated linearly
/// between its values at the bin ends; the two outer bins (`|z| > 3.49`) are computed exactly,
/// so the tails reach ±6.3σ.
#[derive(Debug, Clone)]
struct NormalTable {
    /// `Φ⁻¹(i/4096)` for `i = 0..=4096` (the ends, ±∞, are never read).
    knots: Vec<f32>,
}

impl NormalTable {
    const BITS: u32 = 12;

    fn new() -> Self {
        let bins = 1usize << Self::BITS;
        let knots = (0..=bins)
            .map(|i| probit(i as f64 / bins as f64) as f32)
            .collect();
        Self { knots }
    }

    fn sample(&self, bits: u32) -> f32 {
        let bin = (bits >> (32 - Self::BITS)) as usize;
        if bin == 0 || bin == (1 << Self::BITS) - 1 {
            return probit((f64::from(bits) + 0.5) / 4_294_967_296.0) as f32;
        }
        let frac =
            (bits & ((1 << (32 - Self::BITS)) - 1)) as f32 / (1u32 << (32 - Self::BITS)) as f32;
        let (lo, hi) = (self.knots[bin], self.knots[bin + 1]);
        lo + frac * (hi - lo)
    }
}

/// `Φ⁻¹(p)`, the standard normal quantile, by P. J. Acklam's rational approximation (relative
/// error below 1.2·10⁻⁹); ±∞ at 0 and 1, NaN outside.
fn probit(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    const P_LOW: f64 = 0.02425;
    let tail = |q: f64| {
        let q = (-2.0 * q.ln()).sqrt();
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if !(0.0..=1.0).contains(&p) {
        f64::NAN
    } else if p < P_LOW {
        tail(p)
    } else if p > 1.0 - P_LOW {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Clamps to 0–255 (NaN to 0) and rounds to nearest: adding 2²³ leaves the rounded integer in
/// the low mantissa bits, which vectorises where a saturating `as u8` does not (5× faster).
fn to_u8(v: f32) -> u8 {
    const ROUNDING: f32 = 8_388_608.0;
    let v = if v >= 0.0 { v.min(255.0) } else { 0.0 };
    ((v + ROUNDING).to_bits() & 0xFF) as u8
}

fn union(a: PixelBox, b: PixelBox) -> PixelBox {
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
    use nalgebra::{Rotation3, Vector2};
    use std::time::Instant;

    const SURFACE_Z: f64 = 0.20;

    /// A camera 2 m above (0.6, 0, 0.2) looking straight down: `R = diag(1, −1, −1)`.
    fn top_down_pose() -> CameraPose {
        let rotation = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        let centre = Vector3::new(0.6, 0.0, SURFACE_Z + 2.0);
        CameraPose {
            rotation,
            translation: -(rotation * centre),
        }
    }

    /// SPEC §1: `R_BC = Rz(yaw)·Ry(tilt)·Rx(π)`, `C = T − (h / cos tilt)·z_C`, `R = R_BCᵀ`,
    /// `S = −R C`, with the default target and height.
    fn spec_pose(tilt_deg: f64, yaw_deg: f64) -> CameraPose {
        let target = Vector3::new(0.60, 0.025, SURFACE_Z);
        let height = 2.0;
        let tilt = tilt_deg.to_radians();
        let base_from_camera = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_deg.to_radians())
            * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let z_c = base_from_camera.matrix().column(2).into_owned();
        let centre = target - z_c * (height / tilt.cos());
        let rotation = base_from_camera.matrix().transpose();
        CameraPose {
            rotation,
            translation: -(rotation * centre),
        }
    }

    fn quiet() -> RenderConfig {
        RenderConfig {
            background_noise: 0.0,
            ..RenderConfig::default()
        }
    }

    fn flat_marker(x: f64, y: f64) -> MarkerDisk {
        MarkerDisk {
            center: Vector3::new(x, y, SURFACE_Z),
            normal: Vector3::z(),
        }
    }

    /// The S path of SPEC §5 on the plane z = 0.20.
    fn s_path() -> Vec<MarkerDisk> {
        [
            (0.52, -0.10),
            (0.55, -0.075),
            (0.58, -0.05),
            (0.60, -0.02),
            (0.61, 0.01),
            (0.62, 0.04),
            (0.64, 0.07),
            (0.66, 0.095),
            (0.68, 0.12),
        ]
        .iter()
        .map(|&(x, y)| flat_marker(x, y))
        .collect()
    }

    /// A vertical stylus with its tip `height` above `point`, top 0.15 m and marker 0.10 m
    /// above the tip (SPEC §1 Tool).
    fn vertical_tool(point: Vector3<f64>, height: f64) -> ToolGeometry {
        let tip = point + Vector3::new(0.0, 0.0, height);
        ToolGeometry {
            tip,
            top: tip + Vector3::new(0.0, 0.0, 0.15),
            marker: tip + Vector3::new(0.0, 0.0, 0.10),
        }
    }

    fn render_one(
        config: RenderConfig,
        pose: &CameraPose,
        markers: &[MarkerDisk],
        tool: Option<&ToolGeometry>,
        seed: u64,
    ) -> GreyImage {
        let k = CameraIntrinsics::default();
        let mut renderer = Renderer::new(config, k);
        let mut out = GreyImage::new(k.width, k.height);
        renderer.render(pose, markers, tool, &mut Gaussian::new(seed, 0), &mut out);
        out
    }

    /// Intensity-weighted centroid and total darkness of `background − pixel` within `radius`
    /// px of `around`.
    fn dark_blob(
        image: &GreyImage,
        background: f64,
        around: Vector2<f64>,
        radius: f64,
    ) -> (Vector2<f64>, f64) {
        let mut sum = 0.0;
        let mut moment = Vector2::zeros();
        for y in 0..image.height() {
            for x in 0..image.width() {
                let p = Vector2::new(x as f64, y as f64);
                if (p - around).norm() > radius {
                    continue;
                }
                let weight = background - f64::from(image.get(x, y).unwrap());
                sum += weight;
                moment += p * weight;
            }
        }
        (moment / sum, sum)
    }

    #[test]
    fn a_top_down_disk_has_its_centroid_at_the_projected_centre_and_its_analytic_area() {
        let config = quiet();
        let pose = top_down_pose();
        let k = CameraIntrinsics::default();
        let contrast = config.background - config.marker_level;
        let radius_px = 0.5 * config.marker_diameter_m * k.focal_m / (k.pixel_m * 2.0);
        let analytic_area = std::f64::consts::PI * radius_px * radius_px;
        for (x, y) in [
            (0.6, 0.0),
            (0.6137, -0.0213),
            (0.55, 0.0871),
            (0.672, 0.1333),
        ] {
            let marker = flat_marker(x, y);
            let image = render_one(config, &pose, &[marker], None, 1);
            let centre = pose.project(&k, &marker.center).unwrap();
            let (centroid, darkness) = dark_blob(&image, config.background, centre, 6.0);
            let error = (centroid - centre).norm();
            let area = darkness / contrast;
            let area_error = area / analytic_area - 1.0;
            println!(
                "top-down marker at ({x}, {y}): centroid error {error:.4} px, area {area:.4} px² \
                 vs analytic {analytic_area:.4} px² ({:+.3} %)",
                100.0 * area_error
            );
            assert!(error <= 0.05, "centroid error {error} px");
            assert!(area_error.abs() <= 0.02, "area {area} vs {analytic_area}");
        }
    }

    #[test]
    fn a_tilted_camera_sees_the_disk_centroid_at_the_projected_centre() {
        let config = quiet();
        let pose = spec_pose(15.0, 0.0);
        let k = CameraIntrinsics::default();
        for marker in s_path() {
            let image = render_one(config, &pose, &[marker], None, 1);
            let centre = pose.project(&k, &marker.center).unwrap();
            let (centroid, _) = dark_blob(&image, config.background, centre, 6.0);
            let error = (centroid - centre).norm();
            println!(
                "tilt 15°: marker ({:.3}, {:.3}) at ({:.2}, {:.2}) px, centroid error {error:.4} px",
                marker.center.x, marker.center.y, centre.x, centre.y
            );
            assert!(error <= 0.1, "centroid error {error} px");
        }
    }

    #[test]
    fn the_tool_hides_the_marker_under_its_tip_and_not_one_5_cm_away() {
        let config = quiet();
        let pose = spec_pose(15.0, 0.0);
        let k = CameraIntrinsics::default();
        let under = flat_marker(0.60, 0.025);
        let away = flat_marker(0.60, 0.075);
        let tool = vertical_tool(under.center, 0.001);
        let markers = [under, away];
        let with_tool = render_one(config, &pose, &markers, Some(&tool), 1);
        let without = render_one(config, &pose, &markers, None, 1);

        let c = pose.project(&k, &under.center).unwrap();
        let (cx, cy) = (c.x.round() as usize, c.y.round() as usize);
        let centre_level = f64::from(with_tool.get(cx, cy).unwrap());
        let tool_levels = [config.tool_level, config.tool_marker_level];
        assert!(
            tool_levels.iter().any(|l| (centre_level - l).abs() < 0.5),
            "pixel at the hidden marker's centre is {centre_level}"
        );
        // Mixtures of background, body and tool marker are never darker than the body.
        let mut darkest = 255u8;
        for y in cy - 3..=cy + 3 {
            for x in cx - 3..=cx + 3 {
                darkest = darkest.min(with_tool.get(x, y).unwrap());
            }
        }
        assert!(
            f64::from(darkest) >= config.tool_level - 0.5,
            "marker shows through: {darkest}"
        );

        let a = pose.project(&k, &away.center).unwrap();
        let (ax, ay) = (a.x.round() as usize, a.y.round() as usize);
        for y in ay - 4..=ay + 4 {
            for x in ax - 4..=ax + 4 {
                assert_eq!(with_tool.get(x, y), without.get(x, y), "({x}, {y})");
            }
        }
        assert!(
            without.get(ax, ay).unwrap() < 100,
            "the far marker is visible"
        );
    }

    #[test]
    fn a_seed_fixes_the_noise() {
        let pose = spec_pose(15.0, 0.0);
        let markers = s_path();
        let tool = vertical_tool(markers[2].center, 0.01);
        let config = RenderConfig::default();
        let a = render_one(config, &pose, &markers, Some(&tool), 5);
        let b = render_one(config, &pose, &markers, Some(&tool), 5);
        let c = render_one(config, &pose, &markers, Some(&tool), 6);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let differing = a
            .pixels()
            .iter()
            .zip(c.pixels())
            .filter(|(p, q)| p != q)
            .count();
        assert!(
            differing > a.pixels().len() / 2,
            "only {differing} pixels differ"
        );
    }

    #[test]
    fn probit_matches_reference_quantiles() {
        // Reference values: Python's statistics.NormalDist().inv_cdf.
        for (p, z) in [
            (0.975, 1.959_963_984_540_054),
            (0.841_344_746_068_542_9, 1.0),
            (1e-6, -4.753_424_308_822_899),
            (0.5 / 4_294_967_296.0, -6.337_957_754_553_789),
            (0.5, 0.0),
        ] {
            assert!(
                (probit(p) - z).abs() < 1e-8 * z.abs().max(1.0),
                "Φ⁻¹({p}) = {}",
                probit(p)
            );
            assert!((probit(1.0 - p) + z).abs() < 1e-7 * z.abs().max(1.0));
        }
        assert!(probit(-0.1).is_nan() && probit(f64::NAN).is_nan());
    }

    #[test]
    fn table_normal_samples_have_normal_moments_and_tails() {
        let table = NormalTable::new();
        let mut rng = SplitMix64(4);
        let n = 2_000_000;
        let (mut m1, mut m2, mut m4, mut beyond_3) = (0.0, 0.0, 0.0, 0usize);
        for _ in 0..n {
            let z = f64::from(table.sample(rng.next_u64() as u32));
            m1 += z;
            m2 += z * z;
            m4 += z.powi(4);
            beyond_3 += (z.abs() > 3.0) as usize;
        }
        let (mean, var, kurt) = (m1 / n as f64, m2 / n as f64, m4 / n as f64);
        let tail = beyond_3 as f64 / n as f64;
        assert!(
            mean.abs() < 3e-3 && (var - 1.0).abs() < 4e-3,
            "mean {mean}, variance {var}"
        );
        assert!((kurt - 3.0).abs() < 0.03, "fourth moment {kurt}");
        // P(|z| > 3) = 0.0026998.
        assert!(
            (tail / 0.002_699_8 - 1.0).abs() < 0.05,
            "P(|z| > 3) = {tail}"
        );
        assert!(table.sample(0) < -6.0 && table.sample(u32::MAX) > 6.0);
    }

    #[test]
    fn the_noise_has_the_configured_sigma() {
        let config = RenderConfig::default();
        let image = render_one(config, &top_down_pose(), &[], None, 3);
        let n = image.pixels().len() as f64;
        let mean = image.pixels().iter().map(|&p| f64::from(p)).sum::<f64>() / n;
        let var = image
            .pixels()
            .iter()
            .map(|&p| (f64::from(p) - mean).powi(2))
            .sum::<f64>()
            / n;
        // Rounding to integers adds 1/12 grey level² of variance.
        let expected = config.background_noise.powi(2) + 1.0 / 12.0;
        assert!((mean - config.background).abs() < 0.05, "mean {mean}");
        assert!(
            (var / expected - 1.0).abs() < 0.03,
            "variance {var} vs {expected}"
        );
    }

    #[test]
    fn blur_keeps_the_centroid_and_the_total_darkness() {
        let pose = spec_pose(15.0, 0.0);
        let k = CameraIntrinsics::default();
        for (x, y) in [(0.6137, 0.0313), (0.55, -0.08)] {
            let marker = flat_marker(x, y);
            let centre = pose.project(&k, &marker.center).unwrap();
            let sharp = render_one(quiet(), &pose, &[marker], None, 1);
            let blurred_config = RenderConfig {
                blur_sigma_px: 1.0,
                ..quiet()
            };
            let blurred = render_one(blurred_config, &pose, &[marker], None, 1);
            let (c0, d0) = dark_blob(&sharp, quiet().background, centre, 10.0);
            let (c1, d1) = dark_blob(&blurred, quiet().background, centre, 10.0);
            let shift = (c1 - c0).norm();
            let change = d1 / d0 - 1.0;
            println!(
                "blur σ = 1 px on marker ({x}, {y}): centroid shift {shift:.4} px, darkness \
                 {d0:.0} → {d1:.0} ({:+.3} %)",
                100.0 * change
            );
            assert!(shift <= 0.02, "centroid shift {shift}");
            assert!(change.abs() <= 0.01, "darkness {d0} → {d1}");
        }
    }

    #[test]
    fn objects_behind_the_camera_or_with_nan_do_not_panic() {
        let k = CameraIntrinsics::default();
        let pose = spec_pose(15.0, 0.0);
        let nan = Vector3::new(f64::NAN, 0.0, 0.2);
        let camera = pose.centre();
        let markers = [
            flat_marker(0.6, 0.0),
            MarkerDisk {
                center: Vector3::new(0.6, 0.0, 10.0),
                normal: Vector3::z(),
            },
            MarkerDisk {
                center: nan,
                normal: Vector3::z(),
            },
            MarkerDisk {
                center: Vector3::new(0.6, 0.0, 0.2),
                normal: nan,
            },
            MarkerDisk {
                center: Vector3::new(0.6, 0.0, 0.2),
                normal: Vector3::zeros(),
            },
            MarkerDisk {
                center: Vector3::new(f64::INFINITY, 0.0, 0.2),
                normal: Vector3::z(),
            },
            // Straddling the camera plane: ray-cast over the whole image.
            MarkerDisk {
                center: camera,
                normal: Vector3::x(),
            },
        ];
        let tools = [
            ToolGeometry {
                tip: nan,
                top: nan,
                marker: nan,
            },
            ToolGeometry {
                tip: Vector3::new(0.6, 0.0, 0.3),
                top: Vector3::new(0.6, 0.0, 0.3),
                marker: nan,
            },
            ToolGeometry {
                tip: Vector3::new(0.6, 0.0, 5.0),
                top: Vector3::new(0.6, 0.0, 5.2),
                marker: Vector3::new(0.6, 0.0, 5.1),
            },
            ToolGeometry {
                tip: camera - Vector3::z(),
                top: camera + Vector3::z(),
                marker: camera,
            },
        ];
        let bad_configs = [
            quiet(),
            RenderConfig {
                supersampling: 0,
                blur_sigma_px: f64::NAN,
                ..RenderConfig::default()
            },
            RenderConfig {
                supersampling: usize::MAX,
                blur_sigma_px: 1e300,
                ..RenderConfig::default()
            },
            RenderConfig {
                marker_diameter_m: f64::NAN,
                tool_radius_m: -1.0,
                tool_marker_diameter_m: f64::INFINITY,
                background_noise: f64::NAN,
                background: f64::NAN,
                ..RenderConfig::default()
            },
        ];
        let nan_pose = CameraPose {
            rotation: Matrix3::from_element(f64::NAN),
            translation: Vector3::zeros(),
        };
        for config in bad_configs {
            let mut renderer = Renderer::new(config, k);
            let mut out = GreyImage::new(3, 5);
            let mut noise = Gaussian::new(1, 0);
            for tool in tools.iter().map(Some).chain([None]) {
                renderer.render(&pose, &markers, tool, &mut noise, &mut out);
                renderer.render(&nan_pose, &markers, tool, &mut noise, &mut out);
            }
            assert_eq!((out.width(), out.height()), (k.width, k.height));
        }
        let odd = CameraIntrinsics {
            width: 0,
            height: 7,
            focal_m: 0.0,
            ..k
        };
        let mut out = GreyImage::new(0, 0);
        Renderer::new(
            RenderConfig {
                blur_sigma_px: 2.0,
                ..RenderConfig::default()
            },
            odd,
        )
        .render(
            &pose,
            &markers,
            Some(&tools[3]),
            &mut Gaussian::new(1, 0),
            &mut out,
        );
    }

    #[test]
    fn timing_of_a_full_frame() {
        let k = CameraIntrinsics::default();
        let pose = spec_pose(15.0, 0.0);
        let markers = s_path();
        let tool = vertical_tool(markers[2].center, 0.01);
        let mut out = GreyImage::new(k.width, k.height);
        let mut noise = Gaussian::new(9, 0);
        let mut times = vec![0.0; 300];
        for (name, config) in [
            (
                "default (8×8 samples, noise σ 2, no blur)",
                RenderConfig::default(),
            ),
            (
                "with blur σ 1 px",
                RenderConfig {
                    blur_sigma_px: 1.0,
                    ..RenderConfig::default()
                },
            ),
            (
                "4×4 samples",
                RenderConfig {
                    supersampling: 4,
                    ..RenderConfig::default()
                },
            ),
            ("no noise, no blur", quiet()),
        ] {
            let mut renderer = Renderer::new(config, k);
            renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
            for t in times.iter_mut() {
                let start = Instant::now();
                renderer.render(&pose, &markers, Some(&tool), &mut noise, &mut out);
                *t = start.elapsed().as_secs_f64() * 1e6;
            }
            times.sort_by(f64::total_cmp);
            println!(
                "render, 9 markers + tool, {name}: min {:.0} µs, median {:.0} µs per frame",
                times[0],
                times[times.len() / 2]
            );
        }
    }

    /// With the stylus ending at the tool marker the whole sphere is seen: its bright blob is
    /// centred on the marker's projection. With the stylus going on to the flange (5 cm above
    /// the marker, SPEC §1) a tilted camera sees part of the sphere hidden behind it.
    #[test]
    fn the_tool_marker_blob_is_centred_unless_the_stylus_above_hides_part_of_it() {
        let k = CameraIntrinsics::default();
        let pose = spec_pose(15.0, 0.0);
        // The body at the background level: only the sphere changes the image.
        let config = RenderConfig {
            tool_level: 150.0,
            ..quiet()
        };
        let contrast = config.tool_marker_level - config.background;
        let mut tool = vertical_tool(Vector3::new(0.58, -0.05, SURFACE_Z), 0.01);
        let m = pose.project(&k, &tool.marker).unwrap();
        let to_flange = tool.top;
        tool.top = tool.marker;
        let bright = |image: &GreyImage| {
            let (c, sum) = dark_blob(image, config.background, m, 8.0);
            // `dark_blob` weights by background − pixel; the blob is bright.
            (c, -sum / contrast)
        };
        let (centre, area) = bright(&render_one(config, &pose, &[], Some(&tool), 1));
        let radius_px = 0.5 * config.tool_marker_diameter_m * k.focal_m
            / (k.pixel_m * pose.to_camera(&tool.marker).norm());
        let disk_area = std::f64::consts::PI * radius_px * radius_px;
        println!(
            "tool marker, stylus ending at it: centroid error {:.4} px, area {area:.2} px² (disk of \
             the sphere's angular radius {disk_area:.2} px²)",
            (centre - m).norm()
        );
        assert!((centre - m).norm() < 0.05);
        assert!((area / disk_area - 1.0).abs() < 0.02);

        tool.top = to_flange;
        let (hidden_centre, hidden_area) = bright(&render_one(config, &pose, &[], Some(&tool), 1));
        println!(
            "tool marker, stylus on to the flange: centroid off by {:.3} px, {:.0} % of the sphere \
             visible",
            (hidden_centre - m).norm(),
            100.0 * hidden_area / area
        );
        assert!(hidden_area < area);
    }

    /// The S path with the tip 10 mm above the 3rd marker, seen by the SPEC §1 camera, with the
    /// stylus ending at the tool marker and going on to the flange. Set
    /// `VISFORCE_RENDER_DIR=/some/dir` to write both frames there as binary PGM.
    #[test]
    fn a_realistic_scene_shows_dark_markers_and_the_bright_tool_marker() {
        let k = CameraIntrinsics::default();
        let pose = spec_pose(15.0, 0.0);
        let markers = s_path();
        let to_flange = vertical_tool(markers[2].center, 0.010);
        let to_marker = ToolGeometry {
            top: to_flange.marker,
            ..to_flange
        };
        let config = RenderConfig::default();
        let m = pose.project(&k, &to_flange.marker).unwrap();
        let (mx, my) = (m.x.round() as usize, m.y.round() as usize);
        for (name, tool, brightest_at_least) in [
            ("scene", &to_marker, 240),
            ("scene_to_flange", &to_flange, 200),
        ] {
            let image = render_one(config, &pose, &markers, Some(tool), 11);
            for (i, marker) in markers.iter().enumerate().filter(|(i, _)| *i != 2) {
                let c = pose.project(&k, &marker.center).unwrap();
                let (cx, cy) = (c.x.round() as usize, c.y.round() as usize);
                assert!(
                    image.get(cx, cy).unwrap() < 90,
                    "{name}: marker {i} at ({cx}, {cy})"
                );
            }
            let brightest = (my - 3..=my + 3)
                .flat_map(|y| (mx - 3..=mx + 3).map(move |x| (x, y)))
                .map(|(x, y)| image.get(x, y).unwrap())
                .max()
                .unwrap();
            assert!(
                brightest >= brightest_at_least,
                "{name}: tool marker peak {brightest}"
            );
            if let Ok(dir) = std::env::var("VISFORCE_RENDER_DIR") {
                let mut bytes =
                    format!("P5\n{} {}\n255\n", image.width(), image.height()).into_bytes();
                bytes.extend_from_slice(image.pixels());
                std::fs::write(
                    std::path::Path::new(&dir).join(format!("{name}.pgm")),
                    bytes,
                )
                .unwrap();
            }
        }
    }

    #[test]
    fn the_disk_conic_agrees_with_intersecting_the_ray_and_the_plane() {
        let mut g = Gaussian::new(21, 0);
        let mut agree = 0;
        for _ in 0..200 {
            let center = Vector3::new(
                g.uniform(-0.3, 0.3),
                g.uniform(-0.3, 0.3),
                g.uniform(0.5, 3.0),
            );
            let normal = Vector3::new(g.sample(), g.sample(), g.sample()).normalize();
            let radius = g.uniform(0.002, 0.05);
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
            let tip_perp = tip - axis * tip.dot(&axis);
            let body = Cylinder {
                axis,
                tip_axial: tip.dot(&axis),
                length,
                tip_perp,
                tip_perp_c: tip_perp.norm_squared() - radius * radius,
            };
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

    #[test]
    fn to_u8_clamps_and_rounds() {
        for (v, expected) in [
            (-3.0, 0),
            (0.4, 0),
            (0.6, 1),
            (127.3, 127),
            (254.6, 255),
            (300.0, 255),
        ] {
            assert_eq!(to_u8(v), expected, "{v}");
        }
        assert_eq!(to_u8(f32::NAN), 0);
        assert_eq!(to_u8(f32::INFINITY), 255);
        assert_eq!(to_u8(f32::NEG_INFINITY), 0);
    }
}
