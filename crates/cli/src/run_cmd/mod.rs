//! `visforce run`: one scenario through the workcell, with its log, summary and figures
//! (SPEC §5, §6).

mod csv_sink;
mod outputs;
pub(crate) mod progress;
mod text;

use std::fs;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use visforce_sim::{Scenario, SimError, Simulation, Summary};

use crate::outdir::{self, Kind, OutputLock};
use crate::signals::{self, Interrupt};
use crate::Failure;
use csv_sink::CsvSink;
use outputs::write_outputs;
use progress::Progress;
pub use text::summary_text;

/// Arguments of `visforce run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// A built-in scenario (flat, sloped, curved, camera-moved) or a scenario TOML file.
    pub scenario: String,
    /// Override a scenario key, e.g. `--set surface.tilt_deg=25` (repeatable, applied in order).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Seed of every random stream (overrides the scenario's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (default: out/NAME, NAME the scenario).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the summary as JSON on stdout (and no progress bar).
    #[arg(long)]
    pub json: bool,
    /// Save the camera frames the controller receives as PNG files in this directory.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// With `--frames`: save every Nth frame (the reference image is always saved).
    #[arg(long, default_value_t = 10, value_name = "N")]
    pub frame_every: u64,
}

/// Where and how often frames are saved.
#[derive(Debug, Clone)]
pub struct FrameOptions {
    pub dir: PathBuf,
    pub every: u64,
}

/// The scenario of `spec` with the seed (from the flag named `seed_flag`) and `--set` applied
/// (bad input: exit code 2). The scenario's name must be a plain file name: it names the
/// default output directory.
pub fn resolve_scenario(
    spec: &str,
    seed: Option<u64>,
    seed_flag: &str,
    sets: &[String],
) -> Result<Scenario, Failure> {
    let mut scenario = Scenario::load(spec).map_err(|e| Failure::input(e.into()))?;
    if let Some(seed) = seed {
        if i64::try_from(seed).is_err() {
            return Err(Failure::input(anyhow::anyhow!(
                "{seed_flag} {seed}: expected ≤ {} (a TOML integer)",
                i64::MAX
            )));
        }
        scenario.seed = seed;
    }
    for assignment in sets {
        scenario
            .set(assignment)
            .map_err(|e| Failure::input(e.into()))?;
    }
    check_plain_name(&scenario.name, spec)?;
    Ok(scenario)
}

/// A scenario's `name` must be usable as one directory name: not empty, no path separators,
/// not `.`/`..`, no leading dot or control characters, at most 64 bytes.
fn check_plain_name(name: &str, origin: &str) -> Result<(), Failure> {
    let plain = !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | '+'));
    if plain {
        return Ok(());
    }
    Err(Failure::input(anyhow::anyhow!(
        "{origin}: name: expected a plain file name (letters, digits, - _ . +, not starting \
         with a dot, at most 64 bytes), got {name:?}"
    )))
}

/// Everything one run produced.
pub struct RunOutcome {
    pub summary: Summary,
    pub dir: PathBuf,
}

/// Where one run writes.
#[derive(Debug, Clone)]
pub struct RunOutput {
    /// The run directory (written as `DIR.partial/`, renamed at the end).
    pub dir: PathBuf,
    /// Camera frames saved as PNG files, if asked.
    pub frames: Option<FrameOptions>,
    /// Take the lock `DIR.lock` (off when a suite's lock already covers `dir`).
    pub lock: bool,
}

/// What a run may write, checked and locked before anything runs (exit 2 on refusal).
pub struct PreparedOutput {
    output: RunOutput,
    partial: PathBuf,
    _lock: Option<OutputLock>,
}

impl PreparedOutput {
    /// The run's own directory.
    pub fn dir(&self) -> &std::path::Path {
        &self.output.dir
    }
}

/// Checks `output` (and locks it): the run directory and its `.partial` are absent, empty or
/// wholly visforce's; `--frames` does not overlap them and is absent, empty or a frames
/// directory of visforce's.
pub fn prepare_output(output: &RunOutput) -> Result<PreparedOutput, Failure> {
    let dir = &output.dir;
    outdir::check_output_path(dir, "--out")?;
    let lock = if output.lock {
        Some(OutputLock::acquire(dir, "--out")?)
    } else {
        None
    };
    outdir::check_replaceable(dir, Kind::Run, "--out")?;
    let partial = outdir::sibling(dir, ".partial");
    outdir::check_replaceable(&partial, Kind::Run, "the unfinished output")?;
    if let Some(frames) = &output.frames {
        outdir::check_output_path(&frames.dir, "--frames")?;
        for (other, what) in [(dir, "--out"), (&partial, "its .partial directory")] {
            if outdir::overlaps(&frames.dir, other) {
                return Err(Failure::input(anyhow::anyhow!(
                    "--frames {}: overlaps {what} {}: the frames would be lost when the run \
                     directory is renamed; choose a directory outside it",
                    frames.dir.display(),
                    other.display()
                )));
            }
        }
        outdir::check_replaceable(&frames.dir, Kind::Frames, "--frames")?;
    }
    Ok(PreparedOutput {
        output: output.clone(),
        partial,
        _lock: lock,
    })
}

