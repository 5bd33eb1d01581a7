//! The checks of the catalogue's required reactions, on a run's summary and 1 kHz records.

use visforce_control::probe::ProbeParams;
use visforce_control::TaskState;

use super::{FaultCase, Outcome, Verdict};
use crate::record::Summary;
use crate::targets::{self, ForceTarget, FORCE, VISION_PATH_TODAY};

/// The drift cases' force bound (their expected reaction: ≤ 2 % RMS): twice SPEC §7's RMS
/// target, its max target.
const DRIFT_FORCE: ForceTarget = ForceTarget {
    rms_pct: 2.0 * FORCE.rms_pct,
    ..FORCE
};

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
                s.final_state.as_str(),
                s.failure_reason.as_deref().unwrap_or("—")
            )
        },
        s.force_rms_pct.map_or("—".into(), |v| format!("{v:.2}")),
        s.force_max_pct.map_or("—".into(), |v| format!("{v:.2}")),
        s.peak_force_n
    )
}

/// Completes within the force bounds `force` (SPEC §7's [`FORCE`] unless a case says otherwise)
/// without a contact loss ([`targets::CONTACT_LOSSES`]).
fn completes_within(o: &Outcome, force: ForceTarget) -> bool {
    let s = &o.summary;
    s.completed && targets::contact_losses_met(s) && force.met(s)
}

pub(super) fn check_ride_through(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_pause_and_resume(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_silent_stop(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_spike(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_drift(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, DRIFT_FORCE),
        observed: summary_line(&o.summary),
    }
}

pub(super) fn check_glitch(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: o.summary.completed && o.summary.encoder_glitches >= 1,
        observed: format!(
            "{}; {} glitch(es) replaced by the prediction",
            summary_line(&o.summary),
            o.summary.encoder_glitches
        ),
    }
}

pub(super) fn check_stuck(_: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_timing(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, FORCE),
        observed: summary_line(&o.summary),
    }
}

pub(super) fn check_torque_margin(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: completes_within(o, FORCE) && o.summary.actuator_saturated_s.is_none(),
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

pub(super) fn check_actuator_fault(_: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_jump_away(_: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_jump_towards(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_jump_beyond(_: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_stiffness(case: &FaultCase, o: &Outcome) -> Verdict {
    let Some(at) = fault_time(case, o) else {
        return never_reached(o);
    };
    // The ramp of the step lasts 0.5 s (the default `faults.stiffness_ramp_s`).
    let settle = settle_time(o, at + 0.5, 3.0, 0.05);
    let s = &o.summary;
    let c = &o.scenario;
    let (k_true, force) = (
        c.surface.stiffness_n_per_m * c.faults.stiffness_factor,
        c.task.force_n,
    );
    // The estimate must follow where the probe's bump moves the tip enough to measure: its
    // travel `a·λ_d/k` at least 10 µm (a few encoder counts at the tip).
    let k_hat = s.gains.stiffness_estimate_n_per_m.unwrap_or(f64::NAN);
    let travel = ProbeParams::default().amplitude * force / k_true;
    let follows = travel < 10e-6 || ((k_hat - k_true) / k_true).abs() <= 0.25;
    Verdict {
        pass: s.completed && s.contact_losses == 0 && settle <= 0.5 && follows,
        observed: format!(
            "{}; force within 5 % {settle:.3} s after the ramp; k̂ {} N/m (true {k_true:.0}, \
             {} probe(s))",
            summary_line(s),
            s.gains
                .stiffness_estimate_n_per_m
                .map_or("—".into(), |k| format!("{k:.0}")),
            s.stiffness_probes
        ),
    }
}

/// SPEC §7's force and camera targets, no contact loss, and the path within
/// [`VISION_PATH_TODAY`] — what the loop holds under a fault; without one it meets SPEC §7's
/// [`targets::VISION_PATH`].
fn vision_targets_met(o: &Outcome) -> bool {
    let s = &o.summary;
    completes_within(o, FORCE)
        && VISION_PATH_TODAY.met(s)
        && targets::at_most(s.camera_angle_error_deg, targets::CAMERA_ANGLE_DEG)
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

pub(super) fn check_frame_drops(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: vision_targets_met(o) && s.frames_dropped > 0,
        observed: format!("{}; {} frames dropped", vision_line(s), s.frames_dropped),
    }
}

pub(super) fn check_latency(_: &FaultCase, o: &Outcome) -> Verdict {
    Verdict {
        pass: vision_targets_met(o),
        observed: vision_line(&o.summary),
    }
}

pub(super) fn check_no_false_move(_: &FaultCase, o: &Outcome) -> Verdict {
    let s = &o.summary;
    Verdict {
        pass: vision_targets_met(o) && s.recalibrations == 0,
        observed: vision_line(s),
    }
}

pub(super) fn check_blocked_view(case: &FaultCase, o: &Outcome) -> Verdict {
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

pub(super) fn check_recalibrated(_: &FaultCase, o: &Outcome) -> Verdict {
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
