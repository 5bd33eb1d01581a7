//! The visual planner (SPEC §4, paper (4.32)–(4.39) corrected): the image polyline of the
//! markers, the look-ahead target on it, the tip-image prediction, and the tangential velocity
//! `v_d = −k T Q̂⁻¹ e_im` (S.5) with `Q = [f 0 −x_im; 0 f −y_im] R T` (S.4).

use nalgebra::{Matrix2, Matrix3, Matrix3x2, Vector2, Vector3};

use super::camera::{CameraIntrinsics, CameraPose};

/// Most markers a path may have.
pub const MAX_PATH_POINTS: usize = 64;

/// The markers' image positions in path order, with cumulative arc length (px).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImagePath {
    points: [Vector2<f64>; MAX_PATH_POINTS],
    arc: [f64; MAX_PATH_POINTS],
    len: usize,
}

/// Where a point projects onto the image path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathProjection {
    /// Arc length of the foot point from the first marker, px.
    pub arc_length: f64,
    /// The foot point.
    pub foot: Vector2<f64>,
    /// Signed distance from the path (left positive), px.
    pub offset: f64,
}

impl ImagePath {
    /// A path through `points` (at least 2, at most [`MAX_PATH_POINTS`]); `None` otherwise or
    /// when two consecutive points coincide.
    pub fn new(points: &[Vector2<f64>]) -> Option<Self> {
        if points.len() < 2 || points.len() > MAX_PATH_POINTS {
            return None;
        }
        let mut path = Self {
            points: [Vector2::zeros(); MAX_PATH_POINTS],
            arc: [0.0; MAX_PATH_POINTS],
            len: points.len(),
        };
        for (i, p) in points.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return None;
            }
            path.points[i] = *p;
            if i > 0 {
                let step = (p - points[i - 1]).norm();
                if step < 1e-9 {
                    return None;
                }
                path.arc[i] = path.arc[i - 1] + step;
            }
        }
        Some(path)
    }

    /// The markers, in order.
    pub fn points(&self) -> &[Vector2<f64>] {
        &self.points[..self.len]
    }

    /// Total length, px.
    pub fn length(&self) -> f64 {
        self.arc[self.len - 1]
    }

    /// The last marker.
    pub fn end(&self) -> Vector2<f64> {
        self.points[self.len - 1]
    }

    /// The point at arc length `s` (clamped to the path).
    pub fn point_at(&self, s: f64) -> Vector2<f64> {
        let s = s.clamp(0.0, self.length());
        let mut i = 1;
        while i < self.len - 1 && self.arc[i] < s {
            i += 1;
        }
        let (a, b) = (self.points[i - 1], self.points[i]);
        let u = (s - self.arc[i - 1]) / (self.arc[i] - self.arc[i - 1]);
        a + (b - a) * u
    }

    /// The unit direction of the segment holding arc length `s` (at a marker, the segment
    /// after it), clamped to the path.
    pub fn direction_at(&self, s: f64) -> Vector2<f64> {
        let mut i = 1;
        while i < self.len - 1 && self.arc[i] <= s {
            i += 1;
        }
        (self.points[i] - self.points[i - 1]) / (self.arc[i] - self.arc[i - 1])
    }

    /// The look-ahead target of a tool whose progress along the path is `s = progress` (px),
    /// SPEC §4 Path: `c(s + L)` ([`LookAhead::Chord`]) or `c(s) + L t̂(s + δ)`
    /// ([`LookAhead::Tangent`]); the last marker once `s + L` reaches the path's end.
    pub fn lookahead(&self, progress: f64, params: &PlannerParams) -> Target {
        let ahead = progress + params.lookahead_px;
        if ahead >= self.length() {
            return Target {
                pixel: self.end(),
                final_approach: true,
            };
        }
        let pixel = match params.lookahead {
            LookAhead::Chord => self.point_at(ahead),
            LookAhead::Tangent => {
                self.point_at(progress)
                    + self.direction_at(progress + params.preview_px) * params.lookahead_px
            }
        };
        Target {
            pixel,
            final_approach: false,
        }
    }

    /// The arc length on this path of the place at arc length `s` on `other`, a path through
    /// the same markers seen differently (re-measured after a camera move): the same fraction
    /// `u` of the same segment `i`, `s' = arc'ᵢ₋₁ + u (arc'ᵢ − arc'ᵢ₋₁)`. Clamped to the path.
    pub fn same_place(&self, other: &ImagePath, s: f64) -> f64 {
        let s = s.clamp(0.0, other.length());
        let last = self.len.min(other.len) - 1;
        let mut i = 1;
        while i < last && other.arc[i] < s {
            i += 1;
        }
        let u = ((s - other.arc[i - 1]) / (other.arc[i] - other.arc[i - 1])).clamp(0.0, 1.0);
        self.arc[i - 1] + u * (self.arc[i] - self.arc[i - 1])
    }

    /// The projection of `p` onto the path, searching segments from the one containing
    /// `from_arc` onwards (so the tool's progress only moves forward and the path may cross
    /// itself in the image), and one segment back.
    pub fn project(&self, p: &Vector2<f64>, from_arc: f64) -> PathProjection {
        let mut start = 1;
        while start < self.len - 1 && self.arc[start] < from_arc {
            start += 1;
        }
        let first = start.saturating_sub(1).max(1);
        let mut best: Option<(f64, PathProjection)> = None;
        for i in first..self.len {
            let (a, b) = (self.points[i - 1], self.points[i]);
            let ab = b - a;
            let u = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            let foot = a + ab * u;
            let d = (p - foot).norm();
            if best.is_none_or(|(bd, _)| d < bd) {
                let offset = ab.perp(&(p - a)) / ab.norm();
                best = Some((
                    d,
                    PathProjection {
                        arc_length: self.arc[i - 1] + u * ab.norm(),
                        foot,
                        offset,
                    },
                ));
            }
        }
        best.map(|(_, p)| p).unwrap_or(PathProjection {
            arc_length: 0.0,
            foot: self.points[0],
            offset: 0.0,
        })
    }
}

