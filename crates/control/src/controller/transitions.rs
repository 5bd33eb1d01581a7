//! The task state transitions of SPEC §3: the events the state machine ([`machine`]) sees,
//! and the actions it asks for, carried out.

use super::camera_move::TurnsStart;
use super::events::{Action, EstimateEvent, Events, GuidanceKind};
use super::machine;
use super::patterns::{calibration_pattern, pattern_traced, surface_pattern};
use super::ramp::RampPlan;
use super::task::TOUCH_RECEDE_STIFFNESS;
use super::{Controller, FailureReason, TaskState};
use crate::chatter::CHATTER_STIFFER;
use crate::force::ContactEstimate;
use crate::guidance::DoneCriteria;
use crate::law::TipState;
use crate::probe::ProbeEvent;
use crate::trajectory::PassMove;
use visforce_vision::guidance::VisionAction;

impl Controller {
    pub(super) fn enter(&mut self, state: TaskState, t: f64) {
        let from = self.task.state;
        if state != from {
            self.end_probe();
            self.chatter.reset();
        }
        if state == TaskState::Approach && from != TaskState::Approach {
            // Whatever pushed on the tool before (a calibration move's jerk) was not the
            // surface: the first touch gives the normal afresh.
            self.contact.forget_normal(-self.approach_dir);
        }
        // Lost, the search presses along the last normal (SPEC §3); contact regained, the
        // readings give it again.
        if state == TaskState::Lost {
            self.contact.hold_normal(true);
            self.stiffness.forget();
        } else if from == TaskState::Lost {
            self.contact.hold_normal(false);
        }
        self.task.state = state;
        self.task.since = t;
        self.task.ramp_held_s = 0.0;
        self.task.slide_rate = 1.0;
        self.task.lost_since = None;
        self.task.touch = Default::default();
    }

    /// State transitions of SPEC §3: the tick's [`Events`], the pure [`machine::next`], and
    /// its actions carried out in order (a fallible one that fails stops the task there).
    pub(super) fn transitions(
        &mut self,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) {
        let events = self.events(t, tip, contact);
        let transition = machine::next(self.task.state, &events, &self.params);
        for action in transition.actions() {
            if let Err(reason) = self.act(action, t, dt, tip, contact) {
                self.fail(t, reason);
                return;
            }
        }
        if let Some(to) = transition.to {
            self.enter(to, t);
        }
    }

    /// What this tick observed, for the state machine.
    fn events(&mut self, t: f64, tip: &TipState, contact: &ContactEstimate) -> Events {
        let elapsed = self.task.elapsed(t);
        let contact_lost = Events::loss_evaluated(self.task.state, self.task.pattern_on_surface)
            && self.task.loss_test(&self.params, t, contact.lambda);
        let touch_receding = self.task.touch_receding(
            t,
            contact.lambda,
            self.params.touch_force,
            TOUCH_RECEDE_STIFFNESS * self.params.approach_speed,
        );
        let vision = self.camera.as_ref().map(|camera| camera.events(t));
        let criteria = DoneCriteria {
            tolerance: self.params.done_tolerance,
            settle_s: self.params.done_settle_s,
        };
        // The camera loop says when its path is done; any other guidance, itself.
        let finished = matches!(self.task.state, TaskState::Ramp | TaskState::Track)
            && vision.map_or_else(
                || self.guidance.finished(&tip.position, &criteria),
                |v| v.finished,
            );
        Events {
            t,
            elapsed,
            lambda: contact.lambda,
            ramp_duration: self.task.ramp.duration() + self.task.ramp_held_s,
            contact_lost,
            touch_receding,
            guidance: match vision {
                Some(_) => GuidanceKind::Vision,
                None => GuidanceKind::Path,
            },
            move_pending: vision.is_some_and(|v| v.move_pending),
            camera_moved: vision.is_some_and(|v| v.camera_moved),
            finished,
            pattern_done: self.task.pattern.as_ref().is_none_or(|m| {
                let on_surface = self.task.pattern_on_surface.then_some(&contact.normal);
                pattern_traced(m, self.task.pattern_clock, &tip.position, on_surface)
            }),
            on_surface_pass: self.task.pattern_on_surface,
            recovery_since: self.task.recovery.since(),
            estimate: vision.map_or(EstimateEvent::Idle, |v| v.estimate),
        }
    }

