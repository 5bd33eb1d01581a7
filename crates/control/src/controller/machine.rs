//! The task state machine of SPEC §3 as a pure function: from the state and what this tick
//! observed ([`Events`]) to the next state and what to do about it ([`Transition`]). The
//! controller computes the events, calls [`next`], and carries the actions out in order
//! (`transitions.rs`); everything that decides lives here, testable with synthetic events.

use super::camera_move::CameraMoveRecovery;
use super::events::{Action, EstimateEvent, Events, GuidanceKind, MachineFailure, Transition};
use super::{ControllerParams, TaskState};
use visforce_vision::guidance::CalibrationPass;

/// The transitions of SPEC §3 (and of SPEC §4's calibration passes and camera-move recovery).
pub fn next(state: TaskState, ev: &Events, p: &ControllerParams) -> Transition {
    let mut tr = Transition::stay();
    let vision = ev.guidance == GuidanceKind::Vision;
    match state {
        TaskState::Tare => {
            if ev.elapsed >= p.tare_s {
                tr.push(Action::FinishTare);
                tr.push(Action::HoldAtTip);
                if vision {
                    tr.push(Action::StartFreeSpacePass);
                    tr.go(TaskState::Calibrate);
                } else {
                    tr.go(TaskState::Approach);
                }
            }
        }
        TaskState::Calibrate => calibrate(&mut tr, ev, p),
        TaskState::Approach | TaskState::Lost => return approach(state, ev, p),
        TaskState::Ramp | TaskState::Track | TaskState::Done => return pressing(state, ev),
        TaskState::Hold => {
            if ev.contact_lost {
                // The recovery starts again once contact is back and tracking resumes.
                let mut tr = lost();
                tr.push(Action::ClearRecovery);
                return tr;
            }
            if vision {
                CameraMoveRecovery::next(&mut tr, ev, p);
            }
        }
        TaskState::Failed => {}
    }
    tr
}

/// `Approach` (SPEC §3: the guarded move until the touch) and `Lost` (pressing along the last
/// normal until contact is regained, or the timeout).
fn approach(state: TaskState, ev: &Events, p: &ControllerParams) -> Transition {
    let mut tr = Transition::stay();
    if state == TaskState::Approach && ev.move_pending {
        // Back up to the start and calibrate again (moving away is always safe).
        tr.push(Action::TakeMove);
        tr.push(Action::StartFreeSpacePass);
        tr.go(TaskState::Calibrate);
        return tr;
    }
    if state == TaskState::Approach && ev.lambda > p.touch_force {
        tr.push(Action::FitStiffness);
    }
    if ev.lambda > p.entry_force() || ev.touch_receding {
        tr.push(Action::BeginRamp);
        tr.go(TaskState::Ramp);
    } else if state == TaskState::Lost && ev.elapsed > p.lost_timeout_s {
        tr.push(Action::Fail(MachineFailure::ContactNotRegained {
            after_s: ev.elapsed,
        }));
    }
    tr
}

/// `Ramp`, `Track`, `Done`: pressing on the surface (SPEC §3), with the end of the ramp, the
/// stiffness fit and probe, tracking's end and its camera-move check.
fn pressing(state: TaskState, ev: &Events) -> Transition {
    let mut tr = Transition::stay();
    let vision = ev.guidance == GuidanceKind::Vision;
    if ev.contact_lost {
        return lost();
    }
    let mut now = state;
    if state == TaskState::Ramp {
        tr.push(Action::FitStiffness);
        if ev.elapsed >= ev.ramp_duration {
            tr.push(Action::FinishStiffness);
            tr.push(Action::RestartTracking);
            now = if !vision || ev.on_surface_pass {
                TaskState::Track
            } else if ev.camera_moved {
                // The free-space points are void: the pass is left out, and
                // tracking's move check recovers here at once.
                tr.push(Action::SkipSurfacePass);
                TaskState::Track
            } else {
                tr.push(Action::StartSurfacePass);
                TaskState::Calibrate
            };
            tr.go(now);
        }
    } else {
        tr.push(Action::ProbeStiffness);
    }
    // Tracking's end and its camera-move check (also on the tick the ramp ends).
    if now == TaskState::Track {
        match ev.guidance {
            GuidanceKind::Path if ev.finished => tr.go(TaskState::Done),
            GuidanceKind::Vision if ev.finished => {
                tr.push(Action::HoldAtTip);
                tr.go(TaskState::Done);
            }
            GuidanceKind::Vision if ev.camera_moved => {
                tr.push(Action::EnterRecovery);
                tr.go(TaskState::Hold);
            }
            _ => {}
        }
    }
    tr
}

