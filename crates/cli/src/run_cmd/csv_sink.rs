//! `log.csv` written row by row, with the series the figures need kept in memory.

use std::fs;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};
use visforce_control::TaskState;
use visforce_sim::{Record, Sink};

use super::FrameOptions;

/// The controller's tool point and target pixels for one frame.
type ToolAndTarget = (Option<[f64; 2]>, Option<[f64; 2]>);

/// `log.csv` written row by row, flushed every 100 rows, with the series the figures need kept
/// in memory.
pub(super) struct CsvSink {
    writer: csv::Writer<BufWriter<fs::File>>,
    /// Joints of the arm: the number of `q`, `tau` columns.
    dof: usize,
    rows: u64,
    pub(super) t: Vec<f64>,
    pub(super) lambda_true: Vec<f64>,
    pub(super) lambda_est: Vec<f64>,
    pub(super) lambda_d: Vec<f64>,
    pub(super) tip: Vec<[f64; 3]>,
    pub(super) spans: Vec<(f64, f64, &'static str)>,
    last_state: Option<TaskState>,
    frames: Option<FrameOptions>,
    frame_count: u64,
    /// A frame 5 s into tracking and the controller's tool point and target for it.
    pub(super) snapshot: Option<visforce_vision::GreyImage>,
    pub(super) snapshot_pixels: Option<ToolAndTarget>,
    track_since: Option<f64>,
}

impl CsvSink {
    pub(super) fn create(path: &Path, dof: usize, frames: Option<FrameOptions>) -> Result<Self> {
        let file =
            fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let mut writer = csv::Writer::from_writer(BufWriter::new(file));
        writer.write_record(Record::columns(dof))?;
        Ok(Self {
            writer,
            dof,
            rows: 0,
            t: Vec::new(),
            lambda_true: Vec::new(),
            lambda_est: Vec::new(),
            lambda_d: Vec::new(),
            tip: Vec::new(),
            spans: Vec::new(),
            last_state: None,
            frames,
            frame_count: 0,
            snapshot: None,
            snapshot_pixels: None,
            track_since: None,
        })
    }

    pub(super) fn finish(&mut self) -> std::io::Result<()> {
        if let (Some(state), Some(&end)) = (self.last_state, self.t.last()) {
            self.close_span(state, end);
        }
        self.writer.flush()
    }

    fn close_span(&mut self, state: TaskState, end: f64) {
        let label = match state {
            TaskState::Ramp => "ramp",
            TaskState::Lost => "lost",
            TaskState::Failed => "failed",
            _ => return,
        };
        let start = self
            .spans
            .iter()
            .rev()
            .find(|s| s.2 == "open")
            .map(|s| s.0)
            .unwrap_or(end);
        self.spans.retain(|s| s.2 != "open");
        self.spans.push((start, end, label));
    }
}

impl Sink for CsvSink {
    fn frame(&mut self, capture_t: f64, image: &visforce_vision::GreyImage) -> std::io::Result<()> {
        if self.snapshot.is_none() && self.track_since.is_some_and(|t0| capture_t >= t0 + 5.0) {
            self.snapshot = Some(image.clone());
        }
        let Some(options) = &self.frames else {
            return Ok(());
        };
        let keep = self.frame_count.is_multiple_of(options.every.max(1));
        self.frame_count += 1;
        if !keep {
            return Ok(());
        }
        let name = format!("frame-{:05}-t{:07.3}.png", self.frame_count - 1, capture_t);
        save_png(image, &options.dir.join(name))
    }

    /// With `--frames`, saves the reference image as `reference.png` (whatever
    /// `--frame-every`); it is not counted among the frames.
    fn reference_frame(&mut self, image: &visforce_vision::GreyImage) -> std::io::Result<()> {
        match &self.frames {
            Some(options) => save_png(image, &options.dir.join("reference.png")),
            None => Ok(()),
        }
    }

    fn record(&mut self, r: &Record) -> std::io::Result<()> {
        self.writer
            .write_record(r.fields(self.dof))
            .map_err(std::io::Error::other)?;
        self.rows += 1;
        if self.rows.is_multiple_of(100) {
            self.writer.flush()?;
        }
        if r.state == TaskState::Track && self.track_since.is_none() {
            self.track_since = Some(r.t);
        }
        if self.snapshot.is_some() && self.snapshot_pixels.is_none() {
            self.snapshot_pixels = Some((r.tool_uv, r.target_uv));
        }
        self.t.push(r.t);
        self.lambda_true.push(r.lambda_true);
        self.lambda_est.push(r.lambda_est);
        self.lambda_d.push(r.lambda_d);
        self.tip.push(r.tip.into());
        if self.last_state != Some(r.state) {
            if let Some(previous) = self.last_state {
                self.close_span(previous, r.t);
            }
            if matches!(
                r.state,
                TaskState::Ramp | TaskState::Lost | TaskState::Failed
            ) {
                self.spans.push((r.t, r.t, "open"));
            }
            self.last_state = Some(r.state);
        }
        Ok(())
    }
}

/// Writes a camera image as a greyscale PNG.
fn save_png(image: &visforce_vision::GreyImage, path: &std::path::Path) -> std::io::Result<()> {
    let buffer = image::GrayImage::from_raw(
        image.width() as u32,
        image.height() as u32,
        image.pixels().to_vec(),
    )
    .ok_or_else(|| std::io::Error::other("frame size mismatch"))?;
    buffer.save(path).map_err(std::io::Error::other)
}
