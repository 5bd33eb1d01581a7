//! `visforce paper`: the paper's experiments — the four built-in scenarios — with a report of
//! every metric against SPEC §7's targets (SPEC §5).

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::Context;
use clap::Args;
use visforce_sim::{Scenario, Summary};

use crate::run_cmd::{interrupt_flag, resolve_scenario, run_scenario};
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

/// One target of SPEC §7 and how a summary meets it.
struct Target {
    name: &'static str,
    limit: &'static str,
    value: fn(&Summary) -> Option<f64>,
    ok: fn(&Summary) -> Option<bool>,
    digits: usize,
}

fn targets() -> Vec<Target> {
    vec![
        Target {
            name: "completed",
            limit: "yes",
            value: |s| Some(f64::from(u8::from(s.completed))),
            ok: |s| Some(s.completed),
            digits: 0,
        },
        Target {
            name: "force RMS %",
            limit: "≤ 1",
            value: |s| s.force_rms_pct,
            ok: |s| s.force_rms_pct.map(|v| v <= 1.0),
            digits: 2,
        },
        Target {
            name: "force max %",
            limit: "≤ 5",
            value: |s| s.force_max_pct,
            ok: |s| s.force_max_pct.map(|v| v <= 5.0),
            digits: 2,
        },
        Target {
            name: "contact losses",
            limit: "0",
            value: |s| Some(f64::from(s.contact_losses)),
            ok: |s| Some(s.contact_losses == 0),
            digits: 0,
        },
        Target {
            name: "path RMS mm",
            limit: "≤ 0.5 (known path ≤ 0.1)",
            value: |s| s.path_rms_mm,
            ok: |s| {
                s.path_rms_mm
                    .map(|v| v <= if s.guidance == "vision" { 0.5 } else { 0.1 })
            },
            digits: 3,
        },
        Target {
            name: "path max mm",
            limit: "≤ 2",
            value: |s| s.path_max_mm,
            ok: |s| s.path_max_mm.map(|v| v <= 2.0),
            digits: 3,
        },
        Target {
            name: "R̂ error deg",
            limit: "≤ 0.2",
            value: |s| s.camera_angle_error_deg,
            ok: |s| s.camera_angle_error_deg.map(|v| v <= 0.2),
            digits: 3,
        },
        Target {
            name: "reprojection px",
            limit: "—",
            value: |s| s.reprojection_rms_px,
            ok: |_| None,
            digits: 3,
        },
        Target {
            name: "recalibrations",
            limit: "camera-moved ≥ 1",
            value: |s| Some(f64::from(s.recalibrations)),
            ok: |s| {
                (s.scenario == "camera-moved" && s.guidance == "vision")
                    .then_some(s.recalibrations >= 1)
            },
            digits: 0,
        },
        Target {
            name: "real-time factor",
            limit: "≥ 200",
            value: |s| Some(s.realtime_factor),
            ok: |s| Some(s.realtime_factor >= 200.0),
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

/// `visforce paper`.
pub fn run(args: PaperArgs) -> Result<u8, Failure> {
    let started = Instant::now();
    let many = args.seeds.len() > 1;
    // Resolve every scenario first: bad input is refused before anything runs or is written.
    let mut jobs: Vec<(Scenario, PathBuf)> = Vec::new();
    for name in PAPER_SCENARIOS {
        for &seed in &args.seeds {
            let scenario = resolve_scenario(name, Some(seed), &args.sets)?;
            visforce_sim::Simulation::new(&scenario).map_err(|e| Failure::input(e.into()))?;
            jobs.push((scenario, run_dir(&args.out, name, seed, many)));
        }
    }
    fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))
        .map_err(Failure::run)?;
    let interrupt = interrupt_flag();
    let results = run_parallel(&jobs, &interrupt)?;

    let mut grouped: Vec<(String, Vec<(u64, Summary)>)> = Vec::new();
    for ((scenario, _), summary) in jobs.iter().zip(results) {
        match grouped.iter_mut().find(|(n, _)| *n == scenario.name) {
            Some((_, runs)) => runs.push((scenario.seed, summary)),
            None => grouped.push((scenario.name.clone(), vec![(scenario.seed, summary)])),
        }
    }
    let table = report_table(&grouped);
    let wall = started.elapsed().as_secs_f64();
    let report = report_markdown(&grouped, &table, &args, many, wall);
    fs::write(args.out.join("report.md"), report)
        .context("writing report.md")
        .map_err(Failure::run)?;
    if args.json {
        for (_, runs) in &grouped {
            for (_, s) in runs {
                println!(
                    "{}",
                    serde_json::to_string(s).map_err(|e| Failure::run(e.into()))?
                );
            }
        }
    } else {
        print!("{table}");
        println!(
            "\n{} runs in {wall:.2} s wall; report: {}",
            jobs.len(),
            args.out.join("report.md").display()
        );
    }
    let all: Vec<&Summary> = grouped
        .iter()
        .flat_map(|(_, r)| r.iter().map(|(_, s)| s))
        .collect();
    Ok(if all.iter().any(|s| s.interrupted) {
        130
    } else if all.iter().all(|s| s.completed) {
        0
    } else {
        1
    })
}

/// Runs the jobs on all cores (a shared queue, one worker per core).
fn run_parallel(
    jobs: &[(Scenario, PathBuf)],
    interrupt: &AtomicBool,
) -> Result<Vec<Summary>, Failure> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<Result<Summary, Failure>>>> =
        Mutex::new((0..jobs.len()).map(|_| None).collect());
    let workers = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(jobs.len())
        .max(1);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some((scenario, dir)) = jobs.get(i) else {
                    break;
                };
                let label = format!("{} seed {}", scenario.name, scenario.seed);
                let outcome =
                    run_scenario(scenario, dir, false, &label, interrupt, None).map(|o| o.summary);
                if let Ok(s) = &outcome {
                    eprintln!(
                        "{label}: {} in {:.2} s",
                        if s.completed {
                            "completed"
                        } else {
                            "not completed"
                        },
                        s.wall_s
                    );
                }
                if let Ok(mut slots) = results.lock() {
                    slots[i] = Some(outcome);
                }
            });
        }
    });
    let slots = results
        .into_inner()
        .map_err(|_| Failure::run(anyhow::anyhow!("a worker thread panicked")))?;
    slots
        .into_iter()
        .map(|slot| {
            slot.unwrap_or_else(|| Err(Failure::run(anyhow::anyhow!("a run did not report"))))
        })
        .collect()
}

fn report_markdown(
    grouped: &[(String, Vec<(u64, Summary)>)],
    table: &str,
    args: &PaperArgs,
    many: bool,
    wall: f64,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# visforce — the paper's experiments\n");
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
