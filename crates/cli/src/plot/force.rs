//! The force figure: desired, true and estimated contact force vs time, with the spans of the
//! ramp, a contact loss or a failure shaded and labelled.

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::series::{decimate_min_max, finite_runs, padded_range};
use super::{
    no_data_note, DrawResult, Figure, ForcePlot, ACTUAL, ESTIMATE, FAMILY, MARKER, REFERENCE,
    SPAN_COLOURS,
};

/// Force samples further than this × max λ_d from zero are clipped at the frame and labelled.
const OUTLIER_RATIO: f64 = 5.0;

impl Figure for ForcePlot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let estimate = decimate_min_max(finite_runs(self.t, self.estimate));
        let actual = decimate_min_max(finite_runs(self.t, self.actual));
        let desired = decimate_min_max(finite_runs(self.t, self.desired));

        let all = || estimate.iter().chain(&actual).chain(&desired).flatten();
        let desired_max = desired.iter().flatten().map(|p| p.1).fold(0.0, f64::max);
        let by_value = |a: &&(f64, f64), b: &&(f64, f64)| a.1.total_cmp(&b.1);
        let peak = all().max_by(by_value).copied();
        let trough = all().min_by(by_value).copied();
        let frame = ForceFrame::new(all().map(|p| p.0), peak, trough, desired_max);
        let clip = |runs: &[Vec<(f64, f64)>]| -> Vec<Vec<(f64, f64)>> {
            let (bottom, top) = frame.force;
            runs.iter()
                .map(|run| {
                    run.iter()
                        .map(|&(t, v)| (t, v.clamp(bottom, top)))
                        .collect()
                })
                .collect()
        };
        let (estimate, actual, desired) = (clip(&estimate), clip(&actual), clip(&desired));

        let mut chart = ChartBuilder::on(root)
            .caption(self.title, (FAMILY, 26))
            .margin(18)
            .x_label_area_size(60)
            .y_label_area_size(76)
            .build_cartesian_2d(frame.time.0..frame.time.1, frame.force.0..frame.force.1)?;
        chart
            .configure_mesh()
            .x_desc("time t (s)")
            .y_desc("normal contact force (N)")
            .label_style((FAMILY, 17))
            .axis_desc_style((FAMILY, 19))
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(BLACK.mix(0.04))
            .draw()?;
        draw_spans(&mut chart, self.spans, &frame)?;

        // Measured series are one pixel wide: plotters fills wider polylines as polygons whose
        // inner joins shoot far out at the hairpins of noisy data.
        let estimate_style = ESTIMATE.mix(0.8).stroke_width(1);
        let actual_style = ACTUAL.stroke_width(1);
        let desired_style = REFERENCE.stroke_width(2);
        for (i, run) in estimate.iter().enumerate() {
            let drawn = chart.draw_series(LineSeries::new(run.iter().copied(), estimate_style))?;
            if i == 0 {
                drawn
                    .label("estimate (controller)")
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], estimate_style));
            }
        }
        for (i, run) in actual.iter().enumerate() {
            let drawn = chart.draw_series(LineSeries::new(run.iter().copied(), actual_style))?;
            if i == 0 {
                drawn
                    .label("actual (true contact force)")
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], actual_style));
            }
        }
        for (i, run) in desired.iter().enumerate() {
            let dashed = DashedLineSeries::new(run.iter().copied(), 10, 6, desired_style);
            let drawn = chart.draw_series(dashed)?;
            if i == 0 {
                drawn.label("desired λ_d").legend(move |(x, y)| {
                    EmptyElement::at((x, y))
                        + PathElement::new([(0, 0), (9, 0)], desired_style)
                        + PathElement::new([(15, 0), (24, 0)], desired_style)
                });
            }
        }

        draw_off_scale_notes(&mut chart, peak, trough, &frame)?;

        if peak.is_none() {
            no_data_note(&chart.plotting_area().strip_coord_spec())?;
        } else {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::LowerRight)
                .margin(14)
                .legend_area_size(34)
                .label_font((FAMILY, 17))
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK.mix(0.3))
                .draw()?;
        }
        Ok(())
    }
}

