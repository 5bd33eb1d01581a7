//! The true ceiling camera (SPEC §1): its pose from `camera.*`, the optional move of the
//! `camera-moved` scenario, and radial distortion. The controller never sees any of this.

use nalgebra::{Matrix3, Rotation3, Unit, Vector2, Vector3};
use visforce_vision::{CameraIntrinsics, CameraPose};

use crate::scenario::{CameraConfig, MoveAxis};

/// `R_BC = Rz(yaw)·Ry(tilt)·Rx(π)`, `C = T − (h/cos tilt)·z_C`, `R = R_BCᵀ`, `S = −R C` (SPEC §1).
pub fn camera_pose(config: &CameraConfig) -> CameraPose {
    let (tilt, yaw) = (config.tilt_deg.to_radians(), config.yaw_deg.to_radians());
    let base_rot_camera = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
        * Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let z_c = base_rot_camera.matrix().column(2).into_owned();
    let target = Vector3::from(config.target_m);
    let centre = target - z_c * (config.height_m / tilt.cos());
    pose_from(base_rot_camera.matrix(), &centre)
}

fn pose_from(base_rot_camera: &Matrix3<f64>, centre: &Vector3<f64>) -> CameraPose {
    let rotation = base_rot_camera.transpose();
    CameraPose {
        rotation,
        translation: -(rotation * centre),
    }
}

/// The pose after the scenario's move: turned by `move_deg` about the optical axis or about the
/// vertical through the optical centre, its centre then shifted by `move_shift_m` along the
/// camera's x axis.
pub fn moved_pose(config: &CameraConfig, pose: &CameraPose) -> CameraPose {
    let angle = config.move_deg.to_radians();
    let base_rot_camera = pose.rotation.transpose();
    let centre = pose.centre();
    let axis = match config.move_axis {
        MoveAxis::Optical => Unit::new_normalize(base_rot_camera.column(2).into_owned()),
        MoveAxis::Vertical => Vector3::z_axis(),
    };
    let turned = Rotation3::from_axis_angle(&axis, angle).matrix() * base_rot_camera;
    let shift = base_rot_camera.column(0) * config.move_shift_m;
    pose_from(&turned, &(centre + shift))
}

/// Most Newton steps of [`undistort_radius`]: from `r = r_d` each step removes at least a
/// third of the excess while it is large, then converges quadratically, so even `k₁ = 1e6`
/// needs fewer than 40.
const MAX_NEWTON_STEPS: usize = 100;

/// The ideal radius `r ≥ 0` with `r (1 + k₁ r²) = r_d`, for `k₁ ≥ 0` and `r_d ≥ 0`.
///
/// `f(r) = k₁ r³ + r − r_d` is increasing and convex on `r ≥ 0` and `f(r_d) = k₁ r_d³ ≥ 0`, so
/// Newton's method `r ← r − f(r)/f′(r)`, `f′ = 3k₁r² + 1 ≥ 1`, started at `r_d` decreases
/// monotonically onto the single root, for every `k₁ ≥ 0` (the fixed-point iteration
/// `r ← r_d/(1 + k₁r²)` it replaces oscillates once `2k₁r²/(1 + k₁r²) > 1`). It stops when a
/// step no longer decreases `r`. Negative or non-finite inputs return `r_d`.
pub fn undistort_radius(k1: f64, r_d: f64) -> f64 {
    if !(k1 > 0.0 && k1.is_finite() && r_d > 0.0 && r_d.is_finite()) {
        return r_d;
    }
    let mut r = r_d;
    for _ in 0..MAX_NEWTON_STEPS {
        let f = r * (1.0 + k1 * r * r) - r_d;
        let next = r - f / (1.0 + 3.0 * k1 * r * r);
        match next.partial_cmp(&r) {
            Some(std::cmp::Ordering::Less) => r = next.max(0.0),
            _ => break,
        }
    }
    r
}

/// The true camera over a run: its pose (which may change once) and its lens.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueCamera {
    pub intrinsics: CameraIntrinsics,
    pub pose: CameraPose,
    moved: Option<(f64, CameraPose)>,
    /// A second move, this long after the first, and the pose after it.
    again: Option<(f64, CameraPose)>,
    /// Radial distortion `k₁` on normalised coordinates (0: ideal pinhole).
    pub distortion_k1: f64,
}

impl TrueCamera {
    /// The camera of a scenario.
    pub fn new(config: &CameraConfig) -> Self {
        let pose = camera_pose(config);
        let moved = (config.move_deg != 0.0).then(|| (config.move_at_s, moved_pose(config, &pose)));
        Self {
            intrinsics: CameraIntrinsics::default(),
            pose,
            moved,
            again: None,
            distortion_k1: config.distortion_k1,
        }
    }

