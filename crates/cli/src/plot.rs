//! The figures of a run (SPEC §5): contact force vs time and the tip's path, each written as
//! `<stem>.svg` and `<stem>.png` at 1024 × 768.
//!
//! Text is set in DejaVu Sans, embedded in the binary and registered with plotters' `ab_glyph`
//! font table, so neither backend needs a system font: the bitmap backend rasterises the
//! embedded glyphs, and the SVG backend writes `<text font-family="sans-serif">` and uses the
//! same font only to measure label widths.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Context};
use plotters::coord::ranged3d::ProjectionMatrixBuilder;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Pixel size of both the PNG and the SVG.
const SIZE: (u32, u32) = (1024, 768);
/// Series longer than this are decimated before drawing.
const MAX_POINTS: usize = 5000;
/// Force samples further than this × max λ_d from zero are clipped at the frame and labelled.
const OUTLIER_RATIO: f64 = 5.0;
/// The family every text style names; the embedded font is registered under it.
const FAMILY: &str = "sans-serif";
/// DejaVu Sans 2.37; licence in `assets/DejaVu-LICENSE.txt`.
static FONT: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

const ACTUAL: RGBColor = RGBColor(31, 119, 180);
const ESTIMATE: RGBColor = RGBColor(255, 127, 14);
const REFERENCE: RGBColor = RGBColor(20, 20, 20);
const TRUE_PATH: RGBColor = RGBColor(44, 160, 44);
const MARKER: RGBColor = RGBColor(214, 39, 40);
const SPAN_COLOURS: [RGBColor; 3] = [
    RGBColor(255, 191, 0),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
];

/// Desired and actual contact force vs time — the paper's Figs 5, 7, 9.
///
/// `actual`, `estimate` and `desired` are sampled at the times `t` (s) and are in N; a series
/// shorter than `t` is drawn over its own length, an empty one is left out. Non-finite samples
/// break the line instead of being joined across.
pub struct ForcePlot<'a> {
    /// Figure title, e.g. the scenario name.
    pub title: &'a str,
    /// Sample times (s), increasing.
    pub t: &'a [f64],
    /// The true contact force λ (simulator ground truth), N.
    pub actual: &'a [f64],
    /// The controller's estimate of λ, N.
    pub estimate: &'a [f64],
    /// The desired force λ_d, N.
    pub desired: &'a [f64],
    /// (start, end) time spans to shade, e.g. the ramp or a recalibration; may be empty.
    pub spans: &'a [(f64, f64, &'a str)],
}

/// The tip's 3-D path with the true path and the markers — the paper's Figs 6, 8, 10.
///
/// Points are `[x, y, z]` in the base frame, in m (drawn in mm). Non-finite points are skipped
/// and break the line.
pub struct PathPlot<'a> {
    /// Figure title, e.g. the scenario name.
    pub title: &'a str,
    /// The tool tip's path as it happened.
    pub tip: &'a [[f64; 3]],
    /// The true path: the markers' polyline lifted onto the surface (SPEC §6).
    pub true_path: &'a [[f64; 3]],
    /// The markers on the surface.
    pub markers: &'a [[f64; 3]],
}

/// Writes the force figure to `<stem>.svg` and `<stem>.png` (e.g. stem = `out/flat/force`).
///
/// The parent directory must exist. Errors name the file that could not be drawn or written.
pub fn write_force_plot(stem: &Path, plot: &ForcePlot) -> anyhow::Result<()> {
    write_figure(stem, plot)
}

/// Writes the path figure to `<stem>.svg` and `<stem>.png` (e.g. stem = `out/flat/path`).
///
/// The parent directory must exist. Errors name the file that could not be drawn or written.
pub fn write_path_plot(stem: &Path, plot: &PathPlot) -> anyhow::Result<()> {
    write_figure(stem, plot)
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn on any plotters backend.
trait Figure {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

fn write_figure(stem: &Path, figure: &impl Figure) -> anyhow::Result<()> {
    register_font()?;
    let (width, height) = SIZE;

    let svg_path = with_suffix(stem, ".svg");
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, SIZE).into_drawing_area();
        figure
            .draw(&root)
            .and_then(|()| root.present())
            .map_err(|e| anyhow!("drawing {}: {e}", svg_path.display()))?;
    }
    std::fs::write(&svg_path, svg).with_context(|| format!("writing {}", svg_path.display()))?;

    let png_path = with_suffix(stem, ".png");
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, SIZE).into_drawing_area();
        figure
            .draw(&root)
            .and_then(|()| root.present())
            .map_err(|e| anyhow!("drawing {}: {e}", png_path.display()))?;
    }
    image::save_buffer_with_format(
        &png_path,
        &rgb,
        width,
        height,
        image::ExtendedColorType::Rgb8,
        image::ImageFormat::Png,
    )
    .with_context(|| format!("writing {}", png_path.display()))?;
    Ok(())
}

