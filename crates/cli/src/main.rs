//! `visforce`: the command-line tool of the visforce workcell.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bench_cmd;
mod faults_cmd;
mod frame_plot;
mod model_cmd;
mod outdir;
mod paper_cmd;
mod plot;
mod run_cmd;
mod scenario_cmd;
mod signals;
mod suite;
mod sweep_cmd;

/// Sensor-fusion hybrid position/force control of a PUMA 560 (Xiao, Ghosh, Xi, Tarn 2000).
#[derive(Debug, Parser)]
#[command(name = "visforce", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect and evaluate the robot model.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// The paper's experiments: flat, sloped, curved, camera-moved → out/paper/ with report.md.
    Paper(paper_cmd::PaperArgs),
    /// The fault catalogue: every injected fault and its required reaction → out/faults/report.md.
    Faults(faults_cmd::FaultsArgs),
    /// What this machine does: the algorithms per call and a whole run's real-time factor.
    Bench(bench_cmd::BenchArgs),
    /// A sweep: a base scenario over lists, ranges and seeded draws of keys → out/sweep/.
    Sweep(sweep_cmd::SweepArgs),
    /// Run one scenario: log.csv, summary.json, force and path figures in out/NAME/.
    Run(run_cmd::RunArgs),
    /// List or print the built-in scenarios.
    #[command(subcommand)]
    Scenario(scenario_cmd::ScenarioCommand),
}

/// An error with its exit code (SPEC §5): 2 bad input (before anything runs), 3 the
/// environment failed (the output cannot be created or written), 141 a closed stdout (quietly).
#[derive(Debug)]
pub struct Failure {
    error: anyhow::Error,
    code: u8,
}

impl Failure {
    /// Bad input: exit code 2.
    pub fn input(error: anyhow::Error) -> Self {
        Self {
            error,
            code: EXIT_BAD_INPUT,
        }
    }

    /// The environment failed (cannot create or write the output, disk full): exit code 3.
    pub fn environment(error: anyhow::Error) -> Self {
        Self {
            error,
            code: EXIT_ENVIRONMENT,
        }
    }

    /// stdout was closed by the reader (`visforce scenario list | head`): exit 141, no message.
    pub fn closed_stdout() -> Self {
        Self {
            error: anyhow::anyhow!("stdout closed"),
            code: EXIT_CLOSED_STDOUT,
        }
    }

    /// The exit code.
    pub fn code(&self) -> u8 {
        self.code
    }

    /// The error.
    pub fn error(&self) -> &anyhow::Error {
        &self.error
    }
}

/// Exit code for bad input (SPEC §5).
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code when the environment failed (SPEC §5).
pub const EXIT_ENVIRONMENT: u8 = 3;
/// Exit code for a closed stdout, as if killed by SIGPIPE (SPEC §5).
pub const EXIT_CLOSED_STDOUT: u8 = 141;

/// Writes to stdout; a closed pipe becomes [`Failure::closed_stdout`], any other error (a full
/// disk) an environment failure.
pub fn write_stdout(args: std::fmt::Arguments) -> Result<(), Failure> {
    use std::io::Write as _;
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.flush())
        .map_err(|e| match e.kind() {
            std::io::ErrorKind::BrokenPipe => Failure::closed_stdout(),
            _ => Failure::environment(anyhow::Error::new(e).context("writing to stdout")),
        })
}

/// `print!` that returns a [`Failure`] instead of panicking on a closed or full stdout.
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::write_stdout(format_args!($($arg)*)) };
}

/// `println!` that returns a [`Failure`] instead of panicking on a closed or full stdout.
#[macro_export]
macro_rules! outln {
    () => { $crate::write_stdout(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::write_stdout(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `model` errors: a closed or full stdout is not the input's fault.
fn model_failure(error: anyhow::Error) -> Failure {
    match error
        .chain()
        .find_map(|e| e.downcast_ref::<std::io::Error>())
    {
        Some(io) if io.kind() == std::io::ErrorKind::BrokenPipe => Failure::closed_stdout(),
        // Unreadable input (not UTF-8) is the input's fault; anything else is the machine's.
        Some(io) if io.kind() == std::io::ErrorKind::InvalidData => Failure::input(error),
        Some(_) => Failure::environment(error),
        None => Failure::input(error),
    }
}

/// The error and its causes, `: `-separated, each said once: an error whose message already
/// ends with its cause's text (thiserror's `#[from]` with `{0}` in the message) is not followed
/// by that cause again.
fn chain_text(error: &anyhow::Error) -> String {
    let mut text = String::new();
    let mut previous = String::new();
    for cause in error.chain() {
        let message = cause.to_string();
        if !previous.is_empty() && previous.ends_with(&message) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&message);
        previous = message;
    }
    text
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd).map(|()| 0).map_err(model_failure),
        Command::Paper(args) => paper_cmd::run(args),
        Command::Faults(args) => faults_cmd::run(args),
        Command::Bench(args) => bench_cmd::run(args),
        Command::Sweep(args) => sweep_cmd::run(args),
        Command::Run(args) => run_cmd::run(args),
        Command::Scenario(cmd) => scenario_cmd::run(cmd),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(failure) if failure.code == EXIT_CLOSED_STDOUT => ExitCode::from(failure.code),
        Err(failure) => {
            eprintln!("error: {}", chain_text(&failure.error));
            ExitCode::from(failure.code)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, thiserror::Error)]
    #[error("inner reason")]
    struct Inner;

    #[derive(Debug, thiserror::Error)]
    #[error("outer: {0}")]
    struct Outer(#[from] Inner);

    #[test]
    fn an_error_chain_says_each_cause_once() {
        let error = anyhow::Error::new(Outer(Inner)).context("scenario flat");
        assert_eq!(chain_text(&error), "scenario flat: outer: inner reason");
        let plain = anyhow::anyhow!("a").context("b");
        assert_eq!(chain_text(&plain), "b: a");
    }
}
