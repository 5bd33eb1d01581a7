//! The clock of injected faults (`[faults]`, issue 7): every fault time counts from the start
//! of the run, or from the controller's first entry into the state `faults.phase` names.

use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use visforce_control::TaskState;
use visforce_model::JointVector;

use crate::scenario::{FaultPhase, FaultsConfig};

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

/// The plant- and sensor-side faults of `[faults]` (the camera's are in the camera rig).
#[derive(Debug, Clone)]
pub struct FaultInjector {
    config: FaultsConfig,
    /// The stuck joint's frozen reading, once frozen.
    stuck_value: Option<f64>,
    /// Timing faults: jitter and missed ticks, from their own seeded stream.
    timing: ChaCha8Rng,
}

/// The `[faults]` stream's seed offset (distinct from every other stream of the run).
const TIMING_STREAM: u64 = 0x7469_6d69_6e67;

impl FaultInjector {
    /// The injector of `config` for the run seeded `seed`.
    pub fn new(config: &FaultsConfig, seed: u64) -> Self {
        Self {
            config: config.clone(),
            stuck_value: None,
            timing: ChaCha8Rng::seed_from_u64(seed ^ TIMING_STREAM),
        }
    }

    /// The encoder readings at `t` after a one-tick glitch or a frozen joint.
    pub fn encoders(
        &mut self,
        clock: &FaultClock,
        t: f64,
        dt: f64,
        reading: &JointVector,
    ) -> JointVector {
        let c = &self.config;
        let mut q = *reading;
        if let Some(j) = joint_index(c.encoder_glitch_joint) {
            if c.encoder_glitch_rad != 0.0 && clock.is_tick_of(t, c.encoder_glitch_at_s, dt) {
                q[j] += c.encoder_glitch_rad;
            }
        }
        if let Some(j) = joint_index(c.encoder_stuck_joint) {
            if clock.reached(t, c.encoder_stuck_at_s) {
                q[j] = *self.stuck_value.get_or_insert(q[j]);
            }
        }
        q
    }

    /// The frozen joint (index from 0) and its frozen reading, once frozen.
    pub fn stuck(&self) -> Option<(usize, f64)> {
        joint_index(self.config.encoder_stuck_joint).zip(self.stuck_value)
    }

    /// Whether the F/T delivers a sample at `t` (not during a dropout).
    pub fn ft_delivers(&self, clock: &FaultClock, t: f64) -> bool {
        let c = &self.config;
        !clock.within(t, c.ft_dropout_at_s, c.ft_dropout_s)
    }

    /// The wrench added inside the F/T at `t`: the Fz drift `ṙ t` and, at the spike's tick,
    /// `spike_n` on every force axis.
    pub fn ft_offset(&self, clock: &FaultClock, t: f64, dt: f64) -> Vector6<f64> {
        let c = &self.config;
        let mut offset = Vector6::zeros();
        offset[2] = c.ft_drift_n_per_s * t;
        if c.ft_spike_n != 0.0 && clock.is_tick_of(t, c.ft_spike_at_s, dt) {
            for axis in 0..3 {
                offset[axis] += c.ft_spike_n;
            }
        }
        offset
    }

    /// The torques the actuators deliver: `tau` saturated at `torque_limit_scale` × `limits`
    /// (unchanged when the scale is 0).
    pub fn actuators(&self, tau: &JointVector, limits: &JointVector) -> JointVector {
        let scale = self.config.torque_limit_scale;
        if scale <= 0.0 {
            return *tau;
        }
        tau.zip_map(limits, |t, l| t.clamp(-scale * l, scale * l))
    }

