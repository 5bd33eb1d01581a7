//! Levenberg–Marquardt refinement of a camera pose on the pixel reprojection error
//! (SPEC §4 "Camera estimation"): parameters `(ω, S)` with the rotation updated by a
//! left-multiplied increment `R ← exp([ω]×) R`, analytic Jacobians, Marquardt's diagonal
//! scaling and Nielsen's damping update (a step is accepted only when the cost drops, so a poor
//! start cannot diverge as plain Gauss–Newton does).

use nalgebra::{Matrix2x3, Matrix3, Matrix6, Rotation3, SMatrix, Vector2, Vector3, Vector6};

use super::Correspondence;
use crate::camera::{CameraIntrinsics, CameraPose};

/// Most LM iterations per start.
const MAX_ITERATIONS: usize = 200;
/// A point closer to the camera plane than this (m) makes a pose invalid.
const MIN_DEPTH_M: f64 = 1e-6;

/// A refined pose: where LM stopped, its RMS reprojection error, and whether it stopped at a
/// stationary point (rather than at the iteration limit or stalled away from one).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Refined {
    pub pose: CameraPose,
    pub rms_px: f64,
    pub iterations: usize,
    pub converged: bool,
}

/// The Gauss–Newton model at a pose: cost `F = ½‖r‖²` (px²), gradient `g = Jᵀr`, `A = JᵀJ`.
struct Model {
    cost: f64,
    gradient: Vector6<f64>,
    normal: Matrix6<f64>,
}

impl Model {
    /// Half the Gauss–Newton decrement, `½ gᵀA⁻¹g`: what a full Gauss–Newton step would still
    /// gain. `None` when `A` is singular.
    fn decrement(&self) -> Option<f64> {
        let cholesky = self.normal.cholesky()?;
        Some(0.5 * self.gradient.dot(&cholesky.solve(&self.gradient)))
    }

    /// Stationary: nothing left to gain relative to the cost, or an absolute floor of
    /// (1e-10 px)² per point for exact data.
    fn stationary(&self, points: usize) -> bool {
        self.decrement()
            .is_some_and(|d| d <= 1e-12 * self.cost + 1e-20 * points as f64)
    }
}

/// `R p`, `p_c = R p + S` and the residual `π(p_c) − pixel` (px) of one correspondence;
/// `None` when the point is not in front of the camera.
fn project(
    intrinsics: &CameraIntrinsics,
    pose: &CameraPose,
    c: &Correspondence,
) -> Option<(Vector3<f64>, Vector3<f64>, Vector2<f64>)> {
    let rotated = pose.rotation * c.point;
    let pc = rotated + pose.translation;
    if pc.z.is_nan() || pc.z <= MIN_DEPTH_M {
        return None;
    }
    let k = intrinsics.focal_m / intrinsics.pixel_m;
    let pixel = Vector2::new(
        intrinsics.u0 + k * pc.x / pc.z,
        intrinsics.v0 + k * pc.y / pc.z,
    );
    Some((rotated, pc, pixel - c.pixel))
}

/// The residual `π(R p + S) − pixel` (px) of one correspondence and its 2×6 Jacobian with
/// respect to `(ω, S)`; `None` when the point is not in front of the camera.
fn residual(
    intrinsics: &CameraIntrinsics,
    pose: &CameraPose,
    c: &Correspondence,
) -> Option<(Vector2<f64>, SMatrix<f64, 2, 6>)> {
    let (rotated, pc, r) = project(intrinsics, pose, c)?;
    let k = intrinsics.focal_m / intrinsics.pixel_m;
    let inv_z = 1.0 / pc.z;
    let d_pixel_d_pc = Matrix2x3::new(
        k * inv_z,
        0.0,
        -k * pc.x * inv_z * inv_z,
        0.0,
        k * inv_z,
        -k * pc.y * inv_z * inv_z,
    );
    // exp([ω]×) R p ≈ R p + ω × R p, so ∂p_c/∂ω = −[R p]×.
    let mut jacobian = SMatrix::<f64, 2, 6>::zeros();
    jacobian
        .fixed_view_mut::<2, 3>(0, 0)
        .copy_from(&(d_pixel_d_pc * -rotated.cross_matrix()));
    jacobian
        .fixed_view_mut::<2, 3>(0, 3)
        .copy_from(&d_pixel_d_pc);
    Some((r, jacobian))
}

