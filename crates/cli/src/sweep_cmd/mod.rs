//! `visforce sweep SPEC.toml` (issue 11): every case of a sweep (`visforce_sim::sweep`) on all
//! cores with a progress bar, one row per finished case appended to `OUT/cases.csv` at once
//! (its seed, the swept values, pass/fail against SPEC §7 and every summary metric), then
//! `OUT/report.md` and a plot of each metric against each numeric swept key. Interrupted or
//! stopped, the same command continues where it stopped: the finished cases are read back
//! from `cases.csv` and not run again.

mod report;

use std::fs::{self, OpenOptions};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{anyhow, Context};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use visforce_sim::record::NullSink;
use visforce_sim::sweep::{Case, SweepSpec};
use visforce_sim::targets::{self, PathTarget};
use visforce_sim::{Simulation, Summary};

use crate::outdir::OutputLock;
use crate::signals;
use crate::suite::on_all_cores;
use crate::Failure;

/// Arguments of `visforce sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The sweep: a base scenario and the keys to vary (README: Sweeps).
    pub spec: PathBuf,
    /// Output directory (continued if it holds the same sweep).
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
}

/// The columns before the summary's.
const LEAD: [&str; 4] = ["case", "seed", "pass", "misses"];

/// `visforce sweep`.
pub fn run(args: SweepArgs) -> Result<u8, Failure> {
    let input = |e: anyhow::Error| Failure::input(e);
    let text = fs::read_to_string(&args.spec)
        .with_context(|| format!("{}: cannot read it", args.spec.display()))
        .map_err(input)?;
    let spec =
        SweepSpec::parse(&text, &args.spec.display().to_string()).map_err(|e| input(anyhow!(e)))?;
    let (_lock, done) = prepare(&args.out, &text)?;
    let total = spec.case_count();
    let todo: Vec<usize> = (0..total).filter(|i| !done.contains(i)).collect();
    let csv_path = args.out.join("cases.csv");
    let header_needed = done.is_empty() && fs::metadata(&csv_path).map_or(true, |m| m.len() == 0);
    let file = OpenOptions::new()
        .create(true)
        .append(true)
        .open(&csv_path)
        .with_context(|| format!("opening {}", csv_path.display()))
        .map_err(Failure::environment)?;
    let writer = Mutex::new(Rows {
        csv: csv::Writer::from_writer(file),
        header: if header_needed {
            None
        } else {
            Some(read_header(&csv_path)?)
        },
    });
    let bar = progress(todo.len() as u64, done.len(), total);
    let interrupt = signals::install();
    let keys = spec.keys();
    let refused: Mutex<Vec<(usize, String)>> = Mutex::new(Vec::new());
    let results = on_all_cores(todo.len(), &interrupt, |k| -> Result<(), Failure> {
        let case = spec.case(todo[k]);
        let summary = match run_case(&spec, &case, interrupt.flag())? {
            Ran::Summary(s) => s,
            Ran::Refused(why) => {
                if let Ok(mut r) = refused.lock() {
                    r.push((case.index, why));
                }
                bar.inc(1);
                return Ok(());
            }
        };
        if summary.interrupted {
            return Ok(());
        }
        let row = row_of(&case, &keys, &summary);
        writer
            .lock()
            .map_err(|_| Failure::environment(anyhow!("a worker panicked")))?
            .write(&row, &csv_path)?;
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    for r in results.into_iter().flatten() {
        r?;
    }
    drop(writer);
    let mut refused = refused.into_inner().unwrap_or_default();
    refused.sort();
    let rows = report::read_rows(&csv_path)?;
    report::write(&args.out, &spec, &args.spec, &rows, &refused)?;
    let finished = rows.len() + refused.len();
    if interrupt.is_set() || finished < total {
        eprintln!(
            "interrupted: {finished} of {total} cases in {}; run the same command again to continue",
            csv_path.display()
        );
        return Ok(if interrupt.is_set() {
            interrupt.exit_code()
        } else {
            130
        });
    }
    if !refused.is_empty() {
        eprintln!(
            "{} of {total} cases were refused before running (report.md says why); report: {}",
            refused.len(),
            args.out.join("report.md").display()
        );
        return Ok(1);
    }
    eprintln!(
        "{total} cases; report: {}",
        args.out.join("report.md").display()
    );
    Ok(0)
}

/// The output directory: made, with a copy of the sweep, or — when it already holds this very
/// sweep — the cases it has finished. Another sweep's directory is refused, never overwritten,
/// and so is one another visforce process is writing to now: everything here happens under
/// the directory's lock (`OUT.lock` beside it, as `paper` and `run` take), held until the
/// sweep ends.
fn prepare(
    out: &Path,
    text: &str,
) -> Result<(OutputLock, std::collections::BTreeSet<usize>), Failure> {
    let lock = OutputLock::acquire(out, "--out")?;
    let copy = out.join("sweep.toml");
    if out.exists() {
        match fs::read_to_string(&copy) {
            Ok(previous) if previous == text => {
                let csv = out.join("cases.csv");
                if !csv.exists() {
                    return Ok((lock, Default::default()));
                }
                drop_partial_row(&csv)?;
                let done = report::read_rows(&csv)?.iter().map(|r| r.case).collect();
                return Ok((lock, done));
            }
            Ok(_) => {
                return Err(Failure::input(anyhow!(
                    "--out {}: it holds another sweep (its sweep.toml differs); remove it or give another --out",
                    out.display()
                )))
            }
            Err(_) if fs::read_dir(out).is_ok_and(|mut d| d.next().is_some()) => {
                return Err(Failure::input(anyhow!(
                    "--out {}: not empty and not a sweep's output (no sweep.toml); give another --out",
                    out.display()
                )))
            }
            Err(_) => {}
        }
    }
    let env = Failure::environment;
    fs::create_dir_all(out)
        .with_context(|| format!("creating {}", out.display()))
        .map_err(env)?;
    fs::write(&copy, text)
        .with_context(|| format!("writing {}", copy.display()))
        .map_err(env)?;
    Ok((lock, Default::default()))
}

/// A row cut short (the disk filled, the machine stopped mid-write) is dropped: the file is cut
/// back to its last complete line, and that case runs again.
fn drop_partial_row(csv: &Path) -> Result<(), Failure> {
    let env = |e: std::io::Error| Failure::environment(anyhow!("repairing {}: {e}", csv.display()));
    let bytes = fs::read(csv).map_err(env)?;
    if bytes.last().is_some_and(|&b| b != b'\n') {
        let keep = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let file = OpenOptions::new().write(true).open(csv).map_err(env)?;
        file.set_len(keep as u64).map_err(env)?;
        eprintln!("{}: dropped an incomplete last row", csv.display());
    }
    Ok(())
}

fn progress(todo: u64, done: usize, total: usize) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(todo), ProgressDrawTarget::hidden());
    bar.set_style(
        ProgressStyle::with_template("sweep [{bar:40}] {pos}/{len} cases ({elapsed}, ~{eta} left)")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    if std::io::stderr().is_terminal() {
        bar.set_draw_target(ProgressDrawTarget::stderr());
    }
    if done > 0 {
        eprintln!("continuing: {done} of {total} cases already done");
    }
    bar
}

/// What became of one case.
enum Ran {
    Summary(Box<Summary>),
    /// Its scenario or workcell was refused (a combination of values the single checks did not
    /// see, a draw out of range): nothing ran.
    Refused(String),
}

fn run_case(
    spec: &SweepSpec,
    case: &Case,
    interrupt: &std::sync::atomic::AtomicBool,
) -> Result<Ran, Failure> {
    let scenario = match spec.scenario(case) {
        Ok(s) => s,
        Err(e) => return Ok(Ran::Refused(e.to_string())),
    };
    let mut sim = match Simulation::new(&scenario) {
        Ok(sim) => sim,
        Err(e) if e.is_input_error() => return Ok(Ran::Refused(e.to_string())),
        Err(e) => {
            return Err(Failure::environment(
                anyhow!(e).context(format!("case {}", case.index)),
            ))
        }
    };
    match sim.run(&mut NullSink, &mut |_| {}, interrupt) {
        Ok(s) => Ok(Ran::Summary(Box::new(s))),
        // Refused at the first step (the camera's reference image gave no marker map).
        Err(e) if e.is_input_error() => Ok(Ran::Refused(e.to_string())),
        Err(e) => Err(Failure::environment(
            anyhow!(e).context(format!("case {}", case.index)),
        )),
    }
}

/// A case's row: the lead columns, the swept values, the summary's scalars by name.
fn row_of(case: &Case, keys: &[String], s: &Summary) -> Vec<(String, String)> {
    let why = targets::shortfalls(s, targets::FORCE, PathTarget::for_guidance(s.guidance));
    let mut row = vec![
        ("case".to_string(), case.index.to_string()),
        ("seed".to_string(), case.seed.to_string()),
        ("pass".to_string(), why.is_empty().to_string()),
        ("misses".to_string(), why.join("; ")),
    ];
    for key in keys {
        let value = case
            .sets
            .iter()
            .find(|(k, _)| k == key)
            .map_or(String::new(), |(_, v)| v.clone());
        row.push((key.clone(), value));
    }
    let value = serde_json::to_value(s).unwrap_or_default();
    let mut fields = Vec::new();
    if let Some(map) = value.as_object() {
        for (name, v) in map {
            flatten(name, v, &mut fields);
        }
    }
    // A summary field named like a column already there (its `seed`) is that column.
    for (name, v) in fields {
        if !row.iter().any(|(k, _)| *k == name) {
            row.push((name, v));
        }
    }
    row
}

fn flatten(name: &str, v: &serde_json::Value, row: &mut Vec<(String, String)>) {
    use serde_json::Value;
    match v {
        Value::Object(map) => {
            for (k, inner) in map {
                flatten(&format!("{name}.{k}"), inner, row);
            }
        }
        Value::Array(items) => row.push((
            name.to_string(),
            items
                .iter()
                .map(|i| i.as_str().map_or(i.to_string(), str::to_string))
                .collect::<Vec<_>>()
                .join(";"),
        )),
        Value::Null => row.push((name.to_string(), String::new())),
        Value::String(t) => row.push((name.to_string(), t.clone())),
        other => row.push((name.to_string(), other.to_string())),
    }
}

/// The CSV and its header (fixed by the first row written, or read back).
struct Rows {
    csv: csv::Writer<fs::File>,
    header: Option<Vec<String>>,
}

impl Rows {
    fn write(&mut self, row: &[(String, String)], path: &Path) -> Result<(), Failure> {
        let env = |e: csv::Error| Failure::environment(anyhow!("writing {}: {e}", path.display()));
        let header = match &self.header {
            Some(h) => h.clone(),
            None => {
                let h: Vec<String> = row
                    .iter()
                    .map(|(k, _)| k.clone())
                    .filter(|k| k != "plant_notes")
                    .collect();
                self.csv.write_record(&h).map_err(env)?;
                self.header = Some(h.clone());
                h
            }
        };
        let record: Vec<&str> = header
            .iter()
            .map(|k| {
                row.iter()
                    .find(|(name, _)| name == k)
                    .map_or("", |(_, v)| v.as_str())
            })
            .collect();
        self.csv.write_record(&record).map_err(env)?;
        self.csv
            .flush()
            .map_err(|e| Failure::environment(anyhow!("writing {}: {e}", path.display())))
    }
}

fn read_header(path: &Path) -> Result<Vec<String>, Failure> {
    let mut reader = csv::Reader::from_path(path)
        .map_err(|e| Failure::environment(anyhow!("reading {}: {e}", path.display())))?;
    let header = reader
        .headers()
        .map_err(|e| Failure::environment(anyhow!("reading {}: {e}", path.display())))?;
    let header: Vec<String> = header.iter().map(str::to_string).collect();
    if header.len() < LEAD.len() || header[..LEAD.len()] != LEAD {
        return Err(Failure::input(anyhow!(
            "{}: not a sweep's cases.csv (its first columns are not {})",
            path.display(),
            LEAD.join(", ")
        )));
    }
    Ok(header)
}
