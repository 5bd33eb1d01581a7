//! The linear camera estimates of SPEC §4 "Camera estimation". Eliminating the depth from
//! `x̃ = (r₁·p + s₁)/(r₃·p + s₃)`, `ỹ = (r₂·p + s₂)/(r₃·p + s₃)` gives two equations per point,
//!
//! ```text
//! x̃ (r₃·p + s₃) = r₁·p + s₁,   ỹ (r₃·p + s₃) = r₂·p + s₂,
//! ```
//!
//! linear in `[R|S]`: the 12-unknown DLT for non-coplanar points, a plane homography for
//! coplanar ones. Both are solved on Hartley-normalised coordinates (the null vector of the
//! stacked system by SVD), then de-normalised and projected onto SO(3).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x4, Matrix4, SymmetricEigen, Vector2, Vector3};

use super::{CalibrationError, Degeneracy, Method};
use crate::camera::CameraPose;

/// A stacked system whose second-smallest singular value is below this fraction of the
/// largest has more than a one-dimensional null space.
const RANK_RATIO: f64 = 1e-10;

/// The DLT's 3×3 block is singular when `|det A| ≤ SINGULAR_RATIO · ‖A‖³`.
const SINGULAR_RATIO: f64 = 1e-12;

/// The best-fit plane of a point cloud: `origin` the centroid, `axes = E = [e₁ e₂ e₃]`
/// (right-handed, `e₃` the normal), `spread` the singular values of the centred cloud in the
/// same order (descending).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Plane {
    pub origin: Vector3<f64>,
    pub axes: Matrix3<f64>,
    pub spread: Vector3<f64>,
}

/// Fits the plane by the eigen-decomposition of the 3×3 scatter matrix (its eigenvalues are the
/// squared singular values of the centred cloud).
pub(super) fn fit_plane(points: &[Vector3<f64>]) -> Plane {
    let origin = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let scatter = points.iter().fold(Matrix3::zeros(), |acc, p| {
        let d = p - origin;
        acc + d * d.transpose()
    });
    let eigen = SymmetricEigen::new(scatter);
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
    let mut axes = Matrix3::from_columns(&order.map(|i| eigen.eigenvectors.column(i).into_owned()));
    if axes.determinant() < 0.0 {
        axes.set_column(2, &-axes.column(2));
    }
    let spread = Vector3::from_fn(|i, _| eigen.eigenvalues[order[i]].max(0.0).sqrt());
    Plane {
        origin,
        axes,
        spread,
    }
}

/// `proj_SO3(A) = U diag(1, 1, det UVᵀ) Vᵀ`: the rotation nearest to `A` (Frobenius norm).
pub(super) fn proj_so3(a: &Matrix3<f64>) -> Matrix3<f64> {
    let svd = a.svd(true, true);
    let (mut u, v_t) = (svd.u.expect("requested U"), svd.v_t.expect("requested Vᵀ"));
    if (u * v_t).determinant() < 0.0 {
        // Singular values are sorted descending: flip the direction of the smallest.
        u.set_column(2, &-u.column(2));
    }
    u * v_t
}

/// 12-unknown DLT for non-coplanar points (SPEC §4): `normalised[k]` is `x̃ₖ = x_im/f` of
/// `points[k]` (base frame). The 3×3 block is scaled to unit mean singular value with the sign
/// that makes `det > 0`, so the points lie in front of a proper camera.
pub(super) fn dlt(
    normalised: &[Vector2<f64>],
    points: &[Vector3<f64>],
) -> Result<CameraPose, CalibrationError> {
    let (c3, s3) = hartley_3d(points);
    let (c2, s2) = hartley_2d(normalised);
    let mut system = DMatrix::zeros((2 * points.len()).max(12), 12);
    for (k, (x, p)) in normalised.iter().zip(points).enumerate() {
        let xp = ((p - c3) * s3).push(1.0);
        let q = (x - c2) * s2;
        for j in 0..4 {
            system[(2 * k, j)] = xp[j];
            system[(2 * k, 8 + j)] = -q.x * xp[j];
            system[(2 * k + 1, 4 + j)] = xp[j];
            system[(2 * k + 1, 8 + j)] = -q.y * xp[j];
        }
    }
    let v = null_vector(system, Method::Dlt)?;
    let projection_normalised = Matrix3x4::from_row_slice(v.as_slice());
    let mut normalising_3d = Matrix4::identity() * s3;
    normalising_3d
        .fixed_view_mut::<3, 1>(0, 3)
        .copy_from(&(-s3 * c3));
    normalising_3d[(3, 3)] = 1.0;
    let projection = denormalising(c2, s2) * projection_normalised * normalising_3d;

    let a = projection.fixed_view::<3, 3>(0, 0).into_owned();
    let det = a.determinant();
    // Relative to the scale of A (a scaled rotation s·R has det s³ and ‖A‖³ = 3√3 s³).
    if !det.is_finite() || det.abs() <= SINGULAR_RATIO * a.norm().powi(3) {
        return Err(CalibrationError::Degenerate(
            Degeneracy::SingularRotationBlock { determinant: det },
        ));
    }
    let scale = det.signum() * a.singular_values().mean();
    Ok(CameraPose {
        rotation: proj_so3(&(a / scale)),
        translation: projection.column(3) / scale,
    })
}