/// The residual alone, for the cost of a candidate.
fn reprojection_error(
    intrinsics: &CameraIntrinsics,
    pose: &CameraPose,
    c: &Correspondence,
) -> Option<Vector2<f64>> {
    project(intrinsics, pose, c).map(|(_, _, r)| r)
}

fn cost(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    pose: &CameraPose,
) -> Option<f64> {
    let mut sum = 0.0;
    for c in points {
        sum += reprojection_error(intrinsics, pose, c)?.norm_squared();
    }
    Some(0.5 * sum)
}

fn model(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    pose: &CameraPose,
) -> Option<Model> {
    let mut m = Model {
        cost: 0.0,
        gradient: Vector6::zeros(),
        normal: Matrix6::zeros(),
    };
    for c in points {
        let (r, j) = residual(intrinsics, pose, c)?;
        m.cost += 0.5 * r.norm_squared();
        m.gradient += j.transpose() * r;
        // JᵀJ is symmetric: its upper triangle, mirrored (each entry the same two products).
        for b in 0..6 {
            for a in 0..=b {
                m.normal[(a, b)] += j[(0, a)] * j[(0, b)] + j[(1, a)] * j[(1, b)];
            }
        }
    }
    for b in 0..6 {
        for a in 0..b {
            m.normal[(b, a)] = m.normal[(a, b)];
        }
    }
    Some(m)
}

/// `(R, S) ⊕ (ω, ΔS) = (exp([ω]×) R, S + ΔS)`.
fn apply(pose: &CameraPose, step: &Vector6<f64>) -> CameraPose {
    let increment: Matrix3<f64> =
        Rotation3::from_scaled_axis(step.fixed_rows::<3>(0).into_owned()).into_inner();
    CameraPose {
        rotation: increment * pose.rotation,
        translation: pose.translation + step.fixed_rows::<3>(3),
    }
}

/// LM from `start`; `None` when some point is not in front of the start pose.
pub(super) fn refine(
    intrinsics: &CameraIntrinsics,
    points: &[Correspondence],
    start: CameraPose,
) -> Option<Refined> {
    let mut pose = start;
    let mut current = model(intrinsics, points, &pose)?;
    let mut damping = 1e-3;
    let mut growth = 2.0;
    let mut iterations = 0;
    while iterations < MAX_ITERATIONS && !current.stationary(points.len()) {
        iterations += 1;
        let largest = current.normal.diagonal().max();
        let scaling = current.normal.diagonal().map(|d| d.max(1e-12 * largest));
        let damped = current.normal + Matrix6::from_diagonal(&(scaling * damping));
        let Some(cholesky) = damped.cholesky() else {
            damping *= growth;
            growth *= 2.0;
            continue;
        };
        let step = cholesky.solve(&-current.gradient);
        let candidate = apply(&pose, &step);
        let predicted =
            0.5 * step.dot(&(scaling.component_mul(&step) * damping - current.gradient));
        let gain = cost(intrinsics, points, &candidate).map(|f| (current.cost - f) / predicted);
        match gain {
            Some(rho) if rho > 0.0 && predicted > 0.0 => {
                pose = candidate;
                current = model(intrinsics, points, &pose)?;
                damping *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                growth = 2.0;
            }
            _ => {
                damping *= growth;
                growth *= 2.0;
            }
        }
        if step_is_negligible(&step, &pose.translation) {
            break;
        }
    }
    Some(Refined {
        pose,
        rms_px: (2.0 * current.cost / points.len() as f64).sqrt(),
        iterations,
        converged: current.stationary(points.len()) || at_rounding_floor(&current),
    })
}

/// A step below the resolution of the parameters: nothing more can be gained.
fn step_is_negligible(step: &Vector6<f64>, translation: &Vector3<f64>) -> bool {
    step.fixed_rows::<3>(0).norm() < 1e-14
        && step.fixed_rows::<3>(3).norm() < 1e-14 * (1.0 + translation.norm())
}

