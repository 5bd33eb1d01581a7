//! The tool turns of the camera-move recovery (SPEC §4), planned on the model before they
//! start, so that a recovery near the wrist singularity is made smaller or refused rather than
//! tripping a joint-speed limit half way.

use nalgebra::{Matrix3, Rotation3, Vector3, Vector6};
use visforce_model::{joint_rates_for_twist, tip_jacobian, Data, JointVector, Model};

use visforce_vision::guidance::VisionError;

/// Settling time before the recovery's turns start, s.
pub const RECOVERY_SETTLE_S: f64 = 0.3;
/// Duration of the recovery's tool turns, s.
pub const RECOVERY_TURNS_S: f64 = 8.0;

/// Legs of the turns: about `+x_B`, `+y_B`, `−x_B`, `−y_B` in turn.
const LEGS: usize = 4;
const LEG_S: f64 = RECOVERY_TURNS_S / LEGS as f64;
/// Euler steps of the prediction per leg (50 ms each).
const STEPS: usize = 40;
/// The leg amplitudes tried, as fractions of the full 10°, largest first.
const SCALES: [f64; 3] = [1.0, 0.5, 0.25];
/// The least `σ_min(J)` a turn may reach: well clear of the inner loop's damped least squares
/// (0.03), and of the ≈ 0.01 at which a 10° turn at the first marker tripped joint 4.
pub const SIGMA_FLOOR: f64 = 0.05;
/// The fraction of the joint-speed limit a predicted turn may use (the tracking lags the
/// reference, so the arm moves faster than the kinematic prediction at times).
const SPEED_MARGIN: f64 = 0.5;

/// What the model predicts for one leg: the smallest `σ_min(J)` and the fastest joint.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LegPrediction {
    sigma_min: f64,
    joint: usize,
    speed: f64,
}

/// The recovery's tool turns: leg `k` turns the tool about its tip, about `axis_k` of
/// `+x_B, +y_B, −x_B, −y_B`, by `θ = A_k sin²(π τ / L)` out and back over `L = 2 s`, so that the
/// tool marker (0.1 m above the tip) sweeps up to ±17 mm about it, a layer 0.1 m off the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecoveryTurns {
    /// `A_k`, rad.
    amplitudes: [f64; LEGS],
}

impl RecoveryTurns {
    /// The full turns: 10° each leg.
    pub const FULL: RecoveryTurns = RecoveryTurns {
        amplitudes: [0.174_532_925_199_432_95; LEGS],
    };

    /// The turns from the joint angles `q`, each leg at the largest of 10°, 5° and 2.5° whose
    /// predicted motion keeps `σ_min(J) ≥` [`SIGMA_FLOOR`] and every `|q̇ᵢ|` within half of
    /// `joint_speed_limit`; a leg unsafe even at 2.5° is left out. Refused with
    /// [`VisionError::RecoveryNearSingularity`] when both legs about one axis are left out (the
    /// marker would sweep a single arc). `data` is scratch.
    pub fn plan(
        model: &Model,
        data: &mut Data,
        q: &JointVector,
        joint_speed_limit: f64,
    ) -> Result<Self, VisionError> {
        let speed_limit = SPEED_MARGIN * joint_speed_limit;
        let mut amplitudes = [0.0; LEGS];
        let mut worst: Option<LegPrediction> = None;
        for (leg, amplitude) in amplitudes.iter_mut().enumerate() {
            for scale in SCALES {
                let a = scale * Self::FULL.amplitudes[leg];
                let p = predict_leg(model, data, q, leg, a);
                if p.sigma_min >= SIGMA_FLOOR && p.speed <= speed_limit {
                    *amplitude = a;
                    break;
                }
                if worst.is_none_or(|w| p.sigma_min < w.sigma_min) {
                    worst = Some(p);
                }
            }
        }
        // Legs 0 and 2 turn about x_B, 1 and 3 about y_B.
        let covered = |axis: usize| amplitudes[axis] > 0.0 || amplitudes[axis + 2] > 0.0;
        match worst {
            Some(w) if !(covered(0) && covered(1)) => Err(VisionError::RecoveryNearSingularity {
                sigma_min: w.sigma_min,
                joint: w.joint,
                speed: w.speed,
                sigma_floor: SIGMA_FLOOR,
                speed_limit,
            }),
            _ => Ok(Self { amplitudes }),
        }
    }

