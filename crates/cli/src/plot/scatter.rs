//! A sweep's figure: one metric against one swept key, a dot per case (passing cases blue,
//! failing ones red), with SPEC §7's bound as a dashed line when the metric has one.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::series::padded_range;
use super::{no_data_note, write_figure, DrawResult, Figure, ACTUAL, FAMILY, MARKER, REFERENCE};

/// One metric against one key over a sweep's cases.
pub struct ScatterPlot<'a> {
    pub title: &'a str,
    pub x_label: &'a str,
    pub y_label: &'a str,
    /// `(key value, metric, the case passed SPEC §7)`; non-finite points are left out.
    pub points: &'a [(f64, f64, bool)],
    /// The metric's bound, drawn as a dashed line.
    pub bound: Option<f64>,
}

/// Writes `plot` to `<stem>.svg` and `<stem>.png`.
pub fn write_scatter_plot(stem: &std::path::Path, plot: &ScatterPlot) -> anyhow::Result<()> {
    write_figure(stem, plot)
}

impl Figure for ScatterPlot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let finite: Vec<(f64, f64, bool)> = self
            .points
            .iter()
            .copied()
            .filter(|(x, y, _)| x.is_finite() && y.is_finite())
            .collect();
        let xs = padded_range(finite.iter().map(|p| p.0), 0.05);
        let ys = padded_range(finite.iter().map(|p| p.1).chain(self.bound), 0.08);
        let mut chart = ChartBuilder::on(root)
            .caption(self.title, (FAMILY, 26))
            .margin(18)
            .x_label_area_size(60)
            .y_label_area_size(76)
            .build_cartesian_2d(xs.0..xs.1, ys.0..ys.1)?;
        chart
            .configure_mesh()
            .x_desc(self.x_label)
            .y_desc(self.y_label)
            .label_style((FAMILY, 17))
            .axis_desc_style((FAMILY, 19))
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(BLACK.mix(0.04))
            .draw()?;
        if let Some(bound) = self.bound {
            chart
                .draw_series(DashedLineSeries::new(
                    [(xs.0, bound), (xs.1, bound)],
                    10,
                    6,
                    REFERENCE.stroke_width(2),
                ))?
                .label("SPEC §7 bound")
                .legend(|(x, y)| {
                    PathElement::new([(x, y), (x + 24, y)], REFERENCE.stroke_width(2))
                });
        }
        for (pass, colour, label) in [(true, ACTUAL, "passes SPEC §7"), (false, MARKER, "fails")] {
            let dots: Vec<(f64, f64)> = finite
                .iter()
                .filter(|p| p.2 == pass)
                .map(|p| (p.0, p.1))
                .collect();
            if dots.is_empty() {
                continue;
            }
            chart
                .draw_series(dots.iter().map(|&p| Circle::new(p, 4, colour.filled())))?
                .label(label)
                .legend(move |(x, y)| Circle::new((x + 12, y), 4, colour.filled()));
        }
        if finite.is_empty() {
            no_data_note(&chart.plotting_area().strip_coord_spec())?;
        } else {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperRight)
                .label_font((FAMILY, 16))
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK.mix(0.3))
                .draw()?;
        }
        Ok(())
    }
}
