//! `visforce`: the command-line tool of the visforce workcell.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod frame_plot;
mod model_cmd;
mod paper_cmd;
mod plot;
mod run_cmd;
mod scenario_cmd;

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
    /// Run one scenario: log.csv, summary.json, force and path figures in out/NAME/.
    Run(run_cmd::RunArgs),
    /// List or print the built-in scenarios.
    #[command(subcommand)]
    Scenario(scenario_cmd::ScenarioCommand),
}

/// An error with its exit code: 2 for bad input (nothing written), 1 for a failed run.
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

    /// The run itself failed (I/O): exit code 1.
    pub fn run(error: anyhow::Error) -> Self {
        Self { error, code: 1 }
    }
}

/// Exit code for bad input (SPEC §5).
const EXIT_BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd).map(|()| 0).map_err(Failure::input),
        Command::Paper(args) => paper_cmd::run(args),
        Command::Run(args) => run_cmd::run(args),
        Command::Scenario(cmd) => scenario_cmd::run(cmd),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(failure) => {
            eprintln!("error: {:#}", failure.error);
            ExitCode::from(failure.code)
        }
    }
}
