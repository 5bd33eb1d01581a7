//! The path figure: the tip's path, the true path and the markers in an oblique 3-D view and a
//! top view at equal scale.

use plotters::coord::ranged3d::ProjectionMatrixBuilder;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::series::{decimate_stride, padded_range, point_runs, thin_to_spacing};
use super::{no_data_note, DrawResult, Figure, PathPlot, ACTUAL, FAMILY, MARKER, SIZE, TRUE_PATH};

impl Figure for PathPlot<'_> {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        root.fill(&WHITE)?;
        let tip = decimate_stride(point_runs(self.tip));
        let true_path = decimate_stride(point_runs(self.true_path));
        let markers: Vec<[f64; 3]> = point_runs(self.markers).into_iter().flatten().collect();

        let all = || tip.iter().chain(&true_path).flatten().chain(&markers);
        let x = padded_range(all().map(|p| p[0]), 0.06);
        let y = padded_range(all().map(|p| p[1]), 0.06);
        let z = padded_range(all().map(|p| p[2]), 0.06);
        let empty = all().next().is_none();
        // About 150 steps across the figure: the band stays smooth instead of turning back and
        // forth between neighbouring pixels.
        let longest = (x.1 - x.0).max(y.1 - y.0).max(z.1 - z.0);
        let true_path = thin_to_spacing(true_path, longest / 150.0);

        let area = root.margin(8, 0, 0, 0).titled(self.title, (FAMILY, 26))?;
        let (left, right) = area.split_horizontally(SIZE.0 * 3 / 5);
        let panels = Panels {
            tip: &tip,
            true_path: &true_path,
            markers: &markers,
            x,
            y,
            z,
        };
        panels.draw_3d(&left)?;
        panels.draw_top(&right)?;
        if empty {
            no_data_note(&area)?;
        }
        Ok(())
    }
}

/// The path figure's data in mm, after dropping non-finite points and decimating.
struct Panels<'p> {
    tip: &'p [Vec<[f64; 3]>],
    true_path: &'p [Vec<[f64; 3]>],
    markers: &'p [[f64; 3]],
    x: (f64, f64),
    y: (f64, f64),
    z: (f64, f64),
}

impl Panels<'_> {
    /// Oblique view. Plotters' 3-D frame is right-handed with its Y axis up, so the base
    /// frame's (x, y, z) is drawn as plotters' (Z, X, Y).
    fn draw_3d<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let area = area.titled("3-D view", (FAMILY, 19))?;
        let mut chart = ChartBuilder::on(&area).margin(24).build_cartesian_3d(
            self.y.0..self.y.1,
            self.z.0..self.z.1,
            self.x.0..self.x.1,
        )?;
        let (dx, dy, dz) = (
            self.x.1 - self.x.0,
            self.y.1 - self.y.0,
            self.z.1 - self.z.0,
        );
        // True proportions, except that a nearly flat path keeps a visible height; the box is
        // scaled so that its projection leaves room for the tick labels and axis names.
        let longest = dx.max(dy).max(dz);
        let (w, h) = chart.plotting_area().dim_in_pixel();
        chart.set_3d_pixel_range(box_pixels(
            (dy / longest, (dz / longest).max(0.25), dx / longest),
            (f64::from(w) - 110.0, f64::from(h) - 120.0),
        ));
        chart.with_projection(|mut pb| {
            pb.yaw = YAW;
            pb.pitch = PITCH;
            pb.into_matrix()
        });
        let (fx, fy, fz) = (mm_format(self.x), mm_format(self.y), mm_format(self.z));
        chart
            .configure_axes()
            .x_formatter(&fy)
            .y_formatter(&fz)
            .z_formatter(&fx)
            .label_style((FAMILY, 14))
            .tick_size(6)
            .x_labels(5)
            .y_labels(5)
            .z_labels(5)
            .max_light_lines(0)
            .bold_grid_style(BLACK.mix(0.12))
            .axis_panel_style(BLACK.mix(0.04))
            .draw()?;

        let to_plot = |p: &[f64; 3]| (p[1], p[2], p[0]);
        // Drop lines from the markers to the floor make their heights readable.
        chart.draw_series(self.markers.iter().map(|p| {
            PathElement::new(
                [(p[1], self.z.0, p[0]), to_plot(p)],
                BLACK.mix(0.25).stroke_width(1),
            )
        }))?;
        let (true_style, tip_style) = (true_path_style(), ACTUAL.stroke_width(1));
        for (i, run) in self.true_path.iter().enumerate() {
            let drawn = chart.draw_series(LineSeries::new(run.iter().map(to_plot), true_style))?;
            if i == 0 {
                drawn
                    .label("true path")
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], true_style));
            }
        }
        for (i, run) in self.tip.iter().enumerate() {
            let drawn = chart.draw_series(LineSeries::new(run.iter().map(to_plot), tip_style))?;
            if i == 0 {
                drawn
                    .label("tip")
                    .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], tip_style));
            }
        }
        if !self.markers.is_empty() {
            chart
                .draw_series(
                    self.markers
                        .iter()
                        .map(|p| Circle::new(to_plot(p), 5, MARKER.filled())),
                )?
                .label("markers")
                .legend(|(x, y)| Circle::new((x + 12, y), 5, MARKER.filled()));
        }

        // Plotters draws no axis titles in 3-D; these sit outside the tick labels of the edges
        // that this projection puts the axes on (x and y along the floor's front edges, z up
        // the left corner).
        let name = |anchor| {
            TextStyle::from((FAMILY, 17))
                .color(&BLACK)
                .pos(Pos::new(anchor, VPos::Center))
        };
        let (x_mid, y_mid) = (0.5 * (self.x.0 + self.x.1), 0.5 * (self.y.0 + self.y.1));
        let axis_names = [
            (
                "x (mm)",
                (self.y.0, self.z.0, x_mid),
                (-34, 40),
                HPos::Right,
            ),
            ("y (mm)", (y_mid, self.z.0, self.x.1), (44, 36), HPos::Left),
            (
                "z (mm)",
                (self.y.0, self.z.1, self.x.0),
                (0, -22),
                HPos::Center,
            ),
        ];
        for (text, at, offset, anchor) in axis_names {
            chart.draw_series(std::iter::once(
                EmptyElement::at(at) + Text::new(text, offset, name(anchor)),
            ))?;
        }

        if !(self.tip.is_empty() && self.true_path.is_empty() && self.markers.is_empty()) {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .margin(4)
                .legend_area_size(34)
                .label_font((FAMILY, 17))
                .background_style(WHITE.mix(0.9))
                .border_style(BLACK.mix(0.3))
                .draw()?;
        }
        Ok(())
    }

    /// Top view (x–y) at equal scale on both axes, where in-plane path error shows.
    fn draw_top<DB: DrawingBackend>(&self, area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        const MARGIN: u32 = 14;
        const X_LABELS: u32 = 54;
        const Y_LABELS: u32 = 70;
        let area = area.titled("top view (x–y)", (FAMILY, 19))?;
        let (w, h) = area.dim_in_pixel();
        let plot_w = f64::from(w.saturating_sub(2 * MARGIN + Y_LABELS).max(1));
        let plot_h = f64::from(h.saturating_sub(2 * MARGIN + X_LABELS).max(1));
        let mm_per_px = ((self.x.1 - self.x.0) / plot_w).max((self.y.1 - self.y.0) / plot_h);
        let widen = |(a, b): (f64, f64), px: f64| {
            let half = 0.5 * mm_per_px * px;
            let mid = 0.5 * (a + b);
            (mid - half)..(mid + half)
        };

        let mut chart = ChartBuilder::on(&area)
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(widen(self.x, plot_w), widen(self.y, plot_h))?;
        let (fx, fy) = (mm_format(self.x), mm_format(self.y));
        chart
            .configure_mesh()
            .x_desc("x (mm)")
            .y_desc("y (mm)")
            .x_label_formatter(&fx)
            .y_label_formatter(&fy)
            .x_labels(5)
            .y_labels(8)
            .label_style((FAMILY, 15))
            .axis_desc_style((FAMILY, 17))
            .bold_line_style(BLACK.mix(0.12))
            .light_line_style(BLACK.mix(0.04))
            .draw()?;

        let to_plot = |p: &[f64; 3]| (p[0], p[1]);
        for run in self.true_path {
            chart.draw_series(LineSeries::new(run.iter().map(to_plot), true_path_style()))?;
        }
        for run in self.tip {
            chart.draw_series(LineSeries::new(
                run.iter().map(to_plot),
                ACTUAL.stroke_width(1),
            ))?;
        }
        chart.draw_series(
            self.markers
                .iter()
                .map(|p| Circle::new(to_plot(p), 4, MARKER.filled())),
        )?;
        Ok(())
    }
}

