//! The breakaway stage (an addition to SPEC (S.3), for surfaces with friction): a tip that
//! sticks while its reference has moved on is pushed harder until it slides. The tangential
//! loop alone pushes with at most `Λ K_p e_max` (the reference is held within
//! `max_position_error` of the tip: about 1–2 N on the PUMA), less than the static friction
//! `μ λ` of a rough surface pressed hard (12 N at μ = 0.6 and 20 N), so a stuck tip would stay
//! stuck. The push grows with the integral of the tangential position error while the tip
//! sticks and bleeds away once it slides, where the friction compensation takes over.

use nalgebra::Vector3;

/// The surface holds a stuck tip back when its tangential force against the tip's error is at
/// least this fraction of λ (a static friction of μ ≥ 0.02).
pub const HOLD_FRACTION: f64 = 0.02;

/// The breakaway's state: the tangential acceleration it adds, m/s².
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Breakaway {
    push: Vector3<f64>,
}

/// The breakaway's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BreakawayParams {
    /// How fast the push grows with the tangential position error while the tip sticks,
    /// (m/s²)/(m·s): 2000 adds 10 m/s² a second at the 5 mm the reference may lead the tip.
    pub gain: f64,
    /// Tangential position errors below this are a tip held where it is, m (no push).
    pub deadband_m: f64,
    /// The largest push, m/s².
    pub max_accel: f64,
    /// Time constant of the push's decay once the tip slides, s.
    pub bleed_s: f64,
}

impl Default for BreakawayParams {
    fn default() -> Self {
        Self {
            gain: 2000.0,
            deadband_m: 5e-4,
            max_accel: 30.0,
            bleed_s: 0.05,
        }
    }
}

impl Breakaway {
    /// One tick: `error` the position reference minus the tip (m), `n` the normal estimate,
    /// `force` the contact force on the tool (N), `sliding` how much the tip slides (0
    /// sticking, 1 sliding; `None`: not known this tick, the F/T silent, and the push held),
    /// `pressing` whether the force loop is on. The push grows only while the surface is seen
    /// holding the tip back (a tangential force against the error of at least
    /// [`HOLD_FRACTION`] of λ): a tip that stays behind for another reason is not pushed.
    /// Returns the tangential acceleration to add, m/s².
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        p: &BreakawayParams,
        error: &Vector3<f64>,
        n: &Vector3<f64>,
        force: &Vector3<f64>,
        sliding: Option<f64>,
        pressing: bool,
        dt: f64,
    ) -> Vector3<f64> {
        if !pressing || p.gain <= 0.0 {
            self.push = Vector3::zeros();
            return self.push;
        }
        let Some(sliding) = sliding else {
            return self.push;
        };
        let tangential = error - n * n.dot(error);
        let size = tangential.norm();
        let stuck = 1.0 - sliding.clamp(0.0, 1.0);
        let lambda = n.dot(force);
        let holding = -(force - n * lambda).dot(&tangential) / size.max(1e-12);
        if size > p.deadband_m && stuck > 0.0 && holding >= HOLD_FRACTION * lambda {
            let beyond = tangential * ((size - p.deadband_m) / size);
            self.push += beyond * (p.gain * stuck * dt);
        }
        if sliding > 0.0 {
            self.push *= (-sliding * dt / p.bleed_s.max(1e-6)).exp();
        }
        // Keep it in the tangent plane and within its bound.
        self.push -= n * n.dot(&self.push);
        let size = self.push.norm();
        if size > p.max_accel {
            self.push *= p.max_accel / size;
        }
        self.push
    }

    /// Forgets the push (a state change).
    pub fn reset(&mut self) {
        self.push = Vector3::zeros();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    /// 3 N pressing along +z, and static friction of 0.6 N holding the tip back against
    /// `error`'s tangential part.
    fn held(error: &Vector3<f64>) -> Vector3<f64> {
        let t = Vector3::new(error.x, error.y, 0.0).normalize();
        Vector3::z() * 3.0 - t * 0.6
    }

    #[test]
    fn a_stuck_tip_is_pushed_harder_along_its_error_until_the_bound() {
        let (p, n) = (BreakawayParams::default(), Vector3::z());
        let mut b = Breakaway::default();
        let error = Vector3::new(0.005, 0.0, 0.001);
        let mut push = Vector3::zeros();
        for _ in 0..1000 {
            push = b.update(&p, &error, &n, &held(&error), Some(0.0), true, DT);
        }
        // A second at 4.5 mm beyond the deadband: 2000 × 0.0045 = 9 m/s², along the error's
        // tangential part.
        assert!(
            (push.x - 9.0).abs() < 1e-9 && push.y == 0.0 && push.z == 0.0,
            "{push}"
        );
        for _ in 0..5000 {
            push = b.update(&p, &error, &n, &held(&error), Some(0.0), true, DT);
        }
        assert!((push.norm() - p.max_accel).abs() < 1e-9);
    }

    #[test]
    fn a_tip_held_where_it_is_or_sliding_is_not_pushed() {
        let (p, n) = (BreakawayParams::default(), Vector3::z());
        let mut b = Breakaway::default();
        let small = Vector3::new(4e-4, 0.0, 0.0);
        for _ in 0..1000 {
            assert_eq!(
                b.update(&p, &small, &n, &held(&small), Some(0.0), true, DT),
                Vector3::zeros()
            );
        }
        let large = Vector3::new(0.005, 0.0, 0.0);
        for _ in 0..1000 {
            assert_eq!(
                b.update(&p, &large, &n, &held(&large), Some(1.0), true, DT),
                Vector3::zeros()
            );
        }
    }

    #[test]
    fn once_the_tip_slides_the_push_bleeds_away_and_off_the_surface_it_is_gone() {
        let (p, n) = (BreakawayParams::default(), Vector3::z());
        let mut b = Breakaway::default();
        let error = Vector3::new(0.0, 0.005, 0.0);
        for _ in 0..500 {
            b.update(&p, &error, &n, &held(&error), Some(0.0), true, DT);
        }
        let stuck = b.push.norm();
        // Ten bleed time constants.
        for _ in 0..500 {
            b.update(&p, &error, &n, &held(&error), Some(1.0), true, DT);
        }
        assert!(b.push.norm() < 1e-4 * stuck);
        b.update(&p, &error, &n, &held(&error), Some(0.0), true, DT);
        assert!(b.push.norm() > 0.0);
        assert_eq!(
            b.update(&p, &error, &n, &held(&error), Some(0.0), false, DT),
            Vector3::zeros()
        );
    }

    #[test]
    fn while_the_sliding_is_not_known_the_push_holds() {
        let (p, n) = (BreakawayParams::default(), Vector3::z());
        let mut b = Breakaway::default();
        let error = Vector3::new(0.005, 0.0, 0.0);
        for _ in 0..100 {
            b.update(&p, &error, &n, &held(&error), Some(0.0), true, DT);
        }
        let kept = b.push;
        for _ in 0..100 {
            assert_eq!(
                b.update(&p, &error, &n, &held(&error), None, true, DT),
                kept
            );
        }
    }

    #[test]
    fn a_tip_behind_its_reference_that_the_surface_does_not_hold_is_not_pushed() {
        let (p, n) = (BreakawayParams::default(), Vector3::z());
        let mut b = Breakaway::default();
        let error = Vector3::new(0.005, 0.0, 0.0);
        let pressing_only = Vector3::z() * 3.0;
        for _ in 0..1000 {
            let push = b.update(&p, &error, &n, &pressing_only, Some(0.0), true, DT);
            assert_eq!(push, Vector3::zeros());
        }
    }
}
