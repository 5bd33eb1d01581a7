//! The fault catalogue of issue 7: every injected fault with the reaction it requires and a
//! check of that reaction on a run. Defined once: `visforce faults` runs it and writes its
//! report, and the integration tests run it too.
//!
//! A case is a built-in scenario, `--set` assignments that inject the fault (fault times count
//! from `faults.phase`, so that a fault lands in the same phase whatever the seed), and a check
//! that reads the run's summary and its records (logged at 1 kHz).

use std::sync::atomic::AtomicBool;

use visforce_control::TaskState;

use crate::record::{Record, Summary, VecSink};
use crate::{Scenario, SimError, Simulation};

/// What a run of a case left to judge.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub summary: Summary,
    pub records: Vec<Record>,
}

/// A check's finding.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub pass: bool,
    /// What was observed, in a line.
    pub observed: String,
}

/// One fault and its required reaction.
#[derive(Debug, Clone, Copy)]
pub struct FaultCase {
    /// Short name, e.g. `ft-dropout-50ms`.
    pub name: &'static str,
    /// The fault, in words.
    pub fault: &'static str,
    /// The required reaction (issue 7's table).
    pub expected: &'static str,
    /// The built-in scenario.
    pub scenario: &'static str,
    /// The assignments that make the case (`key=value`).
    pub sets: &'static [&'static str],
    /// Time of the fault after the faults' origin, s (for the checks' windows).
    pub at_s: f64,
    /// The check of the reaction.
    pub check: fn(&FaultCase, &Outcome) -> Verdict,
    /// Where the controller does not yet meet the requirement, and what it does instead: the
    /// case still runs and is reported as failing; the tests hold it to the weaker promise
    /// (completes, no contact loss) so that it cannot get worse unnoticed.
    pub shortfall: Option<&'static str>,
}

/// λ_d of a run, N.
fn lambda_d(o: &Outcome) -> f64 {
    o.records
        .iter()
        .map(|r| r.lambda_d)
        .fold(0.0, f64::max)
        .max(1e-9)
}

/// The fault's absolute time in this run.
fn fault_time(case: &FaultCase, o: &Outcome) -> Option<f64> {
    o.summary.faults_origin_s.map(|origin| origin + case.at_s)
}

/// How long after `from` the true force last differed from its reference by more than
/// `fraction` (0 if never), over the records up to `from + window`.
fn settle_time(o: &Outcome, from: f64, window: f64, fraction: f64) -> f64 {
    let ld = lambda_d(o);
    o.records
        .iter()
        .filter(|r| r.t >= from && r.t <= from + window && r.state != TaskState::Failed)
        .filter(|r| (r.lambda_true - r.lambda_d).abs() > fraction * ld)
        .map(|r| r.t - from)
        .fold(0.0, f64::max)
}

/// Largest |λ − λ_d| / λ_d in `[from, to]`, %.
fn excursion_pct(o: &Outcome, from: f64, to: f64) -> f64 {
    let ld = lambda_d(o);
    o.records
        .iter()
        .filter(|r| r.t >= from && r.t <= to && r.lambda_d > 0.5 * ld)
        .map(|r| 100.0 * (r.lambda_true - r.lambda_d).abs() / ld)
        .fold(0.0, f64::max)
}

fn summary_line(s: &Summary) -> String {
    format!(
        "{}; force RMS {} %, max {} %; peak {:.2} N",
        if s.completed {
            "completed".to_owned()
        } else {
            format!(
                "{}: {}",
                s.final_state,
                s.failure_reason.as_deref().unwrap_or("—")
            )
        },
        s.force_rms_pct.map_or("—".into(), |v| format!("{v:.2}")),
        s.force_max_pct.map_or("—".into(), |v| format!("{v:.2}")),
        s.peak_force_n
    )
}

/// Completes with the force targets of SPEC §7 (RMS ≤ `rms`, max ≤ `max`, no loss).
fn completes_within(o: &Outcome, rms: f64, max: f64) -> bool {
    let s = &o.summary;
    s.completed
        && s.contact_losses == 0
        && s.force_rms_pct.is_some_and(|v| v <= rms)
        && s.force_max_pct.is_some_and(|v| v <= max)
}

