//! The task state transitions of SPEC §3 and the camera-move recovery.

use super::patterns::{calibration_pattern, surface_pattern};
use super::*;

impl Controller {
    pub(super) fn enter(&mut self, state: TaskState, t: f64) {
        if state != self.state {
            self.end_probe();
        }
        self.state = state;
        self.state_since = t;
        self.lost_since = None;
    }

    /// State transitions of SPEC §3.
    pub(super) fn transitions(
        &mut self,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) {
        let lambda_d = self.params.force;
        let elapsed = t - self.state_since;
        match self.state {
            TaskState::Tare => {
                if elapsed >= self.params.tare_s {
                    self.sensing.finish_tare();
                    self.hold_position = tip.position;
                    if let Guidance::Vision(_) = &self.guidance {
                        self.start_free_space_pass(t, &tip.position);
                    } else {
                        self.enter(TaskState::Approach, t);
                    }
                }
            }
            TaskState::Calibrate => {
                if self.pattern_on_surface && self.contact_lost(t, tip, contact) {
                    // The on-surface pass is abandoned; the free-space estimate stays.
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        vision.set_collecting(false);
                    }
                    return;
                }
                if self.take_camera_move() {
                    if !self.pattern_on_surface {
                        self.start_free_space_pass(t, &tip.position);
                        return;
                    }
                    // The surface points are void; the pattern is traced on to its end, back
                    // at its start, where the recovery re-estimates the camera.
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        vision.set_collecting(false);
                    }
                }
                let done = self
                    .pattern
                    .as_ref()
                    .is_none_or(|m| elapsed >= m.duration() + 0.1);
                let moved = self.vision().is_some_and(VisionGuidance::camera_moved);
                if done && self.pattern_on_surface && moved {
                    self.enter_recovery(t, &tip.position);
                } else if done {
                    if let Guidance::Vision(vision) = &mut self.guidance {
                        if self.pattern_on_surface {
                            // A failed refinement keeps the free-space estimate.
                            let _ = vision.refine_calibration();
                            self.vision_position = tip.position;
                            self.vision_velocity = Vector3::zeros();
                            self.enter(TaskState::Track, t);
                        } else {
                            match vision.finish_calibration(&self.hold_position, &self.approach_dir)
                            {
                                Ok(_) => self.enter(TaskState::Approach, t),
                                Err(err) => self.fail(t, FailureReason::Vision(err)),
                            }
                        }
                    }
                }
            }
            TaskState::Approach | TaskState::Lost => {
                if self.state == TaskState::Approach && self.take_camera_move() {
                    // Back up to the start and calibrate again (moving away is always safe).
                    self.start_free_space_pass(t, &tip.position);
                    return;
                }
                if self.state == TaskState::Approach && contact.lambda > self.params.touch_force {
                    self.stiffness
                        .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                }
                let threshold =
                    (self.params.contact_fraction * lambda_d).max(self.params.touch_force);
                if contact.lambda > threshold {
                    self.ramp_from = contact.lambda;
                    self.integral = 0.0;
                    self.hold_position = tip.position;
                    self.enter(TaskState::Ramp, t);
                } else if self.state == TaskState::Lost && elapsed > self.params.lost_timeout_s {
                    self.fail(t, FailureReason::ContactNotRegained { after_s: elapsed });
                }
            }
            TaskState::Ramp | TaskState::Track | TaskState::Done => {
                if self.contact_lost(t, tip, contact) {
                    return;
                }
                if self.state != TaskState::Ramp {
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
                if self.state == TaskState::Ramp {
                    self.stiffness
                        .add(contact.lambda, &tip.velocity, &contact.normal, dt);
                    if elapsed >= self.params.ramp_s {
                        self.stiffness.finish();
                        self.vision_position = tip.position;
                        self.vision_velocity = Vector3::zeros();
                        match &mut self.guidance {
                            // The on-surface camera pass, once, before the first tracking.
                            Guidance::Vision(vision) if !self.pattern_on_surface => {
                                self.pattern_on_surface = true;
                                if vision.camera_moved() {
                                    // The free-space points are void: the pass is left out,
                                    // and tracking's move check recovers here at once.
                                    self.enter(TaskState::Track, t);
                                } else {
                                    self.pattern = Some(surface_pattern(
                                        &tip.position,
                                        &contact.normal,
                                        vision.params(),
                                    ));
                                    vision.resume_collecting();
                                    self.enter(TaskState::Calibrate, t);
                                }
                            }
                            _ => self.enter(TaskState::Track, t),
                        }
                    }
                }
                if self.state == TaskState::Track {
                    if let Guidance::KnownPath(path) = &self.guidance {
                        let mut cursor = self.path_cursor;
                        let sample = path.sample(self.track_elapsed, &mut cursor);
                        let end = path.markers()[path.markers().len() - 1];
                        let close = (tip.position.xy() - end).norm() < self.params.done_tolerance;
                        let settled =
                            self.track_elapsed > path.duration() + self.params.done_settle_s;
                        if sample.finished && (close || settled) {
                            self.enter(TaskState::Done, t);
                        }
                    } else if let Guidance::Vision(vision) = &self.guidance {
                        if vision.finished() {
                            self.hold_position = tip.position;
                            self.enter(TaskState::Done, t);
                        } else if vision.camera_moved() {
                            self.enter_recovery(t, &tip.position);
                        }
                    } else {
                        self.enter(TaskState::Done, t);
                    }
                }
            }
            TaskState::Hold => {
                if self.contact_lost(t, tip, contact) {
                    // The recovery starts again once contact is back and tracking resumes.
                    self.recovery_since = None;
                    return;
                }
                self.recover_from_camera_move(t, elapsed, tip, contact);
            }
            TaskState::Failed => {}
        }
    }

    /// The loss test of SPEC §3 on a state that presses on the surface: λ below the loss level
    /// for `lost_delay_s` → `Lost` (returns true). The level is below half the one that started
    /// force control, so that the first instants of a ramp begun there cannot read as a loss.
    pub(super) fn contact_lost(
        &mut self,
        t: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> bool {
        let lambda_d = self.params.force;
        let entry = (self.params.contact_fraction * lambda_d).max(self.params.touch_force);
        let lost_level = (self.params.lost_fraction * lambda_d).min(0.5 * entry);
        if contact.lambda >= lost_level {
            self.lost_since = None;
            return false;
        }
        let since = *self.lost_since.get_or_insert(t);
        if t - since <= self.params.lost_delay_s {
            return false;
        }
        self.hold_position = tip.position;
        self.enter(TaskState::Lost, t);
        true
    }

    /// Starts the free-space calibration pass (SPEC §4 (1)) from `from`, by way of its start
    /// `hold_position`: after the tare, and again after a camera move before contact (the
    /// points collected so far are void).
    pub(super) fn start_free_space_pass(&mut self, t: f64, from: &Vector3<f64>) {
        if let Guidance::Vision(vision) = &mut self.guidance {
            self.pattern = Some(calibration_pattern(
                from,
                &self.hold_position,
                &self.approach_dir,
                vision.params(),
            ));
            vision.set_collecting(true);
            self.enter(TaskState::Calibrate, t);
        }
    }

    /// Whether the camera moved since this was last asked (the move is then answered).
    pub(super) fn take_camera_move(&mut self) -> bool {
        match &mut self.guidance {
            Guidance::Vision(vision) => vision.take_move(),
            _ => false,
        }
    }

    /// Stops on the surface at `tip` to recover from a camera move (SPEC §4).
    pub(super) fn enter_recovery(&mut self, t: f64, tip: &Vector3<f64>) {
        self.take_camera_move();
        self.hold_position = *tip;
        self.recovery_since = None;
        self.enter(TaskState::Hold, t);
    }

    /// Whether tracking stands still because no frame has shown the markers for longer than a
    /// plan may age (SPEC §3 `Hold`, vision lost: the view blocked, frames missing): the plan
    /// has gone stale, the tool presses where it stopped, and the state is reported as `Hold`.
    pub(super) fn blind(&self, t: f64) -> bool {
        self.state == TaskState::Track && self.vision().is_some_and(|v| v.blind(t))
    }

    /// Hold after a camera move (SPEC §4): settle, then turn the tool about its tip while the
    /// tool marker's images are collected, re-estimate the camera and re-measure the markers,
    /// and resume tracking from where the tool stopped — on the surface throughout.
    pub(super) fn recover_from_camera_move(
        &mut self,
        t: f64,
        elapsed: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) {
        let Guidance::Vision(vision) = &mut self.guidance else {
            return;
        };
        match self.recovery_since {
            None if elapsed >= RECOVERY_SETTLE_S => {
                // A move while settling is answered by this (re)start.
                vision.take_move();
                let surface_point = tip.position + self.surface_offset;
                // The turns are planned on the model first: near the wrist singularity they
                // are made smaller, or refused before any joint limit trips.
                let joint_speed = self.params.safety.joint_speed;
                let planned =
                    RecoveryTurns::plan(&self.model, &mut self.plan_data, &self.q, joint_speed)
                        .and_then(|turns| {
                            vision.begin_recovery(&surface_point, &contact.normal)?;
                            Ok(turns)
                        });
                match planned {
                    Ok(turns) => {
                        self.recovery_turns = turns;
                        self.recovery_since = Some(t);
                    }
                    Err(err) => self.fail(t, FailureReason::Vision(err)),
                }
            }
            Some(since) if t - since >= RECOVERY_TURNS_S + 0.2 => {
                self.recovery_since = None;
                if vision.take_move() {
                    // The camera moved again during the turns: their points are void; settle
                    // and turn again.
                    self.state_since = t;
                    return;
                }
                match vision.finish_recovery() {
                    Ok(_) => {
                        self.vision_position = tip.position;
                        self.vision_velocity = Vector3::zeros();
                        self.enter(TaskState::Track, t);
                    }
                    Err(err) => self.fail(t, FailureReason::Vision(err)),
                }
            }
            _ => {}
        }
    }
}
