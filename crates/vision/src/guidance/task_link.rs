//! The task's link to the camera loop (SPEC §4): at each tick the controller feeds it the
//! arm's [`Kinematics`], reads what the loop reports ([`VisionEvents`]) and tells it what the
//! task did ([`VisionAction`]). It reaches into the loop in no other way during a tick;
//! frames, the reference image and the estimate served off the tick come in between ticks.

use nalgebra::Matrix3;

use super::*;

/// Where the requested camera estimate stands: none requested, waiting since `since` (s), or
/// served: installed, or refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimateEvent {
    Idle,
    Waiting { since: f64 },
    Ready,
    Refused,
}

/// What the camera loop reports to the task at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionEvents {
    /// A camera move was detected and not yet answered ([`VisionAction::TakeMove`]).
    pub move_pending: bool,
    /// The camera moved and has not been recovered from.
    pub camera_moved: bool,
    /// Where the estimate requested off the tick stands.
    pub estimate: EstimateEvent,
    /// No frame delivered for longer than [`PLAN_MAX_AGE_S`] showed the markers.
    pub blind: bool,
    /// The tool point reached the last marker.
    pub finished: bool,
    /// The visual plan's velocity ([`VisionGuidance::velocity_at`]), m/s.
    pub planned_velocity: Vector3<f64>,
}

/// A tick's kinematics (base frame), paired later with the frames of their capture time:
/// the tip, and the flange's pose (the tool marker is `marker_in_flange` on it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    pub t: f64,
    pub tip: Vector3<f64>,
    pub flange_position: Vector3<f64>,
    pub flange_rotation: Matrix3<f64>,
}

/// What the task tells the camera loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum VisionAction {
    /// A calibration pass starts: the points collected so far are cleared.
    StartCollecting,
    StopCollecting,
    /// The on-surface pass goes on collecting beside the free-space pass's points.
    ResumeCollecting,
    /// The task answers a detected camera move.
    TakeMove,
    /// The estimate of `pass` is requested at `t` (collecting stops).
    RequestEstimate {
        pass: CalibrationPass,
        t: f64,
    },
    /// The served estimate's outcome is taken (or a request under way withdrawn).
    ConsumeEstimate,
    /// The refused estimate is answered: forgotten, and its reason returned as the error.
    FailEstimate,
    /// The camera-move recovery begins with the tool resting on the surface at
    /// `surface_point` (undeformed surface, base frame) with normal `normal`.
    BeginRecovery {
        surface_point: Vector3<f64>,
        normal: Vector3<f64>,
    },
}

impl VisionGuidance {
    /// What the loop reports at `t`.
    pub fn events(&self, t: f64) -> VisionEvents {
        VisionEvents {
            move_pending: self.move_pending,
            camera_moved: self.moved,
            estimate: match &self.estimate_state {
                EstimateState::Idle => EstimateEvent::Idle,
                EstimateState::Pending { since, .. } => EstimateEvent::Waiting { since: *since },
                EstimateState::Done(Ok(())) => EstimateEvent::Ready,
                EstimateState::Done(Err(_)) => EstimateEvent::Refused,
            },
            blind: self.blind(t),
            finished: self.finished,
            planned_velocity: self.velocity_at(t),
        }
    }

    /// Stores a tick's kinematics for pairing with frames.
    pub fn record(&mut self, k: &Kinematics) {
        let marker = k.flange_position + k.flange_rotation * self.params.marker_in_flange;
        self.record_kinematics(k.t, &k.tip, &marker);
    }