    /// The pose at time `t`.
    pub fn pose_at(&self, t: f64) -> CameraPose {
        match (self.moved, self.again) {
            (Some((at, _)), Some((delay, again))) if t >= at + delay => again,
            (Some((at, moved)), _) if t >= at => moved,
            _ => self.pose,
        }
    }

    /// A second knock (tests): `delay_s` after the scripted move, the camera turns by the
    /// scenario's `move_deg` about `move_axis` again. No-op without a scripted move.
    pub fn move_again(&mut self, delay_s: f64, config: &CameraConfig) {
        if let Some((_, moved)) = self.moved {
            self.again = Some((delay_s, moved_pose(config, &moved)));
        }
    }

    /// The time of the camera move, if any.
    pub fn move_time(&self) -> Option<f64> {
        self.moved.map(|(at, _)| at)
    }

    /// Moves the camera's scripted move to time `at` (a move counted from a task phase, known
    /// only once the phase begins; `f64::INFINITY` until then). No-op without a move.
    pub fn set_move_time(&mut self, at: f64) {
        if let Some((time, _)) = &mut self.moved {
            *time = at;
        }
    }

    /// The pixel of a base-frame point at time `t`, with the lens distortion
    /// `x̃_d = x̃ (1 + k₁ r²)`.
    pub fn project(&self, t: f64, p: &Vector3<f64>) -> Option<Vector2<f64>> {
        let pose = self.pose_at(t);
        let pc = pose.to_camera(p);
        if pc.z <= 1e-9 {
            return None;
        }
        let n = Vector2::new(pc.x / pc.z, pc.y / pc.z);
        let d = n * (1.0 + self.distortion_k1 * n.norm_squared());
        Some(
            self.intrinsics
                .image_plane_to_pixel(&(d * self.intrinsics.focal_m)),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_camera_sees_the_target_at_the_principal_point_from_2_m_above() {
        let config = CameraConfig::default();
        let pose = camera_pose(&config);
        let k = CameraIntrinsics::default();
        let target = Vector3::from(config.target_m);
        let px = pose.project(&k, &target).unwrap();
        assert!((px - Vector2::new(127.5, 127.5)).norm() < 1e-9, "{px}");
        assert!((pose.centre().z - target.z - 2.0).abs() < 1e-12);
        // The S-path fits in the image.
        for m in [[0.52, -0.10], [0.68, 0.12], [0.48, 0.0], [0.72, 0.08]] {
            let px = pose.project(&k, &Vector3::new(m[0], m[1], 0.2)).unwrap();
            assert!(k.contains(&px), "{m:?} → {px}");
        }
        // R is a rotation.
        let r = pose.rotation;
        assert!(
            (r * r.transpose() - Matrix3::identity()).norm() < 1e-12
                && (r.determinant() - 1.0).abs() < 1e-12
        );
    }

    #[test]
    fn distortion_moves_a_point_outwards_by_k1_r2() {
        // A bright pixel off-centre moves to where TrueCamera::project puts the distorted point.
        let k = CameraIntrinsics::default();
        let mut image = visforce_vision::GreyImage::new(256, 256);
        for y in 0..256 {
            for x in 0..256 {
                // A smooth ramp: its warped value at a pixel reveals the source position.
                image.set(x, y, x as u8);
            }
        }
        let mut lens = LensDistortion::new(2.0);
        lens.apply(&k, &mut image);
        // Along the row through the principal point, the pixel at u_d shows the ideal u.
        let v = 127;
        let u_d = 240usize;
        let scale = k.pixel_m / k.focal_m;
        let xd = (u_d as f64 - k.u0) * scale;
        let yd = (v as f64 - k.v0) * scale;
        let mut x = Vector2::new(xd, yd);
        for _ in 0..20 {
            x = Vector2::new(xd, yd) / (1.0 + 2.0 * x.norm_squared());
        }
        let expected = x.x / scale + k.u0;
        let got = f64::from(image.get(u_d, v).unwrap());
        assert!((got - expected).abs() <= 0.6, "{got} vs {expected}");
        assert!(
            expected < u_d as f64 - 3.0,
            "distortion too weak to test: {expected}"
        );
    }

    /// The normalised coordinates of every pixel centre of the image.
    fn pixel_grid(k: &CameraIntrinsics) -> impl Iterator<Item = Vector2<f64>> + '_ {
        let scale = k.pixel_m / k.focal_m;
        (0..k.height).flat_map(move |v| {
            (0..k.width).map(move |u| Vector2::new(u as f64 - k.u0, v as f64 - k.v0) * scale)
        })
    }

    #[test]
    fn distort_undistort_round_trips_to_1e_9_px_over_the_image() {
        let k = CameraIntrinsics::default();
        let px = k.focal_m / k.pixel_m;
        for k1 in [0.0, 0.5, 2.0] {
            let lens = LensDistortion::new(k1);
            let mut worst: f64 = 0.0;
            for d in pixel_grid(&k) {
                let back = lens.distort(&lens.undistort(&d));
                worst = worst.max((back - d).norm() * px);
                let ideal = d;
                let again = lens.undistort(&lens.distort(&ideal));
                worst = worst.max((again - ideal).norm() * px);
            }
            assert!(worst <= 1e-9, "k1 = {k1}: {worst:e} px");
        }
    }

    #[test]
    fn k1_of_2_moves_the_corner_pixel_by_the_cubic_root() {
        // Corner (0, 0): 127.5 px from the principal point on each axis, r_d = 180.312 px.
        // Cardano on r³ + r/k₁ − r_d/k₁ = 0 (one real root, well conditioned at k₁ = 2).
        let k = CameraIntrinsics::default();
        let scale = k.pixel_m / k.focal_m;
        let k1 = 2.0;
        let d = Vector2::new(-k.u0, -k.v0) * scale;
        let r_d = d.norm();
        let (p, q) = (1.0 / k1, -r_d / k1);
        let root = (q * q / 4.0 + p * p * p / 27.0).sqrt();
        let r = (-q / 2.0 + root).cbrt() + (-q / 2.0 - root).cbrt();
        assert!((r * (1.0 + k1 * r * r) - r_d).abs() < 1e-15);
        let lens = LensDistortion::new(k1);
        let ideal = lens.undistort(&d);
        assert!((ideal.norm() - r).abs() < 1e-15, "{} vs {r}", ideal.norm());
        // The corner shows the ideal image 14.845 px nearer the centre (10.497 px per axis).
        let shift_px = (d - ideal).norm() / scale;
        assert!((shift_px - 14.845154).abs() < 1e-5, "{shift_px}");
        let mut table_lens = LensDistortion::new(k1);
        table_lens.build_table(&k, k.width, k.height);
        let (u0, v0, fu, fv) = table_lens.table[0];
        let source = Vector2::new(f64::from(u0) + f64::from(fu), f64::from(v0) + f64::from(fv));
        let expected = Vector2::new(k.u0, k.v0) + ideal / scale;
        assert!((source - expected).norm() < 1e-5, "{source} vs {expected}");
        assert!((source.x - 10.497109).abs() < 1e-5, "{source}");
    }

    #[test]
    fn large_k1_converges_where_the_fixed_point_iteration_oscillated() {
        let k = CameraIntrinsics::default();
        let scale = k.pixel_m / k.focal_m;
        let lens = LensDistortion::new(1e6);
        for d in pixel_grid(&k) {
            let back = lens.distort(&lens.undistort(&d));
            assert!((back - d).norm() <= 1e-12 * (1.0 + d.norm()), "{d}");
        }
        // The corner shows the ideal image 4.749748 px from the centre (bisection on the cubic).
        let corner = lens.undistort(&(Vector2::new(-k.u0, -k.v0) * scale)).norm() / scale;
        assert!((corner - 4.749748).abs() < 1e-5, "{corner}");
        for k1 in [-0.5, f64::NAN, f64::INFINITY] {
            let d = Vector2::new(0.1, -0.05);
            assert_eq!(LensDistortion::new(k1).undistort(&d), d, "{k1}");
        }
        assert_eq!(undistort_radius(2.0, 0.0), 0.0);
        assert_eq!(undistort_radius(2.0, f64::MAX), f64::MAX);
    }

    #[test]
    fn optical_axis_move_turns_the_image_about_the_principal_point() {
        let config = CameraConfig {
            move_deg: 10.0,
            move_at_s: 5.0,
            ..CameraConfig::default()
        };
        let camera = TrueCamera::new(&config);
        let p = Vector3::new(0.65, 0.08, 0.2);
        let before = camera.project(0.0, &p).unwrap() - Vector2::new(127.5, 127.5);
        let after = camera.project(6.0, &p).unwrap() - Vector2::new(127.5, 127.5);
        let angle = before
            .perp(&after)
            .atan2(before.dot(&after))
            .to_degrees()
            .abs();
        assert!((angle - 10.0).abs() < 1e-6, "{angle}");
        assert!((before.norm() - after.norm()).abs() < 1e-9);
        assert!((camera.pose_at(6.0).rotation_error_deg(&camera.pose_at(0.0)) - 10.0).abs() < 1e-9);
    }
}

/// Radial lens distortion applied to a rendered (ideal pinhole) frame: the pixel at distorted
/// normalised coordinates `x̃_d` shows the ideal image at `x̃`, `x̃_d = x̃ (1 + k₁ |x̃|²)`,
/// bilinearly interpolated. The inverse solves the cubic `k₁ r³ + r − r_d = 0` for the ideal
/// radius `r` by Newton's method ([`undistort_radius`]), which converges for every `k₁ ≥ 0`;
/// `k₁ < 0` (barrel distortion, not modelled) and non-finite `k₁` leave the frame unchanged.
/// The controller's model ignores the distortion (SPEC §4 lets it); its cost is reported. The
/// source positions are computed once (the first frame allocates the table and a scratch copy;
/// later frames do not).
#[derive(Debug, Clone)]
pub struct LensDistortion {
    k1: f64,
    scratch: Vec<u8>,
    /// Per output pixel: the top-left source pixel and the bilinear fractions.
    table: Vec<(u32, u32, f32, f32)>,
}

impl LensDistortion {
    /// The lens `x̃_d = x̃ (1 + k₁ |x̃|²)`; no table is built before the first frame.
    pub fn new(k1: f64) -> Self {
        Self {
            k1,
            scratch: Vec::new(),
            table: Vec::new(),
        }
    }