/// The 3-D view is seen from the +x, −y side and 26° above: x comes toward the viewer and y
/// recedes, both to the right, so a path on a rising slope climbs across the figure. Plotters'
/// yaw turns about its vertical (Y) axis.
const YAW: f64 = -std::f64::consts::FRAC_PI_2 + 0.6;
const PITCH: f64 = 0.45;

/// Pixel size (plotters' X, Y, Z) of a 3-D box with side proportions `unit` (largest 1) whose
/// projection just fits `room` (px).
fn box_pixels(unit: (f64, f64, f64), room: (f64, f64)) -> (i32, i32, i32) {
    const PROBE: f64 = 1000.0;
    let mut pb = ProjectionMatrixBuilder::new();
    pb.yaw = YAW;
    pb.pitch = PITCH;
    let projection = pb.into_matrix();
    let corners = (0..8).map(|i| {
        let pick = |bit: i32, side: f64| if i & bit != 0 { PROBE * side } else { 0.0 };
        projection * (pick(1, unit.0), pick(2, unit.1), pick(4, unit.2))
    });
    let (x, y): (Vec<i32>, Vec<i32>) = corners.unzip();
    let extent = |v: &[i32]| {
        let (lo, hi) = (v.iter().min(), v.iter().max());
        f64::from(hi.zip(lo).map_or(1, |(hi, lo)| (hi - lo).max(1)))
    };
    let scale = (room.0.max(50.0) / extent(&x)).min(room.1.max(50.0) / extent(&y)) * PROBE;
    let px = |side: f64| (scale * side).round().max(1.0) as i32;
    (px(unit.0), px(unit.1), px(unit.2))
}

/// Tick labels in mm with as many decimals as the axis span needs.
fn mm_format((lo, hi): (f64, f64)) -> impl Fn(&f64) -> String {
    let span = hi - lo;
    let decimals: usize = if span >= 50.0 {
        0
    } else if span >= 5.0 {
        1
    } else {
        2
    };
    let half_unit = 0.5 * 0.1f64.powi(decimals as i32);
    // No "-0" for a value that rounds to zero.
    move |&v| format!("{:.decimals$}", if v.abs() < half_unit { 0.0 } else { v })
}

/// The true path is a wide, light band under the one-pixel tip line, so a tip that leaves
/// the band is off by more than about two pixels. It is smooth, so the wide polyline is safe.
fn true_path_style() -> ShapeStyle {
    TRUE_PATH.mix(0.45).stroke_width(5)
}
