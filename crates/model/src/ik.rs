//! Inverse kinematics of the tip (damped least squares with seeded restarts): what places the
//! simulated arm at its start and checks that every marker is reachable, and what a real
//! robot's user needs for the same.

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::{forward_kinematics, orientation_error, tip_jacobian, Data, JointVector, Model};

/// Smallest normalised distance of `q` to a joint limit, in `[0, 0.5]` (a continuous joint
/// counts as 0.5).
pub fn limit_margin(model: &Model, q: &JointVector) -> f64 {
    let (lower, upper) = (model.lower_limits(), model.upper_limits());
    (0..model.dof())
        .map(|i| {
            let range = upper[i] - lower[i];
            if range.is_finite() {
                (q[i] - lower[i]).min(upper[i] - q[i]) / range
            } else {
                0.5
            }
        })
        .fold(f64::INFINITY, f64::min)
}

/// The range seeds are drawn from for joint `i`: its limits, clipped to `±π`.
fn seed_range(model: &Model, i: usize) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    (
        model.lower_limits()[i].max(-pi),
        model.upper_limits()[i].min(pi),
    )
}

/// Solves `tip(q) = (position, rotation)` from `seed`; `None` if it does not converge within
/// the joint limits.
pub fn solve_from(
    model: &Model,
    data: &mut Data,
    position: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    seed: &JointVector,
) -> Option<JointVector> {
    let mut q = *seed;
    for _ in 0..200 {
        let pose = *forward_kinematics(model, data, &q);
        let dp = position - pose.translation.vector;
        // The rotation error by `rotation_log` (atan2 of the skew part): `acos` of the trace
        // resolves no angle below ≈ 1e-8 and gives NaN for a cosine rounded above 1, which
        // stalled and then broke the iteration on the UR5 from its home pose.
        let dr = orientation_error(rotation, pose.rotation.matrix());
        let e = Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z);
        if e.norm() < 1e-12 {
            return model.check_joint_limits(&q).is_ok().then_some(q);
        }
        let j = *tip_jacobian(model, data, &q);
        let jjt = j * j.transpose() + Matrix6::identity() * 1e-6;
        let step = j.transpose() * jjt.cholesky()?.solve(&e);
        let norm = step.norm();
        q += if norm > 0.3 {
            step * (0.3 / norm)
        } else {
            step
        };
    }
    None
}

/// Which of several IK solutions a search keeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preference {
    /// The largest distance to a joint limit (the PUMA's start pose, SPEC §5).
    LimitMargin,
    /// The best-conditioned tip Jacobian (largest σ_min) among those at least 5 % of each range
    /// from the limits: an arm with nearly unlimited joints (a URDF's UR5) otherwise lands
    /// anywhere, singular wrists included.
    Conditioning,
}

/// Solves the IK from seeded random starts inside the limits and returns the solution with the
/// largest limit margin.
pub fn solve(
    model: &Model,
    position: &Vector3<f64>,
    rotation: &Matrix3<f64>,
) -> Option<JointVector> {
    solve_preferring(model, position, rotation, Preference::LimitMargin)
}

