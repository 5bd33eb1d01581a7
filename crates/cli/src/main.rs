//! `visforce`: the command-line tool of the visforce workcell.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod model_cmd;
#[allow(dead_code)]
mod plot;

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
}

/// Exit code for bad input (SPEC §5).
const EXIT_BAD_INPUT: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::from(EXIT_BAD_INPUT)
        }
    }
}
