//! The force loop (SPEC §3): the normal terms `Mᵀ` and `Φ`, the gain schedule, the force
//! reference's smoothstep ramp and its feed-forward, and the integral of (3.19).

use nalgebra::{Vector3, Vector6};

use super::terms::Terms;
use super::ControllerParams;
use crate::law::{scheduled_force_gains, ForceGains, ForceSchedule, NormalFeedforward};

/// A floor on `Φ` (1/kg): an arm with no mobility along the normal would divide by zero.
const PHI_MIN: f64 = 1e-9;

/// What the normal direction `n` makes of the arm this tick (SPEC (S.2)).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct NormalTerms {
    /// `J_vᵀ n`: the joint torques of a unit force along `n` at the tip.
    pub jv_t_n: visforce_model::JointVector,
    /// `D⁻¹ J_vᵀ n`.
    pub w: visforce_model::JointVector,
    /// `Mᵀ = J D⁻¹ J_vᵀ n` (6-vector).
    pub m_t: Vector6<f64>,
    /// `Φ = n·J_v D⁻¹ J_vᵀ n`, the inverse effective mass along `n`, 1/kg.
    pub phi: f64,
}

impl NormalTerms {
    /// `Mᵀ = J D⁻¹ J_vᵀ n`, `Φ = n·J_v D⁻¹ J_vᵀ n` — SPEC (S.2).
    #[inline]
    pub fn new(terms: &Terms, n: &Vector3<f64>) -> Self {
        let jv_t_n = terms.arm.jacobian.fixed_rows::<3>(0).transpose() * n;
        let w = terms.chol.solve(&jv_t_n);
        let m_t = terms.arm.jacobian * w;
        let phi = jv_t_n.dot(&w).max(PHI_MIN);
        Self {
            jv_t_n,
            w,
            m_t,
            phi,
        }
    }
}

impl NormalTerms {
    /// The normal force that cancels the normal pull of a tangential force `r` on the tip
    /// (N along `n`; an addition to SPEC (S.2), which decouples the normal from the motion
    /// but not from the contact's own tangential force): `r` accelerates the tip along `n` by
    /// `(J_v D⁻¹ J_vᵀ n)·r`, the first three rows of `Mᵀ` dotted with `r`, and a force `Δ`
    /// along `n` by `Φ Δ`, so `Δ = −Mᵀ_v·r / Φ`. Static friction holding a tip whose
    /// reference moves off pressed a PUMA into a 20 kN/m surface by 8 % of λ_d through it.
    pub fn tangential_pull(&self, r: &Vector3<f64>) -> f64 {
        -self.m_t.fixed_rows::<3>(0).dot(r) / self.phi
    }
}

/// The force-loop gains of this tick (SPEC §3): by pole placement from `Φ` and the stiffness
/// estimate (`in_doubt`: a probe found the contact may be softer, so placed for
/// `doubt_factor·k̂`); the contact damping from the touch until an estimate exists; the fixed
/// gains otherwise. `ramp`: the force ramps up, where the damping cap is the contact's.
pub(super) fn force_gains(
    params: &ControllerParams,
    phi: f64,
    ramp: bool,
    stiffness: Option<f64>,
    in_doubt: bool,
) -> ForceGains {
    let g = &params.gains;
    let fixed = |kdn| ForceGains {
        kf: g.kf,
        kdn,
        kpf: g.kpf,
    };
    let doubt = if in_doubt {
        params.probe.doubt_factor
    } else {
        1.0
    };
    match (params.gain_schedule, stiffness) {
        (true, Some(k)) => scheduled_force_gains(
            phi,
            k * doubt,
            0.0,
            ForceSchedule {
                // Making contact may use the damping a stiff surface needs to be met without a
                // bounce; while tracking, the cap keeps encoder noise through K_dn in bounds.
                kdn_max: if ramp {
                    params.kdn_max_contact
                } else {
                    params.kdn_max
                },
                omega_min: params.force_bandwidth_min,
                kpf_max: params.kpf_max,
            },
        ),
        (true, None) if ramp => fixed(params.kdn_contact),
        _ => fixed(g.kdn),
    }
}

/// The force reference's ramp (SPEC §3 `Ramp`): from `from` to `to` along a smoothstep over
/// `duration` s.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ForceRamp {
    pub from: f64,
    pub to: f64,
    pub duration: f64,
}

impl ForceRamp {
    /// The reference `elapsed` s into the ramp: `λ = λ₀ + (λ_d − λ₀) x²(3 − 2x)`,
    /// `x = elapsed/duration` clamped to [0, 1].
    pub fn value(&self, elapsed: f64) -> f64 {
        let x = self.progress(elapsed);
        let smooth = x * x * (3.0 - 2.0 * x);
        self.from + (self.to - self.from) * smooth
    }

