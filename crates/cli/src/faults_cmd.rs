//! `visforce faults`: the fault catalogue of issue 7 (`visforce_sim::catalogue`) on both cores,
//! with `out/faults/report.md` — fault, expected reaction, observed reaction, force max %, path
//! max, final state, pass/fail. Exit 0 only when every case passes.

use std::fmt::Write as _;
use std::fs;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{anyhow, Context};
use clap::Args;
use visforce_sim::catalogue::{run_case, FaultCase, Outcome, Verdict, CATALOGUE};

use crate::signals::{self, Interrupt};
use crate::suite::{on_all_cores, SuiteOutput};
use crate::Failure;

/// Arguments of `visforce faults`.
#[derive(Debug, Args)]
pub struct FaultsArgs {
    /// Output directory.
    #[arg(long, default_value = "out/faults")]
    pub out: PathBuf,
    /// Seed of every run.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Run only these cases (comma separated names; `visforce faults --list` shows them).
    #[arg(long, value_delimiter = ',')]
    pub only: Vec<String>,
    /// Override a key in every case (repeatable) before the case's own assignments, e.g.
    /// `--set robot.model=ur5` or `--set sim.engine=mujoco`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// List the cases and exit.
    #[arg(long)]
    pub list: bool,
}

/// One finished case.
struct Done {
    case: &'static FaultCase,
    outcome: Outcome,
    verdict: Verdict,
}

/// `visforce faults`.
pub fn run(args: FaultsArgs) -> Result<u8, Failure> {
    if args.list {
        for case in CATALOGUE {
            crate::outln!("{:<28} {}", case.name, case.fault)?;
        }
        return Ok(0);
    }
    let cases: Vec<&'static FaultCase> = if args.only.is_empty() {
        CATALOGUE.iter().collect()
    } else {
        args.only
            .iter()
            .map(|name| {
                CATALOGUE.iter().find(|c| c.name == name).ok_or_else(|| {
                    Failure::input(anyhow!(
                        "--only {name}: no such case (`visforce faults --list` shows them)"
                    ))
                })
            })
            .collect::<Result<_, _>>()?
    };
    if i64::try_from(args.seed).is_err() {
        return Err(Failure::input(anyhow!(
            "--seed {}: expected ≤ {} (a TOML integer)",
            args.seed,
            i64::MAX
        )));
    }
    for case in &cases {
        let scenario = visforce_sim::catalogue::scenario_with(case, args.seed, &args.sets)
            .map_err(|e| Failure::input(anyhow::Error::new(e).context(case.name)))?;
        visforce_sim::engine::check_engine(&scenario)
            .map_err(|e| Failure::input(anyhow::Error::new(e).context(case.name)))?;
    }
    let suite = SuiteOutput::prepare(&args.out)?;
    let partial = suite.partial().to_owned();

    let started = Instant::now();
    let interrupt = signals::install();
    let done = run_all(&cases, args.seed, &args.sets, &interrupt)?;
    let interrupted = interrupt.is_set() || done.iter().any(|d| d.outcome.summary.interrupted);
    let wall = started.elapsed().as_secs_f64();
    let table = report_table(&done);
    let passed = done.iter().filter(|d| d.verdict.pass).count();
    let mut report = String::new();
    let _ = writeln!(report, "# visforce — the fault catalogue (issue 7)\n");
    if interrupted {
        let _ = writeln!(
            report,
            "**Interrupted**: {} of {} cases ran.\n",
            done.len(),
            cases.len()
        );
    }
    let _ = writeln!(
        report,
        "Seed {}; {passed} of {} cases pass; {wall:.1} s wall on both cores. Each case is a built-in \
         scenario with the fault injected (`visforce faults --list`; the scenario keys are in \
         the README). Force max is the true contact force's largest error from the end of the \
         first ramp, in % of λ_d.\n",
        args.seed,
        done.len()
    );
    if !args.sets.is_empty() {
        let _ = writeln!(
            report,
            "Every case with `{}` (before the case's own assignments).\n",
            args.sets.join("`, `")
        );
    }
    report.push_str(&table);
    let shortfalls: Vec<&Done> = done.iter().filter(|d| d.case.shortfall.is_some()).collect();
    if !shortfalls.is_empty() {
        let _ = writeln!(report, "\n## Not met yet\n");
        for d in shortfalls {
            let _ = writeln!(
                report,
                "- `{}`: {}.",
                d.case.name,
                d.case.shortfall.unwrap_or_default()
            );
        }
    }

    let env = Failure::environment;
    suite.begin()?;
    fs::write(partial.join("report.md"), &report)
        .context("writing report.md")
        .map_err(env)?;
    let mut lines = String::new();
    for d in &done {
        let json = serde_json::json!({
            "case": d.case.name,
            "pass": d.verdict.pass,
            "observed": d.verdict.observed,
            "summary": d.outcome.summary,
        });
        let _ = writeln!(lines, "{json}");
    }
    fs::write(partial.join("summaries.jsonl"), lines)
        .context("writing summaries.jsonl")
        .map_err(env)?;
    let final_dir = suite.finish(interrupted)?;

    crate::out!("{table}")?;
    crate::outln!(
        "\n{passed} of {} cases pass in {wall:.1} s; report: {}",
        done.len(),
        final_dir.join("report.md").display()
    )?;
    Ok(exit_code(
        interrupted.then(|| interrupt.exit_code()),
        passed,
        done.len(),
        cases.len(),
    ))
}

