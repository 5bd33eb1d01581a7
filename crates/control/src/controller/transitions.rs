//! The task state transitions of SPEC §3: the events the state machine ([`machine`]) sees,
//! and the actions it asks for, carried out.

use super::machine::{self, Action, EstimateEvent, Events, GuidanceKind};
use super::patterns::{calibration_pattern, surface_pattern};
use super::*;
use crate::vision::estimate::EstimateStatus;

impl Controller {
    pub(super) fn enter(&mut self, state: TaskState, t: f64) {
        if state != self.state {
            self.end_probe();
        }
        if state == TaskState::Approach && self.state != TaskState::Approach {
            // Whatever pushed on the tool before (a calibration move's jerk) was not the
            // surface: the first touch gives the normal afresh.
            self.sensing.forget_normal(-self.approach_dir);
        }
        // Lost, the search presses along the last normal (SPEC §3); contact regained, the
        // readings give it again.
        if state == TaskState::Lost {
            self.sensing.hold_normal();
        } else if self.state == TaskState::Lost {
            self.sensing.release_normal();
        }
        self.state = state;
        self.state_since = t;
        self.lost_since = None;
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
        let transition = machine::next(self.state, &events, &self.params);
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
        let elapsed = t - self.state_since;
        let contact_lost = Events::loss_evaluated(self.state, self.pattern_on_surface)
            && self.loss_test(t, contact.lambda);
        let (guidance, move_pending, camera_moved) = match self.guidance.vision() {
            Some(v) => (GuidanceKind::Vision, v.move_pending(), v.camera_moved()),
            None => (GuidanceKind::Path, false, false),
        };
        let criteria = DoneCriteria {
            tolerance: self.params.done_tolerance,
            settle_s: self.params.done_settle_s,
        };
        let finished = matches!(self.state, TaskState::Ramp | TaskState::Track)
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
                .pattern
                .as_ref()
                .is_none_or(|m| elapsed >= m.duration() + 0.1),
            on_surface_pass: self.pattern_on_surface,
            recovery_since: self.recovery_since,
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
            Action::FinishTare => {
                self.sensing.finish_tare();
            }
            // Out of the tare the arm holds where it started, not where it is: a model that is
            // off has sagged from there while its disturbance observer learned the error.
            Action::HoldAtTip if self.state == TaskState::Tare => {}
            Action::HoldAtTip => self.hold_position = tip.position,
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
                self.hold_position = tip.position;
                self.recovery_since = None;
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
            Action::RestartTracking => self.guidance.restart(&tip.position),
            Action::BeginRamp => {
                self.ramp_from = contact.lambda;
                self.integral = 0.0;
                // The ramp holds the point of the approach line level with the tip: on a
                // frictionless slope the touch itself slides the tool down it by
                // `f tan θ / (Λ k_p)` (0.8 mm on a 20° slope with the Panda's light arm), which
                // the ramp then takes back.
                // (From a lost contact the tool came back along the normal, not the approach:
                // there the ramp holds the tip.)
                self.hold_position = if self.state == TaskState::Approach {
                    let start = self.hold_position;
                    let along = (tip.position - start).dot(&self.approach_dir);
                    start + self.approach_dir * along
                } else {
                    tip.position
                };
            }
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
            Action::StartSurfacePass => {
                self.pattern_on_surface = true;
                if let Some(vision) = self.guidance.vision_mut() {
                    self.pattern = Some(surface_pattern(
                        &tip.position,
                        &contact.normal,
                        vision.params(),
                    ));
                    vision.resume_collecting();
                }
            }
            Action::SkipSurfacePass => self.pattern_on_surface = true,
            Action::BeginRecoveryTurns => self.begin_recovery_turns(t, tip, contact)?,
            Action::RestartRecovery => self.state_since = t,
            Action::ClearRecovery => self.recovery_since = None,
            Action::Fail(reason) => return Err(reason.clone()),
        }
        Ok(())
    }

    /// The loss test of SPEC §3 on a state that presses on the surface: λ below the loss level
    /// for `lost_delay_s`. The level is below half the one that started force control, so
    /// that the first instants of a ramp begun there cannot read as a loss.
    fn loss_test(&mut self, t: f64, lambda: f64) -> bool {
        let lambda_d = self.params.force;
        let entry = (self.params.contact_fraction * lambda_d).max(self.params.touch_force);
        let lost_level = (self.params.lost_fraction * lambda_d).min(0.5 * entry);
        if lambda >= lost_level {
            self.lost_since = None;
            return false;
        }
        let since = *self.lost_since.get_or_insert(t);
        t - since > self.params.lost_delay_s
    }

    /// Plans the free-space calibration pass (SPEC §4 (1)) from `from`, by way of its start
    /// `hold_position`, and starts collecting: after the tare, and again after a camera move
    /// before contact (the points collected so far are void).
    fn start_free_space_pass(&mut self, from: &Vector3<f64>) {
        if let Some(vision) = self.guidance.vision_mut() {
            self.pattern = Some(calibration_pattern(
                from,
                &self.hold_position,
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
        self.state == TaskState::Track && self.vision().is_some_and(|v| v.blind(t))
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
        let surface_point = tip.position + self.surface_offset;
        let joint_speed = self.params.safety.joint_speed;
        let turns = RecoveryTurns::plan(&self.model, &mut self.plan_data, &self.q, joint_speed)
            .and_then(|turns| {
                vision.begin_recovery(&surface_point, &contact.normal)?;
                Ok(turns)
            })
            .map_err(FailureReason::Vision)?;
        self.recovery_turns = turns;
        self.recovery_since = Some(t);
        Ok(())
    }
}