/// Runs `scenario` into the prepared output (via `DIR.partial/`): the log, summary and
/// figures. An interrupt ends the simulation or skips the remaining figures; the summary then
/// says `"interrupted": true` and the directory is renamed all the same.
pub fn run_scenario(
    scenario: &Scenario,
    prepared: &PreparedOutput,
    show_progress: bool,
    label: &str,
    interrupt: &Interrupt,
) -> Result<RunOutcome, Failure> {
    let mut sim = Simulation::new(scenario).map_err(|e| match e {
        SimError::Sink(_) => Failure::environment(e.into()),
        other => Failure::input(other.into()),
    })?;
    let dir = &prepared.output.dir;
    let partial = &prepared.partial;
    let env = Failure::environment;
    outdir::remove_marked(partial).map_err(env)?;
    if let Some(parent) = partial.parent().filter(|p| !p.as_os_str().is_empty()) {
        fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))
            .map_err(env)?;
    }
    let run_id = outdir::new_run_id();
    outdir::create_marked(partial, Kind::Run, &run_id).map_err(env)?;
    if let Some(frames) = &prepared.output.frames {
        if frames.dir.exists() {
            outdir::clear_frames(&frames.dir).map_err(env)?;
        } else {
            fs::create_dir_all(&frames.dir)
                .with_context(|| format!("creating {}", frames.dir.display()))
                .map_err(env)?;
        }
        outdir::write_marker(&frames.dir, Kind::Frames, &run_id).map_err(env)?;
    }
    let mut sink = CsvSink::create(
        &partial.join("log.csv"),
        sim.dof(),
        prepared.output.frames.clone(),
    )
    .map_err(env)?;
    let mut progress = Progress::new(scenario.sim.max_duration_s, show_progress);
    progress.bar.set_prefix(label.to_owned());
    let result = sim.run(&mut sink, &mut |t| progress.update(t), interrupt.flag());
    progress.finish();
    sink.finish().context("writing log.csv").map_err(env)?;
    let mut summary = match result {
        Ok(summary) => summary,
        // A workcell refused at the first step (the camera's reference image gave no marker
        // map) is the input's error, as one refused before it: nothing of the run is kept
        // (with `--frames`, the reference image is).
        Err(e) if e.is_input_error() => {
            drop(sink);
            outdir::remove_marked(partial).map_err(env)?;
            return Err(Failure::input(e.into()));
        }
        Err(e) => return Err(env(e.into())),
    };
    write_outputs(partial, scenario, &sim, &sink, &mut summary, interrupt).map_err(env)?;
    outdir::remove_marked(dir).map_err(env)?;
    fs::rename(partial, dir)
        .with_context(|| format!("renaming {} to {}", partial.display(), dir.display()))
        .map_err(env)?;
    Ok(RunOutcome {
        summary,
        dir: dir.to_owned(),
    })
}

/// `visforce run`.
pub fn run(args: RunArgs) -> Result<u8, Failure> {
    let scenario = resolve_scenario(&args.scenario, args.seed, "--seed", &args.sets)?;
    if args.frame_every == 0 {
        return Err(Failure::input(anyhow::anyhow!(
            "--frame-every 0: expected ≥ 1"
        )));
    }
    let output = RunOutput {
        dir: args
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("out").join(&scenario.name)),
        frames: args.frames.clone().map(|dir| FrameOptions {
            dir,
            every: args.frame_every,
        }),
        lock: true,
    };
    let prepared = prepare_output(&output)?;
    let interrupt = signals::install();
    let outcome = run_scenario(&scenario, &prepared, !args.json, &scenario.name, &interrupt)?;
    drop(prepared);
    let s = &outcome.summary;
    if args.json {
        let json = serde_json::to_string(s).map_err(|e| Failure::environment(e.into()))?;
        crate::outln!("{json}")?;
    } else {
        crate::out!("{}", summary_text(s))?;
        crate::outln!("  {:<16} {}", "output", outcome.dir.display())?;
    }
    Ok(exit_code(s, &interrupt))
}

/// SPEC §5 exit codes: 0 completed, 1 not completed (reason on stderr), 128 + signal when
/// interrupted.
pub fn exit_code(s: &Summary, interrupt: &Interrupt) -> u8 {
    if s.interrupted {
        eprintln!("{}: interrupted", s.scenario);
        interrupt.exit_code()
    } else if s.completed {
        0
    } else {
        eprintln!(
            "{}: task not completed: {}",
            s.scenario,
            s.failure_reason.as_deref().unwrap_or("unknown reason")
        );
        1
    }
}
