//! The surface's own motion along the normal under a pressing tip (an addition to SPEC (S.2)):
//! what the normal damping `K_dn` must not resist.
//!
//! (S.2) damps the tip's normal velocity `n̂·v`. On a surface that the tip slides over, that
//! velocity is also the surface's: a normal estimate off by ε moves the tip along n̂ at `v_t ε`
//! to stay on the surface, a slope or a curve under the path by more, and `K_dn` resists it
//! with a force error `K_dn v_t ε / Φ` — 0.3 N of a 1 N setpoint for a PUMA sliding at
//! 7 mm/s over a 1e5 N/m slope with the normal 1.4° off (the F/T's resolution at 0.2 N). What
//! the contact's dynamics need damped is the tip's motion into the surface, the penetration's
//! rate `λ̇/k̂`. The surface's part is the difference, slow by nature:
//! `ŝ = LPF(n̂·v + λ̇/k̂)`, and `K_dn` then damps `n̂·v − ŝ`. At the contact's own frequency
//! (tens of Hz on a stiff surface) the low-pass leaves `n̂·v` as it was.

/// The low-pass time constant of the surface's motion, s: well below the contact's frequency
/// on a stiff surface (150–250 rad/s at 1e5 N/m), and the F/T's noise through `λ̇/k̂` on a soft
/// one (6 mN over 50 ms at 1e3 N/m: 0.1 mm/s) stays small.
pub const SURFACE_MOTION_TIME_S: f64 = 0.05;

/// The largest slope of the surface under the tip against the tangent plane of n̂ that ŝ may
/// show, `|ŝ| ≤ SLOPE_MAX v_t` (tan 5.7°): a still surface moves under the tip only as the tip
/// slides over it, and a stiffness estimate far off (220 N/m on a 1e5 N/m surface, fitted in a
/// bounce) must not turn the penetration's rate into a surface motion the damping ignores.
pub const SLOPE_MAX: f64 = 0.1;

/// The stiffness at which half of ŝ is taken, N/m: `ŝ k̂/(k̂ + K_HALF)`. A real surface is
/// damped too, `λ = k p + b ṗ`, and `λ̇/k̂` then leads the penetration's rate by `b/k`: 0.3 ms
/// on a 1e5 N/m surface (b = 30 N·s/m), nothing at the contact's frequency, but 30 ms at
/// 1e3 N/m, where it fed the sinking's own dynamics back into the damping (path max 1.0 →
/// 2.0 mm at 17.5 N on a UR5). There the slow surface motion matters less: a soft contact's
/// `K_dn` is small.
pub const K_HALF: f64 = 1e4;

/// The share of ŝ taken on a surface of stiffness `k`, `k/(k + K_HALF)`.
fn weight(k: f64) -> f64 {
    k / (k + K_HALF)
}

/// The estimate's state: the low-passed normal velocity and λ (none out of contact or
/// without a stiffness estimate).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct SurfaceMotion {
    /// `LPF(n̂·v)`, m/s, and `LPF(λ)`, N, since the estimate started.
    filtered: Option<(f64, f64)>,
    /// `ŝ`, m/s, outward along n̂.
    motion: f64,
}

