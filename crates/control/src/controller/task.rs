//! The task's record: the state and what the states remember between ticks — when the state
//! began, the held pose, the ramp's start, the loss timer, the calibration pattern, the
//! camera-move recovery's turns, a pause while the F/T is silent, the safe stop and why the
//! task failed. The state machine ([`super::machine`]) decides; this is what it decides about.

use nalgebra::{Matrix3, Vector3};
use visforce_model::{JointVector, Model};

use super::camera_move::CameraMoveRecovery;
use super::ramp::RampPlan;
use super::{ControllerParams, FailureReason, TaskState};
use crate::safe_stop::SafeStop;
use crate::trajectory::PassMove;

/// The motion paused while the F/T is silent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SensorPause {
    pub since: f64,
    /// The tip when the pause began (held; tangentially only when pressing).
    pub position: Vector3<f64>,
    pub lambda_ref: f64,
    pub force_active: bool,
}

/// The share of its peak since the touch λ̂ must fall by for the surface to be pushing the
/// tool back ([`Task::touch_receding`]), and the least fall, N: above the 5 ms low-passed
/// force's noise (≈ 0.01 N).
pub(super) const TOUCH_RECEDE_FRACTION: f64 = 0.05;
pub(super) const TOUCH_RECEDE_MIN_N: f64 = 0.04;
/// The least rise above the touch force a bouncing touch shows, N: the force's noise about
/// the touch level rose 0.015 N within a tick and fell back, on a 1 kN/m surface pressed
/// on at 2 N/s (three soft envelope cases entered force control so, and failed).
pub(super) const TOUCH_RECEDE_MIN_RISE_N: f64 = 0.1;
/// The stiffness from which a touch can bounce the tool off before force control takes over,
/// N/m: the impact's peak `v √(k m)` at the approach's 2 mm/s and a 2.5 kg tool is 0.32 N at
/// 1e4 N/m, near the touch level. The force rises at `k v` when the tool presses on: the
/// touch must have risen at least this times the approach speed.
pub(super) const TOUCH_RECEDE_STIFFNESS: f64 = 1e4;

/// `Approach`: the touch so far — when λ̂ first rose above the touch force, s, its peak
/// since, N, and the time it took to rise there, s.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(super) struct Touch {
    since: Option<f64>,
    peak: f64,
    rise_s: f64,
}

/// The task's record.
#[derive(Debug, Clone)]
pub(super) struct Task {
    pub state: TaskState,
    /// When the state was entered (moved on by a pause), s.
    pub since: f64,
    pub failure: Option<FailureReason>,
    pub hold_position: Vector3<f64>,
    /// The tool's orientation at the first tick (SPEC §3's constant `R_d`).
    pub start_rotation: Matrix3<f64>,
    /// The ramp's plan, made when it began from the λ̂ of then.
    pub ramp: RampPlan,
    /// How long the ramp's slide has been held back so far, s ([`super::ramp::slide_rate`]): the ramp's
    /// plan runs on [`Task::ramp_time`].
    pub ramp_held_s: f64,
    /// The rate the ramp's slide ran at this tick (1 outside the slide).
    pub slide_rate: f64,
    /// When λ̂ first fell below the loss level (SPEC §3 `Lost`), if it is below.
    pub lost_since: Option<f64>,
    /// `Approach`: the touch so far ([`Task::touch_receding`]).
    pub touch: Touch,
    /// The calibration pattern of the current `Calibrate` (vision guidance), and whether it is
    /// the on-surface pass (SPEC §4 (2)) rather than the free-space one.
    pub pattern: Option<PassMove>,
    pub pattern_on_surface: bool,
    /// How far into `pattern` its reference is, s: the time since it began, but on the
    /// surface held back while the tip lags ([`super::patterns::pass_rate`]).
    pub pattern_clock: f64,
    /// The fraction of its speed the on-surface pass runs at for its turns, following
    /// [`super::patterns::turn_speed_limit`].
    pub pattern_turn_scale: f64,
    /// The contact offset `n̂·δ̂` of the last tick (tip to the undeformed surface).
    pub surface_offset: Vector3<f64>,
    /// The camera-move recovery under way, if any.
    pub recovery: CameraMoveRecovery,
    /// The motion paused while the F/T is silent.
    pub pause: Option<SensorPause>,
    /// The reaction to a fault, once the task has failed.
    pub safe_stop: Option<SafeStop>,
    /// The tip position of the last tick whose measurement was valid.
    pub last_tip: Option<Vector3<f64>>,
    /// A redundant arm's posture `q₀` (the first tick's configuration unless configured).
    pub posture_target: JointVector,
}

