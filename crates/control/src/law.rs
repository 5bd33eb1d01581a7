//! The control laws: the hybrid force/position law (S.2)/(S.3), its paper `W`-matrix variant
//! (3.24)/(3.29), pure motion control, force-loop gain scheduling, and the inner feedback
//! linearisation (S.1).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use visforce_model::{
    orientation_error, JointMatrix, JointVector, SpdFactor, TaskJacobian, MAX_DOF,
};

/// Which motion part of the hybrid law is used on the surface.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum NormalLaw {
    /// `P_n(a_d + K_v(v_d − v) + K_p(p_d − p)) − n(ṅ·v)` — SPEC (S.3), the default.
    Projected,
    /// The paper's `W[ẍ_d + K_v(ẋ_d − ẋ) + K_p(x_d − x)] + Ẇẋ` in (x, y) coordinates with the
    /// surface slaved through `z_x = −n_x/n_z, z_y = −n_y/n_z` — paper (3.24), (3.29).
    PaperW,
}

/// Gains of the motion loops and of the force loop (SPEC §3). With the `serde` feature they
/// (de)serialise by their field names, a missing one taking its [`Gains::default`] value: the
/// simulator's scenario `[controller]` section and its summary embed them.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(default)
)]
pub struct Gains {
    /// Position gain K_p, s⁻².
    pub kp: f64,
    /// Velocity gain K_v, s⁻¹.
    pub kv: f64,
    /// Orientation gain K_po, s⁻².
    pub kpo: f64,
    /// Angular velocity gain K_vo, s⁻¹.
    pub kvo: f64,
    /// Force integral gain K_f, s⁻¹.
    pub kf: f64,
    /// Normal damping K_dn, s⁻¹ (0: the paper's law).
    pub kdn: f64,
    /// Proportional force gain K_pf (an addition to the paper; 0 recovers (3.19)).
    pub kpf: f64,
}

impl Default for Gains {
    /// SPEC §3 starting gains, but the tangential `K_p = 225 s⁻²`, `K_v = 30 s⁻¹` (SPEC: 100,
    /// 20; critically damped at 15 rad/s): under a large force the normal estimate's lean of a
    /// degree or two pushes the tip sideways by `λ sin δ` (0.3 N at 19 N and 1°), which the
    /// SPEC's loop (250 N/m on a Panda) turned into 1.3 mm of path error; the envelope sweep
    /// passes 390 of 400 with these against 386.
    fn default() -> Self {
        Self {
            kp: 225.0,
            kv: 30.0,
            kpo: 100.0,
            kvo: 20.0,
            kf: 10.0,
            kdn: 15.0,
            kpf: 0.0,
        }
    }
}

/// The desired motion of the tip: position, velocity, acceleration (base frame) and the
/// desired orientation (angular velocity and acceleration references are zero).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionReference {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub rotation: Matrix3<f64>,
}

/// The tip's measured state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipState {
    pub position: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    pub velocity: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
}

fn join(linear: &Vector3<f64>, angular: &Vector3<f64>) -> Vector6<f64> {
    Vector6::new(
        linear.x, linear.y, linear.z, angular.x, angular.y, angular.z,
    )
}

/// Orientation part of (S.3): `α_d + K_vo(ω_d − ω) + K_po e_o` with `ω_d = α_d = 0`.
fn orientation_accel(gains: &Gains, reference: &MotionReference, tip: &TipState) -> Vector3<f64> {
    orientation_error(&reference.rotation, &tip.rotation) * gains.kpo
        - tip.angular_velocity * gains.kvo
}

/// Free-space motion control: `u = (a_d + K_v(v_d − v) + K_p(p_d − p); orientation)`.
pub fn motion_control(gains: &Gains, reference: &MotionReference, tip: &TipState) -> Vector6<f64> {
    let linear = reference.acceleration
        + (reference.velocity - tip.velocity) * gains.kv
        + (reference.position - tip.position) * gains.kp;
    join(&linear, &orientation_accel(gains, reference, tip))
}

