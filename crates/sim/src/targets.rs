//! SPEC §7's targets, defined once: `visforce paper` reports against them, and the fault
//! catalogue and the whole-scenario tests judge a run's [`Summary`] with them.
//!
//! [`VISION_PATH_TODAY`] is not a target: it is what the vision loop reaches under injected
//! faults, with a margin — the bound the fault catalogue and the fault tests hold (without a
//! fault the tests hold [`VISION_PATH`]). The report judges against the SPEC targets only.

use std::fmt;

use crate::record::Summary;
use crate::scenario::Guidance;

/// The force error of the true contact force from the end of the first ramp (SPEC §6), % of
/// λ_d: RMS and max bounds, each with a floor in newtons that a small λ_d is held to instead
/// (SPEC §7's envelope: a good F/T sensor resolves 0.03 N, not 1 % of 1 N).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceTarget {
    pub rms_pct: f64,
    pub max_pct: f64,
    pub rms_floor_n: f64,
    pub max_floor_n: f64,
}

/// The tip's path error over the tracking phase (SPEC §6), mm: the RMS bound and, where SPEC
/// sets one, the max bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathTarget {
    pub rms_mm: f64,
    pub max_mm: Option<f64>,
}

/// SPEC §7, force error on every built-in scenario and over the envelope: RMS ≤ max(1 % of
/// λ_d, 0.03 N), max ≤ max(5 % of λ_d, 0.15 N) (and no contact loss).
pub const FORCE: ForceTarget = ForceTarget {
    rms_pct: 1.0,
    max_pct: 5.0,
    rms_floor_n: 0.03,
    max_floor_n: 0.15,
};

/// SPEC §7, path error with known-path guidance: RMS ≤ 0.1 mm (no max bound).
pub const KNOWN_PATH: PathTarget = PathTarget {
    rms_mm: 0.1,
    max_mm: None,
};

/// SPEC §7, path error with vision guidance: RMS ≤ 0.25 mm, max ≤ 1.0 mm.
pub const VISION_PATH: PathTarget = PathTarget {
    rms_mm: 0.25,
    max_mm: Some(1.0),
};

/// Not a SPEC target: the vision path error the loop keeps under faults and a degraded camera,
/// with a margin (RMS ≤ 0.3 mm, max ≤ 0.8 mm; the fault catalogue and tests reach ≤ 0.18 mm RMS
/// and ≤ 0.41 mm max, 0.56 mm max after a contact loss). Without faults the loop meets
/// [`VISION_PATH`] (0.20 / 0.46 mm worst over the paper's seeds 1–5 since the tangent
/// look-ahead, issue 8 item 8), and the tests assert that.
pub const VISION_PATH_TODAY: PathTarget = PathTarget {
    rms_mm: 0.3,
    max_mm: Some(0.8),
};

// Today's bound is looser than SPEC's, which is looser with the camera than with the path
// known: checked when compiling.
const _: () = assert!(
    VISION_PATH.rms_mm < VISION_PATH_TODAY.rms_mm && KNOWN_PATH.rms_mm < VISION_PATH.rms_mm
);

/// SPEC §7, force error: no contact loss (the first contact included: no bounce) — the most
/// contact losses a run may have.
pub const CONTACT_LOSSES: u32 = 0;

/// SPEC §7, camera estimate: R̂ within 0.2° of the true camera rotation.
pub const CAMERA_ANGLE_DEG: f64 = 0.2;

/// SPEC §7, camera estimate: automatic recovery after a camera move. The built-in scenario
/// that moves the camera ([`CAMERA_MOVE_RECOVERIES`] applies to its runs with vision
/// guidance).
pub const CAMERA_MOVE_SCENARIO: &str = "camera-moved";

/// SPEC §7, camera estimate: the least recoveries (recalibrations) a vision-guided run of
/// [`CAMERA_MOVE_SCENARIO`] makes.
pub const CAMERA_MOVE_RECOVERIES: u32 = 1;

/// SPEC §7, speed: each scenario of the `paper` suite at least 200× real time.
pub const REALTIME_FACTOR: f64 = 200.0;

/// Whether a metric is known and at most `bound` (a missing metric does not meet a bound).
pub fn at_most(value: Option<f64>, bound: f64) -> bool {
    value.is_some_and(|v| v <= bound)
}