    /// Whether the lens changes frames: `k₁ > 0` and finite.
    fn active(&self) -> bool {
        self.k1 > 0.0 && self.k1.is_finite()
    }

    /// The distorted normalised coordinates of ideal ones: `x̃_d = x̃ (1 + k₁ |x̃|²)`.
    pub fn distort(&self, ideal: &Vector2<f64>) -> Vector2<f64> {
        if !self.active() {
            return *ideal;
        }
        ideal * (1.0 + self.k1 * ideal.norm_squared())
    }

    /// The ideal normalised coordinates whose distorted image is `distorted`: the inverse of
    /// [`distort`](Self::distort), along the same ray from the principal point.
    pub fn undistort(&self, distorted: &Vector2<f64>) -> Vector2<f64> {
        if !self.active() {
            return *distorted;
        }
        let r_d = distorted.norm();
        if r_d == 0.0 {
            return *distorted;
        }
        distorted * (undistort_radius(self.k1, r_d) / r_d)
    }

    fn build_table(&mut self, intrinsics: &CameraIntrinsics, w: usize, h: usize) {
        let scale = intrinsics.pixel_m / intrinsics.focal_m;
        self.table.clear();
        for v in 0..h {
            for u in 0..w {
                let d = Vector2::new(u as f64 - intrinsics.u0, v as f64 - intrinsics.v0) * scale;
                let x = self.undistort(&d);
                let su = (x.x / scale + intrinsics.u0).clamp(0.0, (w - 1) as f64);
                let sv = (x.y / scale + intrinsics.v0).clamp(0.0, (h - 1) as f64);
                let (u0, v0) = (su.floor(), sv.floor());
                self.table
                    .push((u0 as u32, v0 as u32, (su - u0) as f32, (sv - v0) as f32));
            }
        }
    }

    /// Warps `image` in place (no-op for `k₁ = 0`).
    pub fn apply(&mut self, intrinsics: &CameraIntrinsics, image: &mut visforce_vision::GreyImage) {
        if !self.active() {
            return;
        }
        let (w, h) = (image.width(), image.height());
        if self.table.len() != w * h {
            self.build_table(intrinsics, w, h);
        }
        self.scratch.clear();
        self.scratch.extend_from_slice(image.pixels());
        let source = &self.scratch;
        let at = |u: u32, v: u32| {
            f32::from(source[(v as usize).min(h - 1) * w + (u as usize).min(w - 1)])
        };
        for (out, &(u0, v0, fu, fv)) in image.pixels_mut().iter_mut().zip(&self.table) {
            let value = at(u0, v0) * (1.0 - fu) * (1.0 - fv)
                + at(u0 + 1, v0) * fu * (1.0 - fv)
                + at(u0, v0 + 1) * (1.0 - fu) * fv
                + at(u0 + 1, v0 + 1) * fu * fv;
            *out = value.round().clamp(0.0, 255.0) as u8;
        }
    }
}