    /// The amplitude of each leg, rad.
    pub fn amplitudes(&self) -> [f64; 4] {
        self.amplitudes
    }

    /// The turn `τ` s after the turns began (identity outside them), to be applied in the base
    /// frame: `R_d ← R(τ) R_d`.
    pub fn rotation(&self, tau: f64) -> Matrix3<f64> {
        let leg = (tau / LEG_S).floor();
        if !(0.0..LEGS as f64).contains(&leg) {
            return Matrix3::identity();
        }
        let leg = leg as usize;
        let (axis, (angle, _)) = leg_turn(leg, self.amplitudes[leg], tau - leg as f64 * LEG_S);
        *Rotation3::from_axis_angle(&axis, angle).matrix()
    }
}

/// Leg `leg`'s axis, and its angle and rate `(θ, θ̇)` at `s` s into the leg for amplitude `a`:
/// `θ = a sin²(π s / L)`, `θ̇ = (π a / L) sin(2π s / L)`.
fn leg_turn(leg: usize, a: f64, s: f64) -> (nalgebra::Unit<Vector3<f64>>, (f64, f64)) {
    let axis = if leg.is_multiple_of(2) {
        Vector3::x_axis()
    } else {
        Vector3::y_axis()
    };
    let sign = if leg < 2 { 1.0 } else { -1.0 };
    let phase = std::f64::consts::PI * s / LEG_S;
    let angle = sign * a * phase.sin().powi(2);
    let rate = sign * a * std::f64::consts::PI / LEG_S * (2.0 * phase).sin();
    (axis, (angle, rate))
}