impl Task {
    pub fn new(model: &Model) -> Self {
        Self {
            state: TaskState::Tare,
            since: 0.0,
            failure: None,
            hold_position: Vector3::zeros(),
            start_rotation: Matrix3::identity(),
            ramp: RampPlan::direct(0.0, 0.0, 0.0),
            ramp_held_s: 0.0,
            slide_rate: 1.0,
            lost_since: None,
            touch: Touch::default(),
            pattern: None,
            pattern_on_surface: false,
            pattern_clock: 0.0,
            pattern_turn_scale: 1.0,
            surface_offset: Vector3::zeros(),
            recovery: CameraMoveRecovery::new(model),
            pause: None,
            safe_stop: None,
            last_tip: None,
            posture_target: JointVector::zeros(),
        }
    }

    /// The first tick with a valid measurement (a fault may have rejected earlier ones): the
    /// task holds where the tip is, with its orientation, from `t`.
    pub fn begin(&mut self, t: f64, tip: &Vector3<f64>, rotation: &Matrix3<f64>, q: JointVector) {
        self.hold_position = *tip;
        self.start_rotation = *rotation;
        self.since = t;
        self.posture_target = q;
    }

    /// Time in the current state, s.
    pub fn elapsed(&self, t: f64) -> f64 {
        t - self.since
    }

    /// How far into its plan the ramp is at `t`, s: the time in the state less the time its
    /// slide was held back.
    pub fn ramp_time(&self, t: f64) -> f64 {
        self.elapsed(t) - self.ramp_held_s
    }

    /// Whether the tool is on (or being pressed towards) the surface; before contact and
    /// after a failure, whether `lambda` (the last estimate) exceeds the touch force.
    pub fn pressing(&self, lambda: f64, touch_force: f64) -> bool {
        match self.state {
            TaskState::Ramp
            | TaskState::Track
            | TaskState::Done
            | TaskState::Hold
            | TaskState::Lost => true,
            TaskState::Calibrate => self.pattern_on_surface,
            TaskState::Tare | TaskState::Approach | TaskState::Failed => lambda > touch_force,
        }
    }

    /// Whether the contact force is real to the dead reckoning: the tool touches the surface.
    pub fn touching(&self) -> bool {
        matches!(
            self.state,
            TaskState::Ramp
                | TaskState::Track
                | TaskState::Done
                | TaskState::Lost
                | TaskState::Hold
        )
    }

    /// `Approach`: whether the surface, touched, pushes the tool back before force control
    /// took over — λ̂ fallen from its peak since the touch by [`TOUCH_RECEDE_FRACTION`] of
    /// it, at least [`TOUCH_RECEDE_MIN_N`] — after rising to that peak at `min_rate` N/s or
    /// faster, by [`TOUCH_RECEDE_MIN_RISE_N`] at least (the touch and the peak kept here; λ̂
    /// at `t`). Met at the approach speed, a
    /// 1e5 N/m surface stops the tool within 8 ms at 0.74 N, under the entry level of a large
    /// λ_d (1.3–1.8 N), and throws it off the surface 8 ms later (4 of the 400 envelope cases
    /// bounced so at the first touch). A soft one is pressed on with the force rising slowly:
    /// its dips (the tip sticking and slipping down a rough slope) are no bounce, and force
    /// control begun at one left the approach's stiffness fit with too few samples (k̂ 2.3 %
    /// low on a 1 kN/m slope at 12.6 N, the tip's sinking misjudged by 0.3 mm).
    pub fn touch_receding(&mut self, t: f64, lambda: f64, touch_force: f64, min_rate: f64) -> bool {
        if self.state != TaskState::Approach {
            return false;
        }
        let touch = &mut self.touch;
        if lambda > touch_force {
            let since = *touch.since.get_or_insert(t);
            if lambda > touch.peak {
                touch.peak = lambda;
                touch.rise_s = t - since;
            }
        }
        let margin = (TOUCH_RECEDE_FRACTION * touch.peak).max(TOUCH_RECEDE_MIN_N);
        let rise = touch.peak - touch_force;
        let fast = rise >= TOUCH_RECEDE_MIN_RISE_N && rise >= min_rate * touch.rise_s;
        fast && lambda < touch.peak - margin
    }