/// The tangent basis of SPEC §4: `t₁ = (1, 0, −n_x/n_z)`, `t₂ = (0, 1, −n_y/n_z)` (the
/// paper's choice; `ṗ_b = T ṡ`). `n_z` is kept away from 0 (a wall seen edge-on).
pub fn tangent_basis(normal: &Vector3<f64>) -> Matrix3x2<f64> {
    let nz = if normal.z.abs() < 1e-3 {
        1e-3f64.copysign(normal.z)
    } else {
        normal.z
    };
    Matrix3x2::new(1.0, 0.0, 0.0, 1.0, -normal.x / nz, -normal.y / nz)
}

/// `Q = [f 0 −x_im; 0 f −y_im] R T` (2×2), SPEC (S.4), at the metric image point `image`.
pub fn image_jacobian(
    focal: f64,
    rotation: &Matrix3<f64>,
    tangent: &Matrix3x2<f64>,
    image: &Vector2<f64>,
) -> Matrix2<f64> {
    let projection = nalgebra::Matrix2x3::new(focal, 0.0, -image.x, 0.0, focal, -image.y);
    projection * rotation * tangent
}

/// `Q⁻¹` as `adj/det`, damped (`adj/(det + ε·sign)`) when `|det|` is tiny: the tangent plane
/// seen edge-on (SPEC §4).
pub fn damped_inverse(q: &Matrix2<f64>, epsilon: f64) -> Matrix2<f64> {
    let det = q.determinant();
    let adj = Matrix2::new(q[(1, 1)], -q[(0, 1)], -q[(1, 0)], q[(0, 0)]);
    let denominator = if det.abs() < epsilon {
        epsilon.copysign(if det == 0.0 { 1.0 } else { det })
    } else {
        det
    };
    adj / denominator
}

/// The look-ahead target (SPEC §4 Path).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Target {
    pub pixel: Vector2<f64>,
    /// The last marker itself: the look-ahead reaches past the path's end.
    pub final_approach: bool,
}

