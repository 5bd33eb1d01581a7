//! Screening of the raw F/T readings for implausible samples (issue 7's fault catalogue: "one
//! sample with a spike on every axis is rejected as implausible").
//!
//! A reading that jumps from the last accepted one by more than the plausible change of one
//! tick is held back, and the last accepted reading is used in its place. The next reading
//! decides: back near the last accepted one, the held sample was a spike and is dropped; near
//! the held sample, the force really changed (a surface that jumped, contact lost) and the new
//! level is accepted — one tick late. A signal that keeps jumping is accepted after
//! `max_pending` ticks, so that a genuine but noisy change cannot be refused for ever.

use nalgebra::Vector6;

/// Thresholds of the screen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchGuardParams {
    /// Largest plausible change of a force axis in one tick, N.
    pub force_jump_n: f64,
    /// Largest plausible change of a torque axis in one tick, N·m.
    pub torque_jump_nm: f64,
    /// Ticks a jumping signal is held back at most.
    pub max_pending: u32,
}

impl Default for WrenchGuardParams {
    /// 1 N and 0.2 N·m per 1 ms tick: twenty times the sensor's noise σ, and five times the
    /// fastest physical change in the workcell (the tip meeting a 1e5 N/m surface at 2 mm/s
    /// changes the force by 0.2 N per tick); 2 ticks.
    fn default() -> Self {
        Self {
            force_jump_n: 1.0,
            torque_jump_nm: 0.2,
            max_pending: 2,
        }
    }
}

/// What the screen makes of one reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Screened {
    /// The reading is plausible: use it.
    Accepted(Vector6<f64>),
    /// The reading jumped: held back, use this (the last accepted reading) instead.
    Held(Vector6<f64>),
}

impl Screened {
    /// The reading to use this tick.
    pub fn reading(&self) -> &Vector6<f64> {
        match self {
            Screened::Accepted(w) | Screened::Held(w) => w,
        }
    }
}

/// The screen's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WrenchGuard {
    params: WrenchGuardParams,
    accepted: Option<Vector6<f64>>,
    pending: Option<Vector6<f64>>,
    pending_ticks: u32,
    rejected: u32,
}

impl WrenchGuard {
    /// A screen with no reading accepted yet (the first one is taken as it is).
    pub fn new(params: WrenchGuardParams) -> Self {
        Self {
            params,
            accepted: None,
            pending: None,
            pending_ticks: 0,
            rejected: 0,
        }
    }

    /// Readings rejected as spikes so far.
    pub fn rejected(&self) -> u32 {
        self.rejected
    }

    fn near(&self, a: &Vector6<f64>, b: &Vector6<f64>) -> bool {
        (0..6).all(|i| {
            let limit = if i < 3 {
                self.params.force_jump_n
            } else {
                self.params.torque_jump_nm
            };
            (a[i] - b[i]).abs() <= limit
        })
    }

    fn accept(&mut self, reading: &Vector6<f64>) -> Screened {
        self.accepted = Some(*reading);
        self.pending = None;
        self.pending_ticks = 0;
        Screened::Accepted(*reading)
    }

    /// Screens one (finite) reading.
    pub fn screen(&mut self, reading: &Vector6<f64>) -> Screened {
        let Some(accepted) = self.accepted else {
            return self.accept(reading);
        };
        if self.near(reading, &accepted) {
            if self.pending.is_some() {
                self.rejected += 1;
            }
            return self.accept(reading);
        }
        if let Some(pending) = self.pending {
            if self.near(reading, &pending) || self.pending_ticks >= self.params.max_pending {
                return self.accept(reading);
            }
        }
        self.pending = Some(*reading);
        self.pending_ticks += 1;
        Screened::Held(accepted)
    }
}

/// How long the F/T may stay silent (no new sample), and what then.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilenceParams {
    /// Up to this long the controller rides through on the model, s (50 ms).
    pub ride_through_s: f64,
    /// After this long the task stops, s (0.5 s); in between, the motion is paused.
    pub stop_after_s: f64,
}

impl Default for SilenceParams {
    fn default() -> Self {
        Self {
            ride_through_s: 0.05,
            stop_after_s: 0.5,
        }
    }
}

/// The F/T's availability this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Availability {
    /// A new sample arrived.
    Fresh,
    /// No sample for a short while: ride through on the model.
    RideThrough,
    /// No sample for longer than the ride-through: pause the motion.
    Pause,
    /// Silent for too long: stop the task. Holds the silent time, s.
    Silent(f64),
}

