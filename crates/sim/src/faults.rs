//! The clock of injected faults (`[faults]`, issue 7): every fault time counts from the start
//! of the run, or from the controller's first entry into the state `faults.phase` names.

use visforce_control::TaskState;

use crate::scenario::FaultPhase;

/// When the faults' time origin is, once it is known.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultClock {
    phase: FaultPhase,
    origin: Option<f64>,
}

impl FaultClock {
    /// A clock counting from `phase` (from t = 0 for [`FaultPhase::Run`]).
    pub fn new(phase: FaultPhase) -> Self {
        Self {
            phase,
            origin: (phase == FaultPhase::Run).then_some(0.0),
        }
    }

    /// The origin, once the phase has been entered.
    pub fn origin(&self) -> Option<f64> {
        self.origin
    }

    /// Sees the controller's (reported) state at `t`; the first entry into the phase's state
    /// sets the origin.
    pub fn observe(&mut self, t: f64, state: TaskState) {
        if self.origin.is_none() && Self::state_of(self.phase) == Some(state) {
            self.origin = Some(t);
        }
    }

    fn state_of(phase: FaultPhase) -> Option<TaskState> {
        Some(match phase {
            FaultPhase::Run => return None,
            FaultPhase::Tare => TaskState::Tare,
            FaultPhase::Calibrate => TaskState::Calibrate,
            FaultPhase::Approach => TaskState::Approach,
            FaultPhase::Ramp => TaskState::Ramp,
            FaultPhase::Track => TaskState::Track,
            FaultPhase::Hold => TaskState::Hold,
            FaultPhase::Lost => TaskState::Lost,
            FaultPhase::Done => TaskState::Done,
        })
    }

    /// The absolute time of an event `at_s` after the origin (`None` before the origin is known).
    pub fn time_of(&self, at_s: f64) -> Option<f64> {
        self.origin.map(|o| o + at_s)
    }

    /// Whether the event `at_s` after the origin has happened by `t`.
    pub fn reached(&self, t: f64, at_s: f64) -> bool {
        self.time_of(at_s).is_some_and(|at| t >= at - 1e-9)
    }

    /// Whether `t` lies in the window of `duration_s` starting `at_s` after the origin (empty
    /// for a zero duration).
    pub fn within(&self, t: f64, at_s: f64, duration_s: f64) -> bool {
        duration_s > 0.0
            && self
                .time_of(at_s)
                .is_some_and(|at| t >= at - 1e-9 && t < at + duration_s - 1e-9)
    }

    /// Whether `t` is the one control tick (of `dt`) at which the event `at_s` after the origin
    /// happens.
    pub fn is_tick_of(&self, t: f64, at_s: f64, dt: f64) -> bool {
        self.time_of(at_s)
            .is_some_and(|at| t >= at - 1e-9 && t < at + dt - 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_the_run_the_origin_is_zero() {
        let c = FaultClock::new(FaultPhase::Run);
        assert_eq!(c.origin(), Some(0.0));
        assert!(c.reached(2.0, 2.0) && !c.reached(1.999, 2.0));
        assert!(c.within(2.05, 2.0, 0.1) && !c.within(2.1, 2.0, 0.1));
        assert!(!c.within(2.0, 2.0, 0.0));
        assert!(c.is_tick_of(2.0, 2.0, 1e-3) && !c.is_tick_of(2.001, 2.0, 1e-3));
    }

    #[test]
    fn a_phase_counts_from_the_first_entry_into_its_state() {
        let mut c = FaultClock::new(FaultPhase::Track);
        c.observe(1.0, TaskState::Approach);
        assert_eq!(c.origin(), None);
        assert!(!c.reached(100.0, 0.0), "a fault before its phase");
        c.observe(12.5, TaskState::Track);
        c.observe(20.0, TaskState::Hold);
        c.observe(30.0, TaskState::Track);
        assert_eq!(c.origin(), Some(12.5));
        assert_eq!(c.time_of(3.0), Some(15.5));
    }
}
