//! `visforce paper`: the paper's experiments — the four built-in scenarios — with a report of
//! every metric against SPEC §7's targets (SPEC §5).

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use clap::Args;
use visforce_sim::targets::{
    PathTarget, CAMERA_ANGLE_DEG, FORCE, KNOWN_PATH, REALTIME_FACTOR, VISION_PATH,
};
use visforce_sim::{Scenario, Summary};

use crate::run_cmd::{prepare_output, resolve_scenario, run_scenario, PreparedOutput, RunOutput};
use crate::signals::{self, Interrupt};
use crate::suite::{on_all_cores, SuiteOutput};
use crate::Failure;

/// The scenarios of the paper's Section V, in report order.
pub const PAPER_SCENARIOS: [&str; 4] = ["flat", "sloped", "curved", "camera-moved"];

/// Arguments of `visforce paper`.
#[derive(Debug, Args)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "out/paper")]
    pub out: PathBuf,
    /// Seeds to run each scenario with, e.g. `--seeds 1,2,3,4,5` (the report shows the worst).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub seeds: Vec<u64>,
    /// Override a key in every scenario (repeatable), e.g. `--set task.guidance=known_path`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Print the summaries as JSON lines instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// One target of SPEC §7 and how a summary meets it (the bounds: [`visforce_sim::targets`]).
