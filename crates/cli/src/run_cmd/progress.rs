//! The progress bar of a run.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// A progress bar on stderr that appears only when the run has lasted a second and stderr is
/// a terminal.
pub(crate) struct Progress {
    pub(crate) bar: ProgressBar,
    started: Instant,
    enabled: bool,
    shown: bool,
}

impl Progress {
    pub(crate) fn new(total_s: f64, enabled: bool) -> Self {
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

    pub(crate) fn update(&mut self, t: f64) {
        if self.enabled && !self.shown && self.started.elapsed() > Duration::from_secs(1) {
            self.bar.set_draw_target(ProgressDrawTarget::stderr());
            self.shown = true;
        }
        self.bar.set_position((t * 10.0) as u64);
        self.bar.set_message(format!("t = {t:.1} s"));
    }

    pub(crate) fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