    /// The loss test of SPEC §3 on a state that presses on the surface: λ below the loss level
    /// for `lost_delay_s`. The level is below half the one that started force control, so
    /// that the first instants of a ramp begun there cannot read as a loss: the entry level,
    /// or the touch level through a ramp a bouncing touch started below it
    /// ([`Task::touch_receding`]; begun at 0.68 N with the true force falling to 0.15 N, a
    /// level of half the start read the bounce's trough as a loss and pulled the tool off).
    pub fn loss_test(&mut self, params: &ControllerParams, t: f64, lambda: f64) -> bool {
        let mut entry = params.entry_force();
        if self.state == TaskState::Ramp && self.ramp.from() < entry {
            entry = params.touch_force;
        }
        let lost_level = (params.lost_fraction * params.force).min(0.5 * entry);
        if lambda >= lost_level {
            self.lost_since = None;
            return false;
        }
        let since = *self.lost_since.get_or_insert(t);
        t - since > params.lost_delay_s
    }
}

#[cfg(test)]
mod tests {
    use visforce_model::puma560;

    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    #[test]
    fn the_loss_test_fires_after_the_delay_below_the_loss_level_only() {
        let p = params();
        let mut task = Task::new(&puma560());
        let low = 0.1 * p.lost_fraction * p.force;
        assert!(!task.loss_test(&p, 1.0, low));
        assert!(!task.loss_test(&p, 1.0 + 0.5 * p.lost_delay_s, low));
        assert!(task.loss_test(&p, 1.0 + 1.5 * p.lost_delay_s, low));
        // Back above the level, the timer starts afresh.
        assert!(!task.loss_test(&p, 2.0, p.force));
        assert_eq!(task.lost_since, None);
        assert!(!task.loss_test(&p, 2.0 + 1.5 * p.lost_delay_s, low));
    }

    #[test]
    fn a_ramp_begun_below_the_entry_level_is_no_loss_above_half_its_start() {
        let mut p = params();
        p.force = 18.0;
        let mut task = Task::new(&puma560());
        task.state = TaskState::Ramp;
        task.ramp = RampPlan::direct(0.55, p.force, 1.0);
        let entry = p.entry_force();
        assert!(entry > 1.0);
        // 0.8 N, under half the entry level, and 0.15 N: not lost while the ramp began at
        // 0.55 N; under half the touch level, lost.
        assert!(!task.loss_test(&p, 0.0, 0.8));
        assert!(!task.loss_test(&p, 1.0, 0.8));
        assert!(!task.loss_test(&p, 1.0, 0.15));
        assert!(!task.loss_test(&p, 1.1, 0.15));
        assert!(!task.loss_test(&p, 1.2, 0.4 * p.touch_force));
        assert!(task.loss_test(&p, 1.3, 0.4 * p.touch_force));
        // Tracking, the entry level's.
        task.state = TaskState::Track;
        task.lost_since = None;
        assert!(!task.loss_test(&p, 2.0, 0.8));
        assert!(task.loss_test(&p, 2.1, 0.8));
    }

