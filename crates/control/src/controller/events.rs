//! The state machine's vocabulary (SPEC §3): what one tick observed ([`Events`]) and what a
//! transition asks the controller to do ([`Action`], in a [`Transition`]). The machine
//! ([`super::machine`]) and the camera-move recovery ([`super::camera_move`]) decide in these
//! terms; the controller computes the one and carries out the other (`transitions.rs`).

use super::{ControllerParams, FailureReason, TaskState};
use visforce_vision::guidance::CalibrationPass;
pub use visforce_vision::guidance::EstimateEvent;

/// What the machine needs to know of the guidance: whether it has a camera loop (SPEC §4's
/// calibration passes and camera-move recovery) or only a path to follow.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GuidanceKind {
    Path,
    Vision,
}

/// What one tick observed, for the transitions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Events {
    pub t: f64,
    /// Time in the current state, s.
    pub elapsed: f64,
    /// The contact force estimate λ̂, N.
    pub lambda: f64,
    /// `Ramp`: how long the whole ramp lasts, s.
    pub ramp_duration: f64,
    /// The loss test (SPEC §3) fired this tick; only evaluated where the task presses
    /// ([`Events::loss_evaluated`]).
    pub contact_lost: bool,
    /// `Approach`: the surface, touched, pushes the tool back before the force reached
    /// the entry level ([`super::task::Task::touch_receding`]).
    pub touch_receding: bool,
    pub guidance: GuidanceKind,
    /// Vision: a camera move was reported and not yet answered.
    pub move_pending: bool,
    /// Vision: the camera moved and has not been recovered from.
    pub camera_moved: bool,
    /// `Ramp`, `Track`: the guidance's path is complete ([`crate::guidance::Guidance::finished`]).
    pub finished: bool,
    /// `Calibrate`: the pattern is traced (or there is none), and whether it is the on-surface
    /// pass (SPEC §4 (2)) rather than the free-space one.
    pub pattern_done: bool,
    pub on_surface_pass: bool,
    /// `Hold`: when the recovery's tool turns began, if they have.
    pub recovery_since: Option<f64>,
    /// Vision: where the camera estimate requested off the tick stands.
    pub estimate: EstimateEvent,
}

impl Events {
    /// Whether the loss test runs in `state` (it keeps a timer: where it does not run, its
    /// result is ignored).
    pub fn loss_evaluated(state: TaskState, on_surface_pass: bool) -> bool {
        match state {
            TaskState::Calibrate => on_surface_pass,
            TaskState::Ramp | TaskState::Track | TaskState::Done | TaskState::Hold => true,
            _ => false,
        }
    }
}

/// A failure the machine decides itself (the stages report theirs): a few bytes, so that a
/// transition is a small copy with nothing to drop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MachineFailure {
    /// `Lost` for longer than `lost_timeout_s`.
    ContactNotRegained { after_s: f64 },
    /// The camera estimate of `pass` not served within `estimate_timeout_s`.
    EstimateTimeout { pass: CalibrationPass, after_s: f64 },
}

impl From<MachineFailure> for FailureReason {
    fn from(failure: MachineFailure) -> Self {
        match failure {
            MachineFailure::ContactNotRegained { after_s } => {
                FailureReason::ContactNotRegained { after_s }
            }
            MachineFailure::EstimateTimeout { pass, after_s } => {
                FailureReason::EstimateTimeout { pass, after_s }
            }
        }
    }
}

/// What the controller does, in order, for a transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Ends the tare (SPEC §3): the F/T bias is taken.
    FinishTare,
    /// The hold position becomes the tip's.
    HoldAtTip,
    /// Plans the free-space calibration pass from the tip to the hold position and starts
    /// collecting (with `to: Calibrate`).
    StartFreeSpacePass,
    /// The vision loop stops collecting calibration points.
    StopCollecting,
    /// The reported camera move is answered (taken).
    TakeMove,
    /// Stops on the surface to recover from a camera move: takes the move, holds at the tip,
    /// forgets any recovery under way (with `to: Hold`).
    EnterRecovery,
    /// Requests the camera estimate of a pass, to be made off the tick.
    RequestEstimate(CalibrationPass),
    /// The served estimate's outcome is taken (an on-surface refinement refused keeps the
    /// free-space estimate).
    ConsumeEstimate,
    /// The served estimate was refused: the task fails with its reason.
    FailEstimate,
    /// The guidance's tracking restarts at the tip ([`crate::guidance::Guidance::restart`]).
    RestartTracking,
    /// Force control begins: the ramp starts from λ̂, the integral is emptied, the hold
    /// position is the tip.
    BeginRamp,
    /// One tick of the contact stiffness fit.
    FitStiffness,
    /// The first ramp's stiffness fit is taken.
    FinishStiffness,
    /// The stiffness probe's watch (and its fit while it bumps).
    ProbeStiffness,
    /// The watch on a beating force alone ([`crate::chatter`]): the on-surface pass presses
    /// with the first ramp's gains, and no probe runs in it.
    WatchChatter,
    /// The on-surface pass begins: planned at the tip, collecting resumed (with `to:
    /// Calibrate`).
    StartSurfacePass,
    /// The on-surface pass is left out (a camera move voided the free-space points).
    SkipSurfacePass,
    /// Plans the recovery's tool turns and starts them (fails the task if refused).
    BeginRecoveryTurns,
    /// The camera moved again during the turns: settle and turn again.
    RestartRecovery,
    /// A recovery under way is forgotten (contact lost during it).
    ClearRecovery,
    /// The task fails.
    Fail(MachineFailure),
}