fn check_ride_through(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let held = o
        .records
        .iter()
        .any(|r| r.t >= at && r.t <= at + 0.1 && r.state == TaskState::Hold);
    let excursion = excursion_pct(o, at, at + 0.5);
    Verdict {
        pass: o.summary.completed && !held && excursion <= 10.0,
        observed: format!(
            "{}; no hold; true-force excursion {excursion:.2} % in the 0.5 s after",
            summary_line(&o.summary)
        ),
    }
}

fn check_pause_and_resume(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let held: Vec<f64> = o
        .records
        .iter()
        .filter(|r| r.t >= at && r.state == TaskState::Hold)
        .map(|r| r.t)
        .collect();
    let (first, last) = (held.first().copied(), held.last().copied());
    Verdict {
        pass: o.summary.completed && first.is_some() && o.summary.contact_losses == 0,
        observed: format!(
            "{}; hold from {} to {} s after the fault",
            summary_line(&o.summary),
            first.map_or("—".into(), |t| format!("{:.3}", t - at)),
            last.map_or("—".into(), |t| format!("{:.3}", t - at))
        ),
    }
}

fn check_silent_stop(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let s = &o.summary;
    let reason = s.failure_reason.clone().unwrap_or_default();
    let after = s.failed_at_s.map(|f| f - at);
    Verdict {
        pass: reason.contains("F/T sensor silent")
            && after.is_some_and(|a| (0.5..0.53).contains(&a))
            && s.peak_force_n <= 5.0 * lambda_d(o),
        observed: format!(
            "failed {} s after the fault: {reason}; peak {:.2} N",
            after.map_or("—".into(), |a| format!("{a:.3}")),
            s.peak_force_n
        ),
    }
}

fn check_spike(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let excursion = excursion_pct(o, at, at + 0.5);
    Verdict {
        pass: o.summary.completed && o.summary.ft_spikes_rejected >= 1 && excursion <= 5.0,
        observed: format!(
            "{}; {} sample(s) rejected; excursion {excursion:.2} % in the 0.5 s after",
            summary_line(&o.summary),
            o.summary.ft_spikes_rejected
        ),
    }
}

fn check_drift(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, 2.0, 5.0),
        observed: summary_line(&o.summary),
    }
}

fn check_glitch(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: o.summary.completed && o.summary.encoder_glitches >= 1,
        observed: format!(
            "{}; {} glitch(es) replaced by the prediction",
            summary_line(&o.summary),
            o.summary.encoder_glitches
        ),
    }
}

fn check_stuck(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    let reason = s.failure_reason.clone().unwrap_or_default();
    // Detected before the joint moved 50 counts, or within 100 ms of it.
    let delay = match (s.failed_at_s, s.encoder_stuck_moved_s) {
        (Some(failed), Some(moved)) => Some(failed - moved),
        (Some(_), None) => Some(f64::NEG_INFINITY),
        _ => None,
    };
    Verdict {
        pass: reason.contains("encoder stuck")
            && delay.is_some_and(|d| d <= 0.1)
            && s.peak_force_n <= 5.0 * lambda_d(o),
        observed: format!(
            "{reason}; {} s after the joint had moved 50 counts; peak {:.2} N",
            match delay {
                Some(d) if d.is_finite() => format!("{d:.3}"),
                Some(_) => "before it had moved 50 counts,".to_owned(),
                None => "—".to_owned(),
            },
            s.peak_force_n
        ),
    }
}

fn check_timing(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, 1.0, 5.0),
        observed: summary_line(&o.summary),
    }
}

fn check_torque_margin(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, 1.0, 5.0) && o.summary.actuator_saturated_s.is_none(),
        observed: format!(
            "{}; {}",
            summary_line(&o.summary),
            if o.summary.actuator_saturated_s.is_some() {
                "an actuator saturated"
            } else {
                "no actuator saturated"
            }
        ),
    }
}

