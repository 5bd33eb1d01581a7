//! The F/T input stage: whether a sample came this tick (the silence watch), the screen for
//! readings out of range or implausibly jumping, and the last good reading, which stands in for
//! a missing or refused one.

use nalgebra::Vector6;

use super::io::ft_limit;
use super::ControllerParams;
use crate::wrench_guard::{Availability, SilenceWatch, WrenchGuard};

/// One tick's F/T reading as the sensing uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ScreenedWrench {
    /// The reading to use: this tick's if it passed the screen, else the last good one.
    pub wrench: Vector6<f64>,
    pub availability: Availability,
}

impl ScreenedWrench {
    /// Whether a new sample arrived this tick.
    pub fn fresh(&self) -> bool {
        self.availability == Availability::Fresh
    }
}

/// The F/T input stage's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WrenchInput {
    silence: SilenceWatch,
    guard: WrenchGuard,
    /// The last reading that passed (zero before the first).
    last: Vector6<f64>,
}

impl WrenchInput {
    pub fn new(params: &ControllerParams) -> Self {
        Self {
            silence: SilenceWatch::new(params.ft_silence),
            guard: WrenchGuard::new(params.wrench_guard),
            last: Vector6::zeros(),
        }
    }

    /// The reading at `t` (`None`: no sample arrived): a finite reading within the sensor's
    /// range goes through the spike screen (a jump is held back a tick); anything else keeps
    /// the last good reading. The input stage has already refused a bad reading unless the
    /// task holds after a fault: then this is what keeps it out of the torque.
    #[inline]
    pub fn screen(
        &mut self,
        t: f64,
        reading: Option<&Vector6<f64>>,
        params: &ControllerParams,
    ) -> ScreenedWrench {
        let availability = self.silence.update(t, reading.is_some());
        let in_range = |w: &&Vector6<f64>| {
            w.iter()
                .enumerate()
                .all(|(i, v)| v.is_finite() && v.abs() < ft_limit(params, i))
        };
        if let Some(w) = reading.filter(in_range) {
            self.last = *self.guard.screen(w).reading();
        }
        ScreenedWrench {
            wrench: self.last,
            availability,
        }
    }

    /// The last reading that passed.
    #[cfg(test)]
    pub fn last(&self) -> &Vector6<f64> {
        &self.last
    }

    /// Readings rejected as spikes so far.
    pub fn spikes_rejected(&self) -> u32 {
        self.guard.rejected()
    }
}

#[cfg(test)]
mod tests {

    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    fn fz(v: f64) -> Vector6<f64> {
        Vector6::new(0.0, 0.0, v, 0.0, 0.0, 0.0)
    }

    #[test]
    fn a_good_reading_passes_and_a_bad_or_missing_one_keeps_the_last_good_one() {
        let p = params();
        let mut input = WrenchInput::new(&p);
        let first = input.screen(0.0, Some(&fz(-2.0)), &p);
        assert_eq!(first.wrench, fz(-2.0));
        assert!(first.fresh());
        for bad in [
            fz(f64::NAN),
            fz(p.ft_range_force),
            fz(-p.ft_range_force * 2.0),
        ] {
            let s = input.screen(0.001, Some(&bad), &p);
            assert_eq!(s.wrench, fz(-2.0), "{bad}");
            assert!(s.fresh(), "a sample came, even if it is refused");
        }
        let missing = input.screen(0.002, None, &p);
        assert_eq!(missing.wrench, fz(-2.0));
        assert_eq!(missing.availability, Availability::RideThrough);
        assert_eq!(input.last(), &fz(-2.0));
    }

    #[test]
    fn a_one_tick_spike_is_held_back_then_dropped_and_counted() {
        let p = params();
        let mut input = WrenchInput::new(&p);
        input.screen(0.0, Some(&fz(-2.0)), &p);
        let spike = input.screen(0.001, Some(&fz(30.0)), &p);
        assert_eq!(spike.wrench, fz(-2.0));
        let after = input.screen(0.002, Some(&fz(-2.1)), &p);
        assert_eq!(after.wrench, fz(-2.1));
        assert_eq!(input.spikes_rejected(), 1);
    }

    #[test]
    fn a_silent_sensor_pauses_then_stops_the_task() {
        let p = params();
        let mut input = WrenchInput::new(&p);
        input.screen(0.0, Some(&fz(0.0)), &p);
        let pause = p.ft_silence.ride_through_s;
        let stop = p.ft_silence.stop_after_s;
        assert_eq!(
            input.screen(0.001 + pause, None, &p).availability,
            Availability::RideThrough
        );
        assert_eq!(
            input.screen(0.001 + 2.0 * pause, None, &p).availability,
            Availability::Pause
        );
        assert!(matches!(
            input
                .screen(0.001 + stop + 2.0 * pause, None, &p)
                .availability,
            Availability::Silent(_)
        ));
    }
}