    /// The reference's rate and acceleration `elapsed` s into the ramp (the smoothstep's
    /// first two derivatives; only its rate vanishes at the ends).
    pub fn rates(&self, elapsed: f64) -> (f64, f64) {
        let d = self.duration;
        let x = self.progress(elapsed);
        let span = self.to - self.from;
        let rate = span * (6.0 * x - 6.0 * x * x) / d;
        let accel = span * (6.0 - 12.0 * x) / (d * d);
        (rate, accel)
    }

    fn progress(&self, elapsed: f64) -> f64 {
        (elapsed / self.duration).clamp(0.0, 1.0)
    }
}

/// The normal motion a changing force reference needs on a surface of stiffness `k`:
/// `v_ref = −λ̇_ref/k̂`, `a_ref = −λ̈_ref/k̂` (SPEC (S.2)'s feed-forward, an addition), from the
/// reference's rate and acceleration.
pub(super) fn normal_feedforward(rate: f64, accel: f64, k: f64) -> NormalFeedforward {
    NormalFeedforward {
        velocity: -rate / k,
        acceleration: -accel / k,
    }
}

/// The force loop's state: the integral of (3.19).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct ForceLoop {
    integral: f64,
}

impl ForceLoop {
    /// `λ_cmd = λ_ref + K_pf(λ_ref − λ) + K_f ∫(λ_ref − λ) dt` — paper (3.19), with the
    /// proportional term (an addition like `K_dn`: on a soft contact the integral alone is too
    /// slow to follow a change of the surface). The integral has an anti-windup clamp,
    /// `|K_f ∫| ≤ integral_limit·λ_d`, and its integrand is clamped to
    /// `±integral_error_band·λ_d`: the integral trims small steady errors; a large one (a
    /// surface that jumped towards the tool) is undone by the contact itself through the
    /// dynamics, and integrating it would wind the loop up into an undershoot.
    pub fn command(
        &mut self,
        params: &ControllerParams,
        gains: &ForceGains,
        lambda_ref: f64,
        lambda: f64,
        dt: f64,
    ) -> f64 {
        let limit = params.integral_limit * params.force;
        let band = params.integral_error_band * params.force;
        let kf = gains.kf;
        if kf > 0.0 {
            let error = (lambda_ref - lambda).clamp(-band, band);
            self.integral = (self.integral + error * dt).clamp(-limit / kf, limit / kf);
        }
        let band = params.proportional_error_band * params.force;
        let error = (lambda_ref - lambda).clamp(-band, band);
        lambda_ref + gains.kpf * error + kf * self.integral
    }

    /// The integral is emptied (force control off, or begun afresh).
    pub fn reset(&mut self) {
        self.integral = 0.0;
    }