type ForceChart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The force figure's axis ranges.
struct ForceFrame {
    /// All of the samples' times (s).
    time: (f64, f64),
    /// From 0 (or the lowest sample) to 1.3 λ_d or above the highest sample (N).
    force: (f64, f64),
}

impl ForceFrame {
    /// Every sample stays on the plot, with headroom above λ_d for the span labels, unless it
    /// is more than [`OUTLIER_RATIO`] × λ_d from zero: a spike that large would flatten the
    /// regulation to a line, so it is clipped at the frame and its value printed instead.
    fn new(
        times: impl Iterator<Item = f64>,
        peak: Option<(f64, f64)>,
        trough: Option<(f64, f64)>,
        desired_max: f64,
    ) -> Self {
        let (lo, hi) = peak.zip(trough).map_or((0.0, 1.0), |(p, t)| (t.1, p.1));
        let limit = if desired_max > 0.0 {
            OUTLIER_RATIO * desired_max
        } else {
            f64::INFINITY
        };
        let (lo, hi) = (lo.max(-limit), hi.min(limit));
        let top = (1.3 * desired_max).max(hi + 0.05 * (hi - lo.min(0.0)));
        let top = if top > 0.0 { top } else { 1.0 };
        let bottom = if lo < 0.0 {
            lo - 0.03 * (top - lo)
        } else {
            0.0
        };
        ForceFrame {
            time: padded_range(times, 0.0),
            force: (bottom, top),
        }
    }
}

/// Shades the spans (clipped to the time axis) and labels each at the top of the frame.
fn draw_spans<DB: DrawingBackend>(
    chart: &mut ForceChart<'_, DB>,
    spans: &[(f64, f64, &str)],
    frame: &ForceFrame,
) -> DrawResult<DB> {
    let ((t0, t1), (bottom, top)) = (frame.time, frame.force);
    for (i, &(start, end, label)) in spans.iter().enumerate() {
        if !(start.is_finite() && end.is_finite()) {
            continue;
        }
        let (a, b) = (start.min(end).max(t0), start.max(end).min(t1));
        if a >= b {
            continue;
        }
        let colour = SPAN_COLOURS[i % SPAN_COLOURS.len()];
        chart.draw_series(std::iter::once(Rectangle::new(
            [(a, bottom), (b, top)],
            colour.mix(0.18).filled(),
        )))?;
        let style = TextStyle::from((FAMILY, 16))
            .color(&RGBColor(64, 64, 64))
            .pos(Pos::new(HPos::Center, VPos::Top));
        // Stagger the labels of neighbouring spans so they do not overprint.
        let dy = 6 + 20 * (i % 2) as i32;
        chart.draw_series(std::iter::once(
            EmptyElement::at((0.5 * (a + b), top)) + Text::new(label.to_string(), (0, dy), style),
        ))?;
    }
    Ok(())
}

/// Prints the value and time of a clipped extreme at the frame edge it was clipped to.
fn draw_off_scale_notes<DB: DrawingBackend>(
    chart: &mut ForceChart<'_, DB>,
    peak: Option<(f64, f64)>,
    trough: Option<(f64, f64)>,
    frame: &ForceFrame,
) -> DrawResult<DB> {
    let ((t0, t1), (bottom, top)) = (frame.time, frame.force);
    let notes = [
        (peak.filter(|p| p.1 > top), top, VPos::Top, 50, "↑ peak"),
        (
            trough.filter(|p| p.1 < bottom),
            bottom,
            VPos::Bottom,
            -8,
            "↓ minimum",
        ),
    ];
    for (extreme, edge, v_pos, dy, what) in notes {
        let Some((t, v)) = extreme else { continue };
        let (h_pos, dx) = if t < 0.5 * (t0 + t1) {
            (HPos::Left, 6)
        } else {
            (HPos::Right, -6)
        };
        let style = TextStyle::from((FAMILY, 16))
            .color(&MARKER)
            .pos(Pos::new(h_pos, v_pos));
        let text = format!("{what} {v:.2} N at t = {t:.2} s, off scale");
        chart.draw_series(std::iter::once(
            EmptyElement::at((t, edge)) + Text::new(text, (dx, dy), style),
        ))?;
    }
    Ok(())
}