/// At most this many actions per transition.
pub const MAX_ACTIONS: usize = 6;

/// The next state (if it changes, or is entered again) and the actions, in order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    pub to: Option<TaskState>,
    actions: [Option<Action>; MAX_ACTIONS],
    len: usize,
}

impl Transition {
    pub fn stay() -> Self {
        Self {
            to: None,
            actions: Default::default(),
            len: 0,
        }
    }

    pub fn push(&mut self, action: Action) {
        debug_assert!(self.len < MAX_ACTIONS, "too many actions");
        if let Some(slot) = self.actions.get_mut(self.len) {
            *slot = Some(action);
            self.len += 1;
        }
    }

    pub fn go(&mut self, to: TaskState) {
        self.to = Some(to);
    }

    /// Waiting for the estimate of `pass` since `since`: past `estimate_timeout_s` the task
    /// fails.
    pub fn wait_for_estimate(
        &mut self,
        ev: &Events,
        p: &ControllerParams,
        pass: CalibrationPass,
        since: f64,
    ) {
        if ev.t - since > p.estimate_timeout_s {
            self.push(Action::Fail(MachineFailure::EstimateTimeout {
                pass,
                after_s: ev.t - since,
            }));
        }
    }

    /// The actions, in order.
    pub fn actions(&self) -> impl Iterator<Item = &Action> {
        self.actions[..self.len].iter().flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{params, quiet_events};
    use super::*;

    fn at(t: f64) -> Events {
        quiet_events(t, GuidanceKind::Vision)
    }

    #[test]
    fn a_transition_keeps_its_actions_in_order_and_its_target() {
        let mut tr = Transition::stay();
        assert_eq!((tr.to, tr.actions().count()), (None, 0));
        tr.push(Action::FinishTare);
        tr.push(Action::HoldAtTip);
        tr.go(TaskState::Approach);
        let actions: Vec<_> = tr.actions().cloned().collect();
        assert_eq!(actions, [Action::FinishTare, Action::HoldAtTip]);
        assert_eq!(tr.to, Some(TaskState::Approach));
    }

    #[test]
    fn waiting_for_an_estimate_fails_only_past_the_timeout() {
        let p = params();
        let pass = CalibrationPass::FreeSpace;
        let mut tr = Transition::stay();
        tr.wait_for_estimate(&at(1.0 + p.estimate_timeout_s), &p, pass, 1.0);
        assert_eq!(tr.actions().count(), 0);
        let late = 1.0 + p.estimate_timeout_s + 0.5;
        tr.wait_for_estimate(&at(late), &p, pass, 1.0);
        let actions: Vec<_> = tr.actions().cloned().collect();
        let Action::Fail(MachineFailure::EstimateTimeout { pass: got, after_s }) = &actions[0]
        else {
            panic!("{actions:?}");
        };
        assert_eq!(*got, pass);
        assert!((after_s - (p.estimate_timeout_s + 0.5)).abs() < 1e-12);
    }

    #[test]
    fn the_loss_test_runs_where_the_task_presses() {
        use TaskState::*;
        for state in [Ramp, Track, Done, Hold] {
            assert!(Events::loss_evaluated(state, false), "{state:?}");
        }
        for state in [Tare, Approach, Lost, Failed] {
            assert!(!Events::loss_evaluated(state, true), "{state:?}");
        }
        assert!(Events::loss_evaluated(Calibrate, true));
        assert!(!Events::loss_evaluated(Calibrate, false));
    }
}
