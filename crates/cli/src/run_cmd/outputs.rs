//! What a run writes after the simulation: the summary and the figures.

use std::fs;
use std::path::Path;

use anyhow::{Context, Result};
use visforce_sim::{Scenario, Simulation, Summary};

use super::csv_sink::CsvSink;
use crate::plot::{write_force_plot, write_path_plot, ForcePlot, PathPlot};
use crate::signals::Interrupt;

fn write_summary(dir: &Path, summary: &Summary) -> Result<()> {
    let json = serde_json::to_string_pretty(summary)?;
    fs::write(dir.join("summary.json"), json + "\n").context("writing summary.json")
}

/// The summary, then the figures; a signal between figures skips the rest and marks the
/// summary interrupted.
pub(super) fn write_outputs(
    dir: &Path,
    scenario: &Scenario,
    sim: &Simulation,
    sink: &CsvSink,
    summary: &mut Summary,
    interrupt: &Interrupt,
) -> Result<()> {
    write_summary(dir, summary)?;
    if let Err(Stopped) = write_figures(dir, scenario, sim, sink, interrupt)? {
        summary.interrupted = true;
        write_summary(dir, summary)?;
    }
    Ok(())
}

/// A signal arrived between two output stages.
struct Stopped;

fn write_figures(
    dir: &Path,
    scenario: &Scenario,
    sim: &Simulation,
    sink: &CsvSink,
    interrupt: &Interrupt,
) -> Result<Result<(), Stopped>> {
    let stage = || {
        if interrupt.is_set() {
            Err(Stopped)
        } else {
            Ok(())
        }
    };
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    let title = format!(
        "{} — contact force (λ_d = {:.3} N)",
        scenario.name, scenario.task.force_n
    );
    write_force_plot(
        &dir.join("force"),
        &ForcePlot {
            title: &title,
            t: &sink.t,
            actual: &sink.lambda_true,
            estimate: &sink.lambda_est,
            desired: &sink.lambda_d,
            spans: &sink.spans,
        },
    )?;
    let true_path: Vec<[f64; 3]> = sim.true_path().iter().map(|p| (*p).into()).collect();
    let markers: Vec<[f64; 3]> = scenario
        .task
        .markers
        .iter()
        .filter_map(|m| {
            use visforce_sim::surface::Surface;
            sim.surface().height_at(m[0], m[1]).map(|z| [m[0], m[1], z])
        })
        .collect();
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    if let Some(frame) = &sink.snapshot {
        let (tool, target) = sink.snapshot_pixels.unwrap_or((None, None));
        let title = format!(
            "{} — camera frame 5 s into tracking, as the controller read it",
            scenario.name
        );
        crate::frame_plot::write_frame_overlay(
            &dir.join("frame.png"),
            &crate::frame_plot::FrameOverlay {
                title: &title,
                image: frame,
                tool,
                target,
            },
        )?;
    }
    if let Err(stopped) = stage() {
        return Ok(Err(stopped));
    }
    let path_title = format!("{} — tip path", scenario.name);
    write_path_plot(
        &dir.join("path"),
        &PathPlot {
            title: &path_title,
            tip: &sink.tip,
            true_path: &true_path,
            markers: &markers,
        },
    )?;
    Ok(stage())
}
