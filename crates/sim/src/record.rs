//! What a run emits: one [`Record`] per log interval into a caller-supplied [`Sink`], and the
//! [`Summary`] of SPEC §6 at the end.

use nalgebra::Vector3;
use visforce_control::TaskState;
use visforce_model::JointVector;

pub use crate::metrics::{GainReport, Summary};

/// One row of `log.csv` (SPEC §5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Record {
    pub t: f64,
    pub state: TaskState,
    pub q: JointVector,
    pub tau: JointVector,
    pub tip: Vector3<f64>,
    pub tip_desired: Vector3<f64>,
    pub lambda_true: f64,
    pub lambda_est: f64,
    pub lambda_d: f64,
    pub n_est: Vector3<f64>,
    pub n_true: Vector3<f64>,
    /// Image of the tool point and of the target, px (none without a camera frame).
    pub tool_uv: Option<[f64; 2]>,
    pub target_uv: Option<[f64; 2]>,
    pub sigma_min: f64,
    pub penetration_mm: f64,
    /// Distance of the tip from the true path while tracking, mm.
    pub path_error_mm: Option<f64>,
    /// The controller's surface stiffness estimate (none before the first touch) and the
    /// surface's true stiffness, N/m.
    pub k_est: Option<f64>,
    pub k_true: f64,
}

impl Record {
    /// Columns after the joint columns, in the order of [`Record::fields`].
    const TASK_COLUMNS: [&'static str; 24] = [
        "tip_x",
        "tip_y",
        "tip_z",
        "tip_d_x",
        "tip_d_y",
        "tip_d_z",
        "lambda_true",
        "lambda_est",
        "lambda_d",
        "n_est_x",
        "n_est_y",
        "n_est_z",
        "n_true_x",
        "n_true_y",
        "n_true_z",
        "tool_u",
        "tool_v",
        "target_u",
        "target_v",
        "sigma_min",
        "penetration_mm",
        "path_error_mm",
        "k_est",
        "k_true",
    ];

    /// Column names for an arm of `dof` joints, in the order of [`Record::fields`]:
    /// `t, state, q1..qn, tau1..taun`, then the task columns.
    pub fn columns(dof: usize) -> Vec<String> {
        let mut columns = vec!["t".to_string(), "state".to_string()];
        columns.extend((1..=dof).map(|i| format!("q{i}")));
        columns.extend((1..=dof).map(|i| format!("tau{i}")));
        columns.extend(Self::TASK_COLUMNS.iter().map(|c| c.to_string()));
        columns
    }

    /// The row for an arm of `dof` joints as text fields in [`Record::columns`] order (empty for
    /// absent values). Floats use the shortest representation that round-trips.
    pub fn fields(&self, dof: usize) -> Vec<String> {
        let f = |x: f64| format!("{x}");
        let opt = |x: Option<f64>| x.map(f).unwrap_or_default();
        let v3 = |v: &Vector3<f64>| [f(v.x), f(v.y), f(v.z)];
        let mut out: Vec<String> = Vec::with_capacity(4 + 2 * dof + Self::TASK_COLUMNS.len());
        out.push(f(self.t));
        out.push(self.state.as_str().to_owned());
        out.extend(self.q.iter().take(dof).map(|x| f(*x)));
        out.extend(self.tau.iter().take(dof).map(|x| f(*x)));
        out.extend(v3(&self.tip));
        out.extend(v3(&self.tip_desired));
        out.extend([f(self.lambda_true), f(self.lambda_est), f(self.lambda_d)]);
        out.extend(v3(&self.n_est));
        out.extend(v3(&self.n_true));
        out.extend([
            opt(self.tool_uv.map(|p| p[0])),
            opt(self.tool_uv.map(|p| p[1])),
        ]);
        out.extend([
            opt(self.target_uv.map(|p| p[0])),
            opt(self.target_uv.map(|p| p[1])),
        ]);
        out.extend([
            f(self.sigma_min),
            f(self.penetration_mm),
            opt(self.path_error_mm),
            opt(self.k_est),
            f(self.k_true),
        ]);
        out
    }
}

/// Where records go: a CSV writer, a buffer for tests, a plot collector.
pub trait Sink {
    /// Takes one record; an error stops the run.
    fn record(&mut self, record: &Record) -> std::io::Result<()>;
    /// Sees each camera frame as the controller receives it (captured at `capture_t` ≥ 0, s);
    /// the default ignores it.
    fn frame(
        &mut self,
        _capture_t: f64,
        _image: &visforce_vision::GreyImage,
    ) -> std::io::Result<()> {
        Ok(())
    }
    /// Sees the camera's reference image, taken before the arm covers the markers and given
    /// to the controller (its marker map) before the first tick, before any
    /// [`frame`](Self::frame); the default ignores it.
    fn reference_frame(&mut self, _image: &visforce_vision::GreyImage) -> std::io::Result<()> {
        Ok(())
    }
}

/// Keeps every record in memory.
#[derive(Debug, Default, Clone)]
pub struct VecSink(pub Vec<Record>);

impl Sink for VecSink {
    fn record(&mut self, record: &Record) -> std::io::Result<()> {
        self.0.push(*record);
        Ok(())
    }
}

/// Discards records.
#[derive(Debug, Default, Clone, Copy)]
pub struct NullSink;

impl Sink for NullSink {
    fn record(&mut self, _record: &Record) -> std::io::Result<()> {
        Ok(())
    }
}
