//! `visforce run`: one scenario through the workcell, with its log, summary and figures
//! (SPEC §5, §6).

use std::fs;
use std::io::{BufWriter, IsTerminal};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use visforce_control::TaskState;
use visforce_sim::{Record, Scenario, SimError, Simulation, Sink, Summary};

use crate::plot::{write_force_plot, write_path_plot, ForcePlot, PathPlot};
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

/// The scenario of `spec` with `--seed` and `--set` applied (bad input: exit code 2).
pub fn resolve_scenario(
    spec: &str,
    seed: Option<u64>,
    sets: &[String],
) -> Result<Scenario, Failure> {
    let mut scenario = Scenario::load(spec).map_err(|e| Failure::input(e.into()))?;
    if let Some(seed) = seed {
        scenario
            .set(&format!("seed={seed}"))
            .map_err(|e| Failure::input(e.into()))?;
    }
    for assignment in sets {
        scenario
            .set(assignment)
            .map_err(|e| Failure::input(e.into()))?;
    }
    Ok(scenario)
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
        if let Some(f) = &frames {
            fs::create_dir_all(&f.dir).with_context(|| format!("creating {}", f.dir.display()))?;
        }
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
        let keep = reference || self.frame_count % options.every.max(1) == 0;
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
        if self.rows % 100 == 0 {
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

/// Runs `scenario` into `dir` (via `dir.partial/`), writes the log, summary and figures.
pub fn run_scenario(
    scenario: &Scenario,
    dir: &Path,
    show_progress: bool,
    label: &str,
    interrupt: &AtomicBool,
    frames: Option<FrameOptions>,
) -> Result<RunOutcome, Failure> {
    let mut sim = Simulation::new(scenario).map_err(|e| match e {
        SimError::Sink(_) => Failure::run(e.into()),
        other => Failure::input(other.into()),
    })?;
    // Replace only an earlier run's output (or an empty directory), never an arbitrary one.
    if dir.exists() {
        let earlier_run = dir.join("summary.json").is_file()
            || fs::read_dir(dir)
                .map(|mut d| d.next().is_none())
                .unwrap_or(false);
        if !earlier_run {
            return Err(Failure::input(anyhow::anyhow!(
                "--out {}: exists and is not an earlier visforce output (no summary.json): not replacing it",
                dir.display()
            )));
        }
    }
    let partial = partial_dir(dir);
    if partial.exists() {
        fs::remove_dir_all(&partial)
            .with_context(|| format!("removing stale {}", partial.display()))
            .map_err(Failure::run)?;
    }
    fs::create_dir_all(&partial)
        .with_context(|| format!("creating {}", partial.display()))
        .map_err(Failure::run)?;
    let mut sink = CsvSink::create(&partial.join("log.csv"), frames).map_err(Failure::run)?;
    let mut progress = Progress::new(scenario.sim.max_duration_s, show_progress);
    progress.bar.set_prefix(label.to_owned());
    let result = sim.run(&mut sink, &mut |t| progress.update(t), interrupt);
    progress.finish();
    sink.finish()
        .context("writing log.csv")
        .map_err(Failure::run)?;
    let summary = result.map_err(|e| Failure::run(e.into()))?;
    write_outputs(&partial, scenario, &sim, &sink, &summary).map_err(Failure::run)?;
    if dir.exists() {
        fs::remove_dir_all(dir)
            .with_context(|| format!("replacing {}", dir.display()))
            .map_err(Failure::run)?;
    }
    fs::rename(&partial, dir)
        .with_context(|| format!("renaming {} to {}", partial.display(), dir.display()))
        .map_err(Failure::run)?;
    Ok(RunOutcome {
        summary,
        dir: dir.to_owned(),
    })
}

fn partial_dir(dir: &Path) -> PathBuf {
    let mut name = dir.as_os_str().to_owned();
    name.push(".partial");
    PathBuf::from(name)
}

fn write_outputs(
    dir: &Path,
    scenario: &Scenario,
    sim: &Simulation,
    sink: &CsvSink,
    summary: &Summary,
) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    fs::write(dir.join("summary.json"), json + "\n").context("writing summary.json")?;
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
    Ok(())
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

/// Installs the Ctrl-C handler once; returns the flag it sets.
pub fn interrupt_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = Arc::clone(&flag);
    // A second handler cannot be installed; without one, Ctrl-C ends the process as usual.
    let _ = ctrlc::set_handler(move || handler_flag.store(true, Ordering::Relaxed));
    flag
}

/// `visforce run`.
pub fn run(args: RunArgs) -> Result<u8, Failure> {
    let scenario = resolve_scenario(&args.scenario, args.seed, &args.sets)?;
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out").join(&scenario.name));
    let interrupt = interrupt_flag();
    let frames = args.frames.clone().map(|dir| FrameOptions {
        dir,
        every: args.frame_every,
    });
    let outcome = run_scenario(
        &scenario,
        &dir,
        !args.json,
        &scenario.name,
        &interrupt,
        frames,
    )?;
    let s = &outcome.summary;
    if args.json {
        println!(
            "{}",
            serde_json::to_string(s).map_err(|e| Failure::run(e.into()))?
        );
    } else {
        print!("{}", summary_text(s));
        println!("  {:<16} {}", "output", outcome.dir.display());
    }
    Ok(exit_code(s))
}

/// SPEC §5 exit codes: 0 completed, 1 not completed (reason on stderr), 130 interrupted.
pub fn exit_code(s: &Summary) -> u8 {
    if s.interrupted {
        eprintln!("{}: interrupted", s.scenario);
        130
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
