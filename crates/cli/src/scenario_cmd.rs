//! `visforce scenario list` and `visforce scenario show`.

use anyhow::Result;
use clap::Subcommand;
use visforce_sim::Scenario;

use crate::Failure;

#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// List the built-in scenarios.
    List,
    /// Print a scenario as TOML (`visforce scenario show sloped > my.toml`, edit, `visforce run my.toml`).
    Show {
        /// A built-in name or a TOML file.
        name: String,
        /// Print every key with its value and, as a comment, its unit and allowed range.
        #[arg(long)]
        full: bool,
    },
}

pub fn run(cmd: ScenarioCommand) -> Result<u8, Failure> {
    match cmd {
        ScenarioCommand::List => {
            for name in Scenario::builtin_names() {
                let s = Scenario::builtin(name).map_err(|e| Failure::input(e.into()))?;
                crate::outln!("{name:<14} {}", s.description)?;
            }
        }
        ScenarioCommand::Show { name, full } => match (full, Scenario::builtin_toml(&name)) {
            (false, Some(text)) => crate::out!("{text}")?,
            _ => {
                let s = Scenario::load(&name).map_err(|e| Failure::input(e.into()))?;
                let text = if full {
                    s.to_toml_string_documented()
                } else {
                    s.to_toml_string()
                };
                crate::out!("{text}")?;
            }
        },
    }
    Ok(0)
}