/// Whether a metric is known and at least `bound` (a missing metric does not meet a bound).
pub fn at_least(value: Option<f64>, bound: f64) -> bool {
    value.is_some_and(|v| v >= bound)
}

/// Whether `s` had at most [`CONTACT_LOSSES`] contact losses.
// With the bound 0 this is `== 0`; `<=` states the rule for any bound.
#[allow(clippy::absurd_extreme_comparisons)]
pub fn contact_losses_met(s: &Summary) -> bool {
    s.contact_losses <= CONTACT_LOSSES
}

/// Whether `s`'s camera estimate is known and within [`CAMERA_ANGLE_DEG`].
pub fn camera_angle_met(s: &Summary) -> bool {
    at_most(s.camera_angle_error_deg, CAMERA_ANGLE_DEG)
}

/// Whether `s` must show a camera-move recovery: a vision-guided run of
/// [`CAMERA_MOVE_SCENARIO`].
pub fn recovery_required(s: &Summary) -> bool {
    s.scenario == CAMERA_MOVE_SCENARIO && s.guidance == Guidance::Vision
}

/// Whether `s` made at least [`CAMERA_MOVE_RECOVERIES`] recoveries (asked of the runs of
/// [`recovery_required`]).
pub fn recoveries_met(s: &Summary) -> bool {
    s.recalibrations >= CAMERA_MOVE_RECOVERIES
}

/// Whether `s` ran at least [`REALTIME_FACTOR`] × real time.
pub fn realtime_met(s: &Summary) -> bool {
    at_least(Some(s.realtime_factor), REALTIME_FACTOR)
}

impl ForceTarget {
    /// Whether the force RMS and max of `s` are known and within the bounds.
    pub fn met(&self, s: &Summary) -> bool {
        self.rms_met(s) && self.max_met(s)
    }

    /// Whether the force RMS of `s` is known and within [`rms_bound_pct`](Self::rms_bound_pct).
    pub fn rms_met(&self, s: &Summary) -> bool {
        at_most(s.force_rms_pct, self.rms_bound_pct(s.lambda_d_n))
    }

    /// Whether the force max of `s` is known and within [`max_bound_pct`](Self::max_bound_pct).
    pub fn max_met(&self, s: &Summary) -> bool {
        at_most(s.force_max_pct, self.max_bound_pct(s.lambda_d_n))
    }

    /// The RMS bound at `lambda_d` (N), % of it: `max(rms_pct, 100·rms_floor_n/λ_d)`.
    pub fn rms_bound_pct(&self, lambda_d: f64) -> f64 {
        Self::bound(self.rms_pct, self.rms_floor_n, lambda_d)
    }

    /// The max bound at `lambda_d` (N), % of it: `max(max_pct, 100·max_floor_n/λ_d)`.
    pub fn max_bound_pct(&self, lambda_d: f64) -> f64 {
        Self::bound(self.max_pct, self.max_floor_n, lambda_d)
    }

    fn bound(pct: f64, floor_n: f64, lambda_d: f64) -> f64 {
        if lambda_d > 0.0 {
            pct.max(100.0 * floor_n / lambda_d)
        } else {
            pct
        }
    }
}

impl PathTarget {
    /// Whether the path RMS of `s` is known and within the bound, and so is its max where
    /// there is a max bound.
    pub fn met(&self, s: &Summary) -> bool {
        self.rms_met(s) && self.max_met(s)
    }

    /// Whether the path RMS of `s` is known and within [`rms_mm`](Self::rms_mm).
    pub fn rms_met(&self, s: &Summary) -> bool {
        at_most(s.path_rms_mm, self.rms_mm)
    }

    /// Whether the path max of `s` is known and within [`max_mm`](Self::max_mm); met where
    /// there is no max bound.
    pub fn max_met(&self, s: &Summary) -> bool {
        self.max_mm.is_none_or(|max| at_most(s.path_max_mm, max))
    }

    /// SPEC §7's path target for runs with this guidance.
    pub fn for_guidance(guidance: Guidance) -> PathTarget {
        match guidance {
            Guidance::Vision => VISION_PATH,
            Guidance::KnownPath => KNOWN_PATH,
        }
    }

    /// As [`PathTarget::for_guidance`], from a summary's `guidance` field (`"vision"` or
    /// `"known_path"`; anything else is judged as known path, the stricter RMS bound).
    pub fn for_summary(s: &Summary) -> PathTarget {
        if s.guidance == crate::scenario::Guidance::Vision {
            VISION_PATH
        } else {
            KNOWN_PATH
        }
    }
}

