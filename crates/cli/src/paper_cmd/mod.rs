//! `visforce paper`: the paper's experiments — the four built-in scenarios — with a report of
//! every metric against SPEC §7's targets (SPEC §5).

mod report;

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{anyhow, Context};
use clap::Args;
use visforce_sim::{Scenario, Summary};

use crate::run_cmd::{prepare_output, resolve_scenario, run_scenario, PreparedOutput, RunOutput};
use crate::signals::{self, Interrupt};
use crate::suite::{on_all_cores, SuiteOutput};
use crate::Failure;
use report::{report_markdown, report_table};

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
        // Interrupted before its first tick, a run never started: it leaves no stub (whether
        // the interrupt came just before or just after its start is the machine's speed).
        if let Ok(s) = &outcome {
            if s.interrupted && s.duration_s <= 0.0 {
                let _ = std::fs::remove_dir_all(jobs[i].output.dir());
                return Ok(None);
            }
        }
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
        outcome.map(Some)
    })?;
    slots
        .into_iter()
        .map(|slot| slot.transpose().map(Option::flatten))
        .collect()
}