/// Registers the embedded font once per process; plotters looks fonts up by family name.
pub(crate) fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(anyhow!(
            "the embedded font DejaVuSans.ttf could not be parsed"
        ))
    }
}

/// `out/flat/force` + `.svg`; unlike `with_extension`, keeps a dot already in the stem.
fn with_suffix(stem: &Path, suffix: &str) -> PathBuf {
    let mut name = OsString::from(stem.as_os_str());
    name.push(suffix);
    PathBuf::from(name)
}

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

fn no_data_note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FAMILY, 24))
        .color(&RGBColor(100, 100, 100))
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new("no data", (w as i32 / 2, h as i32 / 2), style))
}

/// Splits the samples `(t[i], v[i])` into runs of finite points; a non-finite time or value
/// ends a run, so the line is broken there rather than drawn across the gap.
fn finite_runs(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![];
    let mut run = vec![];
    for (&t, &v) in t.iter().zip(v) {
        if t.is_finite() && v.is_finite() && t.abs() <= 1e7 && v.abs() <= 1e9 {
            run.push((t, v));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// No workcell point is further than this from the base (m); beyond it a point is treated as
/// missing, so that a diverged or absurd value cannot stretch the axes without bound (plotters'
/// tick search does not end on an infinite range).
const PLOT_EXTENT_M: f64 = 100.0;

/// Splits 3-D points in m into runs of finite points in mm; a point that is not finite or lies
/// beyond [`PLOT_EXTENT_M`] ends a run.
fn point_runs(points: &[[f64; 3]]) -> Vec<Vec<[f64; 3]>> {
    let mut runs = vec![];
    let mut run = vec![];
    for p in points {
        if p.iter().all(|c| c.is_finite() && c.abs() <= PLOT_EXTENT_M) {
            run.push(p.map(|c| 1e3 * c));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// Thins runs to about [`MAX_POINTS`] in all, keeping the lowest and the highest sample of
/// each bucket (in time order), so a one-sample spike still reaches its peak on the plot.
fn decimate_min_max(runs: Vec<Vec<(f64, f64)>>) -> Vec<Vec<(f64, f64)>> {
    let total: usize = runs.iter().map(Vec::len).sum();
    if total <= MAX_POINTS {
        return runs;
    }
    let bucket = total.div_ceil(MAX_POINTS / 2);
    runs.into_iter()
        .map(|run| {
            let mut kept = Vec::with_capacity(2 * run.len() / bucket + 2);
            for chunk in run.chunks(bucket) {
                let (mut i_min, mut i_max) = (0, 0);
                for (i, p) in chunk.iter().enumerate() {
                    if p.1 < chunk[i_min].1 {
                        i_min = i;
                    }
                    if p.1 > chunk[i_max].1 {
                        i_max = i;
                    }
                }
                kept.push(chunk[i_min.min(i_max)]);
                if i_min != i_max {
                    kept.push(chunk[i_min.max(i_max)]);
                }
            }
            kept
        })
        .collect()
}

/// Thins runs of 3-D points to about [`MAX_POINTS`] in all by keeping every k-th point and
/// each run's last point.
fn decimate_stride(runs: Vec<Vec<[f64; 3]>>) -> Vec<Vec<[f64; 3]>> {
    let total: usize = runs.iter().map(Vec::len).sum();
    if total <= MAX_POINTS {
        return runs;
    }
    let stride = total.div_ceil(MAX_POINTS);
    runs.into_iter()
        .map(|run| {
            let last = run.len() - 1;
            run.into_iter()
                .enumerate()
                .filter(|&(i, _)| i % stride == 0 || i == last)
                .map(|(_, p)| p)
                .collect()
        })
        .collect()
}

/// Drops the points of each run closer than `step` to the last point kept; keeps the ends.
fn thin_to_spacing(runs: Vec<Vec<[f64; 3]>>, step: f64) -> Vec<Vec<[f64; 3]>> {
    let distance = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    runs.into_iter()
        .map(|run| {
            let mut kept: Vec<[f64; 3]> = Vec::with_capacity(run.len());
            for (i, p) in run.iter().enumerate() {
                let far = kept.last().is_none_or(|last| distance(last, p) >= step);
                if far || i + 1 == run.len() {
                    kept.push(*p);
                }
            }
            kept
        })
        .collect()
}

/// Smallest and largest value, or `None` for no values.
fn bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// The values' range widened by `pad` × its span on each side; never empty.
fn padded_range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    match bounds(values) {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi - lo <= 1e-9 * hi.abs().max(1.0) => (lo - 0.5, hi + 0.5),
        Some((lo, hi)) => (lo - pad * (hi - lo), hi + pad * (hi - lo)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A per-test directory under the system temp dir, removed on drop unless
    /// `VISFORCE_KEEP_TEST_PLOTS` is set (to look at the figures).
    struct TestDir(PathBuf);

    impl TestDir {
        fn new(name: &str) -> Self {
            let dir = std::env::temp_dir().join(format!(
                "visforce-plot-{name}-{}-{}",
                std::process::id(),
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos())
            ));
            std::fs::create_dir_all(&dir).expect("create test dir");
            TestDir(dir)
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            if std::env::var_os("VISFORCE_KEEP_TEST_PLOTS").is_none() {
                let _ = std::fs::remove_dir_all(&self.0);
            }
        }
    }

    /// Fixed-seed xorshift64* with Box–Muller, enough for plot noise.
    struct Noise(u64);

    impl Noise {
        fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
        fn gauss(&mut self) -> f64 {
            let u = self.uniform().max(1e-300);
            let v = self.uniform();
            (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
        }
    }

    struct ForceData {
        t: Vec<f64>,
        actual: Vec<f64>,
        estimate: Vec<f64>,
        desired: Vec<f64>,
    }

    /// 100 Hz log: approach, a 1-s smoothstep ramp to 2.942 N from t = 5 s, then 2.942 N with
    /// 1 % noise until 25 s.
    fn sample_force() -> ForceData {
        let lambda_d = 2.942;
        let mut noise = Noise(0x5eed_f0ce);
        let t: Vec<f64> = (0..=2500).map(|i| f64::from(i) * 0.01).collect();
        let desired: Vec<f64> = t
            .iter()
            .map(|&t| {
                let s = (t - 5.0).clamp(0.0, 1.0);
                lambda_d * s * s * (3.0 - 2.0 * s)
            })
            .collect();
        let actual: Vec<f64> = t
            .iter()
            .zip(&desired)
            .map(|(&t, &d)| {
                if t < 5.0 {
                    0.0
                } else {
                    (d + 0.01 * lambda_d * noise.gauss()).max(0.0)
                }
            })
            .collect();
        let estimate = actual
            .iter()
            .map(|&a| a + 0.005 * lambda_d * noise.gauss())
            .collect();
        ForceData {
            t,
            actual,
            estimate,
            desired,
        }
    }

    struct PathData {
        tip: Vec<[f64; 3]>,
        true_path: Vec<[f64; 3]>,
        markers: Vec<[f64; 3]>,
    }

    /// The S-path markers on a plane tilted 20° about an axis through (0.60, 0) at 30° to x;
    /// the tip follows the true path with 0.1 mm noise.
    fn sample_path() -> PathData {
        let xy = [
            (0.52, -0.10),
            (0.55, -0.075),
            (0.58, -0.05),
            (0.60, -0.02),
            (0.61, 0.01),
            (0.62, 0.04),
            (0.64, 0.07),
            (0.66, 0.095),
            (0.68, 0.12),
        ];
        let (s, c) = 30f64.to_radians().sin_cos();
        let surface = |x: f64, y: f64| 0.20 + 20f64.to_radians().tan() * ((x - 0.60) * c + y * s);
        let markers: Vec<[f64; 3]> = xy.iter().map(|&(x, y)| [x, y, surface(x, y)]).collect();
        let true_path: Vec<[f64; 3]> = xy
            .windows(2)
            .flat_map(|w| {
                let ((x0, y0), (x1, y1)) = (w[0], w[1]);
                (0..200).map(move |i| {
                    let f = f64::from(i) / 200.0;
                    (x0 + f * (x1 - x0), y0 + f * (y1 - y0))
                })
            })
            .chain(std::iter::once(xy[xy.len() - 1]))
            .map(|(x, y)| [x, y, surface(x, y)])
            .collect();
        let mut noise = Noise(0xfeed_beef);
        let tip = true_path
            .iter()
            .map(|p| p.map(|c| c + 1e-4 * noise.gauss()))
            .collect();
        PathData {
            tip,
            true_path,
            markers,
        }
    }

    fn assert_figure_files(stem: &Path, title: &str) {
        let svg = std::fs::read_to_string(with_suffix(stem, ".svg")).expect("read svg");
        assert!(svg.starts_with("<svg"), "not an SVG");
        assert!(svg.contains(title), "SVG lacks the title {title:?}");
        let png = image::open(with_suffix(stem, ".png")).expect("decode png");
        assert_eq!((png.width(), png.height()), SIZE);
        let rgb = png.to_rgb8();
        assert!(
            rgb.pixels().any(|p| p.0 != [255, 255, 255]),
            "the PNG is blank"
        );
    }

    #[test]
    fn force_plot_writes_svg_and_png_of_1024x768_with_the_title() {
        let dir = TestDir::new("force");
        let d = sample_force();
        let stem = dir.0.join("force");
        let plot = ForcePlot {
            title: "flat plane — contact force",
            t: &d.t,
            actual: &d.actual,
            estimate: &d.estimate,
            desired: &d.desired,
            spans: &[(5.0, 6.0, "ramp"), (14.0, 14.6, "recalibration")],
        };
        write_force_plot(&stem, &plot).expect("write force plot");
        assert_figure_files(&stem, "flat plane — contact force");
    }

    #[test]
    fn path_plot_writes_svg_and_png_of_1024x768_with_the_title() {
        let dir = TestDir::new("path");
        let d = sample_path();
        let stem = dir.0.join("path");
        let plot = PathPlot {
            title: "tilted plane — tip path",
            tip: &d.tip,
            true_path: &d.true_path,
            markers: &d.markers,
        };
        write_path_plot(&stem, &plot).expect("write path plot");
        assert_figure_files(&stem, "tilted plane — tip path");
    }

    #[test]
    fn plots_with_nan_or_empty_series_are_still_written() {
        let dir = TestDir::new("degenerate");
        let d = sample_force();
        let mut actual = d.actual.clone();
        actual[700..900].fill(f64::NAN);
        actual[1200] = f64::INFINITY;
        let plot = ForcePlot {
            title: "nan force",
            t: &d.t,
            actual: &actual,
            estimate: &[],
            desired: &d.desired[..100],
            spans: &[(f64::NAN, 3.0, "bad"), (30.0, 20.0, "outside")],
        };
        let stem = dir.0.join("force-nan");
        write_force_plot(&stem, &plot).expect("NaN force plot");
        assert_figure_files(&stem, "nan force");

        let empty = ForcePlot {
            title: "empty force",
            t: &[],
            actual: &[],
            estimate: &[],
            desired: &[],
            spans: &[],
        };
        let stem = dir.0.join("force-empty");
        write_force_plot(&stem, &empty).expect("empty force plot");
        assert_figure_files(&stem, "empty force");

        let p = sample_path();
        let mut tip = p.tip.clone();
        tip[300] = [f64::NAN, 0.0, 0.0];
        let plot = PathPlot {
            title: "nan path",
            tip: &tip,
            true_path: &[],
            markers: &[[0.6, 0.0, f64::NAN]],
        };
        let stem = dir.0.join("path-nan");
        write_path_plot(&stem, &plot).expect("NaN path plot");
        assert_figure_files(&stem, "nan path");

        for (name, points) in [
            ("path-empty", &[][..]),
            ("path-single", &[[0.6, 0.0, 0.2]][..]),
        ] {
            let plot = PathPlot {
                title: name,
                tip: points,
                true_path: points,
                markers: points,
            };
            let stem = dir.0.join(name);
            write_path_plot(&stem, &plot).expect("degenerate path plot");
            assert_figure_files(&stem, name);
        }
    }

    #[test]
    fn a_far_spike_is_clipped_and_labelled_with_its_value() {
        let dir = TestDir::new("spike");
        let mut d = sample_force();
        d.actual[510] = 41.3;
        let plot = ForcePlot {
            title: "impact",
            t: &d.t,
            actual: &d.actual,
            estimate: &d.estimate,
            desired: &d.desired,
            spans: &[(5.0, 6.0, "ramp")],
        };
        let stem = dir.0.join("force");
        write_force_plot(&stem, &plot).expect("write");
        assert_figure_files(&stem, "impact");
        let svg = std::fs::read_to_string(with_suffix(&stem, ".svg")).expect("read svg");
        assert!(svg.contains("peak 41.30 N at t = 5.10 s"), "no peak label");
    }

    #[test]
    fn svg_text_is_escaped() {
        let dir = TestDir::new("escape");
        let plot = ForcePlot {
            title: "a < b & c",
            t: &[0.0, 1.0],
            actual: &[1.0, 1.0],
            estimate: &[1.0, 1.0],
            desired: &[1.0, 1.0],
            spans: &[],
        };
        let stem = dir.0.join("force");
        write_force_plot(&stem, &plot).expect("write");
        assert_figure_files(&stem, "a &lt; b &amp; c");
    }

    #[test]
    fn decimation_keeps_a_one_sample_spike_and_the_point_budget() {
        let t: Vec<f64> = (0..30_000).map(|i| f64::from(i) * 1e-3).collect();
        let mut v = vec![2.942; t.len()];
        v[12_345] = 9.0;
        v[20_000] = -1.0;
        let runs = decimate_min_max(finite_runs(&t, &v));
        let kept: Vec<(f64, f64)> = runs.into_iter().flatten().collect();
        assert!(kept.len() <= MAX_POINTS, "{} points kept", kept.len());
        assert!(kept.contains(&(t[12_345], 9.0)));
        assert!(kept.contains(&(t[20_000], -1.0)));
        assert!(kept.windows(2).all(|w| w[0].0 < w[1].0), "time order lost");
    }

    #[test]
    fn points_far_outside_the_workcell_are_dropped_and_the_figure_is_written() {
        let dir = TestDir::new("far");
        let tip = [[0.6, 0.0, 0.2], [0.6, 0.0, -1e308], [0.61, 0.0, 0.2]];
        assert_eq!(point_runs(&tip).len(), 2);
        let stem = dir.0.join("path");
        write_path_plot(
            &stem,
            &PathPlot {
                title: "far",
                tip: &tip,
                true_path: &[[0.6, 0.0, -1e308], [0.7, 0.0, -1e308]],
                markers: &[],
            },
        )
        .unwrap();
        assert!(with_suffix(&stem, ".png").exists());
        let t = [0.0, 1.0, 2.0];
        assert_eq!(finite_runs(&t, &[1.0, 1e300, 1.0]).len(), 2);
    }

    #[test]
    fn non_finite_samples_break_the_line() {
        let runs = finite_runs(
            &[0.0, 1.0, 2.0, 3.0, f64::NAN, 5.0],
            &[1.0, f64::NAN, 1.0, 1.0, 1.0, 1.0],
        );
        assert_eq!(
            runs,
            vec![
                vec![(0.0, 1.0)],
                vec![(2.0, 1.0), (3.0, 1.0)],
                vec![(5.0, 1.0)]
            ]
        );
    }

    #[test]
    fn suffix_keeps_dots_in_the_stem() {
        assert_eq!(
            with_suffix(Path::new("out/run.1/force"), ".png"),
            PathBuf::from("out/run.1/force.png")
        );
        assert_eq!(
            with_suffix(Path::new("out/v1.2"), ".svg"),
            PathBuf::from("out/v1.2.svg")
        );
    }
}