/// Plane-homography estimate for coplanar points (SPEC §4): plane coordinates `a = Eᵀ(p − o)`,
/// `x̃ ≃ H (a₁, a₂, 1)`, `λ = 2/(‖h₁‖ + ‖h₂‖)` signed so that `z_c > 0` for the majority,
/// `R = proj_SO3([λh₁, λh₂, λh₁×λh₂])·Eᵀ`, `S = λh₃ − R o`.
pub(super) fn planar(
    normalised: &[Vector2<f64>],
    points: &[Vector3<f64>],
    plane: &Plane,
) -> Result<CameraPose, CalibrationError> {
    let in_plane: Vec<Vector2<f64>> = points
        .iter()
        .map(|p| (plane.axes.transpose() * (p - plane.origin)).xy())
        .collect();
    let (ca, sa) = hartley_2d(&in_plane);
    let (c2, s2) = hartley_2d(normalised);
    let mut system = DMatrix::zeros((2 * points.len()).max(9), 9);
    for (k, (x, a)) in normalised.iter().zip(&in_plane).enumerate() {
        let ap = ((a - ca) * sa).push(1.0);
        let q = (x - c2) * s2;
        for j in 0..3 {
            system[(2 * k, j)] = ap[j];
            system[(2 * k, 6 + j)] = -q.x * ap[j];
            system[(2 * k + 1, 3 + j)] = ap[j];
            system[(2 * k + 1, 6 + j)] = -q.y * ap[j];
        }
    }
    let v = null_vector(system, Method::Planar)?;
    let homography_normalised = Matrix3::from_row_slice(v.as_slice());
    let homography = denormalising(c2, s2) * homography_normalised * normalising(ca, sa);

    let (h1, h2, h3) = (
        homography.column(0),
        homography.column(1),
        homography.column(2),
    );
    let mut lambda = 2.0 / (h1.norm() + h2.norm());
    let in_front = in_plane
        .iter()
        .filter(|a| lambda * (homography * a.push(1.0)).z > 0.0)
        .count();
    if 2 * in_front < in_plane.len() {
        lambda = -lambda;
    }
    let (r1, r2) = (h1 * lambda, h2 * lambda);
    let plane_to_camera = proj_so3(&Matrix3::from_columns(&[r1, r2, r1.cross(&r2)]));
    let rotation = plane_to_camera * plane.axes.transpose();
    Ok(CameraPose {
        rotation,
        translation: h3 * lambda - rotation * plane.origin,
    })
}

/// The depth-reversal rotation (about the centroid, in the camera frame) that maps a planar
/// pose to its mirror twin: `Q = (I − 2vvᵀ)(I − 2nnᵀ)` with `n` the plane normal and `v` the
/// unit line of sight to the centroid, both in camera coordinates.
///
/// Reflecting the plane through itself (`I − 2nnᵀ`) leaves its points in place; reflecting the
/// scene through the plane ⟂ `v` at the centroid (`I − 2vvᵀ`) leaves their orthographic image
/// along `v` unchanged. Their product is a proper rotation with the same weak-perspective image
/// and the normal mirrored about the line of sight (`n ↦ 2(n·v)v − n`): the second solution
/// of the two-fold planar ambiguity, exact under orthography and refined under perspective.
pub(super) fn depth_reversal(pose: &CameraPose, plane: &Plane) -> Matrix3<f64> {
    let sight = pose.to_camera(&plane.origin).normalize();
    let normal = pose.rotation * plane.axes.column(2);
    let reflect = |u: &Vector3<f64>| Matrix3::identity() - 2.0 * u * u.transpose();
    reflect(&sight) * reflect(&normal)
}

/// Hartley normalisation of 3-D points: the centroid and the scale that makes the mean distance
/// from it √3.
fn hartley_3d(points: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mean = points.iter().map(|p| (p - c).norm()).sum::<f64>() / points.len() as f64;
    (c, 3f64.sqrt() / mean)
}

/// Hartley normalisation of 2-D points: centroid and the scale to a mean distance of √2.
fn hartley_2d(points: &[Vector2<f64>]) -> (Vector2<f64>, f64) {
    let c = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mean = points.iter().map(|p| (p - c).norm()).sum::<f64>() / points.len() as f64;
    (c, 2f64.sqrt() / mean)
}

/// The 2-D normalisation `q = s (x − c)` in homogeneous form.
fn normalising(c: Vector2<f64>, s: f64) -> Matrix3<f64> {
    Matrix3::new(s, 0.0, -s * c.x, 0.0, s, -s * c.y, 0.0, 0.0, 1.0)
}

/// The inverse of the 2-D normalisation `q = s (x − c)` in homogeneous form: `x = q/s + c`.
fn denormalising(c: Vector2<f64>, s: f64) -> Matrix3<f64> {
    Matrix3::new(1.0 / s, 0.0, c.x, 0.0, 1.0 / s, c.y, 0.0, 0.0, 1.0)
}