/// As [`solve`], keeping the solution `preference` likes best.
pub fn solve_preferring(
    model: &Model,
    position: &Vector3<f64>,
    rotation: &Matrix3<f64>,
    preference: Preference,
) -> Option<JointVector> {
    let mut data = Data::new(model);
    // The restarts' seeds: ChaCha8 from seed 0x1c, stream 0, always the same.
    let mut rng = ChaCha8Rng::seed_from_u64(0x1c);
    rng.set_stream(0);
    let mut best: Option<(f64, JointVector)> = None;
    for _ in 0..48 {
        let mut seed = JointVector::zeros();
        for i in 0..model.dof() {
            let (lower, upper) = seed_range(model, i);
            let mid = 0.5 * (lower + upper);
            let half = 0.35 * (upper - lower);
            seed[i] = rng.random_range(mid - half..mid + half);
        }
        if let Some(q) = solve_from(model, &mut data, position, rotation, &seed) {
            let margin = limit_margin(model, &q);
            let score = match preference {
                Preference::LimitMargin => margin,
                Preference::Conditioning => {
                    let j = *tip_jacobian(model, &mut data, &q);
                    let sigma = (j * j.transpose())
                        .symmetric_eigenvalues()
                        .min()
                        .max(0.0)
                        .sqrt();
                    // Within 5 % of a limit ranks below every solution clear of them.
                    if margin >= 0.05 {
                        sigma
                    } else {
                        margin - 1.0
                    }
                }
            };
            if best.is_none_or(|(m, _)| score > m) {
                best = Some((score, q));
            }
        }
    }
    best.map(|(_, q)| q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{puma560, ur5, RigidBody, Tool};

    fn sigma_min(model: &Model, q: &JointVector) -> f64 {
        let j = *tip_jacobian(model, &mut Data::new(model), q);
        (j * j.transpose()).symmetric_eigenvalues().min().sqrt()
    }

    #[test]
    fn the_ur5_with_its_stylus_converges_from_its_home_pose() {
        // This seed used to stall at a rotation error of 2e-8 (`acos` of the trace resolves
        // nothing finer), then turn NaN: the orientation error is `rotation_log`'s now.
        // SPEC §1's stylus: only its tip, 0.15 m along the flange's z, matters to the IK.
        let stylus = Tool::new(
            RigidBody::point_mass(0.2, Vector3::new(0.0, 0.0, 0.07)),
            Vector3::new(0.0, 0.0, 0.15),
        );
        let model = ur5().with_tool(stylus).unwrap();
        let home = JointVector::from_column_slice(&[0.0, -1.57, 1.57, -1.57, -1.57, -1.57, 0.0]);
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        for target in [Vector3::new(0.55, 0.0, 0.30), Vector3::new(0.5, 0.1, 0.25)] {
            let mut data = Data::new(&model);
            let q = solve_from(&model, &mut data, &target, &down, &home).expect("reachable");
            let pose = *forward_kinematics(&model, &mut data, &q);
            assert!((pose.translation.vector - target).norm() < 1e-12);
            assert!((pose.rotation.matrix() - down).amax() < 1e-12);
        }
    }

    #[test]
    fn the_conditioning_preference_keeps_a_well_conditioned_solution() {
        // The UR5's joints turn ±2π: by limit margin alone its start pose lands anywhere.
        let model = ur5();
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let target = Vector3::new(0.52, -0.10, 0.22);
        let by_margin = solve(&model, &target, &down).expect("reachable");
        let conditioned =
            solve_preferring(&model, &target, &down, Preference::Conditioning).expect("reachable");
        let pose = *forward_kinematics(&model, &mut Data::new(&model), &conditioned);
        assert!((pose.translation.vector - target).norm() < 1e-9);
        assert!(limit_margin(&model, &conditioned) >= 0.05);
        let (a, b) = (
            sigma_min(&model, &conditioned),
            sigma_min(&model, &by_margin),
        );
        assert!(
            a >= b && a > 0.1,
            "σ_min {a} (conditioning) vs {b} (margin)"
        );
    }

    #[test]
    fn tool_down_pose_above_the_table_is_reached_with_margin() {
        let model = puma560();
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let target = Vector3::new(0.52, -0.10, 0.22);
        let q = solve(&model, &target, &down).expect("reachable");
        let mut data = Data::new(&model);
        let pose = *forward_kinematics(&model, &mut data, &q);
        assert!((pose.translation.vector - target).norm() < 1e-9);
        assert!(limit_margin(&model, &q) > 0.05, "{q}");
    }

    #[test]
    fn a_point_out_of_reach_has_no_solution() {
        let model = puma560();
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        assert!(solve(&model, &Vector3::new(2.0, 0.0, 0.2), &down).is_none());
    }
}