/// One metric of a run outside its bound (or missing).
#[derive(Debug, Clone, PartialEq)]
pub struct Miss {
    /// The metric, e.g. `"path RMS mm"`.
    pub what: &'static str,
    /// Its value; `None` when the run did not produce it.
    pub value: Option<f64>,
    /// The bound it had to meet.
    pub bound: f64,
}

impl fmt::Display for Miss {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.value {
            Some(v) => write!(f, "{} {v:.4} > {}", self.what, self.bound),
            None => write!(f, "{} missing", self.what),
        }
    }
}

/// The bounded metrics `s` misses: force RMS and max against `force`, path RMS and max against
/// `path`, and the camera estimate against [`CAMERA_ANGLE_DEG`] when the run used the camera.
/// Completion and contact losses are not metrics with a bound: see [`Summary::completed`] and
/// [`Summary::contact_losses`].
pub fn misses(s: &Summary, force: ForceTarget, path: PathTarget) -> Vec<Miss> {
    let mut bounds = vec![
        (
            "force RMS %",
            s.force_rms_pct,
            force.rms_bound_pct(s.lambda_d_n),
        ),
        (
            "force max %",
            s.force_max_pct,
            force.max_bound_pct(s.lambda_d_n),
        ),
        ("path RMS mm", s.path_rms_mm, path.rms_mm),
    ];
    if let Some(max) = path.max_mm {
        bounds.push(("path max mm", s.path_max_mm, max));
    }
    if s.guidance == crate::scenario::Guidance::Vision {
        bounds.push((
            "camera angle error deg",
            s.camera_angle_error_deg,
            CAMERA_ANGLE_DEG,
        ));
    }
    bounds
        .into_iter()
        .filter(|&(_, value, bound)| !at_most(value, bound))
        .map(|(what, value, bound)| Miss { what, value, bound })
        .collect()
}

