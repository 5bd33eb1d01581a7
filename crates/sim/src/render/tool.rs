//! Drawing the tool: the stylus (a finite cylinder) and its marker ball, the nearest hit per
//! sample ray.
//!
//! Both are convex, so each meets a row of samples in one run of sample columns. Per sample row
//! the runs are found once — the ball's from its row interval, trimmed by its hit test at the
//! ends; the stylus's ends by galloping and bisection on its hit test from a column on its
//! projected axis or an end cap — and a pixel counts its samples in them; of the rest only the
//! samples in both runs are ray-cast, to see which is nearer.

use nalgebra::Vector3;
use visforce_vision::CameraPose;

use super::draw::{union, PixelBox, SampleGrid};
use super::shapes::{Cylinder, Disk, Interval, Sphere};
use super::{Renderer, ToolGeometry, MAX_SUPERSAMPLING};

/// An inclusive run of sample columns (numbered `g = pixel·n + i` along the row); `None`: none.
type Run = Option<(i64, i64)>;

impl Renderer {
    pub(super) fn draw_tool(&mut self, pose: &CameraPose, tool: &ToolGeometry, grid: &SampleGrid) {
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
            if let Some(b) = self.cylinder_box(&tip, &top, &axis, radius) {
                grow(b);
                body = Some(Stylus {
                    body: Cylinder::new(&tip, &axis, length, radius),
                    tip,
                    top,
                    caps: [
                        Disk::new(&tip, &axis, radius),
                        Disk::new(&top, &axis, radius),
                    ],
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
        let n = grid.n as i64;
        let row = RowRange {
            lo: bbox.x0 as i64 * n,
            hi: bbox.x1 as i64 * n + n - 1,
        };
        // Per sample row of the current pixel row, the runs of columns hitting each.
        let mut body_runs: [Run; MAX_SUPERSAMPLING] = [None; MAX_SUPERSAMPLING];
        let mut ball_runs: [Run; MAX_SUPERSAMPLING] = [None; MAX_SUPERSAMPLING];
        let total = grid.samples();
        for py in bbox.y0..=bbox.y1 {
            let mut any = false;
            for j in 0..grid.n {
                let y = grid.y(py, j);
                body_runs[j] = body.as_ref().and_then(|s| s.run(grid, y, &row));
                ball_runs[j] = ball.as_ref().and_then(|s| ball_run(s, grid, y, &row));
                any |= body_runs[j].is_some() || ball_runs[j].is_some();
            }
            if !any {
                continue;
            }
            for px in bbox.x0..=bbox.x1 {
                let pixel = (px as i64 * n, px as i64 * n + n - 1);
                let (mut hits, mut bright) = (0usize, 0usize);
                for j in 0..grid.n {
                    let on_body = clip(body_runs[j], pixel);
                    let on_ball = clip(ball_runs[j], pixel);
                    let both = clip(on_body, on_ball.unwrap_or((1, 0)));
                    let (nb, ns, nboth) = (len(on_body), len(on_ball), len(both));
                    hits += nb + ns - nboth;
                    bright += ns - nboth;
                    let (Some((first, last)), Some(stylus), Some(sphere)) = (both, &body, &ball)
                    else {
                        continue;
                    };
                    let y = grid.y(py, j);
                    for g in first..=last {
                        let d = Vector3::new(grid.column_x(g), y, 1.0);
                        match (stylus.body.hit(&d), sphere.hit(&d)) {
                            (Some(t), Some(hit)) if t < Sphere::depth(&d, hit) => {}
                            (_, Some(_)) => bright += 1,
                            (Some(_), None) => {}
                            (None, None) => hits -= 1,
                        }
                    }
                }
                if hits > 0 {
                    let sum = bright as f64 * marker_level + (hits - bright) as f64 * body_level;
                    let p = &mut self.accum[py * w + px];
                    // A covered pixel is the tool's alone (even over a non-finite background).
                    *p = if hits as f64 == total {
                        (sum / total) as f32
                    } else {
                        (f64::from(*p) * (1.0 - hits as f64 / total) + sum / total) as f32
                    };
                }
            }
        }
    }
}

/// The sample columns of the tool's pixel box, inclusive.
struct RowRange {
    lo: i64,
    hi: i64,
}

impl RowRange {
    /// The columns `grid` puts in `span`, one more at each end (the index arithmetic may round
    /// either way), within the box; `None` when none.
    fn within(&self, grid: &SampleGrid, span: &Interval) -> Run {
        let (first, last) = grid.columns(span)?;
        let (first, last) = (
            first.saturating_sub(1).max(self.lo),
            last.saturating_add(1).min(self.hi),
        );
        (first <= last).then_some((first, last))
    }
}

/// The stylus, its axis ends (camera frame) and its end caps: the axis and the caps project
/// inside its silhouette.
struct Stylus {
    body: Cylinder,
    tip: Vector3<f64>,
    top: Vector3<f64>,
    caps: [Option<Disk>; 2],
}

impl Stylus {
    /// The run of columns on the row `ỹ = y` whose rays hit the stylus: a column on the
    /// projected axis or in the middle of an end cap's ellipse hits it, and from there each
    /// end is found by bisection (the silhouette is convex, so the hits form one run). Without
    /// such a column (a row through neither, or too narrow for a sample) the candidates are
    /// tried one by one.
    fn run(&self, grid: &SampleGrid, y: f64, row: &RowRange) -> Run {
        let (lo, hi) = row.within(grid, &self.body.x_range(y))?;
        let hit = |g: i64| {
            self.body
                .hit(&Vector3::new(grid.column_x(g), y, 1.0))
                .is_some()
        };
        let cap_middle = |cap: &Option<Disk>| {
            let span = cap.as_ref()?.row(y)?;
            if span.is_empty() {
                return None;
            }
            column_at(grid, 0.5 * (span.lo + span.hi))
        };
        let candidates = |g: Option<i64>| {
            g.into_iter()
                .flat_map(|g| [g, g.saturating_sub(1)])
                .find(|&g| (lo..=hi).contains(&g) && hit(g))
        };
        let inside = candidates(self.axis_column(grid, y))
            .or_else(|| candidates(cap_middle(&self.caps[0])))
            .or_else(|| candidates(cap_middle(&self.caps[1])));
        let Some(inside) = inside else {
            let first = (lo..=hi).find(|&g| hit(g))?;
            let last = (first..=hi).rev().find(|&g| hit(g))?;
            return Some((first, last));
        };
        Some((edge(&hit, lo, inside), edge(&hit, hi, inside)))
    }

    /// The column nearest where the projected axis crosses the row `ỹ = y`: the axis point
    /// `p(s) = tip + s (top − tip)`, `s ∈ [0, 1]`, with `p_y = y p_z`.
    fn axis_column(&self, grid: &SampleGrid, y: f64) -> Option<i64> {
        let along = self.top - self.tip;
        let s = (y * self.tip.z - self.tip.y) / (along.y - y * along.z);
        if !(0.0..=1.0).contains(&s) {
            return None;
        }
        let p = self.tip + along * s;
        if p.z.is_nan() || p.z <= 0.0 {
            return None;
        }
        column_at(grid, p.x / p.z)
    }
}

/// The hit nearest `outer` on the way from `outer` to `inner` (a hit) when the hits between
/// them form one run ending at `inner`: galloping from `outer` (the run's end is usually
/// within a column or two of the candidates' end), then bisection.
fn edge(hit: &impl Fn(i64) -> bool, outer: i64, inner: i64) -> i64 {
    let toward = (inner - outer).signum();
    let (mut miss, mut step) = (outer, 1);
    if hit(outer) {
        return outer;
    }
    // `miss` misses; find a hit `found` with |found − miss| small.
    let mut found = loop {
        let probe = miss + toward * step;
        if (probe - inner) * toward >= 0 {
            break inner;
        }
        if hit(probe) {
            break probe;
        }
        miss = probe;
        step *= 2;
    };
    while (found - miss).abs() > 1 {
        let mid = miss + (found - miss) / 2;
        if hit(mid) {
            found = mid;
        } else {
            miss = mid;
        }
    }
    found
}

/// The first sample column at or right of `x̃` (the one before is left of it).
fn column_at(grid: &SampleGrid, x: f64) -> Option<i64> {
    grid.columns(&Interval {
        lo: x,
        hi: f64::INFINITY,
    })
    .map(|(g, _)| g)
}

/// The run of columns on the row `ỹ = y` whose rays hit the ball: its row interval (a
/// quadratic's roots, slightly widened), trimmed at each end to the columns that hit.
fn ball_run(ball: &Sphere, grid: &SampleGrid, y: f64, row: &RowRange) -> Run {
    let (mut lo, mut hi) = row.within(grid, &ball.x_range(y))?;
    let hit = |g: i64| ball.hit(&Vector3::new(grid.column_x(g), y, 1.0)).is_some();
    while lo <= hi && !hit(lo) {
        lo += 1;
    }
    while hi >= lo && !hit(hi) {
        hi -= 1;
    }
    (lo <= hi).then_some((lo, hi))
}

/// The part of `run` within `range` (inclusive).
fn clip(run: Run, (lo, hi): (i64, i64)) -> Run {
    let (a, b) = run?;
    let (a, b) = (a.max(lo), b.min(hi));
    (a <= b).then_some((a, b))
}

fn len(run: Run) -> usize {
    run.map_or(0, |(a, b)| (b - a + 1) as usize)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::noise::Gaussian;
    use crate::render::RenderConfig;
    use nalgebra::{Matrix3, Rotation3, Unit};
    use visforce_vision::CameraIntrinsics;

    fn grid_of(k: &CameraIntrinsics, n: usize) -> SampleGrid {
        let mut offsets = [0.0; MAX_SUPERSAMPLING];
        for (i, o) in offsets.iter_mut().enumerate().take(n) {
            *o = (i as f64 + 0.5) / n as f64 - 0.5;
        }
        SampleGrid {
            n,
            offsets,
            scale: k.pixel_m / k.focal_m,
            u0: k.u0,
            v0: k.v0,
        }
    }

    /// Every sample of the frame ray-cast against both shapes: the coverage the runs must give.
    fn brute_force(
        renderer: &Renderer,
        pose: &CameraPose,
        tool: &ToolGeometry,
        n: usize,
    ) -> Vec<f32> {
        let c = renderer.config;
        let k = renderer.intrinsics;
        let grid = grid_of(&k, n);
        let (tip, top) = (pose.to_camera(&tool.tip), pose.to_camera(&tool.top));
        let length = (top - tip).norm();
        let axis = (top - tip) / length;
        let body = Cylinder::new(&tip, &axis, length, c.tool_radius_m);
        let centre = pose.to_camera(&tool.marker);
        let rho = 0.5 * c.tool_marker_diameter_m;
        let ball = Sphere {
            center: centre,
            c: centre.norm_squared() - rho * rho,
        };
        let mut accum = vec![c.background as f32; k.width * k.height];
        let total = grid.samples();
        for py in 0..k.height {
            for px in 0..k.width {
                let (mut hits, mut bright) = (0usize, 0usize);
                for j in 0..n {
                    for i in 0..n {
                        let d = Vector3::new(grid.x(px, i), grid.y(py, j), 1.0);
                        match (body.hit(&d), ball.hit(&d)) {
                            (None, None) => continue,
                            (Some(t), Some(h)) if t < Sphere::depth(&d, h) => {}
                            (_, Some(_)) => bright += 1,
                            (Some(_), None) => {}
                        }
                        hits += 1;
                    }
                }
                if hits > 0 {
                    let sum =
                        bright as f64 * c.tool_marker_level + (hits - bright) as f64 * c.tool_level;
                    let p = &mut accum[py * k.width + px];
                    *p = (f64::from(*p) * (1.0 - hits as f64 / total) + sum / total) as f32;
                }
            }
        }
        accum
    }

    /// Draws the tool into a fresh renderer and returns the pixels differing from ray-casting
    /// every sample; `covered` gets how many pixels the tool covers.
    fn differing(
        pose: &CameraPose,
        tool: &ToolGeometry,
        config: RenderConfig,
        covered: &mut usize,
    ) -> usize {
        let k = CameraIntrinsics::default();
        let n = config.supersampling;
        let mut renderer = Renderer::new(config, k);
        renderer.draw_tool(pose, tool, &grid_of(&k, n));
        let expected = brute_force(&renderer, pose, tool, n);
        *covered = expected
            .iter()
            .filter(|&&p| p != config.background as f32)
            .count();
        renderer
            .accum
            .iter()
            .zip(&expected)
            .filter(|(a, b)| a != b)
            .count()
    }

    /// A camera `distance` from the tool's middle, its view tilted up to `tilt_deg` from the
    /// vertical about a random horizontal axis (optionally offset sideways), looking at a
    /// stylus from `tip` leaning up to `lean` (horizontal slope), its marker on the stylus or
    /// at its top.
    fn scene(
        g: &mut Gaussian,
        distance: f64,
        tilt_deg: f64,
        lean: f64,
        marker_on_stylus: bool,
    ) -> (CameraPose, ToolGeometry) {
        let tilt = Rotation3::from_axis_angle(
            &Unit::new_normalize(Vector3::new(g.sample(), g.sample(), 0.0)),
            g.uniform(0.0, tilt_deg.to_radians()),
        );
        let tip = Vector3::new(
            g.uniform(0.5, 0.7),
            g.uniform(-0.1, 0.1),
            g.uniform(0.0, 0.3),
        );
        let axis = Vector3::new(g.uniform(-lean, lean), g.uniform(-lean, lean), 1.0).normalize();
        let top = tip + axis * 0.15;
        let camera_to_base = tilt.matrix() * Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        let optical_centre = (tip + top) / 2.0 - camera_to_base.column(2) * distance;
        let rotation = camera_to_base.transpose();
        let pose = CameraPose {
            rotation,
            translation: -(rotation * optical_centre),
        };
        let marker = if marker_on_stylus {
            tip + axis * 0.10
        } else {
            top
        };
        (pose, ToolGeometry { tip, top, marker })
    }

    #[test]
    fn the_runs_give_what_ray_casting_every_sample_gives() {
        let mut g = Gaussian::new(41, 0);
        let mut total = 0;
        // The workcell's views: 2 m away, tilted up to 25°, the tool leaning up to 30°; then
        // close (0.4 m) with the stylus lying nearly flat (its end caps broad ellipses); then a
        // stylus thinner than the sample spacing (0.1 mm: rows miss it between samples).
        let views: [(usize, f64, f64, f64); 3] = [
            (40, 2.0, 25.0, 0.5),
            (12, 0.4, 40.0, 4.0),
            (8, 2.0, 25.0, 0.5),
        ];
        for (set, &(cases, distance, tilt, lean)) in views.iter().enumerate() {
            for case in 0..cases {
                let (pose, tool) = scene(&mut g, distance, tilt, lean, case % 2 == 0);
                let config = RenderConfig {
                    supersampling: [8, 3, 1][case % 3],
                    tool_radius_m: if set == 2 { 0.00005 } else { 0.005 },
                    ..RenderConfig::default()
                };
                let mut covered = 0;
                let d = differing(&pose, &tool, config, &mut covered);
                total += d;
                assert!(
                    covered > 5,
                    "set {set}, case {case}: the tool is in view ({covered} px)"
                );
            }
        }
        assert_eq!(total, 0, "pixels differing from ray-casting every sample");
    }

    #[test]
    fn a_stylus_through_the_camera_plane_is_drawn_as_ray_casting_draws_it() {
        // The camera 8 mm beside the stylus' axis (3 mm from its side) at its middle, looking
        // along it: its lower half is in front, its upper half behind the camera (the whole
        // image is its box).
        let tip = Vector3::new(0.6, 0.0, 0.2);
        let top = tip + Vector3::new(0.0, 0.0, 0.15);
        let camera_to_base = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
        let optical_centre = (tip + top) / 2.0 + Vector3::new(0.008, 0.0, 0.0);
        let rotation = camera_to_base.transpose();
        let pose = CameraPose {
            rotation,
            translation: -(rotation * optical_centre),
        };
        for marker in [tip + (top - tip) * 0.3, top] {
            let tool = ToolGeometry { tip, top, marker };
            let config = RenderConfig {
                supersampling: 3,
                ..RenderConfig::default()
            };
            let mut covered = 0;
            assert_eq!(differing(&pose, &tool, config, &mut covered), 0);
            assert!(
                covered > 100,
                "the near stylus fills the view ({covered} px)"
            );
        }
    }
}