/// The right singular vector of the smallest singular value of a stacked homogeneous system
/// (at least as many rows as columns); an error when the null space is not one-dimensional.
fn null_vector(system: DMatrix<f64>, method: Method) -> Result<DVector<f64>, CalibrationError> {
    let columns = system.ncols();
    let svd = system.svd(false, true);
    let largest = svd.singular_values[0];
    let ratio = svd.singular_values[columns - 2] / largest;
    if !largest.is_finite() || ratio.is_nan() || ratio <= RANK_RATIO {
        return Err(CalibrationError::Degenerate(Degeneracy::RankDeficient {
            method,
            ratio,
        }));
    }
    Ok(svd.v_t.expect("requested Vᵀ").row(columns - 1).transpose())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_null_space_of_more_than_one_dimension_is_rank_deficient() {
        assert!(matches!(
            null_vector(DMatrix::zeros(12, 12), Method::Dlt),
            Err(CalibrationError::Degenerate(Degeneracy::RankDeficient { method: Method::Dlt, ratio })) if ratio.is_nan()
        ));
        // Six points that are only three distinct ones: 6 independent rows for 12 unknowns.
        let points: Vec<Vector3<f64>> = (0..6)
            .map(|k| Vector3::new(0.5 + 0.1 * (k % 3) as f64, 0.1 * (k % 2) as f64, 0.3))
            .map(|p| p + Vector3::new(0.0, 0.0, 0.05 * (p.x - 0.5)))
            .collect();
        let image: Vec<Vector2<f64>> = points.iter().map(|p| p.xy() * 0.1).collect();
        match dlt(&image, &points) {
            Err(CalibrationError::Degenerate(Degeneracy::RankDeficient {
                method: Method::Dlt,
                ratio,
            })) => assert!(ratio <= RANK_RATIO, "{ratio:e}"),
            other => panic!("expected a rank-deficient DLT, got {other:?}"),
        }
    }

    #[test]
    fn an_image_that_ignores_two_axes_gives_a_singular_dlt_block() {
        // x̃ = p_x, ỹ = 0: the one solution is P = [e_x 0; 0 0; 0 1], whose 3×3 block has rank 1.
        let points: Vec<Vector3<f64>> = (0..12)
            .map(|k| {
                Vector3::new(
                    0.5 + 0.03 * k as f64,
                    0.1 * ((k * 7) % 5) as f64,
                    0.2 + 0.05 * ((k * 3) % 4) as f64,
                )
            })
            .collect();
        let image: Vec<Vector2<f64>> = points.iter().map(|p| Vector2::new(p.x, 0.0)).collect();
        match dlt(&image, &points) {
            Err(CalibrationError::Degenerate(Degeneracy::SingularRotationBlock {
                determinant,
            })) => assert!(determinant.abs() < 1e-9, "{determinant:e}"),
            other => panic!("expected a singular block, got {other:?}"),
        }
    }

    #[test]
    fn proj_so3_returns_a_rotation_even_from_a_reflection() {
        let a = Matrix3::new(0.9, 0.1, 0.0, -0.1, 1.1, 0.05, 0.0, 0.02, -1.0);
        let r = proj_so3(&a);
        assert!((r * r.transpose() - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn depth_reversal_preserves_the_orthographic_image_and_mirrors_the_normal() {
        let pose = CameraPose {
            rotation: nalgebra::Rotation3::from_euler_angles(2.9, 0.3, 0.4).into_inner(),
            translation: Vector3::new(0.1, -0.2, 2.0),
        };
        let points: Vec<Vector3<f64>> = (0..12)
            .map(|k| Vector3::new(0.05 * (k % 4) as f64, 0.04 * (k / 4) as f64, 0.3))
            .collect();
        let plane = fit_plane(&points);
        let q = depth_reversal(&pose, &plane);
        assert!((q.determinant() - 1.0).abs() < 1e-12);
        let centre = pose.to_camera(&plane.origin);
        let sight = centre.normalize();
        let perpendicular = |w: Vector3<f64>| w - sight * sight.dot(&w);
        for p in &points {
            let d = pose.to_camera(p) - centre;
            assert!((perpendicular(q * d) - perpendicular(d)).norm() < 1e-12);
        }
        let n = pose.rotation * plane.axes.column(2);
        let mirrored = 2.0 * n.dot(&sight) * sight - n;
        assert!((q * n - mirrored).norm() < 1e-12);
    }

    #[test]
    fn fitted_plane_axes_are_right_handed_with_the_normal_last() {
        let points: Vec<Vector3<f64>> = (0..20)
            .map(|k| {
                Vector3::new(
                    0.1 * (k % 5) as f64,
                    0.02 * (k / 5) as f64,
                    0.3 + 0.01 * (k % 5) as f64,
                )
            })
            .collect();
        let plane = fit_plane(&points);
        assert!((plane.axes.determinant() - 1.0).abs() < 1e-12);
        assert!(plane.spread[2] < 1e-7 * plane.spread[0]);
        let normal = Vector3::new(-0.1, 0.0, 1.0).normalize();
        assert!(plane.axes.column(2).dot(&normal).abs() > 1.0 - 1e-12);
    }
}
