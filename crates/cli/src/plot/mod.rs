//! The figures of a run (SPEC §5): contact force vs time and the tip's path, each written as
//! `<stem>.svg` and `<stem>.png` at 1024 × 768.
//!
//! Text is set in DejaVu Sans, embedded in the binary and registered with plotters' `ab_glyph`
//! font table, so neither backend needs a system font: the bitmap backend rasterises the
//! embedded glyphs, and the SVG backend writes `<text font-family="sans-serif">` and uses the
//! same font only to measure label widths.

mod force;
mod path;
mod scatter;
mod series;

pub use scatter::{write_scatter_plot, ScatterPlot};

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use anyhow::{anyhow, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

/// Pixel size of both the PNG and the SVG.
const SIZE: (u32, u32) = (1024, 768);
/// The family every text style names; the embedded font is registered under it.
const FAMILY: &str = "sans-serif";
/// DejaVu Sans 2.37; licence in `assets/DejaVu-LICENSE.txt`.
static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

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

fn no_data_note<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    let style = TextStyle::from((FAMILY, 24))
        .color(&RGBColor(100, 100, 100))
        .pos(Pos::new(HPos::Center, VPos::Center));
    area.draw(&Text::new("no data", (w as i32 / 2, h as i32 / 2), style))
}

#[cfg(test)]
mod tests {
    use super::series::{finite_runs, point_runs};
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
        let xy = visforce_sim::scenario::S_PATH.map(|[x, y]| (x, y));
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
