//! `visforce run`: one scenario through the workcell, with its log, summary and figures
//! (SPEC §5, §6).

use std::fs;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use visforce_control::TaskState;
use visforce_sim::{Record, Scenario, SimError, Simulation, Sink, Summary};

use crate::outdir::{self, Kind, OutputLock};
use crate::plot::{write_force_plot, write_path_plot, ForcePlot, PathPlot};
use crate::signals::{self, Interrupt};
use crate::Failure;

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

/// The controller's tool point and target pixels for one frame.
type ToolAndTarget = (Option<[f64; 2]>, Option<[f64; 2]>);

/// `log.csv` written row by row, flushed every 100 rows, with the series the figures need kept
/// in memory.
struct CsvSink {
    writer: csv::Writer<BufWriter<fs::File>>,
    rows: u64,
    t: Vec<f64>,
    lambda_true: Vec<f64>,
    lambda_est: Vec<f64>,
    lambda_d: Vec<f64>,
    tip: Vec<[f64; 3]>,
    spans: Vec<(f64, f64, &'static str)>,
    last_state: Option<TaskState>,
    frames: Option<FrameOptions>,
    frame_count: u64,
    /// A frame 5 s into tracking and the controller's tool point and target for it.
    snapshot: Option<visforce_control::vision::GreyImage>,
    snapshot_pixels: Option<ToolAndTarget>,
    track_since: Option<f64>,
}

impl CsvSink {
    fn create(path: &Path, frames: Option<FrameOptions>) -> Result<Self> {
        let file =
            fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut writer = csv::Writer::from_writer(BufWriter::new(file));
        writer.write_record(Record::COLUMNS)?;
        Ok(Self {
            writer,
            rows: 0,
            t: Vec::new(),
            lambda_true: Vec::new(),
            lambda_est: Vec::new(),
            lambda_d: Vec::new(),
            tip: Vec::new(),
            spans: Vec::new(),
            last_state: None,
            frames,
            frame_count: 0,
            snapshot: None,
            snapshot_pixels: None,
            track_since: None,
        })
    }

    fn finish(&mut self) -> std::io::Result<()> {
        if let (Some(state), Some(&end)) = (self.last_state, self.t.last()) {
            self.close_span(state, end);
        }
        self.writer.flush()
    }

    fn close_span(&mut self, state: TaskState, end: f64) {
        let label = match state {
            TaskState::Ramp => "ramp",
            TaskState::Lost => "lost",
            TaskState::Failed => "failed",
            _ => return,
        };
        let start = self
            .spans
            .iter()
            .rev()
            .find(|s| s.2 == "open")
            .map(|s| s.0)
            .unwrap_or(end);
        self.spans.retain(|s| s.2 != "open");
        self.spans.push((start, end, label));
    }
}

impl Sink for CsvSink {
    fn frame(
        &mut self,
        capture_t: f64,
        image: &visforce_control::vision::GreyImage,
    ) -> std::io::Result<()> {
        if self.snapshot.is_none() && self.track_since.is_some_and(|t0| capture_t >= t0 + 5.0) {
            self.snapshot = Some(image.clone());
        }
        let Some(options) = &self.frames else {
            return Ok(());
        };
        let reference = capture_t < 0.0;
        let keep = reference || self.frame_count.is_multiple_of(options.every.max(1));
        if !reference {
            self.frame_count += 1;
        }
        if !keep {
            return Ok(());
        }
        let name = if reference {
            "reference.png".to_owned()
        } else {
            format!("frame-{:05}-t{:07.3}.png", self.frame_count - 1, capture_t)
        };
        let buffer = image::GrayImage::from_raw(
            image.width() as u32,
            image.height() as u32,
            image.pixels().to_vec(),
        )
        .ok_or_else(|| std::io::Error::other("frame size mismatch"))?;
        buffer
            .save(options.dir.join(name))
            .map_err(std::io::Error::other)
    }

    fn record(&mut self, r: &Record) -> std::io::Result<()> {
        self.writer
            .write_record(r.fields())
            .map_err(std::io::Error::other)?;
        self.rows += 1;
        if self.rows.is_multiple_of(100) {
            self.writer.flush()?;
        }
        if r.state == TaskState::Track && self.track_since.is_none() {
            self.track_since = Some(r.t);
        }
        if self.snapshot.is_some() && self.snapshot_pixels.is_none() {
            self.snapshot_pixels = Some((r.tool_uv, r.target_uv));
        }
        self.t.push(r.t);
        self.lambda_true.push(r.lambda_true);
        self.lambda_est.push(r.lambda_est);
        self.lambda_d.push(r.lambda_d);
        self.tip.push(r.tip.into());
        if self.last_state != Some(r.state) {
            if let Some(previous) = self.last_state {
                self.close_span(previous, r.t);
            }
            if matches!(
                r.state,
                TaskState::Ramp | TaskState::Lost | TaskState::Failed
            ) {
                self.spans.push((r.t, r.t, "open"));
            }
            self.last_state = Some(r.state);
        }
        Ok(())
    }
}

/// A progress bar on stderr that appears only when the run has lasted a second and stderr is
/// a terminal.
struct Progress {
    bar: ProgressBar,
    started: Instant,
    enabled: bool,
    shown: bool,
}

impl Progress {
    fn new(total_s: f64, enabled: bool) -> Self {
        let bar = ProgressBar::with_draw_target(
            Some((total_s * 10.0) as u64),
            ProgressDrawTarget::hidden(),
        );
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:40}] {msg} ({elapsed})")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        Self {
            bar,
            started: Instant::now(),
            enabled: enabled && std::io::stderr().is_terminal(),
            shown: false,
        }
    }

    fn update(&mut self, t: f64) {
        if self.enabled && !self.shown && self.started.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position((t * 10.0) as u64);
        self.bar.set_message(format!("t = {t:.1} s"));
    }

    fn finish(&self) {
        self.bar.finish_and_clear();
    }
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
    let mut sink =
        CsvSink::create(&partial.join("log.csv"), prepared.output.frames.clone()).map_err(env)?;
    let mut progress = Progress::new(scenario.sim.max_duration_s, show_progress);
    progress.bar.set_prefix(label.to_owned());
    let result = sim.run(&mut sink, &mut |t| progress.update(t), interrupt.flag());
    progress.finish();
    sink.finish().context("writing log.csv").map_err(env)?;
    let mut summary = result.map_err(|e| env(e.into()))?;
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

