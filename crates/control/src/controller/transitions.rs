//! The task state transitions of SPEC §3: the events the state machine ([`machine`]) sees,
//! and the actions it asks for, carried out.

use nalgebra::Vector3;

use super::machine::{self, Action, EstimateEvent, Events, GuidanceKind};
use super::patterns::{calibration_pattern, surface_pattern};
use super::{Controller, FailureReason, TaskState};
use crate::force::ContactEstimate;
use crate::guidance::DoneCriteria;
use crate::law::TipState;
use crate::probe::ProbeEvent;
use crate::recovery::RecoveryTurns;
use visforce_vision::estimate::EstimateStatus;
use visforce_vision::guidance::VisionGuidance;

impl Controller {
    pub(super) fn enter(&mut self, state: TaskState, t: f64) {
        let from = self.task.state;
        if state != from {
            self.end_probe();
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
        } else if from == TaskState::Lost {
            self.contact.hold_normal(false);
        }
        self.task.state = state;
        self.task.since = t;
        self.task.lost_since = None;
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
        let (guidance, move_pending, camera_moved) = match self.guidance.vision() {
            Some(v) => (GuidanceKind::Vision, v.move_pending(), v.camera_moved()),
            None => (GuidanceKind::Path, false, false),
        };
        let criteria = DoneCriteria {
            tolerance: self.params.done_tolerance,
            settle_s: self.params.done_settle_s,
        };
        let finished = matches!(self.task.state, TaskState::Ramp | TaskState::Track)
            && self.guidance.finished(&tip.position, &criteria);
        Events {
            t,
            elapsed,
            lambda: contact.lambda,
            contact_lost,
            guidance,
            move_pending,
            camera_moved,
            finished,
            pattern_done: self
                .task
                .pattern
                .as_ref()
                .is_none_or(|m| elapsed >= m.duration() + 0.1),
            on_surface_pass: self.task.pattern_on_surface,
            recovery_since: self.task.recovery_since,
            estimate: match self.guidance.vision().map(VisionGuidance::estimate_status) {
                None | Some(EstimateStatus::Idle) => EstimateEvent::Idle,
                Some(EstimateStatus::Waiting { since }) => EstimateEvent::Waiting { since },
                Some(EstimateStatus::Done(Ok(()))) => EstimateEvent::Ready,
                Some(EstimateStatus::Done(Err(_))) => EstimateEvent::Refused,
            },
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
                self.task.ramp_from = contact.lambda;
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
            Action::FitStiffness | Action::FinishStiffness | Action::ProbeStiffness => {
                self.act_on_stiffness(action, t, dt, tip, contact);
            }
            Action::SkipSurfacePass => self.task.pattern_on_surface = true,
            Action::RestartRecovery => self.task.since = t,
            Action::ClearRecovery => self.task.recovery_since = None,
            Action::Fail(reason) => return Err(reason.clone()),
            _ => return self.act_on_vision(action, t, tip, contact),
        }
        Ok(())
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
            Action::FitStiffness => {
                self.stiffness
                    .add(contact.lambda, &tip.velocity, &contact.normal, dt);
            }
            Action::FinishStiffness => self.stiffness.finish(),
            Action::ProbeStiffness => {
                let lambda_d = self.params.force;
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
    /// recovery (no-ops without a camera loop).
    fn act_on_vision(
        &mut self,
        action: &Action,
        t: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> Result<(), FailureReason> {
        match action {
            Action::StartFreeSpacePass => self.start_free_space_pass(&tip.position),
            Action::StopCollecting => {
                if let Some(vision) = self.guidance.vision_mut() {
                    vision.set_collecting(false);
                }
            }
            Action::TakeMove => {
                self.take_camera_move();
            }
            Action::EnterRecovery => {
                self.take_camera_move();
                self.task.hold_position = tip.position;
                self.task.recovery_since = None;
            }
            Action::RequestEstimate(pass) => {
                if let Some(vision) = self.guidance.vision_mut() {
                    vision
                        .request_estimate(*pass, t)
                        .map_err(FailureReason::Vision)?;
                }
            }
            Action::ConsumeEstimate => {
                if let Some(vision) = self.guidance.vision_mut() {
                    vision.clear_estimate();
                }
            }
            Action::FailEstimate => {
                if let Some(vision) = self.guidance.vision_mut() {
                    let status = vision.estimate_status();
                    vision.clear_estimate();
                    if let EstimateStatus::Done(Err(err)) = status {
                        return Err(FailureReason::Vision(err));
                    }
                }
            }
            Action::StartSurfacePass => {
                self.task.pattern_on_surface = true;
                if let Some(vision) = self.guidance.vision_mut() {
                    self.task.pattern = Some(surface_pattern(
                        &tip.position,
                        &contact.normal,
                        vision.params(),
                    ));
                    vision.resume_collecting();
                }
            }
            Action::BeginRecoveryTurns => self.begin_recovery_turns(t, tip, contact)?,
            _ => {}
        }
        Ok(())
    }

    /// Plans the free-space calibration pass (SPEC §4 (1)) from `from`, by way of its start
    /// `hold_position`, and starts collecting: after the tare, and again after a camera move
    /// before contact (the points collected so far are void).
    fn start_free_space_pass(&mut self, from: &Vector3<f64>) {
        if let Some(vision) = self.guidance.vision_mut() {
            self.task.pattern = Some(calibration_pattern(
                from,
                &self.task.hold_position,
                &self.approach_dir,
                vision.params(),
            ));
            vision.set_collecting(true);
        }
    }

    /// Whether the camera moved since this was last asked (the move is then answered).
    pub(super) fn take_camera_move(&mut self) -> bool {
        self.guidance.vision_mut().is_some_and(|v| v.take_move())
    }

    /// Whether tracking stands still because no frame has shown the markers for longer than a
    /// plan may age (SPEC §3 `Hold`, vision lost: the view blocked, frames missing): the plan
    /// has gone stale, the tool presses where it stopped, and the state is reported as `Hold`.
    pub(super) fn blind(&self, t: f64) -> bool {
        self.task.state == TaskState::Track && self.vision().is_some_and(|v| v.blind(t))
    }

    /// The recovery's tool turns (SPEC §4, after a camera move): planned on the model first,
    /// so that near the wrist singularity they are made smaller, or refused before any joint
    /// limit trips; the tool marker's images are collected about the tip's surface point.
    fn begin_recovery_turns(
        &mut self,
        t: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> Result<(), FailureReason> {
        let Some(vision) = self.guidance.vision_mut() else {
            return Ok(());
        };
        let surface_point = tip.position + self.task.surface_offset;
        let joint_speed = self.params.safety.joint_speed;
        let q = self.joints.q();
        let turns = RecoveryTurns::plan(&self.model, &mut self.task.plan_data, q, joint_speed)
            .and_then(|turns| {
                vision.begin_recovery(&surface_point, &contact.normal)?;
                Ok(turns)
            })
            .map_err(FailureReason::Vision)?;
        self.task.recovery_turns = turns;
        self.task.recovery_since = Some(t);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{at, controller, params, run};
    use super::*;

    fn tip_at(position: Vector3<f64>) -> TipState {
        TipState {
            position,
            rotation: nalgebra::Matrix3::identity(),
            velocity: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
        }
    }

    fn touching(lambda: f64) -> ContactEstimate {
        ContactEstimate {
            force: Vector3::z() * lambda,
            normal: Vector3::z(),
            normal_rate: Vector3::zeros(),
            lambda,
            moment_residual: 0.0,
        }
    }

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
        assert_eq!(c.task.ramp_from, 0.4);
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
        let reason = FailureReason::ContactNotRegained { after_s: 5.0 };
        assert_eq!(
            c.act(
                &Action::Fail(reason.clone()),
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
        assert!(c.task.recovery_since.is_none());
        assert!(!c.blind(1.0));
        c.step(&at(0, &Vector3::zeros())).unwrap();
    }
}
