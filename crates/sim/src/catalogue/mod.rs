//! The fault catalogue of issue 7: every injected fault with the reaction it requires and a
//! check of that reaction on a run. Defined once: `visforce faults` runs it and writes its
//! report, and the integration tests run it too.
//!
//! A case is a built-in scenario, `--set` assignments that inject the fault (fault times count
//! from `faults.phase`, so that a fault lands in the same phase whatever the seed), and a check
//! that reads the run's summary and its records (logged at 1 kHz).

use std::sync::atomic::AtomicBool;

mod cases;
mod checks;

pub use cases::CATALOGUE;

use crate::record::{Record, Summary, VecSink};
use crate::{Scenario, SimError, Simulation};

/// What a run of a case left to judge.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The scenario the case ran.
    pub scenario: Scenario,
    pub summary: Summary,
    pub records: Vec<Record>,
}

/// A check's finding.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub pass: bool,
    /// What was observed, in a line.
    pub observed: String,
}

/// One fault and its required reaction.
#[derive(Debug, Clone, Copy)]
pub struct FaultCase {
    /// Short name, e.g. `ft-dropout-50ms`.
    pub name: &'static str,
    /// The fault, in words.
    pub fault: &'static str,
    /// The required reaction (issue 7's table).
    pub expected: &'static str,
    /// The built-in scenario.
    pub scenario: &'static str,
    /// The assignments that make the case (`key=value`).
    pub sets: &'static [&'static str],
    /// Time of the fault after the faults' origin, s (for the checks' windows).
    pub at_s: f64,
    /// The check of the reaction.
    pub check: fn(&FaultCase, &Outcome) -> Verdict,
    /// Where the controller does not yet meet the requirement, and what it does instead: the
    /// case still runs and is reported as failing; the tests hold it to the weaker promise
    /// (completes, no contact loss) so that it cannot get worse unnoticed.
    pub shortfall: Option<&'static str>,
}

/// The scenario of `case` with `seed`.
pub fn scenario_of(case: &FaultCase, seed: u64) -> Result<Scenario, SimError> {
    scenario_with(case, seed, &[])
}

/// The scenario of `case` with `seed`, `extra` assignments applied before the case's own (so
/// that the fault stays the case's): another arm, another engine, other gains.
pub fn scenario_with(case: &FaultCase, seed: u64, extra: &[String]) -> Result<Scenario, SimError> {
    let mut scenario = Scenario::builtin(case.scenario)?;
    scenario.seed = seed;
    scenario.set("log.rate_hz=1000")?;
    for assignment in extra {
        scenario.set(assignment)?;
    }
    for assignment in case.sets {
        scenario.set(assignment)?;
    }
    Ok(scenario)
}

/// Runs `case` with `seed` and the `extra` assignments ([`scenario_with`]; records kept in
/// memory) and judges it.
pub fn run_case(
    case: &FaultCase,
    seed: u64,
    extra: &[String],
    interrupt: &AtomicBool,
) -> Result<(Outcome, Verdict), SimError> {
    let scenario = scenario_with(case, seed, extra)?;
    let mut sim = Simulation::new(&scenario)?;
    let mut sink = VecSink::default();
    let summary = sim.run(&mut sink, &mut |_| {}, interrupt)?;
    let outcome = Outcome {
        scenario,
        summary,
        records: sink.0,
    };
    let verdict = (case.check)(case, &outcome);
    Ok((outcome, verdict))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_case_builds_a_valid_scenario_and_names_are_unique() {
        for (i, case) in CATALOGUE.iter().enumerate() {
            scenario_of(case, 1).unwrap_or_else(|e| panic!("{}: {e}", case.name));
            assert!(
                CATALOGUE[..i].iter().all(|c| c.name != case.name),
                "{} twice",
                case.name
            );
        }
    }
}
