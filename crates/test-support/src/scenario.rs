//! Scenario builders and runs for the simulator's tests (`sim` feature): a built-in scenario
//! with `--set` overrides, a run that prints its summary, the state sequence of a log, the
//! misses of SPEC §7's targets, and a sink that keeps the records and a hash of every frame.
//!
//! Every run prints its summary as JSON on stderr (`--nocapture` shows it).

use std::sync::atomic::AtomicBool;

use visforce_control::TaskState;
use visforce_sim::targets::{self, PathTarget, FORCE};
use visforce_sim::{Record, Scenario, Simulation, Sink, Summary};
use visforce_vision::GreyImage;

/// Applies `overrides` (`key=value`, as `--set` takes them) in order.
fn set_all(scenario: &mut Scenario, overrides: &[&str]) {
    for o in overrides {
        scenario.set(o).unwrap_or_else(|e| panic!("--set {o}: {e}"));
    }
}

/// Built-in `name` with `overrides` applied.
pub fn builtin(name: &str, overrides: &[&str]) -> Scenario {
    let mut scenario = Scenario::builtin(name).expect("builtin");
    set_all(&mut scenario, overrides);
    scenario
}

/// Runs `sim` to its end into `sink` and prints its summary after `label`.
pub fn run_sim(sim: &mut Simulation, label: &str, sink: &mut dyn Sink) -> Summary {
    let summary = sim
        .run(sink, &mut |_| {}, &AtomicBool::new(false))
        .expect("run");
    eprintln!("{label}: {}", serde_json::to_string(&summary).unwrap());
    summary
}

/// Runs `scenario` into `sink` and prints its summary after `label`.
pub fn run(scenario: &Scenario, label: &str, sink: &mut dyn Sink) -> Summary {
    let mut sim = Simulation::new(scenario).expect("valid scenario");
    run_sim(&mut sim, label, sink)
}

/// The state sequence of a log, consecutive repeats removed.
pub fn state_sequence(records: &[Record]) -> Vec<TaskState> {
    let mut out: Vec<TaskState> = Vec::new();
    for r in records {
        if out.last() != Some(&r.state) {
            out.push(r.state);
        }
    }
    out
}

/// Completed, no contact loss, SPEC §7's force and camera targets and the path within `path`;
/// every miss, each after `label`, so that all runs can be reported at once.
pub fn misses(label: &str, s: &Summary, path: PathTarget) -> Vec<String> {
    let mut misses = Vec::new();
    if !s.completed {
        misses.push(format!(
            "{label}: not completed ({}, {:?})",
            s.final_state.as_str(),
            s.failure_reason
        ));
    }
    if s.contact_losses != 0 {
        misses.push(format!("{label}: {} contact loss(es)", s.contact_losses));
    }
    misses.extend(
        targets::misses(s, FORCE, path)
            .iter()
            .map(|m| format!("{label}: {m}")),
    );
    misses
}

/// Keeps the records and, for every frame delivered, its capture time's bits and an FNV-1a
/// hash of its pixels and width; the reference image's hash apart.
#[derive(Default)]
pub struct HashingSink {
    pub records: Vec<Record>,
    pub frames: Vec<(u64, u64)>,
    pub reference: Option<u64>,
}

/// FNV-1a of an image's pixels, then of that hash and the image's width.
fn image_hash(image: &GreyImage) -> u64 {
    let h = fnv1a(image.pixels());
    fnv1a(&[h.to_le_bytes(), (image.width() as u64).to_le_bytes()].concat())
}

fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Sink for HashingSink {
    fn record(&mut self, record: &Record) -> std::io::Result<()> {
        self.records.push(*record);
        Ok(())
    }

    fn frame(&mut self, capture_t: f64, image: &GreyImage) -> std::io::Result<()> {
        self.frames.push((capture_t.to_bits(), image_hash(image)));
        Ok(())
    }

    fn reference_frame(&mut self, image: &GreyImage) -> std::io::Result<()> {
        self.reference = Some(image_hash(image));
        Ok(())
    }
}

/// `job(0)`, …, `job(count − 1)` on two workers, each taking every other index (whole runs in
/// parallel on the two cores SPEC's machine has); the results in index order.
pub fn on_two_workers<T: Send>(count: usize, job: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let mut results: Vec<Option<T>> = (0..count).map(|_| None).collect();
    let job = &job;
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..2)
            .map(|worker| {
                scope.spawn(move || {
                    (worker..count)
                        .step_by(2)
                        .map(|i| (i, job(i)))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        for h in handles {
            for (i, r) in h.join().expect("worker panicked") {
                results[i] = Some(r);
            }
        }
    });
    results
        .into_iter()
        .map(|r| r.expect("every job ran"))
        .collect()
}