/// The damping a guarded move adds along its direction `d` (unit), on top of `K_v`:
/// `−(c − K_v) d (d·(v − v_d))` with `c` the contact damping (an addition to SPEC §3's
/// approach). Position control alone meets a stiff surface like a lightly damped spring
/// (`K_v = 20` against `√(Φk)` ≈ 80 rad/s on 20 kN/m: ζ ≈ 0.12), and the tool bounced off at
/// the first touch; with the contact's damping along the approach the touch is overdamped.
pub fn guarded_damping(
    gains: &Gains,
    contact_damping: f64,
    direction: &Vector3<f64>,
    reference: &MotionReference,
    tip: &TipState,
) -> Vector3<f64> {
    let extra = (contact_damping - gains.kv).max(0.0);
    let slip = direction.dot(&(tip.velocity - reference.velocity));
    -direction * (extra * slip)
}

/// Motion part `u_m` of the hybrid law on a surface with normal `n` and normal rate `ṅ`:
/// SPEC (S.3) (`Projected`) or the paper's (3.24)/(3.29) (`PaperW`).
pub fn hybrid_motion(
    law: NormalLaw,
    gains: &Gains,
    reference: &MotionReference,
    tip: &TipState,
    normal: &Vector3<f64>,
    normal_rate: &Vector3<f64>,
) -> Vector6<f64> {
    let a = reference.acceleration
        + (reference.velocity - tip.velocity) * gains.kv
        + (reference.position - tip.position) * gains.kp;
    let linear = match law {
        NormalLaw::Projected => {
            // P_n a − n (ṅ·v)  — SPEC (S.3).
            a - normal * normal.dot(&a) - normal * normal_rate.dot(&tip.velocity)
        }
        NormalLaw::PaperW => {
            // W a_xy + Ẇ v_xy with W = [1 0; 0 1; z_x z_y], z_x = −n_x/n_z — paper (3.24).
            let nz = if normal.z.abs() < 1e-3 {
                1e-3_f64.copysign(normal.z)
            } else {
                normal.z
            };
            let (zx, zy) = (-normal.x / nz, -normal.y / nz);
            let zx_dot = -(normal_rate.x * nz - normal.x * normal_rate.z) / (nz * nz);
            let zy_dot = -(normal_rate.y * nz - normal.y * normal_rate.z) / (nz * nz);
            Vector3::new(
                a.x,
                a.y,
                zx * a.x + zy * a.y + zx_dot * tip.velocity.x + zy_dot * tip.velocity.y,
            )
        }
    };
    join(&linear, &orientation_accel(gains, reference, tip))
}

/// Force part of the hybrid law, SPEC (S.2): `u_f = −Mᵀ Φ⁻¹ (Φ λ_cmd + K_dn G ξ)`, with
/// `Mᵀ = Λ⁻¹Gᵀ` (`m_t`, 6-vector) and `Φ = GΛ⁻¹Gᵀ`, extended by a feed-forward of the normal
/// motion a force ramp needs (an addition, like `K_dn`): with `v_ref`, `a_ref` the outward
/// normal velocity and acceleration of the penetration that gives λ_ref (`−λ̇_ref/k̂`,
/// `−λ̈_ref/k̂`), `u_f = −MᵀΦ⁻¹(Φλ_cmd + K_dn(Gξ − v_ref) − a_ref)`; zero references recover (S.2).
pub fn hybrid_force(
    m_t: &Vector6<f64>,
    phi: f64,
    lambda_cmd: f64,
    kdn: f64,
    normal_velocity: f64,
    feedforward: NormalFeedforward,
) -> Vector6<f64> {
    let v_err = normal_velocity - feedforward.velocity;
    -m_t * ((phi * lambda_cmd + kdn * v_err - feedforward.acceleration) / phi)
}

/// Outward normal velocity and acceleration references of a force ramp (zero: none).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct NormalFeedforward {
    pub velocity: f64,
    pub acceleration: f64,
}

/// Force-loop gains: `K_f`, `K_dn` and the proportional force gain `K_pf` of
/// `λ_cmd = λ_d + K_pf(λ_d − λ) + K_f∫(λ_d − λ)` (SPEC (3.19) with a proportional term, an
/// addition like `K_dn`; `K_pf = 0` recovers the paper).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceGains {
    pub kf: f64,
    pub kdn: f64,
    pub kpf: f64,
}

/// Limits of the force-loop pole placement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSchedule {
    /// Cap on `K_dn` (s⁻¹): bounds the encoder noise fed through the normal damping.
    pub kdn_max: f64,
    /// Lowest loop bandwidth ω (rad/s) reached with the proportional term on soft contacts.
    pub omega_min: f64,
    /// Cap on `K_pf` (dimensionless): bounds the F/T noise fed through it.
    pub kpf_max: f64,
}