/// One leg predicted on the model from `q` by resolved rates: the tip held still while the tool
/// turns, `q̇ = J(q)⁻¹ (0, ω)` with `ω = θ̇ axis`, integrated by Euler steps; the smallest
/// `σ_min(J)` met and the fastest joint. A singular `J` counts as `σ_min = 0`.
fn predict_leg(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    leg: usize,
    amplitude: f64,
) -> LegPrediction {
    let dt = LEG_S / STEPS as f64;
    let mut q = *q;
    let mut worst = LegPrediction {
        sigma_min: f64::INFINITY,
        joint: 1,
        speed: 0.0,
    };
    for step in 0..STEPS {
        let jacobian = *tip_jacobian(model, data, &q);
        let sigma = jacobian.singular_values().min();
        worst.sigma_min = worst.sigma_min.min(sigma);
        let (axis, (_, rate)) = leg_turn(leg, amplitude, (step as f64 + 0.5) * dt);
        let omega = axis.into_inner() * rate;
        let twist = Vector6::new(0.0, 0.0, 0.0, omega.x, omega.y, omega.z);
        let Some(qd) = joint_rates_for_twist(model.dof(), &jacobian, &twist) else {
            worst.sigma_min = 0.0;
            break;
        };
        for (i, v) in qd.iter().enumerate() {
            if v.abs() > worst.speed {
                worst.speed = v.abs();
                worst.joint = i + 1;
            }
        }
        q += qd * dt;
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_model::{puma560, RigidBody, Tool};

    /// The PUMA with the stylus of SPEC §1 (0.2 kg at 7 cm, tip at 15 cm).
    fn model() -> Model {
        puma560()
            .with_tool(Tool::new(
                RigidBody::point_mass(0.2, Vector3::new(0.0, 0.0, 0.07)),
                Vector3::new(0.0, 0.0, 0.15),
            ))
            .unwrap()
    }

    /// The arm on `flat`'s first marker (0.52, −0.10) after the on-surface pass, from the log
    /// of defect 13's run: the wrist 14.4° from its singularity (q₅ = −0.252 rad).
    fn first_marker() -> JointVector {
        JointVector::from_column_slice(&[0.0973, 0.2356, -3.1253, 0.0001, -0.2520, -3.0444, 0.0])
    }

    #[test]
    fn on_the_first_marker_the_legs_towards_the_singularity_are_made_smaller() {
        let model = model();
        let mut data = Data::new(&model);
        // The full −y_B turn is predicted to take σ_min(J) to ≈ 0.008 and joint 6 to
        // ≈ 2.8 rad/s (the run tripped joint 4 at 2.003 rad/s with σ_min 0.010).
        let p = predict_leg(&model, &mut data, &first_marker(), 3, 10f64.to_radians());
        assert!(p.sigma_min < 0.02 && p.speed > 2.0, "{p:?}");
        let turns = RecoveryTurns::plan(&model, &mut data, &first_marker(), 2.0).unwrap();
        let degrees = turns.amplitudes().map(f64::to_degrees);
        assert!((degrees[1] - 10.0).abs() < 1e-9, "{degrees:?}");
        assert!(degrees[3] > 0.0 && degrees[3] < 10.0, "{degrees:?}");
        for leg in 0..4 {
            let p = predict_leg(
                &model,
                &mut data,
                &first_marker(),
                leg,
                turns.amplitudes()[leg],
            );
            assert!(
                p.sigma_min >= SIGMA_FLOOR && p.speed <= 1.0,
                "leg {leg}: {p:?}"
            );
        }
    }

    #[test]
    fn a_wrist_at_its_singularity_refuses_the_recovery() {
        let model = model();
        let mut data = Data::new(&model);
        let mut q = first_marker();
        q[4] = -0.01;
        match RecoveryTurns::plan(&model, &mut data, &q, 2.0) {
            Err(VisionError::RecoveryNearSingularity {
                sigma_min, speed, ..
            }) => assert!(sigma_min < SIGMA_FLOOR || speed > 1.0),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn away_from_the_singularity_the_turns_are_full() {
        let model = model();
        let mut data = Data::new(&model);
        let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
        let turns = RecoveryTurns::plan(&model, &mut data, &q, 2.0).unwrap();
        assert_eq!(turns, RecoveryTurns::FULL);
    }

    #[test]
    fn each_leg_goes_out_and_back_about_its_axis() {
        let turns = RecoveryTurns::FULL;
        for (leg, axis, sign) in [
            (0, Vector3::x(), 1.0),
            (1, Vector3::y(), 1.0),
            (2, Vector3::x(), -1.0),
            (3, Vector3::y(), -1.0),
        ] {
            let start = leg as f64 * LEG_S;
            let peak = turns.rotation(start + 0.5 * LEG_S);
            let r = Rotation3::from_matrix_unchecked(peak);
            let angle = r.angle();
            assert!((angle - 10f64.to_radians()).abs() < 1e-12, "leg {leg}");
            let turned = r.axis().unwrap().into_inner() * angle;
            assert!((turned - axis * sign * angle).norm() < 1e-12, "leg {leg}");
            assert!((turns.rotation(start + 1e-9) - Matrix3::identity()).norm() < 1e-6);
        }
        assert_eq!(turns.rotation(-0.1), Matrix3::identity());
        assert_eq!(turns.rotation(RECOVERY_TURNS_S), Matrix3::identity());
    }

    #[test]
    fn the_rate_is_the_derivative_of_the_angle() {
        let (h, a) = (1e-6, 0.1);
        for s in [0.1, 0.5, 1.0, 1.7] {
            let (_, (_, rate)) = leg_turn(3, a, s);
            let (_, (up, _)) = leg_turn(3, a, s + h);
            let (_, (down, _)) = leg_turn(3, a, s - h);
            assert!((rate - (up - down) / (2.0 * h)).abs() < 1e-8, "s = {s}");
        }
    }
}