/// Every reason `s` fails an envelope case (SPEC §7): not completed (with the run's reason),
/// contact losses, then each bounded metric it misses ([`misses`]); empty when it passes. A
/// sweep's `misses` column, so that a failing row always says why.
pub fn shortfalls(s: &Summary, force: ForceTarget, path: PathTarget) -> Vec<String> {
    let mut why = Vec::new();
    if !s.completed {
        why.push(match &s.failure_reason {
            Some(reason) => format!("not completed: {reason}"),
            None => "not completed".to_owned(),
        });
    }
    if !contact_losses_met(s) {
        why.push(format!(
            "contact losses {} > {CONTACT_LOSSES}",
            s.contact_losses
        ));
    }
    why.extend(misses(s, force, path).iter().map(Miss::to_string));
    why
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bound_is_met_at_equality_and_never_by_a_missing_or_nan_value() {
        assert!(at_most(Some(0.25), VISION_PATH.rms_mm));
        assert!(!at_most(Some(0.2501), VISION_PATH.rms_mm));
        assert!(!at_most(None, VISION_PATH.rms_mm));
        assert!(!at_most(Some(f64::NAN), VISION_PATH.rms_mm));
    }

    #[test]
    fn each_guidance_has_its_spec_path_target() {
        assert_eq!(PathTarget::for_guidance(Guidance::Vision), VISION_PATH);
        assert_eq!(PathTarget::for_guidance(Guidance::KnownPath), KNOWN_PATH);
    }

    /// The summary of an empty run of the built-in scenario `name`: `recalibrations`
    /// recoveries, `losses` contact losses.
    fn summary(name: &str, guidance: Guidance, recalibrations: u32, losses: u32) -> Summary {
        use crate::metrics::{Metrics, RunEnd};
        use visforce_control::TaskState;
        let mut scenario = crate::scenario::Scenario::builtin(name).unwrap();
        scenario.task.guidance = guidance;
        let mut s = Metrics::new(&scenario).finish(RunEnd {
            duration_s: 2.0,
            wall_s: 0.5,
            interrupted: false,
            diverged: None,
            final_state: TaskState::Done,
            controller_failure: None,
            stiffness_probes: 0,
            ft_spikes_rejected: 0,
            encoder_glitches: 0,
            stiffness_estimate: None,
            camera_angle_error_deg: Some(CAMERA_ANGLE_DEG),
            reprojection_rms_px: None,
            recalibrations,
            frames_dropped: 0,
            frames_rejected: Default::default(),
            faults_origin_s: None,
            path_length_m: 0.3,
        });
        s.contact_losses = losses;
        s
    }

    #[test]
    fn a_small_force_is_held_to_the_sensor_floor_not_to_a_percentage_of_it() {
        let mut s = summary("flat", Guidance::KnownPath, 0, 0);
        // 1 N: the floors are 3 % and 15 %.
        s.lambda_d_n = 1.0;
        assert_eq!(FORCE.rms_bound_pct(1.0), 3.0);
        assert_eq!(FORCE.max_bound_pct(1.0), 15.0);
        s.force_rms_pct = Some(2.9);
        s.force_max_pct = Some(14.9);
        assert!(FORCE.met(&s));
        s.force_max_pct = Some(15.1);
        assert!(!FORCE.max_met(&s) && FORCE.rms_met(&s));
        let missed = misses(&s, FORCE, KNOWN_PATH);
        assert!(missed
            .iter()
            .any(|m| m.what == "force max %" && m.bound == 15.0));
        // 10 N: the percentages bind.
        s.lambda_d_n = 10.0;
        s.force_rms_pct = Some(1.1);
        s.force_max_pct = Some(4.0);
        assert!(!FORCE.rms_met(&s) && FORCE.max_met(&s));
        assert_eq!(FORCE.max_bound_pct(0.0), FORCE.max_pct);
    }

    #[test]
    fn the_rules_without_a_metric_bound_read_their_constants() {
        use Guidance::*;
        assert!(contact_losses_met(&summary(
            "flat",
            Vision,
            0,
            CONTACT_LOSSES
        )));
        assert!(!contact_losses_met(&summary(
            "flat",
            Vision,
            0,
            CONTACT_LOSSES + 1
        )));
        let moved = summary(CAMERA_MOVE_SCENARIO, Vision, CAMERA_MOVE_RECOVERIES, 0);
        assert!(recovery_required(&moved) && recoveries_met(&moved));
        let none = summary(CAMERA_MOVE_SCENARIO, Vision, CAMERA_MOVE_RECOVERIES - 1, 0);
        assert!(recovery_required(&none) && !recoveries_met(&none));
        assert!(!recovery_required(&summary(
            CAMERA_MOVE_SCENARIO,
            KnownPath,
            0,
            0
        )));
        assert!(!recovery_required(&summary("flat", Vision, 0, 0)));
        assert!(camera_angle_met(&moved));
        // 2 s simulated in 0.5 s wall: 4× real time.
        assert!(!realtime_met(&moved));
        assert!(at_least(Some(REALTIME_FACTOR), REALTIME_FACTOR));
        assert!(!at_least(None, REALTIME_FACTOR) && !at_least(Some(f64::NAN), 0.0));
    }

    #[test]
    fn a_shortfall_names_every_reason_a_case_fails() {
        let mut s = summary("flat", Guidance::KnownPath, 0, 0);
        s.completed = true;
        s.force_rms_pct = Some(0.5);
        s.force_max_pct = Some(2.0);
        s.path_rms_mm = Some(0.05);
        s.path_max_mm = Some(0.2);
        assert!(shortfalls(&s, FORCE, KNOWN_PATH).is_empty());
        s.contact_losses = 3;
        assert_eq!(shortfalls(&s, FORCE, KNOWN_PATH), ["contact losses 3 > 0"]);
        s.completed = false;
        s.failure_reason = Some("time limit".into());
        s.force_max_pct = Some(9.0);
        let why = shortfalls(&s, FORCE, KNOWN_PATH);
        assert_eq!(why.len(), 3, "{why:?}");
        assert_eq!(why[0], "not completed: time limit");
        assert!(why[2].starts_with("force max % 9.0000 > "), "{why:?}");
    }

    #[test]
    fn a_miss_names_the_metric_its_value_and_bound() {
        let miss = Miss {
            what: "path max mm",
            value: Some(1.23456),
            bound: 1.0,
        };
        assert_eq!(miss.to_string(), "path max mm 1.2346 > 1");
        let missing = Miss {
            value: None,
            ..miss
        };
        assert_eq!(missing.to_string(), "path max mm missing");
    }
}