    #[test]
    fn the_loss_level_stays_below_half_the_entry_level() {
        let mut p = params();
        p.lost_fraction = 0.9;
        let mut task = Task::new(&puma560());
        let entry = p.entry_force();
        assert!(!task.loss_test(&p, 0.0, 0.5 * entry));
        assert!(!task.loss_test(&p, 1.0, 0.5 * entry));
        task.loss_test(&p, 2.0, 0.49 * entry);
        assert!(task.loss_test(&p, 3.0, 0.49 * entry));
    }

    #[test]
    fn a_touch_recedes_once_a_fast_rise_falls_from_its_peak_and_only_before_force_control() {
        let p = params();
        let touch = p.touch_force;
        let fast = TOUCH_RECEDE_STIFFNESS * p.approach_speed;
        let mut task = Task::new(&puma560());
        task.state = TaskState::Approach;
        // Below the touch: no peak, never receding.
        assert!(!task.touch_receding(0.0, 0.2 * touch, touch, fast));
        // A stiff surface's touch: up 0.35 N in 5 ms (70 N/s), then falling.
        let mut t = 1.0;
        for lambda in [0.3, 0.45, 0.6, 0.65, 0.64, 0.625] {
            t += 1e-3;
            assert!(!task.touch_receding(t, lambda, touch, fast), "{lambda}");
        }
        assert_eq!(task.touch.peak, 0.65);
        assert!(task.touch_receding(t + 1e-3, 0.6, touch, fast));
        // The same fall after a slow rise (a soft surface sticking and slipping): no bounce.
        let mut soft = Task::new(&puma560());
        soft.state = TaskState::Approach;
        for k in 0..200 {
            let noise = if k % 2 == 0 { 0.015 } else { -0.015 };
            let lambda = 0.3 + 2e-3 * f64::from(k) + noise;
            let t = 1.0 + 1e-3 * f64::from(k);
            assert!(!soft.touch_receding(t, lambda, touch, fast), "tick {k}");
        }
        assert!(!soft.touch_receding(1.2, 0.3, touch, fast));
        // Noise about the touch level: up 0.015 N within a tick, then back: no bounce.
        let mut noisy = Task::new(&puma560());
        noisy.state = TaskState::Approach;
        for (k, lambda) in [0.249, 0.265, 0.26, 0.252, 0.2255].iter().enumerate() {
            let t = 1.0 + 1e-3 * k as f64;
            assert!(!noisy.touch_receding(t, *lambda, touch, fast), "{lambda}");
        }
        // Force control under way, or a search for a lost contact: the test is off.
        for state in [TaskState::Ramp, TaskState::Lost] {
            task.state = state;
            assert!(!task.touch_receding(t + 2e-3, 0.0, touch, fast));
        }
    }

    #[test]
    fn pressing_is_the_states_except_before_contact_and_after_a_failure() {
        let mut task = Task::new(&puma560());
        for (state, pressing) in [
            (TaskState::Ramp, true),
            (TaskState::Track, true),
            (TaskState::Done, true),
            (TaskState::Hold, true),
            (TaskState::Lost, true),
            (TaskState::Calibrate, false),
            (TaskState::Tare, false),
            (TaskState::Approach, false),
            (TaskState::Failed, false),
        ] {
            task.state = state;
            assert_eq!(task.pressing(0.1, 0.25), pressing, "{state:?}");
        }
        task.state = TaskState::Failed;
        assert!(
            task.pressing(1.0, 0.25),
            "a force above the touch level presses"
        );
        task.state = TaskState::Calibrate;
        task.pattern_on_surface = true;
        assert!(task.pressing(0.0, 0.25));
        task.state = TaskState::Lost;
        assert!(task.touching());
        task.state = TaskState::Approach;
        assert!(!task.touching());
    }

    #[test]
    fn the_first_tick_holds_the_tip_from_then() {
        let mut task = Task::new(&puma560());
        let tip = Vector3::new(0.6, 0.1, 0.2);
        let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        task.begin(4.0, &tip, &r, JointVector::repeat(0.2));
        assert_eq!(
            (task.hold_position, task.start_rotation, task.since),
            (tip, r, 4.0)
        );
        assert_eq!(task.elapsed(4.5), 0.5);
        assert_eq!(task.posture_target, JointVector::repeat(0.2));
    }
}