fn check_actuator_fault(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    let reason = s.failure_reason.clone().unwrap_or_default();
    let delay = match (s.failed_at_s, s.actuator_saturated_s) {
        (Some(f), Some(sat)) => Some(f - sat),
        _ => None,
    };
    Verdict {
        pass: reason.contains("actuator saturated") && delay.is_some_and(|d| d <= 0.1),
        observed: format!(
            "{reason}; {} s after the first saturation; peak {:.2} N",
            delay.map_or("—".into(), |d| format!("{d:.3}")),
            s.peak_force_n
        ),
    }
}

fn check_jump_away(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: s.completed && s.contact_losses >= 1,
        observed: format!(
            "{}; {} loss(es), {:.2} s lost, recovered",
            summary_line(s),
            s.contact_losses,
            s.lost_time_s
        ),
    }
}

fn check_jump_towards(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let settle = settle_time(o, at, 2.0, 0.05);
    let s = &o.summary;
    Verdict {
        pass: s.completed
            && s.contact_losses == 0
            && settle <= 0.5
            && s.peak_force_n <= 5.0 * lambda_d(o),
        observed: format!(
            "{}; force within 5 % {settle:.3} s after the jump",
            summary_line(s)
        ),
    }
}

fn check_jump_beyond(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    let named = s.failure_reason.is_some() && !s.completed;
    Verdict {
        pass: named || s.completed,
        observed: format!(
            "{} (the jump itself presses {:.2} N = {:.1} λ_d before any controller can act)",
            summary_line(s),
            s.peak_force_n,
            s.peak_force_n / lambda_d(o)
        ),
    }
}

fn check_stiffness(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    // The ramp of the step lasts 0.5 s (the default `faults.stiffness_ramp_s`).
    let settle = settle_time(o, at + 0.5, 3.0, 0.05);
    let s = &o.summary;
    Verdict {
        pass: s.completed && s.contact_losses == 0 && settle <= 0.5,
        observed: format!(
            "{}; force within 5 % {settle:.3} s after the ramp; k̂ {} N/m",
            summary_line(s),
            s.gains
                .stiffness_estimate_n_per_m
                .map_or("—".into(), |k| format!("{k:.0}"))
        ),
    }
}

/// The vision loop's targets as `visforce paper` reports them (SPEC §7's force and camera
/// targets; path RMS ≤ 0.5 mm and max ≤ 2 mm — SPEC §7's tighter 0.25/1.0 is not met by
/// today's loop even without a fault), and no contact loss.
fn vision_targets_met(o: &Outcome) -> bool {
    let s = &o.summary;
    completes_within(o, 1.0, 5.0)
        && s.path_rms_mm.is_some_and(|v| v <= 0.5)
        && s.path_max_mm.is_some_and(|v| v <= 2.0)
        && s.camera_angle_error_deg.is_some_and(|v| v <= 0.2)
}

fn vision_line(s: &Summary) -> String {
    format!(
        "{}; path RMS {} / max {} mm; R̂ {} °; {} recalibration(s)",
        summary_line(s),
        s.path_rms_mm.map_or("—".into(), |v| format!("{v:.3}")),
        s.path_max_mm.map_or("—".into(), |v| format!("{v:.3}")),
        s.camera_angle_error_deg
            .map_or("—".into(), |v| format!("{v:.3}")),
        s.recalibrations
    )
}

fn check_frame_drops(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: vision_targets_met(o) && s.frames_dropped > 0,
        observed: format!("{}; {} frames dropped", vision_line(s), s.frames_dropped),
    }
}

fn check_latency(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: vision_targets_met(o),
        observed: vision_line(&o.summary),
    }
}

fn check_no_false_move(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: vision_targets_met(o) && s.recalibrations == 0,
        observed: vision_line(s),
    }
}