/// Force-loop gains by pole placement for the loop (SPEC §3, with `P = 1 + K_pf`)
/// `s³ + (K_dn + ΦbP)s² + Φ(kP + bK_f)s + ΦkK_f`: a real pole at `−ω` and a pair at
/// `ω(−ζ ± j√(1−ζ²))`, `ζ = 0.7`. Where the contact alone (`P = 1`) gives ω below
/// `omega_min`, `K_pf` raises it, up to `kpf_max`. `K_f` is clamped to `[0.5, 60] s⁻¹`, `K_dn`
/// to `[2, kdn_max] s⁻¹` (on stiff surfaces ζ then drops below 0.7 but the loop stays stable).
pub fn scheduled_force_gains(
    phi: f64,
    stiffness: f64,
    damping: f64,
    limits: ForceSchedule,
) -> ForceGains {
    const ZETA: f64 = 0.7;
    let phik = phi * stiffness;
    // P that puts ω at omega_min (neglecting b, which only lowers it).
    let p = ((1.0 + 2.0 * ZETA) * limits.omega_min.powi(2) / phik)
        .clamp(1.0, 1.0 + limits.kpf_max.max(0.0));
    // Match the s¹ and s⁰ coefficients: ω²(1 + 2ζ) = Φ(kP + bK_f), ω³ = ΦkK_f.
    let mut omega = (phik * p / (1.0 + 2.0 * ZETA)).sqrt();
    for _ in 0..20 {
        let kf = omega.powi(3) / phik;
        omega = (phi * (stiffness * p + damping * kf) / (1.0 + 2.0 * ZETA)).sqrt();
    }
    let kf = omega.powi(3) / phik;
    let kdn = (1.0 + 2.0 * ZETA) * omega - phi * damping * p;
    ForceGains {
        kf: kf.clamp(0.5, 60.0),
        kdn: kdn.clamp(2.0, limits.kdn_max.max(2.0)),
        kpf: p - 1.0,
    }
}

/// Result of the inner loop (S.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InnerLoop {
    pub tau: JointVector,
    /// `y = J̄(u − J̇q̇)` (`J⁻¹` for a square `J`), the commanded joint acceleration.
    pub joint_accel: JointVector,
    /// Whether damped least squares replaced the exact solve.
    pub damped: bool,
}

/// The arm's dynamics at one state, as the inner loop needs them.
#[derive(Debug, Clone, Copy)]
pub struct ArmDynamics<'a> {
    /// Number of joints `n` (6 or 7).
    pub dof: usize,
    /// Tip Jacobian `J` (6×n, linear rows first; zero columns past `n`).
    pub jacobian: &'a TaskJacobian,
    /// Joint-space inertia `D` (identity past `n`).
    pub mass_matrix: &'a JointMatrix,
    /// Cholesky factor of `D`.
    pub mass_cholesky: &'a SpdFactor<MAX_DOF>,
    /// Cholesky factor of `JJᵀ` (6×6), from [`task_gram`] on this `J` (a factor of another
    /// `J` gives a wrong solve); `None`: the square case solves by LU.
    pub gram: Option<&'a SpdFactor<6>>,
    /// `c + p`.
    pub bias: &'a JointVector,
    /// `J̇q̇`.
    pub jdot_qd: &'a Vector6<f64>,
}