/// Tracks how long the F/T has been silent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilenceWatch {
    params: SilenceParams,
    missing_since: Option<f64>,
    dropouts: u32,
}

impl SilenceWatch {
    /// A watch that has seen every sample so far.
    pub fn new(params: SilenceParams) -> Self {
        Self {
            params,
            missing_since: None,
            dropouts: 0,
        }
    }

    /// Silent spells so far.
    pub fn dropouts(&self) -> u32 {
        self.dropouts
    }

    /// The availability at `t`, a sample having arrived (`fresh`) or not.
    pub fn update(&mut self, t: f64, fresh: bool) -> Availability {
        if fresh {
            self.missing_since = None;
            return Availability::Fresh;
        }
        let since = *self.missing_since.get_or_insert_with(|| {
            self.dropouts += 1;
            t
        });
        let silent = t - since;
        if silent >= self.params.stop_after_s {
            Availability::Silent(silent)
        } else if silent >= self.params.ride_through_s {
            Availability::Pause
        } else {
            Availability::RideThrough
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn silence_rides_through_then_pauses_then_stops_and_a_sample_resets_it() {
        let mut w = SilenceWatch::new(SilenceParams::default());
        assert_eq!(w.update(0.0, true), Availability::Fresh);
        assert_eq!(w.update(0.001, false), Availability::RideThrough);
        assert_eq!(w.update(0.050, false), Availability::RideThrough);
        assert_eq!(w.update(0.052, false), Availability::Pause);
        assert_eq!(w.update(0.500, false), Availability::Pause);
        assert!(matches!(
            w.update(0.502, false),
            Availability::Silent(s) if (s - 0.501).abs() < 1e-9
        ));
        assert_eq!(w.update(0.503, true), Availability::Fresh);
        assert_eq!(w.update(0.504, false), Availability::RideThrough);
        assert_eq!(w.dropouts(), 2);
    }

    fn w(fz: f64) -> Vector6<f64> {
        Vector6::new(0.1, -0.2, fz, 0.01, 0.0, 0.0)
    }

    #[test]
    fn a_one_sample_spike_on_every_axis_is_rejected() {
        let mut g = WrenchGuard::new(WrenchGuardParams::default());
        assert_eq!(g.screen(&w(2.0)), Screened::Accepted(w(2.0)));
        let spike = w(2.0) + Vector6::repeat(40.0);
        assert_eq!(g.screen(&spike), Screened::Held(w(2.0)));
        assert_eq!(g.screen(&w(2.01)), Screened::Accepted(w(2.01)));
        assert_eq!(g.rejected(), 1);
    }

    #[test]
    fn a_real_step_is_accepted_one_tick_late() {
        let mut g = WrenchGuard::new(WrenchGuardParams::default());
        g.screen(&w(-1.0));
        // The surface jumped towards the tool: +10 N that stays.
        assert_eq!(g.screen(&w(9.0)), Screened::Held(w(-1.0)));
        assert_eq!(g.screen(&w(9.05)), Screened::Accepted(w(9.05)));
        assert_eq!(g.screen(&w(9.1)), Screened::Accepted(w(9.1)));
        assert_eq!(g.rejected(), 0);
    }

    #[test]
    fn small_changes_and_noise_pass_untouched() {
        let mut g = WrenchGuard::new(WrenchGuardParams::default());
        for k in 0..1000 {
            let reading = w(2.0 + 0.2 * ((k as f64) * 0.7).sin() + 0.001 * k as f64);
            assert_eq!(g.screen(&reading), Screened::Accepted(reading));
        }
        assert_eq!(g.rejected(), 0);
    }

    #[test]
    fn a_signal_that_keeps_jumping_is_accepted_after_max_pending_ticks() {
        let mut g = WrenchGuard::new(WrenchGuardParams::default());
        g.screen(&w(0.0));
        assert!(matches!(g.screen(&w(5.0)), Screened::Held(_)));
        assert!(matches!(g.screen(&w(10.0)), Screened::Held(_)));
        assert_eq!(g.screen(&w(15.0)), Screened::Accepted(w(15.0)));
    }

    #[test]
    fn a_torque_spike_alone_is_caught() {
        let mut g = WrenchGuard::new(WrenchGuardParams::default());
        g.screen(&w(1.0));
        let mut spike = w(1.0);
        spike[4] += 0.5;
        assert_eq!(g.screen(&spike), Screened::Held(w(1.0)));
        assert_eq!(g.screen(&w(1.0)), Screened::Accepted(w(1.0)));
        assert_eq!(g.rejected(), 1);
    }
}