fn write_summary(dir: &Path, summary: &Summary) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    fs::write(dir.join("summary.json"), json + "\n").context("writing summary.json")
}

/// The summary, then the figures; a signal between figures skips the rest and marks the
/// summary interrupted.
fn write_outputs(
    dir: &Path,
    scenario: &Scenario,
    sim: &Simulation,
    sink: &CsvSink,
    summary: &mut Summary,
    interrupt: &Interrupt,
) -> Result<()> {
    write_summary(dir, summary)?;
    if let Err(Stopped) = write_figures(dir, scenario, sim, sink, interrupt)? {
        summary.interrupted = true;
        write_summary(dir, summary)?;
    }
    Ok(())
}

/// A signal arrived between two output stages.
struct Stopped;

fn write_figures(
    dir: &Path,
    scenario: &Scenario,
    sim: &Simulation,
    sink: &CsvSink,
    interrupt: &Interrupt,
) -> Result<Result<(), Stopped>> {
    let stage = || {
        if interrupt.is_set() {
            Err(Stopped)
        } else {
            Ok(())
        }
    };
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    let title = format!(
        "{} — contact force (λ_d = {:.3} N)",
        scenario.name, scenario.task.force_n
    );
    write_force_plot(
        &dir.join("force"),
        &ForcePlot {
            title: &title,
            t: &sink.t,
            actual: &sink.lambda_true,
            estimate: &sink.lambda_est,
            desired: &sink.lambda_d,
            spans: &sink.spans,
        },
    )?;
    let true_path: Vec<[f64; 3]> = sim.true_path().iter().map(|p| (*p).into()).collect();
    let markers: Vec<[f64; 3]> = scenario
        .task
        .markers
        .iter()
        .filter_map(|m| {
            use visforce_sim::surface::Surface;
            sim.surface().height_at(m[0], m[1]).map(|z| [m[0], m[1], z])
        })
        .collect();
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    if let Some(frame) = &sink.snapshot {
        let (tool, target) = sink.snapshot_pixels.unwrap_or((None, None));
        let title = format!(
            "{} — camera frame 5 s into tracking, as the controller read it",
            scenario.name
        );
        crate::frame_plot::write_frame_overlay(
            &dir.join("frame.png"),
            &crate::frame_plot::FrameOverlay {
                title: &title,
                image: frame,
                tool,
                target,
            },
        )?;
    }
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    let path_title = format!("{} — tip path", scenario.name);
    write_path_plot(
        &dir.join("path"),
        &PathPlot {
            title: &path_title,
            tip: &sink.tip,
            true_path: &true_path,
            markers: &markers,
        },
    )?;
    Ok(stage())
}

/// A human-readable summary for stdout.
pub fn summary_text(s: &Summary) -> String {
    use std::fmt::Write as _;
    let f = |x: Option<f64>, digits: usize| x.map_or("—".to_owned(), |v| format!("{v:.digits$}"));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} ({} s simulated in {:.2} s, {:.0}× real time)",
        s.scenario,
        if s.completed {
            "completed"
        } else {
            "NOT completed"
        },
        f(Some(s.duration_s), 1),
        s.wall_s,
        s.realtime_factor
    );
    let rows = [
        (
            "force RMS error",
            format!(
                "{} % of λ_d ({} N)",
                f(s.force_rms_pct, 2),
                f(s.force_rms_n, 4)
            ),
        ),
        (
            "force max error",
            format!(
                "{} % (ramp peak {} %)",
                f(s.force_max_pct, 2),
                f(s.ramp_peak_pct, 1)
            ),
        ),
        (
            "path error",
            format!(
                "RMS {} mm, max {} mm",
                f(s.path_rms_mm, 3),
                f(s.path_max_mm, 3)
            ),
        ),
        (
            "contact",
            format!(
                "{} losses, {:.2} s lost, penetration {} mm",
                s.contact_losses,
                s.lost_time_s,
                f(s.penetration_mm, 3)
            ),
        ),
        (
            "speed",
            format!(
                "{} mm/s over {} s of tracking",
                f(s.mean_speed_mm_s, 1),
                f(s.tracking_s, 1)
            ),
        ),
        (
            "gains",
            format!(
                "K_f {:.2}, K_dn {:.2} ({}), k̂ {} N/m",
                s.gains.kf,
                s.gains.kdn,
                if s.gains.scheduled {
                    "scheduled"
                } else {
                    "fixed"
                },
                f(s.gains.stiffness_estimate_n_per_m, 0)
            ),
        ),
        ("σ_min(J)", format!("{:.3} (minimum)", s.min_jacobian_sigma)),
        (
            "control tick",
            format!("{:.0} ns (mean)", s.control_tick_ns),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(out, "  {k:<16} {v}");
    }
    if let Some(reason) = &s.failure_reason {
        let _ = writeln!(out, "  {:<16} {reason}", "reason");
    }
    out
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