/// The hybrid law's inner loop, `τ = c + p + JᵀΛ(u − J̇q̇) + Nᵀτ₀` — paper (3.10), SPEC (S.1),
/// with the redundant arm's null space (issue 9).
///
/// For a square `J` (n = 6) this is exactly `τ = c + p + D J⁻¹(u − J̇q̇)`, and `Nᵀ = 0`: `J y =
/// u − J̇q̇` is solved as `y = Jᵀ(JJᵀ)⁻¹(u − J̇q̇)` on the factor of `JJᵀ` that σ_min's estimate
/// made (the same `y` for an invertible `J`, without a factorisation of its own); below `σ_min(J) < sigma_threshold` by damped least squares
/// `y = Jᵀ(JJᵀ + μ²1)⁻¹(u − J̇q̇)` with `μ² = σ_th² − σ_min²`.
///
/// For n = 7, `Λ = (J D⁻¹ Jᵀ)⁻¹`, `J̄ = D⁻¹JᵀΛ` and `Nᵀ = 1 − JᵀJ̄ᵀ` (the dynamically
/// consistent null space: `Nᵀτ₀` makes no tip acceleration), computed through `D`'s factor
/// `L` (`Λ⁻¹ = YᵀY`, `Y = L⁻¹Jᵀ`); below the threshold `Λ⁻¹` gains
/// `μ²·tr(Λ⁻¹)/6` on its diagonal. `posture` is `τ₀`, ignored for n = 6.
pub fn feedback_linearisation(
    arm: &ArmDynamics,
    u: &Vector6<f64>,
    posture: &JointVector,
    sigma_min: f64,
    sigma_threshold: f64,
) -> InnerLoop {
    let rhs = u - arm.jdot_qd;
    let damping = (sigma_min < sigma_threshold)
        .then(|| (sigma_threshold * sigma_threshold - sigma_min * sigma_min).max(1e-8));
    if arm.dof == 6 {
        return square_inner_loop(arm, &rhs, damping);
    }
    let j = arm.jacobian;
    let d = arm.mass_cholesky;
    // D = L Lᵀ: Y = L⁻¹Jᵀ (n×6) and Λ⁻¹ = J D⁻¹ Jᵀ = YᵀY; X = D⁻¹Jᵀ = L⁻ᵀY is applied, never
    // formed.
    let y = d.forward_matrix(&j.transpose());
    let mut lambda_inv = y.tr_mul(&y);
    if let Some(mu2) = damping {
        let scale = lambda_inv.trace() / 6.0;
        lambda_inv += Matrix6::identity() * (mu2 * scale);
    }
    let Some(lambda) = SpdFactor::<6>::new(&lambda_inv) else {
        return InnerLoop {
            tau: *arm.bias,
            joint_accel: JointVector::zeros(),
            damped: true,
        };
    };
    // q̈ = J̄ (u − J̇q̇) = D⁻¹Jᵀ Λ (u − J̇q̇) = L⁻ᵀ(Y Λ(u − J̇q̇)).
    let joint_accel = d.backward(&(y * lambda.solve(&rhs)));
    // Nᵀτ₀ = τ₀ − Jᵀ (J̄ᵀ τ₀), J̄ᵀτ₀ = Λ J D⁻¹ τ₀ = Λ Yᵀ(L⁻¹τ₀).
    let null_space_torque =
        posture - j.transpose() * lambda.solve(&(y.transpose() * d.forward(posture)));
    InnerLoop {
        tau: arm.bias + arm.mass_matrix * joint_accel + null_space_torque,
        joint_accel,
        damped: damping.is_some(),
    }
}

/// The square case of [`feedback_linearisation`] on the first six columns.
fn square_inner_loop(arm: &ArmDynamics, rhs: &Vector6<f64>, damping: Option<f64>) -> InnerLoop {
    let j: Matrix6<f64> = arm.jacobian.fixed_columns::<6>(0).into_owned();
    let exact = match (damping, arm.gram) {
        // J y = r with J invertible: y = Jᵀ(JJᵀ)⁻¹ r.
        (None, Some(gram)) => Some(j.transpose() * gram.solve(rhs)),
        // No factor given: LU.
        (None, None) => j.lu().solve(rhs),
        (Some(_), _) => None,
    };
    let (y, damped) = match exact {
        Some(y) => (y, false),
        None => {
            let mu2 = damping.unwrap_or(1e-8);
            let jjt = j * j.transpose() + Matrix6::identity() * mu2;
            let y = SpdFactor::<6>::new(&jjt)
                .map(|c| j.transpose() * c.solve(rhs))
                .unwrap_or_else(Vector6::zeros);
            (y, true)
        }
    };
    let mut joint_accel = JointVector::zeros();
    joint_accel.fixed_rows_mut::<6>(0).copy_from(&y);
    InnerLoop {
        tau: arm.bias + arm.mass_matrix * joint_accel,
        joint_accel,
        damped,
    }
}

/// The posture torque `τ₀ = D (K_p (q₀ − q) − K_d q̇)` of a redundant arm (issue 9): a joint
/// PD law at acceleration level, so `K_p = ω²` and `K_d = 2ζω` set its bandwidth whatever the
/// arm's inertia. Only its null-space part `Nᵀτ₀` acts (see [`feedback_linearisation`]).
pub fn posture_torque(
    mass_matrix: &JointMatrix,
    q: &JointVector,
    qd: &JointVector,
    target: &JointVector,
    stiffness: f64,
    damping: f64,
    dof: usize,
) -> JointVector {
    let mut accel = (target - q) * stiffness - qd * damping;
    for i in dof..MAX_DOF {
        accel[i] = 0.0;
    }
    mass_matrix * accel
}

