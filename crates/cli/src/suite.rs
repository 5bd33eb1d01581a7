//! What `visforce paper` and `visforce faults` share: a suite's output directory (checked and
//! locked before anything runs, written as `OUT.partial/`, renamed to `OUT` when complete or to
//! `OUT.interrupted` when a signal cut it short) and its jobs run on every core.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use anyhow::{anyhow, Context};

use crate::outdir::{self, Kind, OutputLock};
use crate::signals::Interrupt;
use crate::Failure;

/// A suite's output: `OUT`, `OUT.partial` and `OUT.interrupted`, all checked, and the lock.
#[derive(Debug)]
pub struct SuiteOutput {
    out: PathBuf,
    partial: PathBuf,
    interrupted: PathBuf,
    _lock: OutputLock,
}

impl SuiteOutput {
    /// Locks `out` and refuses (exit 2) unless it, its `.partial` and its `.interrupted` are
    /// absent, empty or wholly visforce's.
    pub fn prepare(out: &Path) -> Result<Self, Failure> {
        outdir::check_output_path(out, "--out")?;
        let lock = OutputLock::acquire(out, "--out")?;
        outdir::check_replaceable(out, Kind::Suite, "--out")?;
        let partial = outdir::sibling(out, ".partial");
        let interrupted = outdir::sibling(out, ".interrupted");
        outdir::check_replaceable(&partial, Kind::Suite, "the unfinished output")?;
        outdir::check_replaceable(&interrupted, Kind::Suite, "the interrupted output")?;
        Ok(Self {
            out: out.to_owned(),
            partial,
            interrupted,
            _lock: lock,
        })
    }

    /// Where the suite writes while it runs.
    pub fn partial(&self) -> &Path {
        &self.partial
    }

    /// Creates the (marked) `OUT.partial`, replacing a stale one of visforce's.
    pub fn begin(&self) -> Result<(), Failure> {
        let env = Failure::environment;
        outdir::remove_marked(&self.partial).map_err(env)?;
        if let Some(parent) = self.partial.parent().filter(|p| !p.as_os_str().is_empty()) {
            fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))
                .map_err(env)?;
        }
        outdir::create_marked(&self.partial, Kind::Suite, &outdir::new_run_id()).map_err(env)
    }

    /// Renames `OUT.partial` to `OUT`, or, when `interrupted`, to `OUT.interrupted` (an
    /// interrupted suite never replaces a complete one); returns where it went.
    pub fn finish(&self, interrupted: bool) -> Result<&Path, Failure> {
        let env = Failure::environment;
        let target = if interrupted {
            &self.interrupted
        } else {
            &self.out
        };
        outdir::remove_marked(target).map_err(env)?;
        fs::rename(&self.partial, target)
            .with_context(|| {
                format!(
                    "renaming {} to {}",
                    self.partial.display(),
                    target.display()
                )
            })
            .map_err(env)?;
        if interrupted {
            eprintln!(
                "interrupted: what finished is in {}; {} was left as it was",
                target.display(),
                self.out.display()
            );
        }
        Ok(target)
    }
}

/// Runs `job(0..n)` on every core (a shared queue, one worker per core; with more than one,
/// the simulations they build paint their camera frames in place). After a signal no worker
/// takes another job: those slots stay `None`.
pub fn on_all_cores<T: Send>(
    n: usize,
    interrupt: &Interrupt,
    job: impl Fn(usize) -> T + Sync,
) -> Result<Vec<Option<T>>, Failure> {
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<T>>> = Mutex::new((0..n).map(|_| None).collect());
    let workers = std::thread::available_parallelism()
        .map_or(1, |c| c.get())
        .min(n)
        .max(1);
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| loop {
                // A core per case: the camera frames are painted in place.
                visforce_sim::camera_rig::cores_taken_on_this_thread(workers > 1);
                if interrupt.is_set() {
                    break;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let result = job(i);
                if let Ok(mut slots) = slots.lock() {
                    slots[i] = Some(result);
                }
            });
        }
    });
    slots
        .into_inner()
        .map_err(|_| Failure::environment(anyhow!("a worker thread panicked")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_runs_once_in_its_slot() {
        let results = on_all_cores(17, &Interrupt::never(), |i| i * i).unwrap();
        assert_eq!(results, (0..17).map(|i| Some(i * i)).collect::<Vec<_>>());
        assert!(on_all_cores(0, &Interrupt::never(), |i| i)
            .unwrap()
            .is_empty());
    }
}
