//! The report of `visforce paper`: the table of every metric's worst seed against SPEC §7's
//! targets, and `report.md` around it.

use std::fmt::Write as _;

use visforce_sim::scenario::Guidance;
use visforce_sim::targets::{
    self, PathTarget, CAMERA_ANGLE_DEG, CAMERA_MOVE_RECOVERIES, CAMERA_MOVE_SCENARIO,
    CONTACT_LOSSES, FORCE, KNOWN_PATH, REALTIME_FACTOR, VISION_PATH,
};
use visforce_sim::Summary;

use super::PaperArgs;

/// One target of SPEC §7 and how a summary meets it: the bounds and the rules are
/// [`visforce_sim::targets`]; here only how the report shows them.
struct Target {
    name: &'static str,
    limit: String,
    value: fn(&Summary) -> Option<f64>,
    ok: fn(&Summary) -> Option<bool>,
    digits: usize,
}

/// `met` where `value` is known; `None` (no mark) for a metric the run did not produce.
fn judged(value: Option<f64>, met: bool) -> Option<bool> {
    value.map(|_| met)
}

fn targets() -> Vec<Target> {
    let vision_max = VISION_PATH.max_mm.unwrap_or(f64::INFINITY);
    vec![
        Target {
            name: "completed",
            limit: "yes".to_owned(),
            value: |s| Some(f64::from(u8::from(s.completed))),
            ok: |s| Some(s.completed),
            digits: 0,
        },
        Target {
            name: "force RMS %",
            limit: format!("≤ {}", FORCE.rms_pct),
            value: |s| s.force_rms_pct,
            ok: |s| judged(s.force_rms_pct, FORCE.rms_met(s)),
            digits: 2,
        },
        Target {
            name: "force max %",
            limit: format!("≤ {}", FORCE.max_pct),
            value: |s| s.force_max_pct,
            ok: |s| judged(s.force_max_pct, FORCE.max_met(s)),
            digits: 2,
        },
        Target {
            name: "contact losses",
            limit: if CONTACT_LOSSES == 0 {
                "0".to_owned()
            } else {
                format!("≤ {CONTACT_LOSSES}")
            },
            value: |s| Some(f64::from(s.contact_losses)),
            ok: |s| Some(targets::contact_losses_met(s)),
            digits: 0,
        },
        Target {
            name: "path RMS mm",
            limit: format!(
                "≤ {} (known path ≤ {})",
                VISION_PATH.rms_mm, KNOWN_PATH.rms_mm
            ),
            value: |s| s.path_rms_mm,
            ok: |s| judged(s.path_rms_mm, PathTarget::for_summary(s).rms_met(s)),
            digits: 3,
        },
        Target {
            name: "path max mm",
            limit: format!("≤ {vision_max} (vision)"),
            value: |s| s.path_max_mm,
            ok: |s| {
                let target = PathTarget::for_summary(s);
                target.max_mm?;
                judged(s.path_max_mm, target.max_met(s))
            },
            digits: 3,
        },
        Target {
            name: "R̂ error deg",
            limit: format!("≤ {CAMERA_ANGLE_DEG}"),
            value: |s| s.camera_angle_error_deg,
            ok: |s| judged(s.camera_angle_error_deg, targets::camera_angle_met(s)),
            digits: 3,
        },
        Target {
            name: "reprojection px",
            limit: "—".to_owned(),
            value: |s| s.reprojection_rms_px,
            ok: |_| None,
            digits: 3,
        },
        Target {
            name: "recalibrations",
            limit: format!("{CAMERA_MOVE_SCENARIO} ≥ {CAMERA_MOVE_RECOVERIES}"),
            value: |s| Some(f64::from(s.recalibrations)),
            ok: |s| targets::recovery_required(s).then(|| targets::recoveries_met(s)),
            digits: 0,
        },
        Target {
            name: "real-time factor",
            limit: format!("≥ {REALTIME_FACTOR}"),
            value: |s| Some(s.realtime_factor),
            ok: |s| Some(targets::realtime_met(s)),
            digits: 0,
        },
    ]
}