/// `JJᵀ` of the tip Jacobian factored, and its smallest singular value: what the inner loop
/// needs of `J` beyond `J` itself.
#[derive(Debug, Clone)]
pub struct TaskGram {
    /// The estimate of `σ_min(J)` (0 for a rank-deficient `J`).
    pub sigma_min: f64,
    /// The Cholesky factor of `JJᵀ`, `None` if `J` has not full row rank.
    pub factor: Option<SpdFactor<6>>,
}

/// Smallest singular value of the 6×n `J` by inverse iteration on `JJᵀ` (6×6, for any n ≥ 6),
/// warm-started from `vector` (updated in place; a few iterations per tick suffice as `J`
/// changes slowly), with the factor of `JJᵀ` it iterated on.
pub fn task_gram(
    jacobian: &TaskJacobian,
    vector: &mut Vector6<f64>,
    iterations: usize,
) -> TaskGram {
    let jjt = jacobian * jacobian.transpose();
    let Some(chol) = SpdFactor::<6>::new(&jjt) else {
        return TaskGram {
            sigma_min: 0.0,
            factor: None,
        };
    };
    if vector.norm_squared() < 1e-24 || !vector.iter().all(|v| v.is_finite()) {
        *vector = Vector6::repeat(1.0 / 6f64.sqrt());
    }
    for _ in 0..iterations {
        let next = chol.solve(vector);
        let norm = next.norm();
        if !(norm.is_finite() && norm > 0.0) {
            return TaskGram {
                sigma_min: 0.0,
                factor: Some(chol),
            };
        }
        *vector = next / norm;
    }
    // Rayleigh quotient of JJᵀ at the converged vector: σ_min² = xᵀJJᵀx.
    TaskGram {
        sigma_min: (jacobian.transpose() * *vector).norm(),
        factor: Some(chol),
    }
}