/// Where the planner aims, `lookahead_px` (L) ahead of the tool's progress `s` along the image
/// path `c(s)` (unit direction `t̂(s)`), SPEC §4 Path. On a straight segment both cases give the
/// same target, so the same cross-track gain (|v_d|/L); they differ at the markers where the
/// path turns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LookAhead {
    /// The path point `c(s + L)`: pure pursuit; cuts each corner from `L` before it.
    Chord,
    /// `c(s) + L t̂(s + δ)`: along the path's direction a preview `δ` ahead, so the target
    /// turns δ before the corner, not `L` before (4 px ≈ 10 mm on the table: the chord cut
    /// 1.0–1.3 mm off the built-in S-path's 15–17° turns). δ covers the loop's lag: the plan
    /// held for a frame (33 ms, ≈ 0.25 px at 20 mm/s) and the rate-limited reference's turn.
    Tangent,
}

/// Planner settings (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerParams {
    /// Speed bounds, m/s (paper: 0.01, 0.02).
    pub v_min: f64,
    pub v_max: f64,
    /// Look-ahead L, px (4).
    pub lookahead_px: f64,
    /// How the look-ahead target is placed.
    pub lookahead: LookAhead,
    /// The tangent target's preview δ, px (0.3; measured best between 0.15 and 0.3 on the
    /// built-in paths and one of 20° turns, 1 px already cuts 0.7–0.85 mm).
    pub preview_px: f64,
    /// Done within this of the last marker, px (0.3).
    pub finish_px: f64,
    /// Image error at which the speed reaches `v_max` on the final approach, px.
    pub full_speed_px: f64,
    /// The arc length over which the cross-track integral learns a steady offset, px (20;
    /// 0 turns it off): [`CrossTrack`].
    pub cross_track_arc_px: f64,
    /// The most the cross-track integral moves the target, px (1).
    pub cross_track_max_px: f64,
}

impl Default for PlannerParams {
    fn default() -> Self {
        Self {
            v_min: 0.01,
            v_max: 0.02,
            lookahead_px: 4.0,
            lookahead: LookAhead::Tangent,
            preview_px: 0.3,
            finish_px: 0.3,
            full_speed_px: 4.0,
            cross_track_arc_px: 20.0,
            cross_track_max_px: 1.0,
        }
    }
}

/// The most arc length one frame may teach the cross-track integral, px: the tool advances
/// 0.2–0.5 px a frame; more is a jump of the progress (a new path, a first frame).
const CROSS_TRACK_MAX_STEP_PX: f64 = 1.0;

/// The cross-track integral (an addition to SPEC §4's look-ahead, which is proportional
/// alone): with the loop's direction off by ε — the image Jacobian from the estimates R̂ and
/// n̂, the tip following its reference a little sideways — the look-ahead holds the tool's image
/// `L·tan ε` off the path (0.085 px, 0.26 mm, on a 32° slope under a 20° camera). The offset
/// `d` is learned over the arc length `Δs` the tool advances, `b ← clamp(b + d·Δs/S_i, ±b_max)`,
/// and the target moved by `b` to the other side. Learned per pixel advanced, not per
/// second, its dynamics do not depend on the speed: the look-ahead's cross-track loop closes
/// over `L` of arc (4 px), the integral over `S_i = 20` px, five times slower (damped).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CrossTrack {
    bias_px: f64,
}

impl CrossTrack {
    /// The offset learned so far, px (left of the path positive).
    pub fn bias_px(&self) -> f64 {
        self.bias_px
    }

    /// Learns from the tool's signed `offset_px` from the path after it `advanced_px` along
    /// it; non-finite inputs teach nothing.
    pub fn learn(&mut self, offset_px: f64, advanced_px: f64, params: &PlannerParams) {
        let step = advanced_px.clamp(0.0, CROSS_TRACK_MAX_STEP_PX);
        if params.cross_track_arc_px <= 0.0 || !(offset_px.is_finite() && step.is_finite()) {
            return;
        }
        let max = params.cross_track_max_px;
        self.bias_px =
            (self.bias_px + offset_px * step / params.cross_track_arc_px).clamp(-max, max);
    }

    /// `target` moved across the path (unit `direction`) against the offset learned.
    pub fn aim(&self, target: &Vector2<f64>, direction: &Vector2<f64>) -> Vector2<f64> {
        let left = Vector2::new(-direction.y, direction.x);
        target - left * self.bias_px
    }

    /// Forgets the offset (a new path).
    pub fn reset(&mut self) {
        self.bias_px = 0.0;
    }
}