    /// The surface stiffness factor at `t`: 1 before the step, then a smoothstep to
    /// `stiffness_factor` over `stiffness_ramp_s`.
    pub fn stiffness_factor(&self, clock: &FaultClock, t: f64) -> f64 {
        let c = &self.config;
        if c.stiffness_factor == 1.0 {
            return 1.0;
        }
        let Some(at) = clock.time_of(c.stiffness_step_at_s) else {
            return 1.0;
        };
        if t < at {
            return 1.0;
        }
        let x = if c.stiffness_ramp_s > 0.0 {
            ((t - at) / c.stiffness_ramp_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        1.0 + (c.stiffness_factor - 1.0) * x * x * (3.0 - 2.0 * x)
    }

    /// Draws the next tick's timing: how late it runs (uniform in `[0, tick_jitter_s]`) and
    /// whether it runs at all (`missed_tick_rate`). Draws nothing when both are off, so that a
    /// run without timing faults keeps its streams.
    pub fn next_tick(&mut self) -> (f64, bool) {
        let c = &self.config;
        let late = if c.tick_jitter_s > 0.0 {
            self.timing.random::<f64>() * c.tick_jitter_s
        } else {
            0.0
        };
        let runs = c.missed_tick_rate <= 0.0 || self.timing.random::<f64>() >= c.missed_tick_rate;
        (late, runs)
    }
}

/// A joint number 1–6 as an index; 0 (none) gives `None`.
fn joint_index(joint: u64) -> Option<usize> {
    (1..=6).contains(&joint).then(|| joint as usize - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn injector(set: impl FnOnce(&mut FaultsConfig)) -> FaultInjector {
        let mut c = FaultsConfig::default();
        set(&mut c);
        FaultInjector::new(&c, 7)
    }

    #[test]
    fn defaults_inject_nothing() {
        let mut f = injector(|_| {});
        let clock = FaultClock::new(FaultPhase::Run);
        let q = JointVector::repeat(0.3);
        for k in 0..100 {
            let t = k as f64 * 1e-3;
            assert_eq!(f.encoders(&clock, t, 1e-3, &q), q);
            assert!(f.ft_delivers(&clock, t));
            assert_eq!(f.ft_offset(&clock, t, 1e-3), Vector6::zeros());
            assert_eq!(f.stiffness_factor(&clock, t), 1.0);
            assert_eq!(f.next_tick(), (0.0, true));
        }
        let tau = JointVector::repeat(500.0);
        assert_eq!(f.actuators(&tau, &JointVector::repeat(10.0)), tau);
    }

    #[test]
    fn a_glitch_lasts_one_tick_and_a_stuck_joint_keeps_its_reading() {
        let mut f = injector(|c| {
            c.encoder_glitch_at_s = 1.0;
            c.encoder_glitch_joint = 2;
            c.encoder_glitch_rad = 0.05;
            c.encoder_stuck_at_s = 2.0;
            c.encoder_stuck_joint = 4;
        });
        let clock = FaultClock::new(FaultPhase::Run);
        let q = JointVector::repeat(0.1);
        assert_eq!(f.encoders(&clock, 0.999, 1e-3, &q)[1], 0.1);
        assert!((f.encoders(&clock, 1.0, 1e-3, &q)[1] - 0.15).abs() < 1e-12);
        assert_eq!(f.encoders(&clock, 1.001, 1e-3, &q)[1], 0.1);
        assert_eq!(f.stuck(), None);
        f.encoders(&clock, 2.0, 1e-3, &q);
        let moved = JointVector::repeat(0.2);
        assert_eq!(f.encoders(&clock, 2.5, 1e-3, &moved)[3], 0.1);
        assert_eq!(f.encoders(&clock, 2.5, 1e-3, &moved)[2], 0.2);
        assert_eq!(f.stuck(), Some((3, 0.1)));
    }

    #[test]
    fn dropout_spike_drift_saturation_and_stiffness() {
        let f = injector(|c| {
            c.ft_dropout_at_s = 1.0;
            c.ft_dropout_s = 0.04;
            c.ft_spike_at_s = 2.0;
            c.ft_spike_n = 30.0;
            c.ft_drift_n_per_s = 0.005;
            c.torque_limit_scale = 0.5;
            c.stiffness_step_at_s = 3.0;
            c.stiffness_factor = 4.0;
            c.stiffness_ramp_s = 0.5;
        });
        let clock = FaultClock::new(FaultPhase::Run);
        assert!(f.ft_delivers(&clock, 0.999) && !f.ft_delivers(&clock, 1.0));
        assert!(!f.ft_delivers(&clock, 1.039) && f.ft_delivers(&clock, 1.04));
        let spike = f.ft_offset(&clock, 2.0, 1e-3);
        assert_eq!(spike[0], 30.0);
        assert!((spike[2] - 30.01).abs() < 1e-12);
        assert_eq!(spike[3], 0.0);
        assert!((f.ft_offset(&clock, 2.001, 1e-3)[2] - 0.010005).abs() < 1e-12);
        let limits = JointVector::repeat(10.0);
        let tau = JointVector::from_column_slice(&[-20.0, 3.0, 6.0, 0.0, 4.9, -5.1, 0.0]);
        assert_eq!(
            f.actuators(&tau, &limits),
            JointVector::from_column_slice(&[-5.0, 3.0, 5.0, 0.0, 4.9, -5.0, 0.0])
        );
        assert_eq!(f.stiffness_factor(&clock, 2.9), 1.0);
        assert!((f.stiffness_factor(&clock, 3.25) - 2.5).abs() < 1e-12);
        assert_eq!(f.stiffness_factor(&clock, 3.6), 4.0);
    }

    #[test]
    fn timing_faults_are_seeded_and_within_their_bounds() {
        let draw = || {
            let mut f = injector(|c| {
                c.tick_jitter_s = 2e-4;
                c.missed_tick_rate = 0.05;
            });
            (0..20_000).map(|_| f.next_tick()).collect::<Vec<_>>()
        };
        let (a, b) = (draw(), draw());
        assert_eq!(a, b, "not seeded");
        assert!(a.iter().all(|(late, _)| (0.0..=2e-4).contains(late)));
        let missed = a.iter().filter(|(_, runs)| !runs).count() as f64 / a.len() as f64;
        assert!((missed - 0.05).abs() < 0.01, "{missed}");
    }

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