/// The exit code: the signal's after an interrupt, 0 when every case asked for ran and
/// passed, 1 otherwise.
fn exit_code(interrupted: Option<u8>, passed: usize, ran: usize, asked: usize) -> u8 {
    match interrupted {
        Some(code) => code,
        None if passed == ran && ran == asked => 0,
        None => 1,
    }
}

/// The report's result cell of a case.
fn result_cell(pass: bool, shortfall: bool) -> &'static str {
    match (pass, shortfall) {
        (true, _) => "pass",
        (false, true) => "**FAIL** (not met yet)",
        (false, false) => "**FAIL**",
    }
}

/// Runs the cases on all cores; after a signal no worker takes another case.
fn run_all(
    cases: &[&'static FaultCase],
    seed: u64,
    sets: &[String],
    interrupt: &Interrupt,
) -> Result<Vec<Done>, Failure> {
    let slots = on_all_cores(cases.len(), interrupt, |i| {
        let case = cases[i];
        let (mut outcome, verdict) = run_case(case, seed, sets, interrupt.flag())
            .map_err(|e| Failure::environment(anyhow::Error::new(e).context(case.name)))?;
        // The checks have read the records; the report needs only the summary (a case's
        // records are ≈ 15 MB: all 35 kept made the catalogue peak at 0.5 GB).
        outcome.records = Vec::new();
        eprintln!(
            "{} {}: {}",
            if verdict.pass { "pass" } else { "FAIL" },
            case.name,
            verdict.observed
        );
        Ok(Done {
            case,
            outcome,
            verdict,
        })
    })?;
    slots.into_iter().flatten().collect()
}

/// The report's table: one row per case.
fn report_table(done: &[Done]) -> String {
    let mut out = String::from(
        "| case | fault | expected reaction | observed reaction | force max % | path max mm | final state | result |\n|---|---|---|---|---|---|---|---|\n",
    );
    for d in done {
        let s = &d.outcome.summary;
        let _ = writeln!(
            out,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} |",
            d.case.name,
            d.case.fault,
            d.case.expected,
            d.verdict.observed.replace('|', "/"),
            s.force_max_pct.map_or("—".into(), |v| format!("{v:.2}")),
            s.path_max_mm.map_or("—".into(), |v| format!("{v:.3}")),
            s.final_state.as_str(),
            result_cell(d.verdict.pass, d.case.shortfall.is_some())
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_complete_all_pass_run_exits_zero() {
        assert_eq!(exit_code(None, 3, 3, 3), 0);
        assert_eq!(exit_code(None, 2, 3, 3), 1);
        // A case that never ran is not a pass.
        assert_eq!(exit_code(None, 2, 2, 3), 1);
        assert_eq!(exit_code(Some(130), 3, 3, 3), 130);
    }

    #[test]
    fn a_failing_case_is_marked_and_a_known_shortfall_says_so() {
        assert_eq!(result_cell(true, true), "pass");
        assert_eq!(result_cell(false, false), "**FAIL**");
        assert_eq!(result_cell(false, true), "**FAIL** (not met yet)");
    }
}