/// `v_d = −k T Q̂⁻¹ e_im` — SPEC (S.5) — with `e_im = tip − target` in metric image
/// coordinates, `Q̂` from the estimated camera rotation, and `k` chosen so that
/// `v_min ≤ |v_d| ≤ v_max` (no floor when `final_approach`, where the speed falls with the
/// error to stop on the last marker). Returns the base-frame tangential velocity.
pub fn planned_velocity(
    intrinsics: &CameraIntrinsics,
    estimated: &CameraPose,
    normal: &Vector3<f64>,
    tip_pixel: &Vector2<f64>,
    target_pixel: &Vector2<f64>,
    params: &PlannerParams,
    final_approach: bool,
) -> Vector3<f64> {
    let tip_image = intrinsics.pixel_to_image_plane(tip_pixel);
    let error = tip_image - intrinsics.pixel_to_image_plane(target_pixel);
    let t = tangent_basis(normal);
    let q = image_jacobian(intrinsics.focal_m, &estimated.rotation, &t, &tip_image);
    let scale = intrinsics.focal_m * intrinsics.focal_m;
    let direction = -(t * (damped_inverse(&q, 1e-6 * scale) * error));
    let norm = direction.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return Vector3::zeros();
    }
    let error_px = (tip_pixel - target_pixel).norm();
    let speed = if final_approach {
        params.v_max * (error_px / params.full_speed_px).min(1.0)
    } else {
        params.v_max.clamp(params.v_min, params.v_max)
    };
    direction * (speed / norm)
}

