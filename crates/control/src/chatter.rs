//! A force loop shaking the tool on the surface (an addition to SPEC §3's gain schedule): the
//! gains are placed from the stiffness estimate, and one far too soft — a first ramp whose
//! slide shook the fit, 2.7 kN/m on a 1e5 N/m surface — places a proportional force gain
//! (`K_pf` up to 8, for the bandwidth a soft contact lacks) that makes the loop on the true,
//! stiff surface unstable: the force beats between 0 and 5 λ_d at 20 Hz, each beat a contact
//! loss too short for the loss test, until the excess force stops the run. A softer estimate
//! is never the cause of a stiffer surface's calm, so the watch answers a beating force by
//! taking the surface for [`CHATTER_STIFFER`] times stiffer: the gains fall, and again if
//! the beating goes on.

/// The force beats when λ̂ falls below this share of λ_d…
pub const CHATTER_DIP_FRACTION: f64 = 0.5;
/// …this many times…
pub const CHATTER_DIPS: u32 = 3;
/// …within this long, s (a stable loop's transient after a change of the contact dips once).
pub const CHATTER_WINDOW_S: f64 = 0.5;
/// The factor the stiffness estimate is raised by when the force beats.
pub const CHATTER_STIFFER: f64 = 4.0;

/// Counts the force's dips below [`CHATTER_DIP_FRACTION`] of λ_d.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ChatterWatch {
    /// λ̂ was below the dip level last tick.
    below: bool,
    /// The dips in the current window, and when its first began, s.
    dips: u32,
    since: f64,
}

impl ChatterWatch {
    pub fn new() -> Self {
        Self::default()
    }

    /// Forgets the dips (force control left, or the stiffness just raised).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// One tick at `t` with force estimate `lambda` against `lambda_d`: whether the force
    /// beats (the watch then starts afresh). Non-finite inputs count as no dip.
    pub fn update(&mut self, t: f64, lambda: f64, lambda_d: f64) -> bool {
        let below = lambda < CHATTER_DIP_FRACTION * lambda_d;
        let dip = below && !self.below;
        self.below = below;
        if !dip {
            return false;
        }
        if self.dips == 0 || t - self.since > CHATTER_WINDOW_S {
            self.dips = 1;
            self.since = t;
            return false;
        }
        self.dips += 1;
        if self.dips >= CHATTER_DIPS {
            self.reset();
            self.below = below;
            return true;
        }
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The watch over a force `f(t)` sampled at 1 kHz for `seconds`: the times it fired.
    fn run(seconds: f64, f: impl Fn(f64) -> f64) -> Vec<f64> {
        let mut watch = ChatterWatch::new();
        let mut fired = Vec::new();
        for k in 0..(seconds * 1000.0) as usize {
            let t = k as f64 * 1e-3;
            if watch.update(t, f(t), 2.0) {
                fired.push(t);
            }
        }
        fired
    }

    #[test]
    fn a_force_beating_at_20_hz_fires_and_again_while_it_goes_on() {
        // 0 to 4 N about λ_d = 2 N, 20 Hz: a dip every 50 ms from 29 ms, the third at 0.13 s.
        let beat = |t: f64| 2.0 + 2.0 * (2.0 * std::f64::consts::PI * 20.0 * t).sin() * 1.01;
        let fired = run(0.5, beat);
        assert!(fired.len() >= 3, "{fired:?}");
        assert!((fired[0] - 0.129).abs() < 0.005, "{fired:?}");
    }

    #[test]
    fn noise_a_single_dip_and_dips_far_apart_never_fire() {
        // ±0.3 N about 2 N: never below 1 N.
        let noisy = |t: f64| 2.0 + 0.3 * (t * 997.0).sin();
        assert!(run(2.0, noisy).is_empty());
        // One dip (a step off the surface and back).
        let step = |t: f64| if (0.5..0.6).contains(&t) { 0.2 } else { 2.0 };
        assert!(run(2.0, step).is_empty());
        // A dip every 0.3 s: two in a window at most.
        let slow = |t: f64| if (t % 0.3) < 0.02 { 0.5 } else { 2.0 };
        assert!(run(3.0, slow).is_empty());
        // Non-finite readings are no dips.
        let mut watch = ChatterWatch::new();
        for k in 0..10 {
            assert!(!watch.update(f64::from(k) * 1e-3, f64::NAN, 2.0));
        }
    }

    #[test]
    fn a_reset_forgets_the_dips() {
        let mut watch = ChatterWatch::new();
        let mut t = 0.0;
        for _ in 0..2 {
            watch.update(t, 0.1, 2.0);
            t += 0.01;
            watch.update(t, 2.0, 2.0);
            t += 0.01;
        }
        watch.reset();
        assert!(!watch.update(t, 0.1, 2.0));
        assert_eq!(watch.dips, 1);
    }
}