/// Stalled with a remaining decrement that is tiny relative to the cost (rounding, not a slope).
fn at_rounding_floor(m: &Model) -> bool {
    m.decrement().is_some_and(|d| d <= 1e-8 * m.cost)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose() -> CameraPose {
        CameraPose {
            rotation: Rotation3::from_euler_angles(3.0, -0.2, 0.1).into_inner(),
            translation: Vector3::new(0.1, 0.3, 2.2),
        }
    }

    #[test]
    fn the_model_is_the_sum_over_points_and_the_cost_its_residuals() {
        let k = CameraIntrinsics::default();
        let truth = pose();
        let points: Vec<Correspondence> = (0..12)
            .map(|i| {
                let x = i as f64;
                let point = Vector3::new(0.5 + 0.03 * x, (0.7 * x).sin() * 0.1, 0.1 * (x % 3.0));
                let pc = truth.rotation * point + truth.translation;
                let f = k.focal_m / k.pixel_m;
                let pixel = Vector2::new(k.u0 + f * pc.x / pc.z, k.v0 + f * pc.y / pc.z)
                    + Vector2::new(0.3 * (x * 1.3).cos(), 0.2 * (x * 0.4).sin());
                Correspondence { point, pixel }
            })
            .collect();
        let m = model(&k, &points, &truth).unwrap();
        let (mut cost, mut gradient, mut normal) = (0.0, Vector6::zeros(), Matrix6::zeros());
        for c in &points {
            let (r, j) = residual(&k, &truth, c).unwrap();
            assert_eq!(reprojection_error(&k, &truth, c), Some(r));
            cost += 0.5 * r.norm_squared();
            gradient += j.transpose() * r;
            normal += j.transpose() * j;
        }
        assert_eq!(m.cost, cost);
        assert_eq!(m.gradient, gradient);
        assert_eq!(m.normal, normal);
        assert_eq!(m.normal, m.normal.transpose());
        assert_eq!(super::cost(&k, &points, &truth), Some(cost));
    }

    #[test]
    fn analytic_jacobian_matches_central_differences() {
        let k = CameraIntrinsics::default();
        let c = Correspondence {
            point: Vector3::new(0.6, 0.05, 0.3),
            pixel: Vector2::new(120.0, 130.0),
        };
        let (_, jacobian) = residual(&k, &pose(), &c).unwrap();
        let h = 1e-6;
        for i in 0..6 {
            let e = Vector6::ith(i, h);
            let plus = residual(&k, &apply(&pose(), &e), &c).unwrap().0;
            let minus = residual(&k, &apply(&pose(), &-e), &c).unwrap().0;
            let numeric = (plus - minus) / (2.0 * h);
            assert!(
                (numeric - jacobian.column(i)).norm() < 1e-6 * (1.0 + numeric.norm()),
                "column {i}"
            );
        }
    }

    #[test]
    fn lm_recovers_a_pose_from_a_start_40_degrees_off() {
        let k = CameraIntrinsics::default();
        let truth = pose();
        let points: Vec<Correspondence> = (0..27)
            .map(|i| {
                let point = Vector3::new(
                    0.5 + 0.1 * (i % 3) as f64,
                    0.1 * (i / 3 % 3) as f64,
                    0.2 + 0.05 * (i / 9) as f64,
                );
                Correspondence {
                    point,
                    pixel: truth.project(&k, &point).unwrap(),
                }
            })
            .collect();
        let centre = truth.to_camera(&Vector3::new(0.6, 0.1, 0.25));
        let turn =
            Rotation3::from_scaled_axis(Vector3::new(0.0, 40f64.to_radians(), 0.0)).into_inner();
        let start = CameraPose {
            rotation: turn * truth.rotation,
            translation: centre - turn * (centre - truth.translation),
        };
        let refined = refine(&k, &points, start).unwrap();
        assert!(refined.converged);
        assert!(refined.rms_px < 1e-9, "rms {}", refined.rms_px);
        assert!(refined.pose.rotation_error_deg(&truth) < 1e-8);
    }
}