/// The tip's image predicted from the tool marker's measured image and the kinematics at the
/// frame's capture time: `m_tip ≈ m_mark + π(R̂p_tip + Ŝ) − π(R̂p_mark + Ŝ)` (SPEC §4).
pub fn predict_tip_pixel(
    intrinsics: &CameraIntrinsics,
    estimated: &CameraPose,
    marker_pixel: &Vector2<f64>,
    tip_base: &Vector3<f64>,
    marker_base: &Vector3<f64>,
) -> Option<Vector2<f64>> {
    let tip = estimated.project(intrinsics, tip_base)?;
    let mark = estimated.project(intrinsics, marker_base)?;
    Some(marker_pixel + (tip - mark))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> CameraPose {
        // Looking straight down from 2 m above (0.6, 0, 0.2): x_c = x_b, y_c = −y_b, z_c = −z_b.
        let rotation = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let centre = Vector3::new(0.6, 0.0, 2.2);
        CameraPose {
            rotation,
            translation: -(rotation * centre),
        }
    }

    #[test]
    fn the_same_place_is_the_same_fraction_of_the_same_segment() {
        let a = [[0.0, 0.0], [10.0, 0.0], [10.0, 20.0]].map(|p| Vector2::new(p[0], p[1]));
        let b = [[0.0, 0.0], [0.0, 30.0], [-5.0, 30.0]].map(|p| Vector2::new(p[0], p[1]));
        let (a, b) = (ImagePath::new(&a).unwrap(), ImagePath::new(&b).unwrap());
        // 4 px along a's first 10 px segment: 12 px along b's first 30 px one.
        assert!((b.same_place(&a, 4.0) - 12.0).abs() < 1e-12);
        // Half way along a's second segment: half way along b's second, 30 + 2.5.
        assert!((b.same_place(&a, 20.0) - 32.5).abs() < 1e-12);
        assert_eq!(b.same_place(&a, -1.0), 0.0);
        assert!((b.same_place(&a, 99.0) - b.length()).abs() < 1e-12);
    }

    #[test]
    fn image_jacobian_matches_finite_differences_of_the_projection() {
        // ẋ_im = (1/z_c) Q ṡ for a point moving in the tangent plane (S.4).
        let k = CameraIntrinsics::default();
        let tilted = {
            let r = *nalgebra::Rotation3::from_euler_angles(0.1, -0.2, 0.3).matrix();
            CameraPose {
                rotation: r * camera().rotation,
                translation: Vector3::new(0.05, -0.1, 2.0),
            }
        };
        let n = Vector3::new(0.2, -0.3, 1.0).normalize();
        let t = tangent_basis(&n);
        let p = Vector3::new(0.62, 0.03, 0.21);
        let s_dot = Vector2::new(0.7, -0.4);
        let h = 1e-7;
        let img = |p: &Vector3<f64>| k.pixel_to_image_plane(&tilted.project(&k, p).unwrap());
        let fd = (img(&(p + t * s_dot * h)) - img(&(p - t * s_dot * h))) / (2.0 * h);
        let z_c = tilted.to_camera(&p).z;
        let q = image_jacobian(k.focal_m, &tilted.rotation, &t, &img(&p));
        assert!(
            (fd - q * s_dot / z_c).norm() < 1e-9 * fd.norm().max(1e-12) + 1e-12,
            "{fd} vs {}",
            q * s_dot / z_c
        );
    }

    /// The tool's image after `steps` frames on the straight image path `(0,0) → (400,0)`,
    /// starting `start_offset` px to its left, each frame moving 0.3 px in the direction of
    /// the look-ahead target rotated by `skew` rad (the loop's direction error), with the
    /// planner's cross-track integral set by `params`. Returns the last offset and the bias.
    fn steer_with_skew(
        params: &PlannerParams,
        skew: f64,
        start_offset: f64,
        steps: usize,
    ) -> (f64, f64) {
        let path = ImagePath::new(&[Vector2::new(0.0, 0.0), Vector2::new(400.0, 0.0)]).unwrap();
        let turn = nalgebra::Rotation2::new(skew);
        let (mut p, mut progress, mut cross) =
            (Vector2::new(0.0, start_offset), 0.0, CrossTrack::default());
        let mut offset = start_offset;
        for _ in 0..steps {
            let projection = path.project(&p, progress);
            offset = projection.offset;
            let advanced = projection.arc_length - progress;
            progress = f64::max(progress, projection.arc_length);
            let target = path.lookahead(progress, params).pixel;
            cross.learn(offset, advanced, params);
            let target = cross.aim(&target, &path.direction_at(progress));
            p += turn * (target - p).normalize() * 0.3;
        }
        (offset, cross.bias_px())
    }

    #[test]
    fn the_cross_track_integral_removes_the_offset_a_skewed_loop_holds() {
        let skew = 2f64.to_radians();
        let off = PlannerParams {
            cross_track_arc_px: 0.0,
            ..PlannerParams::default()
        };
        // Proportional alone: the look-ahead holds the tool L·tan ε off (0.14 px at L = 4).
        let (held, bias) = steer_with_skew(&off, skew, 0.5, 1000);
        let expected = off.lookahead_px * skew.tan();
        assert!((held - expected).abs() < 0.01, "{held} vs {expected}");
        assert_eq!(bias, 0.0);
        // With the integral the offset goes, the bias holding the target L·tan ε across.
        let on = PlannerParams::default();
        let (left, bias) = steer_with_skew(&on, skew, 0.5, 1000);
        assert!(left.abs() < 0.005, "{left}");
        assert!((bias - expected).abs() < 0.01, "{bias} vs {expected}");
        // The other way round, the same.
        let (right, bias) = steer_with_skew(&on, -skew, -0.5, 1000);
        assert!(
            right.abs() < 0.005 && (bias + expected).abs() < 0.01,
            "{right} {bias}"
        );
    }

    #[test]
    fn the_cross_track_integral_is_bounded_and_learns_only_from_finite_advances() {
        let p = PlannerParams::default();
        let mut cross = CrossTrack::default();
        // 20 px of advance at 0.1 px left teach 0.1 px; the target then moves 0.1 px right.
        for _ in 0..40 {
            cross.learn(0.1, 0.5, &p);
        }
        assert!((cross.bias_px() - 0.1).abs() < 1e-12);
        let aimed = cross.aim(&Vector2::new(10.0, 5.0), &Vector2::new(1.0, 0.0));
        assert!((aimed - Vector2::new(10.0, 4.9)).norm() < 1e-12);
        // A jump of the progress teaches at most one pixel's worth; going back, nothing.
        cross.learn(1.0, 50.0, &p);
        assert!((cross.bias_px() - 0.15).abs() < 1e-12);
        cross.learn(1.0, -3.0, &p);
        cross.learn(f64::NAN, 1.0, &p);
        cross.learn(1.0, f64::NAN, &p);
        assert!((cross.bias_px() - 0.15).abs() < 1e-12);
        // Bounded by `cross_track_max_px`, and forgotten with the path.
        for _ in 0..1000 {
            cross.learn(-5.0, 1.0, &p);
        }
        assert_eq!(cross.bias_px(), -p.cross_track_max_px);
        cross.reset();
        assert_eq!(cross.bias_px(), 0.0);
    }

    #[test]
    fn planned_velocity_moves_the_tip_image_towards_the_target_at_the_bounded_speed() {
        let k = CameraIntrinsics::default();
        let cam = camera();
        let n = Vector3::new(0.1, 0.2, 1.0).normalize();
        let tip = Vector3::new(0.6, 0.0, 0.2);
        let tip_px = cam.project(&k, &tip).unwrap();
        let target = tip_px + Vector2::new(3.0, -2.0);
        let v = planned_velocity(
            &k,
            &cam,
            &n,
            &tip_px,
            &target,
            &PlannerParams::default(),
            false,
        );
        assert!((v.norm() - 0.02).abs() < 1e-12);
        assert!(v.dot(&n).abs() < 1e-12, "stays in the tangent plane");
        // A small step along v moves the image straight at the target.
        let next = cam.project(&k, &(tip + v * 1e-3)).unwrap();
        let moved = (next - tip_px).normalize();
        assert!(
            (moved - (target - tip_px).normalize()).norm() < 1e-6,
            "{moved}"
        );
        // On the final approach the speed falls with the error.
        let close = tip_px + Vector2::new(0.4, 0.0);
        let slow = planned_velocity(
            &k,
            &cam,
            &n,
            &tip_px,
            &close,
            &PlannerParams::default(),
            true,
        );
        assert!((slow.norm() - 0.02 * 0.1).abs() < 1e-9);
    }

    #[test]
    fn a_rotated_camera_estimate_still_converges_when_q_qhat_inverse_is_positive_definite() {
        // SPEC §4: convergence needs only QQ̂⁻¹ with a positive-definite symmetric part (an
        // imprecise R̂ works); check the image error decreases with a 30° wrong estimate.
        let k = CameraIntrinsics::default();
        let cam = camera();
        let wrong = CameraPose {
            rotation: nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), 30f64.to_radians())
                .matrix()
                * cam.rotation,
            translation: cam.translation,
        };
        let n = Vector3::z();
        let mut tip = Vector3::new(0.6, 0.0, 0.2);
        let target = cam.project(&k, &Vector3::new(0.63, 0.02, 0.2)).unwrap();
        let start = (cam.project(&k, &tip).unwrap() - target).norm();
        for _ in 0..300 {
            let px = cam.project(&k, &tip).unwrap();
            let v = planned_velocity(
                &k,
                &wrong,
                &n,
                &px,
                &target,
                &PlannerParams::default(),
                true,
            );
            tip += v * 0.01;
        }
        let end = (cam.project(&k, &tip).unwrap() - target).norm();
        assert!(end < 0.05 * start, "{start} → {end}");
    }

    #[test]
    fn path_projection_and_lookahead() {
        let path = ImagePath::new(&[
            Vector2::new(0.0, 0.0),
            Vector2::new(10.0, 0.0),
            Vector2::new(10.0, 10.0),
        ])
        .unwrap();
        assert!((path.length() - 20.0).abs() < 1e-12);
        let pr = path.project(&Vector2::new(4.0, 1.0), 0.0);
        assert!((pr.arc_length - 4.0).abs() < 1e-12 && (pr.offset - 1.0).abs() < 1e-12);
        assert!((path.point_at(pr.arc_length + 4.0) - Vector2::new(8.0, 0.0)).norm() < 1e-12);
        assert!((path.point_at(12.0) - Vector2::new(10.0, 2.0)).norm() < 1e-12);
        assert!(ImagePath::new(&[Vector2::new(1.0, 1.0)]).is_none());
    }

    #[test]
    fn tip_prediction_offsets_the_marker_image_by_the_projected_tool() {
        let k = CameraIntrinsics::default();
        let cam = camera();
        let tip = Vector3::new(0.61, 0.02, 0.2);
        let mark = tip + Vector3::new(0.0, 0.0, 0.1);
        let measured = cam.project(&k, &mark).unwrap();
        let predicted = predict_tip_pixel(&k, &cam, &measured, &tip, &mark).unwrap();
        assert!((predicted - cam.project(&k, &tip).unwrap()).norm() < 1e-12);
    }

    /// A path of `n` 20 px segments, turning by `turn_deg` at each interior marker.
    fn turning_path(n: usize, turn_deg: f64) -> ImagePath {
        let mut points = [Vector2::zeros(); 8];
        for i in 1..=n {
            let heading = (turn_deg * (i - 1) as f64).to_radians();
            points[i] = points[i - 1] + Vector2::new(heading.cos(), heading.sin()) * 20.0;
        }
        ImagePath::new(&points[..=n]).unwrap()
    }

    /// Largest distance from `path` of a point that starts on its first marker and steps
    /// `step` px per frame straight at the look-ahead target, until the final approach.
    fn worst_offset(path: &ImagePath, params: &PlannerParams, step: f64) -> f64 {
        let (mut p, mut progress, mut worst) = (path.points()[0], 0.0f64, 0.0f64);
        for _ in 0..10_000 {
            let projection = path.project(&p, progress);
            progress = progress.max(projection.arc_length);
            worst = worst.max(projection.offset.abs());
            let target = path.lookahead(progress, params);
            if target.final_approach {
                return worst;
            }
            p += (target.pixel - p).normalize() * step;
        }
        panic!("did not reach the end");
    }

    #[test]
    fn direction_at_a_marker_is_the_next_segment_and_clamps_at_the_ends() {
        let path = turning_path(2, 90.0);
        assert!((path.direction_at(5.0) - Vector2::x()).norm() < 1e-12);
        assert!((path.direction_at(20.0) - Vector2::y()).norm() < 1e-12);
        assert!((path.direction_at(-3.0) - Vector2::x()).norm() < 1e-12);
        assert!((path.direction_at(99.0) - Vector2::y()).norm() < 1e-12);
    }

    #[test]
    fn tangent_and_chord_targets_agree_on_a_straight_segment_and_end_on_the_last_marker() {
        let path = turning_path(2, 20.0);
        let tangent = PlannerParams::default();
        let chord = PlannerParams {
            lookahead: LookAhead::Chord,
            ..tangent
        };
        let (a, b) = (path.lookahead(7.0, &tangent), path.lookahead(7.0, &chord));
        assert!((a.pixel - b.pixel).norm() < 1e-12 && !a.final_approach);
        assert!((a.pixel - Vector2::new(11.0, 0.0)).norm() < 1e-12);
        // Within δ of the corner the tangent target already points along the next segment:
        // c(s) + L t̂(s + δ).
        let near = path.lookahead(19.8, &tangent);
        let next = path.direction_at(20.0);
        assert!((near.pixel - (Vector2::new(19.8, 0.0) + next * 4.0)).norm() < 1e-12);
        let end = path.lookahead(path.length() - 3.0, &tangent);
        assert!(end.final_approach && end.pixel == path.end());
    }

    #[test]
    fn the_tangent_target_cuts_a_20_degree_corner_far_less_than_the_chord() {
        // Per frame the tool moves ≈ 0.25 px (20 mm/s at 30 Hz, 2.6 mm/px). Measured: the
        // tangent target 0.086 px (δ sin 20°), the chord 0.48 px.
        let path = turning_path(4, 20.0);
        let tangent = PlannerParams::default();
        let chord = PlannerParams {
            lookahead: LookAhead::Chord,
            ..tangent
        };
        let cut_tangent = worst_offset(&path, &tangent, 0.25);
        let cut_chord = worst_offset(&path, &chord, 0.25);
        assert!(cut_tangent < 0.1, "tangent cuts {cut_tangent} px");
        assert!(cut_chord > 4.0 * cut_tangent, "chord {cut_chord} px");
    }

    #[test]
    fn damped_inverse_is_exact_when_well_conditioned_and_finite_when_singular() {
        let q = Matrix2::new(2.0, 1.0, 0.5, 3.0);
        assert!((damped_inverse(&q, 1e-9) * q - Matrix2::identity()).norm() < 1e-12);
        let singular = Matrix2::new(1.0, 2.0, 2.0, 4.0);
        assert!(damped_inverse(&singular, 1e-6)
            .iter()
            .all(|x| x.is_finite()));
    }
}