struct Target {
    name: &'static str,
    limit: String,
    value: fn(&Summary) -> Option<f64>,
    ok: fn(&Summary) -> Option<bool>,
    digits: usize,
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
            ok: |s| s.force_rms_pct.map(|v| v <= FORCE.rms_pct),
            digits: 2,
        },
        Target {
            name: "force max %",
            limit: format!("≤ {}", FORCE.max_pct),
            value: |s| s.force_max_pct,
            ok: |s| s.force_max_pct.map(|v| v <= FORCE.max_pct),
            digits: 2,
        },
        Target {
            name: "contact losses",
            limit: "0".to_owned(),
            value: |s| Some(f64::from(s.contact_losses)),
            ok: |s| Some(s.contact_losses == 0),
            digits: 0,
        },
        Target {
            name: "path RMS mm",
            limit: format!(
                "≤ {} (known path ≤ {})",
                VISION_PATH.rms_mm, KNOWN_PATH.rms_mm
            ),
            value: |s| s.path_rms_mm,
            ok: |s| {
                let bound = PathTarget::for_summary(s).rms_mm;
                s.path_rms_mm.map(|v| v <= bound)
            },
            digits: 3,
        },
        Target {
            name: "path max mm",
            limit: format!("≤ {vision_max} (vision)"),
            value: |s| s.path_max_mm,
            ok: |s| {
                let bound = PathTarget::for_summary(s).max_mm?;
                s.path_max_mm.map(|v| v <= bound)
            },
            digits: 3,
        },
        Target {
            name: "R̂ error deg",
            limit: format!("≤ {CAMERA_ANGLE_DEG}"),
            value: |s| s.camera_angle_error_deg,
            ok: |s| s.camera_angle_error_deg.map(|v| v <= CAMERA_ANGLE_DEG),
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
            limit: "camera-moved ≥ 1".to_owned(),
            value: |s| Some(f64::from(s.recalibrations)),
            ok: |s| {
                (s.scenario == "camera-moved" && s.guidance == "vision")
                    .then_some(s.recalibrations >= 1)
            },
            digits: 0,
        },
        Target {
            name: "real-time factor",
            limit: format!("≥ {REALTIME_FACTOR}"),
            value: |s| Some(s.realtime_factor),
            ok: |s| Some(s.realtime_factor >= REALTIME_FACTOR),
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

fn run_dir(out: &Path, name: &str, seed: u64, many: bool) -> PathBuf {
    if many {
        out.join(format!("{name}-seed{seed}"))
    } else {
        out.join(name)
    }
}

/// One scenario run of the suite and where it writes.
struct Job {
    scenario: Scenario,
    output: PreparedOutput,
}

/// `visforce paper`.
///
/// Everything is checked before anything runs: the scenarios, the seeds (no repeats), and the
/// output directories (`OUT`, `OUT.partial`, `OUT.interrupted`: absent, empty or visforce's,
/// and not in use). The suite is written into `OUT.partial/` and renamed to `OUT` when every
/// run has finished. An interrupted suite never replaces `OUT`: the runs that finished are
/// kept in `OUT.interrupted/` with a report that says what did not run.
pub fn run(args: PaperArgs) -> Result<u8, Failure> {
    let started = Instant::now();
    if args.seeds.is_empty() {
        return Err(Failure::input(anyhow!(
            "--seeds: expected at least one seed"
        )));
    }
    for (i, seed) in args.seeds.iter().enumerate() {
        if args.seeds[..i].contains(seed) {
            return Err(Failure::input(anyhow!(
                "--seeds: seed {seed} is given twice (each seed's runs would overwrite the other's)"
            )));
        }
    }
    let many = args.seeds.len() > 1;
    let out = &args.out;
    let suite = SuiteOutput::prepare(out)?;
    let partial = suite.partial().to_owned();
    let mut jobs: Vec<Job> = Vec::new();
    for name in PAPER_SCENARIOS {
        for &seed in &args.seeds {
            let scenario = resolve_scenario(name, Some(seed), "--seeds", &args.sets)?;
            visforce_sim::Simulation::new(&scenario).map_err(|e| Failure::input(e.into()))?;
            let output = prepare_output(&RunOutput {
                dir: run_dir(&partial, name, seed, many),
                frames: None,
                lock: false,
            })?;
            jobs.push(Job { scenario, output });
        }
    }

    let env = Failure::environment;
    suite.begin()?;
    let interrupt = signals::install();
    let results = run_parallel(&jobs, &interrupt)?;

    let mut grouped: Vec<(String, Vec<(u64, Summary)>)> = Vec::new();
    let mut not_run: Vec<String> = Vec::new();
    for (job, result) in jobs.iter().zip(results) {
        let scenario = &job.scenario;
        let Some(summary) = result else {
            not_run.push(format!("{} seed {}", scenario.name, scenario.seed));
            continue;
        };
        match grouped.iter_mut().find(|(n, _)| *n == scenario.name) {
            Some((_, runs)) => runs.push((scenario.seed, summary)),
            None => grouped.push((scenario.name.clone(), vec![(scenario.seed, summary)])),
        }
    }
    let all: Vec<&Summary> = grouped
        .iter()
        .flat_map(|(_, r)| r.iter().map(|(_, s)| s))
        .collect();
    let interrupted = interrupt.is_set() || all.iter().any(|s| s.interrupted);
    let table = report_table(&grouped);
    let wall = started.elapsed().as_secs_f64();
    let note = interrupted.then(|| {
        let cut: Vec<String> = grouped
            .iter()
            .flat_map(|(n, r)| {
                r.iter()
                    .filter(|(_, s)| s.interrupted)
                    .map(move |(seed, _)| format!("{n} seed {seed}"))
            })
            .collect();
        format!(
            "**Interrupted.** {} of {} runs finished; cut short: {}; not run: {}. \
             `{}` (an earlier complete result, if any) was left as it was.\n",
            all.iter().filter(|s| !s.interrupted).count(),
            jobs.len(),
            if cut.is_empty() {
                "none".to_owned()
            } else {
                cut.join(", ")
            },
            if not_run.is_empty() {
                "none".to_owned()
            } else {
                not_run.join(", ")
            },
            out.display()
        )
    });
    let report = report_markdown(&grouped, &table, &args, many, wall, note.as_deref());
    fs::write(partial.join("report.md"), report)
        .context("writing report.md")
        .map_err(env)?;
    let final_dir = suite.finish(interrupted)?;
    if args.json {
        for s in &all {
            let json = serde_json::to_string(s).map_err(|e| env(e.into()))?;
            crate::outln!("{json}")?;
        }
    } else {
        crate::out!("{table}")?;
        crate::outln!(
            "\n{} runs in {wall:.2} s wall; report: {}",
            all.len(),
            final_dir.join("report.md").display()
        )?;
    }
    Ok(if interrupted {
        interrupt.exit_code()
    } else if all.iter().all(|s| s.completed) {
        0
    } else {
        1
    })
}

/// Runs the jobs on all cores. After a signal no worker takes another job: those jobs' slots
/// stay `None`. The first run that failed to write ends the suite with its error.
fn run_parallel(jobs: &[Job], interrupt: &Interrupt) -> Result<Vec<Option<Summary>>, Failure> {
    let slots = on_all_cores(jobs.len(), interrupt, |i| {
        let scenario = &jobs[i].scenario;
        let label = format!("{} seed {}", scenario.name, scenario.seed);
        let outcome =
            run_scenario(scenario, &jobs[i].output, false, &label, interrupt).map(|o| o.summary);
        if let Ok(s) = &outcome {
            eprintln!(
                "{label}: {} in {:.2} s",
                if s.interrupted {
                    "interrupted"
                } else if s.completed {
                    "completed"
                } else {
                    "not completed"
                },
                s.wall_s
            );
        }
        outcome
    })?;
    slots.into_iter().map(|slot| slot.transpose()).collect()
}

fn report_markdown(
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
        if s.guidance == "vision" {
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