impl SurfaceMotion {
    /// Starts afresh (out of contact, or the force loop off).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// The surface's normal velocity under the tip, m/s outward:
    /// `ŝ = LPF(n̂·v) + d/dt LPF(λ) / k̂`, both low-passed alike over
    /// [`SURFACE_MOTION_TIME_S`] from the tick it started (which gives 0 and only takes λ), as
    /// if at rest then: their transients match, so a motion into the surface gives none. Zero
    /// without a stiffness estimate (`k`), which also starts it afresh. At most
    /// [`SLOPE_MAX`] × the tip's `tangential_speed` either way, and weighted by
    /// `k̂/(k̂ + K_HALF)` ([`K_HALF`]).
    pub fn update(
        &mut self,
        normal_velocity: f64,
        tangential_speed: f64,
        lambda: f64,
        k: Option<f64>,
        dt: f64,
    ) -> f64 {
        let Some(k) = k.filter(|k| *k > 0.0) else {
            self.reset();
            return 0.0;
        };
        let Some((v, l)) = self.filtered else {
            self.filtered = Some((0.0, lambda));
            self.motion = 0.0;
            return 0.0;
        };
        let a = (dt / (SURFACE_MOTION_TIME_S + dt)).clamp(0.0, 1.0);
        let (v_f, l_f) = (v + (normal_velocity - v) * a, l + (lambda - l) * a);
        self.filtered = Some((v_f, l_f));
        if dt > 0.0 {
            self.motion = v_f + (l_f - l) / (dt * k);
        }
        let bound = SLOPE_MAX * tangential_speed.abs();
        self.motion.clamp(-bound, bound) * weight(k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    #[test]
    fn a_tip_riding_a_surface_that_rises_under_it_shows_the_surface_s_motion() {
        // The tip slides over a plane tilted by ε against the estimate at v_t: it rises at
        // v_t ε with the penetration constant (λ steady).
        let (k, lambda, rise) = (1e5, 1.0, 7e-3 * 0.024);
        let mut s = SurfaceMotion::default();
        let mut last = 0.0;
        for _ in 0..1000 {
            last = s.update(rise, 7e-3, lambda, Some(k), DT);
        }
        assert!(
            (last - rise * weight(k)).abs() < 1e-6 * rise,
            "{last} vs {rise}"
        );
        assert!(weight(k) > 0.9);
    }

    #[test]
    fn a_tip_pressing_into_a_still_surface_shows_none() {
        // Sinking at 2 mm/s into 1e5 N/m, then an oscillation at 200 rad/s: the penetration
        // alone, the surface still (the tip's velocity over each tick, as λ's change is).
        let k = 1e5;
        let p = |t: f64| {
            if t < 0.5 {
                2e-3 * t
            } else {
                1e-3 + 2e-5 * (200.0 * (t - 0.5)).sin()
            }
        };
        let mut s = SurfaceMotion::default();
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let t = i as f64 * DT;
            let pd = (p(t) - p(t - DT)) / DT;
            worst = worst.max(s.update(-pd, 0.01, k * p(t), Some(k), DT).abs());
        }
        assert!(worst < 1e-9, "{worst} m/s");
    }

    #[test]
    fn the_contact_s_oscillation_is_left_to_the_damping_when_the_stiffness_is_off() {
        // k̂ 20 % low: the oscillation leaks into ŝ, but the low-pass keeps it a small part of
        // the tip's velocity at the contact's frequency.
        let (k, w, amp) = (1e5, 200.0, 2e-5);
        let mut s = SurfaceMotion::default();
        let mut worst: f64 = 0.0;
        for i in 0..2000 {
            let t = i as f64 * DT;
            let (p, pd) = (1e-4 + amp * (w * t).sin(), amp * w * (w * t).cos());
            let m = s.update(-pd, 0.01, k * p, Some(0.8 * k), DT);
            if t > 0.5 {
                worst = worst.max(m.abs());
            }
        }
        assert!(worst < 0.05 * amp * w, "{worst} of {}", amp * w);
    }

    #[test]
    fn a_stiffness_estimate_far_off_shows_no_more_than_the_slide_allows() {
        // k̂ 220 N/m on a 1e5 N/m surface, the tip sinking at 0.1 mm/s while sliding at
        // 5 mm/s: λ̇/k̂ reads 45 mm/s.
        let (k, v_t) = (1e5, 5e-3);
        let mut s = SurfaceMotion::default();
        let mut last = 0.0;
        for i in 0..200 {
            let p = 1e-4 * i as f64 * DT;
            last = s.update(-1e-4, v_t, k * p, Some(220.0), DT);
        }
        assert!(
            (last.abs() - SLOPE_MAX * v_t * weight(220.0)).abs() < 1e-12,
            "{last}"
        );
        // A still tip: a still surface under it.
        assert_eq!(s.update(-1e-4, 0.0, 0.0, Some(220.0), DT), 0.0);
    }

    #[test]
    fn without_a_stiffness_estimate_there_is_none_and_it_starts_afresh() {
        let mut s = SurfaceMotion::default();
        for _ in 0..100 {
            s.update(1e-3, 0.01, 5.0, Some(1e4), DT);
        }
        assert_eq!(s.update(1e-3, 0.01, 5.0, None, DT), 0.0);
        assert_eq!(s, SurfaceMotion::default());
        // The first tick after only takes λ; the next low-passes from rest.
        assert_eq!(s.update(1e-3, 0.01, 5.0, Some(1e4), DT), 0.0);
        let second = s.update(1e-3, 0.01, 5.0, Some(1e4), DT);
        let share = DT / (SURFACE_MOTION_TIME_S + DT) * weight(1e4);
        assert!((second - 1e-3 * share).abs() < 1e-12);
        assert_eq!(weight(1e4), 0.5);
    }
}