/// The worst of several seeds' summaries for one metric (larger is worse, except "completed").
fn worst<'a>(runs: &'a [(u64, Summary)], target: &Target) -> Option<&'a (u64, Summary)> {
    runs.iter().max_by(|a, b| {
        let key = |s: &Summary| match (target.ok)(s) {
            Some(false) => (1, (target.value)(s).unwrap_or(f64::INFINITY)),
            _ => (0, (target.value)(s).unwrap_or(0.0)),
        };
        let (ka, kb) = (key(&a.1), key(&b.1));
        let flip = if target.name == "real-time factor" || target.name == "completed" {
            -1.0
        } else {
            1.0
        };
        ka.0.cmp(&kb.0)
            .then((ka.1 * flip).total_cmp(&(kb.1 * flip)))
    })
}

/// The report table: one row per scenario, the worst seed's value per target, ✓/✗.
pub fn report_table(results: &[(String, Vec<(u64, Summary)>)]) -> String {
    let targets = targets();
    let mut out = String::new();
    let _ = write!(out, "| scenario |");
    for t in &targets {
        let _ = write!(out, " {} ({}) |", t.name, t.limit);
    }
    let _ = writeln!(out);
    let _ = write!(out, "|---|");
    for _ in &targets {
        let _ = write!(out, "---|");
    }
    let _ = writeln!(out);
    for (name, runs) in results {
        let _ = write!(out, "| {name} |");
        for t in &targets {
            let cell = match worst(runs, t) {
                Some((_, s)) => {
                    let mark = match (t.ok)(s) {
                        Some(true) => " ✓",
                        Some(false) => " ✗",
                        None => "",
                    };
                    match (t.value)(s) {
                        Some(v) if t.name == "completed" => {
                            format!("{}{mark}", if v > 0.5 { "yes" } else { "no" })
                        }
                        Some(v) => format!("{v:.*}{mark}", t.digits),
                        None => "—".to_owned(),
                    }
                }
                None => "—".to_owned(),
            };
            let _ = write!(out, " {cell} |");
        }
        let _ = writeln!(out);
    }
    out
}

pub(super) fn report_markdown(
    grouped: &[(String, Vec<(u64, Summary)>)],
    table: &str,
    args: &PaperArgs,
    many: bool,
    wall: f64,
    interrupted_note: Option<&str>,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# visforce — the paper's experiments\n");
    if let Some(note) = interrupted_note {
        let _ = writeln!(md, "{note}");
    }
    let _ = writeln!(
        md,
        "Xiao, Ghosh, Xi & Tarn (IEEE TCST 2000), Section V, simulated: the four built-in scenarios, seeds {:?}{}. \
Each cell is the worst seed's value; ✓/✗ against SPEC §7. Wall time for the suite: {wall:.2} s.\n",
        args.seeds,
        if args.sets.is_empty() { String::new() } else { format!(", with {}", args.sets.join(" ")) }
    );
    let _ = writeln!(md, "{table}");
    let _ = writeln!(
        md,
        "Guidance: {}.\n",
        grouped
            .first()
            .and_then(|(_, r)| r.first())
            .map_or("—", |(_, s)| s.guidance.as_str())
    );
    for (name, runs) in grouped {
        let Some((seed, s)) = runs.first() else {
            continue;
        };
        let dir = if many {
            format!("{name}-seed{seed}")
        } else {
            name.clone()
        };
        let _ = writeln!(md, "## {name}\n");
        let _ = writeln!(
            md,
            "Seed {seed}: force RMS {} %, path RMS {} mm, {} contact losses, duration {:.1} s.\n",
            s.force_rms_pct.map_or("—".into(), |v| format!("{v:.2}")),
            s.path_rms_mm.map_or("—".into(), |v| format!("{v:.3}")),
            s.contact_losses,
            s.duration_s
        );
        let _ = writeln!(
            md,
            "![{name}: contact force]({dir}/force.png)\n![{name}: tip path]({dir}/path.png)\n"
        );
        if s.guidance == Guidance::Vision {
            let _ = writeln!(
                md,
                "![{name}: a camera frame with what the controller detected and planned]({dir}/frame.png)\n"
            );
            if s.recalibrations > 0 {
                let _ = writeln!(
                    md,
                    "Camera move detected and recovered {} time(s); {:.1} s in `hold` (excluded from the path metric); final R̂ error {} deg.\n",
                    s.recalibrations,
                    s.recalibration_s,
                    s.camera_angle_error_deg.map_or("—".into(), |v| format!("{v:.3}"))
                );
            }
        }
    }
    md
}