/// The loss of SPEC §3: hold at the tip and press along the last normal.
fn lost() -> Transition {
    let mut tr = Transition::stay();
    tr.push(Action::HoldAtTip);
    tr.go(TaskState::Lost);
    tr
}

/// `Calibrate`: the free-space pass (SPEC §4 (1)) or the on-surface one (SPEC §4 (2)).
fn calibrate(tr: &mut Transition, ev: &Events, p: &ControllerParams) {
    if ev.on_surface_pass && ev.contact_lost {
        // The on-surface pass is abandoned; the free-space estimate stays.
        *tr = lost();
        tr.push(Action::StopCollecting);
        return;
    }
    if ev.on_surface_pass {
        tr.push(Action::WatchChatter);
    }
    if ev.move_pending {
        tr.push(Action::TakeMove);
        if !ev.on_surface_pass {
            tr.push(Action::StartFreeSpacePass);
            tr.go(TaskState::Calibrate);
            return;
        }
        // The surface points are void; the pattern is traced on to its end, back at its
        // start, where the recovery re-estimates the camera.
        tr.push(Action::StopCollecting);
    }
    if !ev.pattern_done || ev.guidance != GuidanceKind::Vision {
        return;
    }
    if ev.on_surface_pass && ev.camera_moved {
        tr.push(Action::EnterRecovery);
        tr.go(TaskState::Hold);
        return;
    }
    let pass = if ev.on_surface_pass {
        CalibrationPass::OnSurface
    } else {
        CalibrationPass::FreeSpace
    };
    match ev.estimate {
        EstimateEvent::Idle => tr.push(Action::RequestEstimate(pass)),
        EstimateEvent::Waiting { since } => tr.wait_for_estimate(ev, p, pass, since),
        // A refined estimate refused keeps the free-space one.
        EstimateEvent::Ready | EstimateEvent::Refused if ev.on_surface_pass => {
            tr.push(Action::ConsumeEstimate);
            tr.push(Action::RestartTracking);
            tr.go(TaskState::Track);
        }
        EstimateEvent::Ready => {
            tr.push(Action::ConsumeEstimate);
            tr.go(TaskState::Approach);
        }
        EstimateEvent::Refused => tr.push(Action::FailEstimate),
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::quiet_events;
    use super::*;
    use crate::recovery::{RECOVERY_SETTLE_S, RECOVERY_TURNS_S};
    use Action::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    fn ev(guidance: GuidanceKind) -> Events {
        quiet_events(10.0, guidance)
    }

    fn run(state: TaskState, ev: Events) -> (Option<TaskState>, Vec<Action>) {
        let tr = next(state, &ev, &params());
        (tr.to, tr.actions().cloned().collect())
    }

    const KNOWN: GuidanceKind = GuidanceKind::Path;
    const VISION: GuidanceKind = GuidanceKind::Vision;

    #[test]
    fn tare_waits_then_approaches_or_calibrates_with_the_camera() {
        let p = params();
        assert_eq!(run(TaskState::Tare, ev(KNOWN)), (None, vec![]));
        let done = Events {
            elapsed: p.tare_s,
            ..ev(KNOWN)
        };
        assert_eq!(
            run(TaskState::Tare, done),
            (Some(TaskState::Approach), vec![FinishTare, HoldAtTip])
        );
        assert_eq!(
            run(
                TaskState::Tare,
                Events {
                    guidance: VISION,
                    ..done
                }
            ),
            (
                Some(TaskState::Calibrate),
                vec![FinishTare, HoldAtTip, StartFreeSpacePass]
            )
        );
    }

    #[test]
    fn the_free_space_pass_requests_the_estimate_waits_for_it_and_approaches() {
        let p = params();
        let traced = Events {
            pattern_done: true,
            ..ev(VISION)
        };
        assert_eq!(run(TaskState::Calibrate, ev(VISION)), (None, vec![]));
        assert_eq!(
            run(TaskState::Calibrate, traced),
            (None, vec![RequestEstimate(CalibrationPass::FreeSpace)])
        );
        let waiting = Events {
            estimate: EstimateEvent::Waiting {
                since: traced.t - 0.5 * p.estimate_timeout_s,
            },
            ..traced
        };
        assert_eq!(run(TaskState::Calibrate, waiting), (None, vec![]));
        let late = Events {
            estimate: EstimateEvent::Waiting {
                since: traced.t - p.estimate_timeout_s - 0.1,
            },
            ..traced
        };
        match run(TaskState::Calibrate, late) {
            (None, actions) => assert!(matches!(
                actions[..],
                [Fail(MachineFailure::EstimateTimeout {
                    pass: CalibrationPass::FreeSpace,
                    ..
                })]
            )),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            run(
                TaskState::Calibrate,
                Events {
                    estimate: EstimateEvent::Ready,
                    ..traced
                }
            ),
            (Some(TaskState::Approach), vec![ConsumeEstimate])
        );
        assert_eq!(
            run(
                TaskState::Calibrate,
                Events {
                    estimate: EstimateEvent::Refused,
                    ..traced
                }
            ),
            (None, vec![FailEstimate])
        );
        // A move during it (or while its estimate is made) starts the pass again.
        let moved = Events {
            move_pending: true,
            ..waiting
        };
        assert_eq!(
            run(TaskState::Calibrate, moved),
            (
                Some(TaskState::Calibrate),
                vec![TakeMove, StartFreeSpacePass]
            )
        );
    }

    #[test]
    fn the_on_surface_pass_watches_for_a_beating_force_and_the_free_space_one_does_not() {
        let on_surface = Events {
            on_surface_pass: true,
            ..ev(VISION)
        };
        assert_eq!(
            run(TaskState::Calibrate, on_surface),
            (None, vec![WatchChatter])
        );
        assert_eq!(
            run(
                TaskState::Calibrate,
                Events {
                    pattern_done: true,
                    estimate: EstimateEvent::Ready,
                    ..on_surface
                }
            ),
            (
                Some(TaskState::Track),
                vec![WatchChatter, ConsumeEstimate, RestartTracking]
            )
        );
        // A loss ends the pass before any watch.
        assert_eq!(
            run(
                TaskState::Calibrate,
                Events {
                    contact_lost: true,
                    ..on_surface
                }
            ),
            (Some(TaskState::Lost), vec![HoldAtTip, StopCollecting])
        );
        assert_eq!(run(TaskState::Calibrate, ev(VISION)), (None, vec![]));
    }

    #[test]
    fn the_approach_fits_the_stiffness_from_the_touch_and_ramps_from_the_entry_level() {
        let p = params();
        let entry = (p.contact_fraction * p.force).max(p.touch_force);
        let touch = Events {
            lambda: p.touch_force + 1e-3,
            ..ev(KNOWN)
        };
        assert!(touch.lambda < entry);
        assert_eq!(run(TaskState::Approach, touch), (None, vec![FitStiffness]));
        assert_eq!(
            run(
                TaskState::Approach,
                Events {
                    lambda: entry + 1e-3,
                    ..ev(KNOWN)
                }
            ),
            (Some(TaskState::Ramp), vec![FitStiffness, BeginRamp])
        );
        // Touched and pushed back below the entry level: force control takes over now.
        assert_eq!(
            run(
                TaskState::Approach,
                Events {
                    touch_receding: true,
                    ..touch
                }
            ),
            (Some(TaskState::Ramp), vec![FitStiffness, BeginRamp])
        );
        // A camera move before contact: back to the free-space pass.
        assert_eq!(
            run(
                TaskState::Approach,
                Events {
                    move_pending: true,
                    lambda: entry + 1.0,
                    ..ev(VISION)
                }
            ),
            (
                Some(TaskState::Calibrate),
                vec![TakeMove, StartFreeSpacePass]
            )
        );
    }

    #[test]
    fn a_lost_contact_is_regained_or_fails_after_the_timeout() {
        let p = params();
        let entry = (p.contact_fraction * p.force).max(p.touch_force);
        assert_eq!(
            run(
                TaskState::Lost,
                Events {
                    lambda: entry + 1e-3,
                    ..ev(KNOWN)
                }
            ),
            (Some(TaskState::Ramp), vec![BeginRamp])
        );
        let late = Events {
            elapsed: p.lost_timeout_s + 0.1,
            ..ev(KNOWN)
        };
        assert_eq!(
            run(TaskState::Lost, late),
            (
                None,
                vec![Fail(MachineFailure::ContactNotRegained {
                    after_s: p.lost_timeout_s + 0.1
                })]
            )
        );
        // No move check while lost.
        assert_eq!(
            run(
                TaskState::Lost,
                Events {
                    move_pending: true,
                    ..ev(VISION)
                }
            ),
            (None, vec![])
        );
    }

    #[test]
    fn the_ramp_ends_in_tracking_or_the_surface_pass() {
        let p = params();
        let ramping = ev(KNOWN);
        assert_eq!(run(TaskState::Ramp, ramping), (None, vec![FitStiffness]));
        let ended = Events {
            elapsed: p.ramp_s,
            ..ramping
        };
        let end = vec![FitStiffness, FinishStiffness, RestartTracking];
        assert_eq!(
            run(TaskState::Ramp, ended),
            (Some(TaskState::Track), end.clone())
        );
        let vision = Events {
            guidance: VISION,
            ..ended
        };
        let mut pass = end.clone();
        pass.push(StartSurfacePass);
        assert_eq!(
            run(TaskState::Ramp, vision),
            (Some(TaskState::Calibrate), pass)
        );
        // After a move the pass is left out and the recovery starts on the same tick.
        let mut skip = end.clone();
        skip.extend([SkipSurfacePass, EnterRecovery]);
        assert_eq!(
            run(
                TaskState::Ramp,
                Events {
                    camera_moved: true,
                    ..vision
                }
            ),
            (Some(TaskState::Hold), skip)
        );
        // A later ramp (after a loss) goes straight back to tracking.
        assert_eq!(
            run(
                TaskState::Ramp,
                Events {
                    on_surface_pass: true,
                    ..vision
                }
            ),
            (Some(TaskState::Track), end.clone())
        );
        // A guidance finished at once (holding the contact) is done as soon as the ramp is.
        assert_eq!(
            run(
                TaskState::Ramp,
                Events {
                    finished: true,
                    ..ended
                }
            ),
            (Some(TaskState::Done), end)
        );
    }

    #[test]
    fn tracking_ends_at_the_path_end_or_recovers_from_a_camera_move() {
        assert_eq!(
            run(TaskState::Track, ev(KNOWN)),
            (None, vec![ProbeStiffness])
        );
        assert_eq!(
            run(
                TaskState::Track,
                Events {
                    finished: true,
                    ..ev(KNOWN)
                }
            ),
            (Some(TaskState::Done), vec![ProbeStiffness])
        );
        assert_eq!(
            run(
                TaskState::Track,
                Events {
                    finished: true,
                    camera_moved: true,
                    ..ev(VISION)
                }
            ),
            (Some(TaskState::Done), vec![ProbeStiffness, HoldAtTip])
        );
        assert_eq!(
            run(
                TaskState::Track,
                Events {
                    camera_moved: true,
                    ..ev(VISION)
                }
            ),
            (Some(TaskState::Hold), vec![ProbeStiffness, EnterRecovery])
        );
        // Done only watches the contact and the stiffness.
        assert_eq!(
            run(
                TaskState::Done,
                Events {
                    finished: true,
                    camera_moved: true,
                    ..ev(VISION)
                }
            ),
            (None, vec![ProbeStiffness])
        );
    }

    #[test]
    fn a_loss_while_pressing_is_lost_in_every_pressing_state() {
        for state in [TaskState::Ramp, TaskState::Track, TaskState::Done] {
            assert_eq!(
                run(
                    state,
                    Events {
                        contact_lost: true,
                        elapsed: 100.0,
                        finished: true,
                        ..ev(KNOWN)
                    }
                ),
                (Some(TaskState::Lost), vec![HoldAtTip]),
                "{state:?}"
            );
        }
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    contact_lost: true,
                    ..ev(VISION)
                }
            ),
            (Some(TaskState::Lost), vec![HoldAtTip, ClearRecovery])
        );
    }

    #[test]
    fn the_recovery_settles_turns_and_re_estimates_or_turns_again_after_another_move() {
        let hold = ev(VISION);
        assert_eq!(run(TaskState::Hold, hold), (None, vec![]));
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    elapsed: RECOVERY_SETTLE_S,
                    ..hold
                }
            ),
            (None, vec![TakeMove, BeginRecoveryTurns])
        );
        let turning = Events {
            recovery_since: Some(hold.t - 0.1),
            elapsed: 10.0,
            ..hold
        };
        assert_eq!(run(TaskState::Hold, turning), (None, vec![]));
        let turned = Events {
            recovery_since: Some(hold.t - RECOVERY_TURNS_S - 0.2),
            ..turning
        };
        assert_eq!(
            run(TaskState::Hold, turned),
            (None, vec![RequestEstimate(CalibrationPass::Recovery)])
        );
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    estimate: EstimateEvent::Ready,
                    ..turned
                }
            ),
            (
                Some(TaskState::Track),
                vec![ConsumeEstimate, ClearRecovery, RestartTracking]
            )
        );
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    estimate: EstimateEvent::Refused,
                    ..turned
                }
            ),
            (None, vec![FailEstimate])
        );
        let late = Events {
            estimate: EstimateEvent::Waiting {
                since: turned.t - params().estimate_timeout_s - 0.1,
            },
            ..turned
        };
        assert!(matches!(
            run(TaskState::Hold, late).1[..],
            [Fail(MachineFailure::EstimateTimeout {
                pass: CalibrationPass::Recovery,
                ..
            })]
        ));
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    move_pending: true,
                    ..turned
                }
            ),
            (None, vec![ClearRecovery, TakeMove, RestartRecovery])
        );
        // Without vision, Hold has nothing to recover.
        assert_eq!(
            run(
                TaskState::Hold,
                Events {
                    elapsed: 100.0,
                    ..ev(KNOWN)
                }
            ),
            (None, vec![])
        );
    }

    #[test]
    fn failed_is_final() {
        let everything = Events {
            elapsed: 1e3,
            lambda: 100.0,
            contact_lost: true,
            move_pending: true,
            camera_moved: true,
            finished: true,
            pattern_done: true,
            ..ev(VISION)
        };
        assert_eq!(run(TaskState::Failed, everything), (None, vec![]));
    }
}
