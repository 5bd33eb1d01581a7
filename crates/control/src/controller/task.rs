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
    /// When λ̂ first fell below the loss level (SPEC §3 `Lost`), if it is below.
    pub lost_since: Option<f64>,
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
            lost_since: None,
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

    /// The loss test of SPEC §3 on a state that presses on the surface: λ below the loss level
    /// for `lost_delay_s`. The level is below half the one that started force control, so that
    /// the first instants of a ramp begun there cannot read as a loss.
    pub fn loss_test(&mut self, params: &ControllerParams, t: f64, lambda: f64) -> bool {
        let entry = params.entry_force();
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
