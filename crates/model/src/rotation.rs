//! Rotation errors as rotation vectors: the orientation error of the control law and of the
//! inverse kinematics.

use nalgebra::{Matrix3, Vector3};

/// `e_o = log(R_d R_tᵀ)^∨`, the orientation error as a rotation vector (SPEC §2).
pub fn orientation_error(desired: &Matrix3<f64>, actual: &Matrix3<f64>) -> Vector3<f64> {
    rotation_log(&(desired * actual.transpose()))
}

/// `log(R)^∨` for a rotation matrix that may be off orthonormal by rounding: the angle from
/// `atan2(|v|, (tr R − 1)/2)` with `v = vee(R − Rᵀ)/2`, never `acos` (which returns NaN for a
/// cosine a rounding error above 1 — the failure this replaces), and the axis from the
/// symmetric part near π.
pub fn rotation_log(r: &Matrix3<f64>) -> Vector3<f64> {
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    ) * 0.5;
    let cos = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let sin = v.norm();
    let angle = sin.atan2(cos);
    if sin > 1e-6 {
        return v * (angle / sin);
    }
    if cos > 0.0 {
        // θ ≈ sin θ: the rotation vector is v itself to O(θ³).
        return v;
    }
    // θ ≈ π: R ≈ 2aaᵀ − 1, so the axis is the largest column of (R + 1)/2.
    let sym = (r + Matrix3::identity()) * 0.5;
    let k = (0..3)
        .max_by(|&i, &j| sym[(i, i)].total_cmp(&sym[(j, j)]))
        .unwrap_or(0);
    let axis = sym.column(k).into_owned();
    let axis = axis.try_normalize(1e-12).unwrap_or_else(Vector3::x);
    // Keep the sign consistent with v when it carries any information.
    let sign = if axis.dot(&v) < 0.0 { -1.0 } else { 1.0 };
    axis * (angle * sign)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_log_is_finite_and_exact_from_zero_to_pi() {
        for angle in [
            0.0,
            1e-12,
            1e-7,
            1e-3,
            0.5,
            2.0,
            3.1,
            std::f64::consts::PI - 1e-9,
            std::f64::consts::PI,
        ] {
            let axis = nalgebra::Unit::new_normalize(Vector3::new(0.3, -0.5, 0.8));
            let r = *nalgebra::Rotation3::from_axis_angle(&axis, angle).matrix();
            // Perturb off orthonormality by rounding-sized noise, as composed frames are.
            let noisy = r + Matrix3::from_fn(|i, j| 1e-16 * ((i * 3 + j) as f64 - 4.0));
            let log = rotation_log(&noisy);
            assert!(log.iter().all(|x| x.is_finite()), "{angle}");
            let expected = axis.into_inner() * angle;
            let err = (log - expected).norm().min((log + expected).norm());
            assert!(
                err < 1e-7 * (1.0 + angle),
                "angle {angle}: {log} vs {expected}"
            );
        }
    }
}