    /// Carries out what the task did; an action the loop cannot follow is the error (and
    /// [`VisionAction::FailEstimate`] returns the refused estimate's reason).
    pub fn act(&mut self, action: VisionAction) -> Result<(), VisionError> {
        match action {
            VisionAction::StartCollecting => self.set_collecting(true),
            VisionAction::StopCollecting => self.set_collecting(false),
            VisionAction::ResumeCollecting => self.resume_collecting(),
            VisionAction::TakeMove => self.move_pending = false,
            VisionAction::RequestEstimate { pass, t } => self.request_estimate(pass, t)?,
            VisionAction::ConsumeEstimate => self.clear_estimate(),
            VisionAction::FailEstimate => {
                let state = std::mem::replace(&mut self.estimate_state, EstimateState::Idle);
                self.clear_estimate();
                if let EstimateState::Done(Err(err)) = state {
                    return Err(err);
                }
            }
            VisionAction::BeginRecovery {
                surface_point,
                normal,
            } => self.begin_recovery(&surface_point, &normal)?,
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn vision() -> VisionGuidance {
        VisionGuidance::new(VisionParams::default()).expect("vision")
    }

    #[test]
    fn a_new_loop_reports_nothing_and_is_blind() {
        let v = vision();
        let e = v.events(1.0);
        assert!(!e.move_pending && !e.camera_moved && !e.finished);
        assert_eq!(e.estimate, EstimateEvent::Idle);
        assert_eq!(e.planned_velocity, Vector3::zeros());
        // No frame ever showed the markers.
        assert!(e.blind);
    }

    #[test]
    fn collecting_starts_stops_and_resumes_through_actions() {
        let mut v = vision();
        v.act(VisionAction::StartCollecting).unwrap();
        assert!(v.collecting);
        v.act(VisionAction::StopCollecting).unwrap();
        assert!(!v.collecting);
        v.act(VisionAction::ResumeCollecting).unwrap();
        assert!(v.collecting);
    }

    #[test]
    fn kinematics_place_the_marker_on_the_flange() {
        let mut v = vision();
        let rotation = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let flange = Vector3::new(0.5, 0.1, 0.4);
        let tip = Vector3::new(0.5, 0.1, 0.3);
        v.record(&Kinematics {
            t: 2.0,
            tip,
            flange_position: flange,
            flange_rotation: rotation,
        });
        let (t, got_tip, marker) = v.latest_kinematics().expect("recorded");
        assert_eq!((t, got_tip), (2.0, tip));
        let want = flange + rotation * v.params.marker_in_flange;
        assert!((marker - want).norm() < 1e-15);
    }

    #[test]
    fn an_estimate_request_waits_and_its_withdrawal_is_idle_again() {
        let mut v = vision();
        let pass = CalibrationPass::FreeSpace;
        v.act(VisionAction::RequestEstimate { pass, t: 3.0 })
            .unwrap();
        assert_eq!(
            v.events(3.1).estimate,
            EstimateEvent::Waiting { since: 3.0 }
        );
        let epoch = v.epoch;
        v.act(VisionAction::ConsumeEstimate).unwrap();
        assert_eq!(v.events(3.2).estimate, EstimateEvent::Idle);
        // The withdrawn request's result would be discarded.
        assert!(v.epoch > epoch);
    }

    #[test]
    fn a_refused_estimate_is_answered_with_its_reason_once() {
        let mut v = vision();
        let pass = CalibrationPass::FreeSpace;
        v.act(VisionAction::RequestEstimate { pass, t: 0.0 })
            .unwrap();
        let result = v.take_request().expect("request").solve();
        let refused = result.estimate.clone().expect_err("no points: refused");
        assert!(v.install_estimate(result, &Vector3::zeros(), &-Vector3::z()));
        assert_eq!(v.events(0.1).estimate, EstimateEvent::Refused);
        assert_eq!(v.act(VisionAction::FailEstimate), Err(refused));
        assert_eq!(v.events(0.2).estimate, EstimateEvent::Idle);
        assert_eq!(v.act(VisionAction::FailEstimate), Ok(()));
    }

    #[test]
    fn a_detected_move_stays_pending_until_taken() {
        let mut v = vision();
        v.move_pending = true;
        v.moved = true;
        assert!(v.events(0.0).move_pending);
        v.act(VisionAction::TakeMove).unwrap();
        let e = v.events(0.0);
        assert!(!e.move_pending && e.camera_moved);
    }

    #[test]
    fn a_recovery_without_an_estimate_is_refused() {
        let mut v = vision();
        let begin = VisionAction::BeginRecovery {
            surface_point: Vector3::zeros(),
            normal: Vector3::z(),
        };
        assert_eq!(v.act(begin), Err(VisionError::NoEstimate));
    }
}