    /// Carries out one action of a transition.
    fn act(
        &mut self,
        action: &Action,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> Result<(), FailureReason> {
        match action {
            Action::FinishTare => self.contact.finish_tare(),
            // Out of the tare the arm holds where it started, not where it is: a model that is
            // off has sagged from there while its disturbance observer learned the error.
            Action::HoldAtTip if self.task.state == TaskState::Tare => {}
            Action::HoldAtTip => self.task.hold_position = tip.position,
            Action::RestartTracking => self.guidance.restart(&tip.position),
            Action::BeginRamp => {
                // A first touch slides to find the normal; after a loss it is known.
                // From the force as it is now, not as the 5 ms low-pass has it: rising at the
                // touch, λ̂ lags it (1.2 of 1.9 N on a PUMA at 1e5 N/m), and a ramp begun below
                // the contact's force backs the tool off a stiff surface.
                let raw = self.contact.predicted_force(contact).dot(&contact.normal);
                let from = contact.lambda.max(raw);
                let (to, ramp_s) = (self.params.force, self.params.ramp_s);
                self.task.ramp = if self.contact.slid() {
                    RampPlan::direct(from, to, ramp_s)
                } else {
                    RampPlan::with_slide(from, to, ramp_s, &self.params.ramp_slide, &contact.normal)
                };
                self.force_loop.reset();
                // The ramp holds the point of the approach line level with the tip: on a
                // frictionless slope the touch itself slides the tool down it by
                // `f tan θ / (Λ k_p)` (0.8 mm on a 20° slope with the Panda's light arm), which
                // the ramp then takes back.
                // (From a lost contact the tool came back along the normal, not the approach:
                // there the ramp holds the tip.)
                self.task.hold_position = if self.task.state == TaskState::Approach {
                    let start = self.task.hold_position;
                    let along = (tip.position - start).dot(&self.approach_dir);
                    start + self.approach_dir * along
                } else {
                    tip.position
                };
            }
            Action::FitStiffness
            | Action::FinishStiffness
            | Action::ProbeStiffness
            | Action::WatchChatter => {
                self.act_on_stiffness(action, t, dt, tip, contact);
            }
            Action::SkipSurfacePass => self.task.pattern_on_surface = true,
            Action::RestartRecovery => self.task.since = t,
            Action::ClearRecovery => self.task.recovery.clear(),
            Action::Fail(failure) => return Err((*failure).into()),
            _ => return self.act_on_vision(action, t, tip, contact),
        }
        Ok(())
    }

    /// A beating force takes the surface for stiffer than the estimate ([`crate::chatter`]):
    /// whether it beat this tick (the estimate then raised).
    fn watch_chatter(&mut self, t: f64, lambda: f64) -> bool {
        let beats = self.stiffness.is_final() && self.chatter.update(t, lambda, self.params.force);
        if beats {
            self.stiffness.stiffer(CHATTER_STIFFER);
        }
        beats
    }

    /// The stiffness fit's and probe's actions.
    fn act_on_stiffness(
        &mut self,
        action: &Action,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) {
        match action {
            // The travel from the measured positions; the slide that finds the normal moves
            // the tip without a sample (its force is the force loop's, not the surface's).
            Action::FitStiffness => {
                if self.task.ramp.sliding(self.task.ramp_time(t)) {
                    self.stiffness.slide(&tip.position, &contact.normal);
                } else {
                    self.stiffness
                        .press(contact.lambda, &tip.position, &contact.normal);
                }
            }
            Action::FinishStiffness => self.stiffness.finish(),
            Action::WatchChatter => {
                self.watch_chatter(t, contact.lambda);
            }
            Action::ProbeStiffness => {
                let lambda_d = self.params.force;
                if self.watch_chatter(t, contact.lambda) {
                    self.end_probe();
                    return;
                }
                match self.probe.update(t, (lambda_d - contact.lambda) / lambda_d) {
                    ProbeEvent::Start => self.stiffness.restart(),
                    ProbeEvent::Finish => self.stiffness.finish(),
                    ProbeEvent::None => {}
                }
                if self.probe.probing() {
                    self.stiffness
                        .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                }
            }
            _ => {}
        }
    }

    /// The camera loop's actions: the calibration passes, the estimate, the camera-move
    /// recovery (the task's part of them only, without a camera loop). What the loop cannot
    /// follow fails the task.
    fn act_on_vision(
        &mut self,
        action: &Action,
        t: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> Result<(), FailureReason> {
        match action {
            Action::EnterRecovery => {
                self.task.hold_position = tip.position;
                self.task.recovery.clear();
            }
            Action::StartSurfacePass => self.task.pattern_on_surface = true,
            _ => {}
        }
        let Some(camera) = self.camera.as_mut() else {
            return Ok(());
        };
        let order = match action {
            // The free-space pass (SPEC §4 (1)) from the tip, by way of its start: after the
            // tare, and again after a camera move before contact (the points so far void).
            Action::StartFreeSpacePass => {
                self.task.pattern_clock = 0.0;
                self.task.pattern = Some(PassMove::Waypoints(calibration_pattern(
                    &tip.position,
                    &self.task.hold_position,
                    &self.approach_dir,
                    camera.params(),
                )));
                VisionAction::StartCollecting
            }
            Action::StopCollecting => VisionAction::StopCollecting,
            Action::TakeMove | Action::EnterRecovery => VisionAction::TakeMove,
            Action::RequestEstimate(pass) => VisionAction::RequestEstimate { pass: *pass, t },
            Action::ConsumeEstimate => VisionAction::ConsumeEstimate,
            Action::FailEstimate => VisionAction::FailEstimate,
            Action::StartSurfacePass => {
                let surface_point = tip.position + self.task.surface_offset;
                let path = camera.path_start_on(&surface_point, &contact.normal);
                let pattern = surface_pattern(
                    &tip.position,
                    &contact.normal,
                    path.as_ref(),
                    camera.params(),
                );
                self.task.pattern_clock = 0.0;
                self.task.pattern_turn_scale = 1.0;
                self.task.pattern = Some(PassMove::Smooth(pattern));
                VisionAction::ResumeCollecting
            }
            // The recovery's tool turns, planned on the model first (SPEC §4, after a move).
            Action::BeginRecoveryTurns => {
                let start = TurnsStart {
                    t,
                    q: self.joints.q(),
                    joint_speed: self.params.safety.joint_speed,
                    surface_point: tip.position + self.task.surface_offset,
                    normal: contact.normal,
                };
                let recovery = &mut self.task.recovery;
                return recovery
                    .begin(&self.model, camera, &start)
                    .map_err(FailureReason::Vision);
            }
            _ => return Ok(()),
        };
        camera.act(order).map_err(FailureReason::Vision)
    }

    /// Whether tracking stands still because no frame has shown the markers for longer than a
    /// plan may age (SPEC §3 `Hold`, vision lost: the view blocked, frames missing): the plan
    /// has gone stale, the tool presses where it stopped, and the state is reported as `Hold`.
    pub(super) fn blind(&self, t: f64) -> bool {
        self.task.state == TaskState::Track
            && self.camera.as_ref().is_some_and(|c| c.events(t).blind)
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{
        at, camera_controller, controller, params, run, tip_at, touching,
    };
    use super::*;
    use crate::controller::events::MachineFailure;
    use nalgebra::Vector3;
    use visforce_vision::guidance::{CalibrationPass, EstimateEvent, VisionError};

    #[test]
    fn the_tare_ends_in_the_approach_without_a_camera() {
        let mut c = controller();
        let ticks = (params().tare_s / 1e-3) as u32 + 2;
        run(&mut c, 0, ticks, &Vector3::zeros());
        assert_eq!(c.state(), TaskState::Approach);
        assert!(c.contact.tared());
    }

    #[test]
    fn the_ramp_begins_on_the_approach_line_level_with_the_tip() {
        let mut c = controller();
        c.task.state = TaskState::Approach;
        c.task.hold_position = Vector3::new(0.6, 0.0, 0.2);
        c.approach_dir = -Vector3::z();
        // The touch slid the tip 1 mm sideways and 5 mm down.
        let tip = tip_at(Vector3::new(0.601, 0.0, 0.195));
        c.act(&Action::BeginRamp, 1.0, 1e-3, &tip, &touching(0.4))
            .unwrap();
        assert_eq!(c.task.ramp.force(0.0).0, 0.4);
        assert!((c.task.hold_position - Vector3::new(0.6, 0.0, 0.195)).norm() < 1e-15);
        // From a lost contact the ramp holds the tip.
        c.task.state = TaskState::Lost;
        c.act(&Action::BeginRamp, 2.0, 1e-3, &tip, &touching(0.4))
            .unwrap();
        assert_eq!(c.task.hold_position, tip.position);
    }

    #[test]
    fn entering_lost_holds_the_normal_and_a_failing_action_fails_the_task() {
        let mut c = controller();
        c.enter(TaskState::Lost, 1.0);
        assert_eq!((c.task.state, c.task.since), (TaskState::Lost, 1.0));
        let failure = MachineFailure::ContactNotRegained { after_s: 5.0 };
        let reason = FailureReason::ContactNotRegained { after_s: 5.0 };
        assert_eq!(
            c.act(
                &Action::Fail(failure),
                2.0,
                1e-3,
                &tip_at(Vector3::zeros()),
                &touching(0.0)
            ),
            Err(reason)
        );
    }

    #[test]
    fn a_lost_contact_is_found_by_the_loss_test_while_pressing() {
        let mut c = controller();
        run(&mut c, 0, 5, &Vector3::zeros());
        // Done presses too (holding the contact has no path: it is done at once).
        c.task.state = TaskState::Done;
        let tip = tip_at(Vector3::new(0.6, 0.0, 0.1));
        let delay = params().lost_delay_s;
        c.transitions(1.0, 1e-3, &tip, &touching(0.0));
        assert_eq!(c.task.state, TaskState::Done);
        c.transitions(1.0 + 2.0 * delay, 1e-3, &tip, &touching(0.0));
        assert_eq!(c.task.state, TaskState::Lost);
        assert_eq!(c.task.hold_position, tip.position);
    }

    #[test]
    fn vision_actions_without_a_camera_loop_do_nothing() {
        let mut c = controller();
        let tip = tip_at(Vector3::new(0.6, 0.0, 0.1));
        for action in [
            Action::StartFreeSpacePass,
            Action::StopCollecting,
            Action::TakeMove,
            Action::ConsumeEstimate,
            Action::FailEstimate,
            Action::StartSurfacePass,
            Action::BeginRecoveryTurns,
        ] {
            assert_eq!(c.act(&action, 1.0, 1e-3, &tip, &touching(1.0)), Ok(()));
        }
        assert!(c.task.pattern.is_none());
        assert!(c.task.recovery.since().is_none());
        assert!(!c.blind(1.0));
        c.step(&at(0, &Vector3::zeros())).unwrap();
    }

    #[test]
    fn with_a_camera_loop_the_passes_and_the_recovery_go_through_its_actions() {
        let mut c = camera_controller();
        run(&mut c, 0, 5, &Vector3::zeros());
        let tip = tip_at(Vector3::new(0.6, 0.0, 0.1));
        let contact = touching(1.0);
        let act = |c: &mut Controller, action: Action| c.act(&action, 1.0, 1e-3, &tip, &contact);
        // The free-space pass: a pattern to trace, the loop collecting.
        assert_eq!(act(&mut c, Action::StartFreeSpacePass), Ok(()));
        assert!(c.task.pattern.is_some() && !c.task.pattern_on_surface);
        // Its estimate requested at the tick's time: the loop reports it waiting.
        let request = Action::RequestEstimate(CalibrationPass::FreeSpace);
        assert_eq!(act(&mut c, request), Ok(()));
        let events = c.events(1.1, &tip, &contact);
        assert_eq!(events.guidance, GuidanceKind::Vision);
        assert_eq!(events.estimate, EstimateEvent::Waiting { since: 1.0 });
        assert!(c.estimate_request().is_some());
        assert_eq!(act(&mut c, Action::ConsumeEstimate), Ok(()));
        assert_eq!(c.events(1.2, &tip, &contact).estimate, EstimateEvent::Idle);
        // The on-surface pass keeps collecting with a pattern in the tangent plane.
        assert_eq!(act(&mut c, Action::StartSurfacePass), Ok(()));
        assert!(c.task.pattern_on_surface);
        // A recovery without a camera estimate cannot back-project the markers: the task
        // fails with the loop's reason, and no turns start.
        assert_eq!(
            act(&mut c, Action::BeginRecoveryTurns),
            Err(FailureReason::Vision(VisionError::NoEstimate))
        );
        assert!(c.task.recovery.since().is_none());
        // No frame has shown the markers: tracking would stand still, blind.
        c.task.state = TaskState::Track;
        assert!(c.blind(1.0));
    }
}
