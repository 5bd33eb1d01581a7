//! The camera-move recovery (SPEC §4) as the task runs it, in one place: in `Hold` the tool
//! settles, turns about its tip (the turns planned on the model, made smaller or refused near
//! the wrist singularity) while the camera loop collects the tool marker's images about the
//! contact, then the camera is estimated again and tracking resumes. What the camera loop
//! does meanwhile (the markers back-projected onto the tangent plane, the recovery's estimate)
//! is its own, behind [`VisionAction::BeginRecovery`]; the turns' planning is
//! [`RecoveryTurns`].

use nalgebra::{Matrix3, Vector3};
use visforce_model::{Data, JointVector, Model};
use visforce_vision::guidance::{
    CalibrationPass, EstimateEvent, VisionAction, VisionError, VisionGuidance,
};

use super::events::{Action, Events, Transition};
use super::{ControllerParams, TaskState};
use crate::recovery::{RecoveryTurns, RECOVERY_SETTLE_S, RECOVERY_TURNS_S};

/// How long after the turns' end the recovery asks for its estimate, s (the last frames of
/// the turns delivered).
pub const RECOVERY_FRAMES_S: f64 = 0.2;

/// The recovery under way: when its tool turns began, and the turns planned.
#[derive(Debug, Clone)]
pub(super) struct CameraMoveRecovery {
    since: Option<f64>,
    turns: RecoveryTurns,
    /// Scratch for planning the turns on the model.
    data: Data,
}

/// Where the recovery's turns are planned from and about: the arm's angles and joint-speed
/// limit, the tip's point of the undeformed surface and the normal there.
#[derive(Debug, Clone, Copy)]
pub(super) struct TurnsStart<'a> {
    pub t: f64,
    pub q: &'a JointVector,
    pub joint_speed: f64,
    pub surface_point: Vector3<f64>,
    pub normal: Vector3<f64>,
}

impl CameraMoveRecovery {
    pub fn new(model: &Model) -> Self {
        Self {
            since: None,
            turns: RecoveryTurns::FULL,
            data: Data::new(model),
        }
    }

    /// When the tool turns began, if they have.
    pub fn since(&self) -> Option<f64> {
        self.since
    }

    /// Forgets a recovery under way (another move, contact lost, tracking again).
    pub fn clear(&mut self) {
        self.since = None;
    }

    /// Plans the turns on `model` and starts them, the camera loop collecting about the
    /// contact; refused (nothing started) near the wrist singularity or when the camera loop
    /// cannot back-project the markers.
    pub fn begin(
        &mut self,
        model: &Model,
        camera: &mut VisionGuidance,
        at: &TurnsStart,
    ) -> Result<(), VisionError> {
        let turns = RecoveryTurns::plan(model, &mut self.data, at.q, at.joint_speed)?;
        camera.act(VisionAction::BeginRecovery {
            surface_point: at.surface_point,
            normal: at.normal,
        })?;
        self.turns = turns;
        self.since = Some(at.t);
        Ok(())
    }

    /// The tool's turn at `t`, to apply to the held orientation (`None` before the turns).
    pub fn rotation(&self, t: f64) -> Option<Matrix3<f64>> {
        self.since.map(|since| self.turns.rotation(t - since))
    }

    /// The transitions of `Hold` after a camera move: settle, turn, re-estimate (or turn
    /// again after another move), then track.
    pub fn next(tr: &mut Transition, ev: &Events, p: &ControllerParams) {
        match ev.recovery_since {
            None if ev.elapsed >= RECOVERY_SETTLE_S => {
                // A move while settling is answered by this (re)start.
                tr.push(Action::TakeMove);
                tr.push(Action::BeginRecoveryTurns);
            }
            Some(since) if ev.t - since >= RECOVERY_TURNS_S + RECOVERY_FRAMES_S => {
                if ev.move_pending {
                    // The camera moved again during the turns (or while estimating): their
                    // points are void, settle and turn again.
                    tr.push(Action::ClearRecovery);
                    tr.push(Action::TakeMove);
                    tr.push(Action::RestartRecovery);
                    return;
                }
                match ev.estimate {
                    EstimateEvent::Idle => {
                        tr.push(Action::RequestEstimate(CalibrationPass::Recovery))
                    }
                    EstimateEvent::Waiting { since } => {
                        tr.wait_for_estimate(ev, p, CalibrationPass::Recovery, since)
                    }
                    EstimateEvent::Ready => {
                        tr.push(Action::ConsumeEstimate);
                        tr.push(Action::ClearRecovery);
                        tr.push(Action::RestartTracking);
                        tr.go(TaskState::Track);
                    }
                    EstimateEvent::Refused => tr.push(Action::FailEstimate),
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{model, pose};
    use super::*;
    use visforce_vision::guidance::VisionParams;

    #[test]
    fn without_turns_there_is_no_rotation_and_clearing_forgets_them() {
        let mut r = CameraMoveRecovery::new(&model());
        assert_eq!((r.since(), r.rotation(1.0)), (None, None));
        r.since = Some(2.0);
        // At the start of a leg the turn is nought.
        let at_start = r.rotation(2.0).expect("turning");
        assert!((at_start - Matrix3::identity()).norm() < 1e-12);
        let mid_leg = r.rotation(3.0).expect("turning");
        assert!((mid_leg - Matrix3::identity()).norm() > 0.1);
        r.clear();
        assert_eq!(r.rotation(3.0), None);
    }

    #[test]
    fn a_camera_loop_that_cannot_back_project_refuses_and_nothing_starts() {
        let m = model();
        let mut r = CameraMoveRecovery::new(&m);
        let mut camera = VisionGuidance::new(VisionParams::default()).expect("vision");
        let q = pose();
        let at = TurnsStart {
            t: 1.0,
            q: &q,
            joint_speed: 2.0,
            surface_point: Vector3::new(0.6, 0.0, 0.0),
            normal: Vector3::z(),
        };
        // No camera estimate yet: the markers cannot be back-projected.
        assert_eq!(r.begin(&m, &mut camera, &at), Err(VisionError::NoEstimate));
        assert_eq!(r.since(), None);
    }
}