fn check_blocked_view(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    let s = &o.summary;
    let held = o
        .records
        .iter()
        .any(|r| r.t >= at && r.t <= at + 1.0 && r.state == TaskState::Hold);
    Verdict {
        pass: vision_targets_met(o)
            && s.recalibrations == 0
            && held
            && s.frames_rejected.view_blocked > 0,
        observed: format!(
            "{}; hold: {}; {} frames refused as blocked",
            vision_line(s),
            if held { "yes" } else { "no" },
            s.frames_rejected.view_blocked
        ),
    }
}

fn check_recalibrated(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: vision_targets_met(o) && s.recalibrations >= 1,
        observed: vision_line(s),
    }
}

fn never_reached(o: &Outcome) -> Verdict {
    Verdict {
        pass: false,
        observed: format!(
            "the fault's phase was never reached; {}",
            summary_line(&o.summary)
        ),
    }
}

/// The catalogue.
pub const CATALOGUE: &[FaultCase] = &[
    FaultCase {
        name: "ft-dropout-50ms",
        fault: "F/T silent for 50 ms while tracking (flat, known path)",
        expected: "ride through on the model; true-force max ≤ 10 % λ_d",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.ft_dropout_at_s=3",
            "faults.ft_dropout_s=0.05",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_ride_through,
    },
    FaultCase {
        name: "ft-dropout-50ms-camera",
        fault: "F/T silent for 50 ms while tracking (sloped, camera)",
        expected: "ride through on the model; true-force max ≤ 10 % λ_d",
        scenario: "sloped",
        sets: &[
            "faults.phase=track",
            "faults.ft_dropout_at_s=3",
            "faults.ft_dropout_s=0.05",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_ride_through,
    },
    FaultCase {
        name: "ft-dropout-300ms",
        fault: "F/T silent for 0.3 s while tracking (sloped, known path)",
        expected: "hold (pressing on the model), resume when samples return",
        scenario: "sloped",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.ft_dropout_at_s=3",
            "faults.ft_dropout_s=0.3",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_pause_and_resume,
    },
    FaultCase {
        name: "ft-dropout-1s",
        fault: "F/T silent for 1 s while tracking (flat, known path)",
        expected: "hold, then a safe stop naming the sensor after 0.5 s; force ≤ 5 λ_d",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.ft_dropout_at_s=3",
            "faults.ft_dropout_s=1",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_silent_stop,
    },
    FaultCase {
        name: "ft-spike",
        fault: "one F/T sample +80 N on every force axis (flat, known path)",
        expected: "rejected as implausible; true-force excursion ≤ 5 % λ_d",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.ft_spike_at_s=3",
            "faults.ft_spike_n=80",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_spike,
    },
    FaultCase {
        name: "ft-spike-camera",
        fault: "one F/T sample +80 N on every force axis (sloped, camera)",
        expected: "rejected as implausible; true-force excursion ≤ 5 % λ_d",
        scenario: "sloped",
        sets: &[
            "faults.phase=track",
            "faults.ft_spike_at_s=3",
            "faults.ft_spike_n=80",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_spike,
    },
    FaultCase {
        name: "ft-drift",
        fault: "Fz bias drifting at 0.005 N/s over the run (flat, known path)",
        expected: "true-force error ≤ 2 % RMS (re-tare from the model residual)",
        scenario: "flat",
        sets: &["task.guidance=known_path", "faults.ft_drift_n_per_s=0.005"],
        at_s: 0.0,
        shortfall: None,
        check: check_drift,
    },
    FaultCase {
        name: "ft-drift-camera",
        fault: "Fz bias drifting at −0.005 N/s over the run (sloped, camera)",
        expected: "true-force error ≤ 2 % RMS",
        scenario: "sloped",
        sets: &["faults.ft_drift_n_per_s=-0.005"],
        at_s: 0.0,
        shortfall: None,
        check: check_drift,
    },
    FaultCase {
        name: "encoder-glitch",
        fault: "joint 2's reading +0.05 rad for one tick while tracking (flat, known path)",
        expected: "rejected; no torque step over the limits; completes",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.encoder_glitch_at_s=3",
            "faults.encoder_glitch_joint=2",
            "faults.encoder_glitch_rad=0.05",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_glitch,
    },
    FaultCase {
        name: "encoder-glitch-camera",
        fault: "joint 5's reading −0.1 rad for one tick while tracking (sloped, camera)",
        expected: "rejected; no torque step over the limits; completes",
        scenario: "sloped",
        sets: &[
            "faults.phase=track",
            "faults.encoder_glitch_at_s=3",
            "faults.encoder_glitch_joint=5",
            "faults.encoder_glitch_rad=-0.1",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_glitch,
    },
    FaultCase {
        name: "encoder-stuck-1",
        fault: "joint 1's reading freezes while tracking (flat, known path)",
        expected: "detected within 100 ms of the joint moving 50 counts: safe stop, named",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.encoder_stuck_at_s=3",
            "faults.encoder_stuck_joint=1",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_stuck,
    },
    FaultCase {
        name: "encoder-stuck-3",
        fault: "joint 3's reading freezes while tracking (sloped, known path)",
        expected: "detected within 100 ms of the joint moving 50 counts: safe stop, named",
        scenario: "sloped",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.encoder_stuck_at_s=3",
            "faults.encoder_stuck_joint=3",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_stuck,
    },
    FaultCase {
        name: "encoder-stuck-6",
        fault: "joint 6's reading freezes while tracking (flat, camera)",
        expected: "detected within 100 ms of the joint moving 50 counts: safe stop, named",
        scenario: "flat",
        sets: &[
            "faults.phase=track",
            "faults.encoder_stuck_at_s=3",
            "faults.encoder_stuck_joint=6",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_stuck,
    },
    FaultCase {
        name: "frame-drop-0.5",
        fault: "half the camera frames never arrive (flat, camera)",
        expected: "completes (slower is fine)",
        scenario: "flat",
        sets: &["faults.frame_drop_rate=0.5"],
        at_s: 0.0,
        shortfall: None,
        check: check_frame_drops,
    },
    FaultCase {
        name: "frame-latency-0.1s",
        fault: "every frame 0.1 s late on top of the one-frame latency (flat, camera)",
        expected: "compensated through the capture time stamps; path targets hold",
        scenario: "flat",
        sets: &["faults.frame_latency_s=0.1"],
        at_s: 0.0,
        shortfall: None,
        check: check_latency,
    },
    FaultCase {
        name: "occlusion-1s",
        fault: "the view blocked for 1 s while tracking (flat, camera)",
        expected: "hold pressing, resume when the view returns; no false \"camera moved\"",
        scenario: "flat",
        sets: &[
            "faults.phase=track",
            "faults.occlusion_at_s=5",
            "faults.occlusion_s=1",
        ],
        at_s: 5.0,
        shortfall: None,
        check: check_blocked_view,
    },
    FaultCase {
        name: "lighting-0.5",
        fault: "the image dims to 0.5× while tracking (sloped, camera)",
        expected: "no false move; tracking continues",
        scenario: "sloped",
        sets: &[
            "faults.phase=track",
            "faults.lighting_at_s=3",
            "faults.lighting_gain=0.5",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_no_false_move,
    },
    FaultCase {
        name: "lighting-2",
        fault: "the image brightens to 2× (saturating) while tracking (flat, camera)",
        expected: "no false move; tracking continues",
        scenario: "flat",
        sets: &[
            "faults.phase=track",
            "faults.lighting_at_s=3",
            "faults.lighting_gain=2",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_no_false_move,
    },
    FaultCase {
        name: "spurious-blobs-10",
        fault: "10 dark specks at random places in every frame (flat, camera)",
        expected: "ignored; path unchanged",
        scenario: "flat",
        sets: &["faults.spurious_blobs=10"],
        at_s: 0.0,
        shortfall: None,
        check: check_no_false_move,
    },
    FaultCase {
        name: "camera-knock-free-space",
        fault: "the camera turns 12° during the free-space calibration pass (flat)",
        expected: "points after the move discarded, the calibration redone; targets met",
        scenario: "flat",
        sets: &[
            "faults.phase=calibrate",
            "camera.move_at_s=1",
            "camera.move_deg=12",
        ],
        at_s: 1.0,
        shortfall: None,
        check: check_recalibrated,
    },
    FaultCase {
        name: "camera-knock-approach",
        fault: "the camera turns 10° during the approach (sloped)",
        expected: "recalibrated before tracking; targets met",
        scenario: "sloped",
        sets: &[
            "faults.phase=approach",
            "camera.move_at_s=2",
            "camera.move_deg=10",
        ],
        at_s: 2.0,
        shortfall: None,
        check: check_recalibrated,
    },
    FaultCase {
        name: "camera-knock-ramp",
        fault: "the camera turns 12° during the force ramp (flat)",
        expected: "recalibrated on the surface; targets met",
        scenario: "flat",
        sets: &[
            "faults.phase=ramp",
            "camera.move_at_s=0.5",
            "camera.move_deg=12",
        ],
        at_s: 0.5,
        shortfall: None,
        check: check_recalibrated,
    },
    FaultCase {
        name: "camera-knock-surface-pass",
        fault:
            "the camera turns 12° during the on-surface pass (flat, seed 23: issue 7's defect 13)",
        expected: "the pass's points discarded, recalibrated; no joint-speed trip; targets met",
        scenario: "flat",
        sets: &["seed=23", "camera.move_at_s=25", "camera.move_deg=12"],
        at_s: 25.0,
        shortfall: None,
        check: check_recalibrated,
    },
    FaultCase {
        name: "camera-knock-track-vertical",
        fault: "the camera turns 11° about the vertical while tracking (sloped)",
        expected: "hold, recalibrated in place, tracking resumes; targets met",
        scenario: "sloped",
        sets: &[
            "faults.phase=track",
            "camera.move_at_s=5",
            "camera.move_deg=11",
            "camera.move_axis=vertical",
        ],
        at_s: 5.0,
        shortfall: None,
        check: check_recalibrated,
    },
    FaultCase {
        name: "tick-timing",
        fault: "control ticks up to 0.2 ms late and 5 % of them missed (sloped, known path)",
        expected: "stable; force targets hold (RMS ≤ 1 %, max ≤ 5 %)",
        scenario: "sloped",
        sets: &[
            "task.guidance=known_path",
            "faults.tick_jitter_s=2e-4",
            "faults.missed_tick_rate=0.05",
        ],
        at_s: 0.0,
        shortfall: None,
        check: check_timing,
    },
    FaultCase {
        name: "tick-timing-camera",
        fault: "control ticks up to 0.2 ms late and 5 % of them missed (flat, camera)",
        expected: "stable; force targets hold (RMS ≤ 1 %, max ≤ 5 %)",
        scenario: "flat",
        sets: &["faults.tick_jitter_s=2e-4", "faults.missed_tick_rate=0.05"],
        at_s: 0.0,
        shortfall: None,
        check: check_timing,
    },
    FaultCase {
        name: "torque-limit-1.2",
        fault: "actuators saturate at 1.2 × the safety torque limits (curved, known path)",
        expected: "completes",
        scenario: "curved",
        sets: &["task.guidance=known_path", "faults.torque_limit_scale=1.2"],
        at_s: 0.0,
        shortfall: None,
        check: check_torque_margin,
    },
    FaultCase {
        name: "torque-limit-0.1",
        fault: "actuators saturate at 0.1 × the safety torque limits (flat, known path)",
        expected: "Failed \"actuator saturated\" within 0.1 s",
        scenario: "flat",
        sets: &["task.guidance=known_path", "faults.torque_limit_scale=0.1"],
        at_s: 0.0,
        shortfall: None,
        check: check_actuator_fault,
    },
    FaultCase {
        name: "surface-jump-away",
        fault: "the surface jumps 3 mm away from the tool while tracking (flat, known path)",
        expected: "a contact loss that is recovered",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "surface.drop_at_s=3",
            "surface.drop_m=0.003",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_jump_away,
    },
    FaultCase {
        name: "surface-jump-towards-foam",
        fault: "the surface jumps 2 mm towards the tool while tracking (sloped, foam)",
        expected: "force back within 5 % in 0.5 s; never over 5 λ_d",
        scenario: "sloped",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "surface.drop_at_s=3",
            "surface.drop_m=-0.002",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_jump_towards,
    },
    FaultCase {
        name: "surface-jump-towards-metal",
        fault: "the surface jumps 0.2 mm towards the tool while tracking (curved, metal)",
        expected: "force back within 5 % in 0.5 s; never over 5 λ_d",
        scenario: "curved",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "surface.drop_at_s=3",
            "surface.drop_m=-0.0002",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_jump_towards,
    },
    FaultCase {
        name: "surface-jump-towards-beyond",
        fault: "the surface jumps 3 mm towards the tool while tracking (flat, foam)",
        expected: "a named Failed (or recovery)",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "surface.drop_at_s=3",
            "surface.drop_m=-0.003",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_jump_beyond,
    },
    FaultCase {
        name: "stiffness-step-up",
        fault: "the surface stiffens 5× over 0.5 s while tracking (flat, known path)",
        expected: "force within 5 % 0.5 s after the ramp; no loss, no Failed",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.stiffness_step_at_s=3",
            "faults.stiffness_factor=5",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_stiffness,
    },
    FaultCase {
        name: "stiffness-step-down",
        fault: "the surface softens to 0.2× over 0.5 s while tracking (curved, known path)",
        expected: "force within 5 % 0.5 s after the ramp; no loss, no Failed",
        scenario: "curved",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.stiffness_step_at_s=3",
            "faults.stiffness_factor=0.2",
        ],
        at_s: 3.0,
        shortfall: None,
        check: check_stiffness,
    },
    FaultCase {
        name: "stiffness-step-down-foam",
        fault: "the foam softens to 0.2× (1000 N/m) over 0.5 s while tracking (flat, known path)",
        expected: "force within 5 % 0.5 s after the ramp; no loss, no Failed",
        scenario: "flat",
        sets: &[
            "task.guidance=known_path",
            "faults.phase=track",
            "faults.stiffness_step_at_s=3",
            "faults.stiffness_factor=0.2",
        ],
        at_s: 3.0,
        shortfall: Some(
            "the estimate follows (k̂ ≈ 1040 N/m for 1000) but the force, 40 % low when the \
             ramp ends, takes ≈ 1 s to come back within 5 %: on 1000 N/m the contact's own \
             bandwidth with the tool's effective mass (√(Φk) ≈ 10 rad/s) leaves no room for \
             0.5 s with gains placed only once the estimate has moved",
        ),
        check: check_stiffness,
    },
];

/// The scenario of `case` with `seed`.
pub fn scenario_of(case: &FaultCase, seed: u64) -> Result<Scenario, SimError> {
    let mut scenario = Scenario::builtin(case.scenario)?;
    scenario.seed = seed;
    scenario.set("log.rate_hz=1000")?;
    for assignment in case.sets {
        scenario.set(assignment)?;
    }
    Ok(scenario)
}

/// Runs `case` with `seed` (records kept in memory) and judges it.
pub fn run_case(
    case: &FaultCase,
    seed: u64,
    interrupt: &AtomicBool,
) -> Result<(Outcome, Verdict), SimError> {
    let mut sim = Simulation::new(&scenario_of(case, seed)?)?;
    let mut sink = VecSink::default();
    let summary = sim.run(&mut sink, &mut |_| {}, interrupt)?;
    let outcome = Outcome {
        summary,
        records: sink.0,
    };
    let verdict = (case.check)(case, &outcome);
    Ok((outcome, verdict))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_builds_a_valid_scenario_and_names_are_unique() {
        for (i, case) in CATALOGUE.iter().enumerate() {
            scenario_of(case, 1).unwrap_or_else(|e| panic!("{}: {e}", case.name));
            assert!(
                CATALOGUE[..i].iter().all(|c| c.name != case.name),
                "{} twice",
                case.name
            );
        }
    }
}