/// [`task_gram`]'s `σ_min(J)` alone. Returns 0 for a rank-deficient `J`.
pub fn sigma_min_estimate(
    jacobian: &TaskJacobian,
    vector: &mut Vector6<f64>,
    iterations: usize,
) -> f64 {
    task_gram(jacobian, vector, iterations).sigma_min
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tip_on_plane() -> (MotionReference, TipState) {
        let reference = MotionReference {
            position: Vector3::new(0.61, 0.02, 0.2),
            velocity: Vector3::new(0.01, 0.005, 0.0),
            acceleration: Vector3::new(0.02, -0.01, 0.0),
            rotation: Matrix3::identity(),
        };
        let tip = TipState {
            position: Vector3::new(0.6, 0.01, 0.2),
            rotation: nalgebra::Rotation3::from_euler_angles(0.01, 0.0, 0.02).into_inner(),
            velocity: Vector3::new(0.008, 0.004, 0.0),
            angular_velocity: Vector3::new(0.0, 0.01, 0.0),
        };
        (reference, tip)
    }

    #[test]
    fn a_guarded_move_is_damped_along_its_direction_only_up_to_the_contact_damping() {
        let (mut reference, mut tip) = tip_on_plane();
        let d = Vector3::new(0.0, 0.0, -1.0);
        reference.velocity = d * 0.002;
        // Stopped by the surface, and drifting sideways.
        tip.velocity = Vector3::new(0.001, 0.0, 0.0);
        let gains = Gains::default();
        let extra = guarded_damping(&gains, 200.0, &d, &reference, &tip);
        // (200 − K_v) × 2 mm/s along the approach; nothing across it.
        let expected = d * ((200.0 - gains.kv) * 0.002);
        assert!((extra - expected).norm() < 1e-12, "{extra}");
        // A contact damping below K_v adds nothing.
        let none = guarded_damping(&gains, gains.kv * 0.5, &d, &reference, &tip);
        assert_eq!(none, Vector3::zeros());
    }

    #[test]
    fn projected_and_paper_w_agree_on_the_constraint_of_a_plane() {
        // Reference and velocity in the tangent plane of a tilted plane, ṅ = 0.
        let n = Vector3::new(0.2, -0.3, 1.0).normalize();
        let project = |v: Vector3<f64>| v - n * n.dot(&v);
        let (mut reference, mut tip) = tip_on_plane();
        reference.velocity = project(reference.velocity);
        reference.acceleration = project(reference.acceleration);
        reference.position = tip.position + project(reference.position - tip.position);
        tip.velocity = project(tip.velocity);
        let gains = Gains::default();
        let a = hybrid_motion(
            NormalLaw::Projected,
            &gains,
            &reference,
            &tip,
            &n,
            &Vector3::zeros(),
        );
        let b = hybrid_motion(
            NormalLaw::PaperW,
            &gains,
            &reference,
            &tip,
            &n,
            &Vector3::zeros(),
        );
        assert!((a - b).norm() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn both_laws_give_the_curvature_term_along_the_normal() {
        // G u_m = −ṅ·v for either law when n·v = 0 (the paper's Ẇẋ term).
        let n = Vector3::new(0.1, 0.25, 1.0).normalize();
        let n_dot = Vector3::new(0.3, -0.1, 0.0);
        let n_dot = n_dot - n * n.dot(&n_dot);
        let (mut reference, mut tip) = tip_on_plane();
        tip.velocity -= n * n.dot(&tip.velocity);
        reference.velocity -= n * n.dot(&reference.velocity);
        reference.acceleration -= n * n.dot(&reference.acceleration);
        reference.position = tip.position;
        let gains = Gains::default();
        for law in [NormalLaw::Projected, NormalLaw::PaperW] {
            let u = hybrid_motion(law, &gains, &reference, &tip, &n, &n_dot);
            let normal_part = n.dot(&Vector3::new(u[0], u[1], u[2]));
            assert!(
                (normal_part + n_dot.dot(&tip.velocity)).abs() < 1e-12,
                "{law:?}"
            );
        }
    }

    #[test]
    fn force_part_sets_the_normal_acceleration_to_minus_phi_lambda_minus_damping() {
        // G u_f = −Φ λ_cmd − K_dn G ξ, since G Mᵀ = Φ.
        let n = Vector3::new(0.0, 0.3, 1.0).normalize();
        let lambda_inv = Matrix6::from_fn(|i, j| if i == j { 0.2 } else { 0.01 * (i + j) as f64 });
        let g = Vector6::new(n.x, n.y, n.z, 0.0, 0.0, 0.0);
        let m_t = lambda_inv * g;
        let phi = g.dot(&m_t);
        let u = hybrid_force(&m_t, phi, 2.942, 15.0, -0.001, NormalFeedforward::default());
        assert!((g.dot(&u) - (-phi * 2.942 + 15.0 * 0.001)).abs() < 1e-12);
    }

    /// `(a2, a1, a0)` of `s³ + a2 s² + a1 s + a0`, the force loop on a contact of stiffness `k`
    /// and damping `b` (SPEC §3 with `P = 1 + K_pf`).
    fn force_loop(phi: f64, k: f64, b: f64, g: ForceGains) -> (f64, f64, f64) {
        let p = 1.0 + g.kpf;
        (
            g.kdn + phi * b * p,
            phi * (k * p + b * g.kf),
            phi * k * g.kf,
        )
    }

    fn hurwitz((a2, a1, a0): (f64, f64, f64)) -> bool {
        a2 > 0.0 && a1 > 0.0 && a0 > 0.0 && a2 * a1 > a0
    }

    const PAPER_LOOP: ForceSchedule = ForceSchedule {
        kdn_max: 80.0,
        omega_min: 0.0,
        kpf_max: 0.0,
    };

    #[test]
    fn scheduled_gains_place_a_well_damped_loop() {
        let mut placed = 0;
        for (phi, k, b) in [
            (0.05, 5e3, 30.0),
            (0.28, 5e3, 30.0),
            (0.05, 5e4, 100.0),
            (0.1, 1e3, 0.0),
            (0.28, 5e4, 100.0),
            (0.28, 1e5, 100.0),
        ] {
            for limits in [
                PAPER_LOOP,
                ForceSchedule {
                    kdn_max: 100.0,
                    omega_min: 30.0,
                    kpf_max: 8.0,
                },
            ] {
                let g = scheduled_force_gains(phi, k, b, limits);
                let (a2, a1, a0) = force_loop(phi, k, b, g);
                assert!(hurwitz((a2, a1, a0)), "unstable at {phi} {k}");
                // ζ = 0.7 where no clamp binds.
                if g.kf < 60.0 && g.kdn < limits.kdn_max {
                    placed += 1;
                    // With the real pole at −ω, the quadratic factor is s² + (a2 − ω)s + a0/ω.
                    let omega = a0.cbrt();
                    let zeta = (a2 - omega) / (2.0 * (a0 / omega).sqrt());
                    assert!(
                        (zeta - 0.7).abs() < 0.02,
                        "ζ = {zeta} at Φ = {phi}, k = {k}"
                    );
                }
            }
        }
        assert!(placed >= 6, "only {placed} placements checked");
    }

    #[test]
    fn the_proportional_term_raises_a_soft_contact_to_the_bandwidth_floor() {
        let limits = ForceSchedule {
            kdn_max: 100.0,
            omega_min: 30.0,
            kpf_max: 8.0,
        };
        // Foam at 1000 N/m, Φ = 0.28: the contact alone gives ω = √(Φk/2.4) ≈ 10.8 rad/s.
        let paper = scheduled_force_gains(0.28, 1e3, 0.0, PAPER_LOOP);
        assert_eq!(paper.kpf, 0.0);
        assert!((paper.kdn / 2.4 - (280.0f64 / 2.4).sqrt()).abs() < 1e-9);
        let g = scheduled_force_gains(0.28, 1e3, 0.0, limits);
        // ω = 30 needs P = 2.4·900/280 = 7.71 (under the cap): K_dn = 2.4ω, K_f = ω³/(Φk).
        assert!((g.kpf - (2.4 * 900.0 / 280.0 - 1.0)).abs() < 1e-9);
        assert!((g.kdn - 72.0).abs() < 1e-9);
        assert!((g.kf - 27_000.0 / 280.0).min(60.0) - g.kf < 1e-9);
        // Where the cap binds, ω is what P = 1 + kpf_max gives.
        let capped = scheduled_force_gains(0.05, 1e3, 0.0, limits);
        assert_eq!(capped.kpf, 8.0);
        assert!((capped.kdn / 2.4 - (50.0f64 * 9.0 / 2.4).sqrt()).abs() < 1e-9);
        // A stiff contact is fast on its own: no proportional term.
        assert_eq!(scheduled_force_gains(0.28, 5e4, 100.0, limits).kpf, 0.0);
    }

    proptest::proptest! {
        /// The gains placed for the estimate k̂ keep the loop stable on any true stiffness
        /// (without damping, `a2·a1 > a0` reads `K_dn·P > K_f`, free of k): a surface that
        /// changes under a stale estimate cannot destabilise the force loop.
        #[test]
        fn scheduled_gains_are_stable_on_any_true_stiffness(
            phi in 0.05f64..0.3,
            k_hat in 1e3f64..1e5,
            ratio in 0.1f64..10.0,
            b in 0.0f64..100.0,
        ) {
            let limits = ForceSchedule { kdn_max: 100.0, omega_min: 30.0, kpf_max: 8.0 };
            let g = scheduled_force_gains(phi, k_hat, 0.0, limits);
            proptest::prop_assert!(hurwitz(force_loop(phi, k_hat * ratio, b, g)));
        }
    }

    fn redundant_arm() -> (TaskJacobian, JointMatrix) {
        let j = TaskJacobian::from_fn(|i, k| {
            ((i * 7 + k * 3) % 5) as f64 * 0.1 + if i == k { 0.8 } else { 0.0 }
        });
        let a = JointMatrix::from_fn(|i, k| ((i + 2 * k) % 4) as f64 * 0.1);
        let d = a * a.transpose() + JointMatrix::identity() * 0.5;
        (j, d)
    }

    #[test]
    fn inner_loop_realises_the_commanded_task_acceleration() {
        let mut j = TaskJacobian::from_fn(|i, k| {
            if i == k {
                1.0 + 0.1 * i as f64
            } else {
                0.05 * (i as f64 - k as f64)
            }
        });
        j.column_mut(6).fill(0.0);
        let d = JointMatrix::identity() * 2.0;
        let chol = SpdFactor::new(&d).unwrap();
        let mut bias = JointVector::repeat(0.3);
        bias[6] = 0.0;
        let jdot = Vector6::repeat(0.01);
        let u = Vector6::new(0.1, -0.2, 0.3, 0.0, 0.1, -0.1);
        let gram = task_gram(&j, &mut Vector6::zeros(), 2).factor;
        let arm = ArmDynamics {
            dof: 6,
            jacobian: &j,
            mass_matrix: &d,
            mass_cholesky: &chol,
            gram: gram.as_ref(),
            bias: &bias,
            jdot_qd: &jdot,
        };
        let out = feedback_linearisation(&arm, &u, &JointVector::repeat(5.0), 1.0, 0.03);
        assert!(!out.damped);
        assert!((j * out.joint_accel + jdot - u).norm() < 1e-12);
        assert!((out.tau - (bias + d * out.joint_accel)).norm() < 1e-12);
        // Without the factor: by LU, the same acceleration to rounding.
        let without = ArmDynamics { gram: None, ..arm };
        let by_lu = feedback_linearisation(&without, &u, &JointVector::repeat(5.0), 1.0, 0.03);
        assert!(!by_lu.damped);
        assert!((by_lu.joint_accel - out.joint_accel).norm() < 1e-12);
        assert_eq!(
            out.tau[6], 0.0,
            "no torque on a joint the arm does not have"
        );
    }

    #[test]
    fn redundant_inner_loop_tracks_the_task_and_hides_the_posture_torque() {
        let (j, d) = redundant_arm();
        let chol = SpdFactor::new(&d).unwrap();
        let bias = JointVector::from_fn(|i, _| 0.1 * i as f64);
        let jdot = Vector6::repeat(0.02);
        let u = Vector6::new(0.1, -0.2, 0.3, 0.05, 0.1, -0.1);
        let gram = task_gram(&j, &mut Vector6::zeros(), 2).factor;
        let arm = ArmDynamics {
            dof: 7,
            jacobian: &j,
            mass_matrix: &d,
            mass_cholesky: &chol,
            gram: gram.as_ref(),
            bias: &bias,
            jdot_qd: &jdot,
        };
        let posture = JointVector::from_fn(|i, _| (i as f64 - 3.0) * 0.7);
        let with = feedback_linearisation(&arm, &u, &posture, 1.0, 0.03);
        let without = feedback_linearisation(&arm, &u, &JointVector::zeros(), 1.0, 0.03);
        // The plant's q̈ = D⁻¹(τ − c − p) gives the commanded tip acceleration J q̈ + J̇q̇ = u,
        // with or without the posture torque, and the posture torque does act on the joints.
        for out in [with, without] {
            let qdd = chol.solve(&(out.tau - bias));
            assert!(
                (j * qdd + jdot - u).norm() < 1e-10,
                "{}",
                j * qdd + jdot - u
            );
        }
        let null_part = with.tau - without.tau;
        assert!(null_part.norm() > 0.1, "{null_part}");
        assert!((j * chol.solve(&null_part)).norm() < 1e-10);
        // τ = c + p + JᵀΛ(u − J̇q̇) without posture.
        let lambda = (j * chol.solve_matrix(&j.transpose()))
            .try_inverse()
            .unwrap();
        let expected = bias + j.transpose() * (lambda * (u - jdot));
        assert!((without.tau - expected).norm() < 1e-10);
    }

    #[test]
    fn posture_torque_is_a_pd_law_at_acceleration_level() {
        let d = JointMatrix::identity() * 2.0;
        let q = JointVector::repeat(0.1);
        let qd = JointVector::repeat(0.5);
        let tau = posture_torque(&d, &q, &qd, &JointVector::zeros(), 36.0, 12.0, 6);
        assert!((tau[0] - 2.0 * (-3.6 - 6.0)).abs() < 1e-12);
        assert_eq!(tau[6], 0.0);
    }

    #[test]
    fn sigma_min_estimate_matches_the_svd() {
        let mut square = TaskJacobian::from_fn(|i, k| {
            ((i * 7 + k * 3) % 5) as f64 * 0.1 + if i == k { 0.5 } else { 0.0 }
        });
        square.column_mut(6).fill(0.0);
        let (redundant, _) = redundant_arm();
        for j in [square, redundant] {
            let svd = j.svd(false, false).singular_values.min();
            let mut v = Vector6::zeros();
            let mut est = 0.0;
            for _ in 0..20 {
                est = sigma_min_estimate(&j, &mut v, 3);
            }
            assert!((est - svd).abs() < 1e-9 * (1.0 + svd), "{est} vs {svd}");
        }
    }
}