    /// `∫(λ_ref − λ) dt`, N·s.
    #[cfg(test)]
    pub fn integral(&self) -> f64 {
        self.integral
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector3;

    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    fn gains(kf: f64, kpf: f64) -> ForceGains {
        ForceGains { kf, kdn: 15.0, kpf }
    }

    #[test]
    fn at_zero_error_the_command_is_the_reference_plus_the_integral() {
        let p = params();
        let mut f = ForceLoop::default();
        assert_eq!(f.command(&p, &gains(10.0, 1.0), 3.0, 3.0, 1e-3), 3.0);
        assert_eq!(f.integral(), 0.0);
    }

    #[test]
    fn the_integral_converges_on_a_steady_error_and_is_clamped() {
        let p = params();
        let g = gains(10.0, 0.0);
        let mut f = ForceLoop::default();
        // A small error (inside the band) integrates exactly.
        f.command(&p, &g, 3.0, 2.9, 0.01);
        assert!((f.integral() - 0.1 * 0.01).abs() < 1e-15);
        // A large error is integrated as the band's edge only ...
        f.reset();
        f.command(&p, &g, 3.0, 0.0, 0.01);
        let band = p.integral_error_band * p.force;
        assert!((f.integral() - band * 0.01).abs() < 1e-15);
        // ... and the integral never exceeds integral_limit·λ_d / K_f (anti-windup).
        for _ in 0..100_000 {
            f.command(&p, &g, 3.0, 0.0, 0.01);
        }
        let cap = p.integral_limit * p.force / g.kf;
        assert!((f.integral() - cap).abs() < 1e-12, "{}", f.integral());
        let cmd = f.command(&p, &g, 3.0, 0.0, 0.01);
        assert!((cmd - (3.0 + g.kf * cap)).abs() < 1e-12);
    }

    #[test]
    fn the_proportional_term_is_clamped_to_its_band() {
        let p = params();
        let mut f = ForceLoop::default();
        let g = gains(0.0, 2.0);
        let band = p.proportional_error_band * p.force;
        assert_eq!(f.command(&p, &g, 3.0, -100.0, 1e-3), 3.0 + 2.0 * band);
        assert_eq!(f.integral(), 0.0, "K_f = 0 integrates nothing");
    }

    #[test]
    fn the_gain_schedule_places_poles_only_with_a_stiffness_estimate() {
        let p = params();
        let fixed = force_gains(&p, 0.1, false, None, false);
        assert_eq!(fixed, gains(p.gains.kf, p.gains.kpf).with_kdn(p.gains.kdn));
        let contact = force_gains(&p, 0.1, true, None, false);
        assert_eq!(contact.kdn, p.kdn_contact);
        let placed = force_gains(&p, 0.1, false, Some(1e4), false);
        let soft = force_gains(&p, 0.1, false, Some(1e4), true);
        assert_ne!(placed, fixed);
        // In doubt, the gains are those of a softer surface.
        assert_eq!(
            soft,
            force_gains(&p, 0.1, false, Some(1e4 * p.probe.doubt_factor), false)
        );
        // The damping cap is the contact's while ramping, the tracking one after.
        let stiff = force_gains(&p, 0.28, true, Some(1e6), false);
        assert_eq!(stiff.kdn, p.kdn_max_contact);
        let stiff = force_gains(&p, 0.28, false, Some(1e6), false);
        assert_eq!(stiff.kdn, p.kdn_max);
        let mut off = p.clone();
        off.gain_schedule = false;
        assert_eq!(
            force_gains(&off, 0.1, true, Some(1e4), false).kdn,
            p.gains.kdn
        );
    }

    impl ForceGains {
        fn with_kdn(mut self, kdn: f64) -> Self {
            self.kdn = kdn;
            self
        }
    }

    #[test]
    fn the_ramp_is_a_smoothstep_whose_rates_are_its_derivatives() {
        let ramp = ForceRamp {
            from: 0.5,
            to: 3.0,
            duration: 1.0,
        };
        assert_eq!(ramp.value(-1.0), 0.5);
        assert_eq!(ramp.value(0.5), 0.5 + 2.5 * 0.5);
        assert_eq!(ramp.value(2.0), 3.0);
        let h = 1e-6;
        for e in [0.1, 0.3, 0.7, 0.9] {
            let (rate, accel) = ramp.rates(e);
            let fd_rate = (ramp.value(e + h) - ramp.value(e - h)) / (2.0 * h);
            let fd_accel = (ramp.rates(e + h).0 - ramp.rates(e - h).0) / (2.0 * h);
            assert!((rate - fd_rate).abs() < 1e-6, "{e}: {rate} {fd_rate}");
            assert!((accel - fd_accel).abs() < 1e-5, "{e}: {accel} {fd_accel}");
        }
        assert_eq!(ramp.rates(1.0).0, 0.0);
        let ff = normal_feedforward(2.0, -4.0, 1e3);
        assert_eq!((ff.velocity, ff.acceleration), (-2e-3, 4e-3));
    }

    #[test]
    fn phi_is_the_inverse_effective_mass_along_the_normal() {
        use super::super::terms::ModelTerms;
        use visforce_model::{puma560, JointVector};
        let model = puma560();
        let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
        let terms = ModelTerms::new(&model)
            .at(&model, &q, &JointVector::zeros())
            .unwrap();
        let n = Vector3::new(0.1, -0.3, 0.9).normalize();
        let nt = NormalTerms::new(&terms, &n);
        // Against Λ⁻¹ = J D⁻¹ Jᵀ formed with an explicit inverse.
        let j = terms.arm.jacobian.fixed_columns::<6>(0).into_owned();
        let d_inv = terms
            .arm
            .mass
            .fixed_view::<6, 6>(0, 0)
            .into_owned()
            .try_inverse()
            .unwrap();
        let lambda_inv = j * d_inv * j.transpose();
        let n6 = Vector6::new(n.x, n.y, n.z, 0.0, 0.0, 0.0);
        assert!((nt.phi - n6.dot(&(lambda_inv * n6))).abs() < 1e-9);
        assert!((nt.m_t - lambda_inv * n6).amax() < 1e-9);
        // A tangential force and the normal force that cancels its pull: the tip's
        // acceleration J D⁻¹ Jᵀ (r + Δ n) has no part along n.
        let r = (Vector3::new(2.0, -1.0, 0.5)).cross(&n);
        let pull = nt.tangential_pull(&r);
        let f = r + n * pull;
        let a = lambda_inv * Vector6::new(f.x, f.y, f.z, 0.0, 0.0, 0.0);
        assert!(a.fixed_rows::<3>(0).dot(&n).abs() < 1e-9, "{a}");
        assert!(pull.abs() > 1e-3, "the PUMA couples the two: {pull}");
    }
}
