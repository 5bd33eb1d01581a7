//! `visforce bench`: what this machine does (issue 11) — the rigid-body algorithms per call
//! on an arm, and the pipeline's parts in a whole `flat` run with its real-time factor
//! (`visforce_sim::bench`). Nothing is written but stdout.

use anyhow::anyhow;
use clap::Args;
use visforce_sim::bench::{self, BenchOptions, BenchReport};

use crate::run_cmd::progress::Progress;
use crate::signals;
use crate::Failure;

/// Arguments of `visforce bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// The arm: `puma560`, `ur5`, `panda` or a URDF path (as `robot.model`).
    #[arg(long, default_value = "puma560")]
    pub robot: String,
    /// Print the figures as one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// `visforce bench`.
pub fn run(args: BenchArgs) -> Result<u8, Failure> {
    let scenario = bench::bench_scenario(&args.robot)
        .map_err(|e| Failure::input(anyhow!(e).context("--robot")))?;
    visforce_sim::arm::Arm::of(&scenario.robot)
        .map_err(|e| Failure::input(anyhow!(e).context("--robot")))?;
    let interrupt = signals::install();
    let runs = bench::SCENARIO_RUNS as f64;
    let mut progress = Progress::new(runs * scenario.sim.max_duration_s.min(70.0), !args.json);
    progress.bar.set_prefix("flat");
    let report = bench::run(
        &args.robot,
        &BenchOptions::default(),
        &mut |t| progress.update(t),
        interrupt.flag(),
    )
    .map_err(|e| Failure::environment(anyhow!(e)))?;
    progress.finish();
    if interrupt.is_set() {
        eprintln!("interrupted: the scenario's figures are from the part that ran");
    }
    if args.json {
        let line = serde_json::to_string(&report).map_err(|e| Failure::environment(e.into()))?;
        crate::outln!("{line}")?;
    } else {
        crate::write_stdout(format_args!("{}", table(&report)))?;
    }
    Ok(if interrupt.is_set() {
        interrupt.exit_code()
    } else {
        0
    })
}

/// The figures as a Markdown table.
fn table(r: &BenchReport) -> String {
    let ns = |v: f64| {
        if v.is_finite() {
            format!("{v:.0} ns")
        } else {
            "—".to_string()
        }
    };
    let rows = [
        ("forward kinematics (every link, flange, tip)", ns(r.fk_ns)),
        ("tip Jacobian (with FK)", ns(r.jacobian_ns)),
        ("tip J̇q̇ (with FK)", ns(r.jdot_qd_ns)),
        ("RNEA", ns(r.rnea_ns)),
        ("CRBA (with FK)", ns(r.crba_ns)),
        ("ABA (with FK)", ns(r.aba_ns)),
        (
            "controller tick while tracking (median)",
            ns(r.control_tick_ns),
        ),
        ("plant step (median)", ns(r.plant_step_ns)),
        ("frame render (median)", ns(r.render_ns)),
        ("perception pass (median)", ns(r.perception_ns)),
        (
            "whole flat run, vision, built-in plant",
            format!(
                "{:.1} s simulated in {:.2} s: {:.0}× real time",
                r.scenario_simulated_s, r.scenario_wall_s, r.realtime_factor
            ),
        ),
    ];
    let mut out = format!(
        "visforce bench — {} ({} joints)\n\n| what | per call |\n|---|---|\n",
        r.robot, r.dof
    );
    for (what, value) in rows {
        out.push_str(&format!("| {what} | {value} |\n"));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_has_a_row_per_figure_and_a_dash_for_a_missing_one() {
        let report = BenchReport {
            robot: "ur5".into(),
            dof: 6,
            fk_ns: 150.4,
            jacobian_ns: 200.0,
            jdot_qd_ns: 220.0,
            rnea_ns: 230.0,
            crba_ns: 340.0,
            aba_ns: 650.0,
            control_tick_ns: 3600.0,
            plant_step_ns: 900.0,
            render_ns: f64::NAN,
            perception_ns: 40000.0,
            realtime_factor: 38.2,
            scenario_simulated_s: 65.8,
            scenario_wall_s: 1.72,
        };
        let text = table(&report);
        assert!(text.starts_with("visforce bench — ur5 (6 joints)"));
        assert_eq!(text.lines().filter(|l| l.starts_with("| ")).count(), 12);
        assert!(text.contains("| forward kinematics (every link, flange, tip) | 150 ns |"));
        assert!(text.contains("| frame render (median) | — |"));
        assert!(text.contains("65.8 s simulated in 1.72 s: 38× real time"));
    }
}
