//! Vision guidance (SPEC §4): the camera frames turned into a path, a camera estimate and a
//! tangential velocity. The controller feeds it kinematics every tick and frames as they
//! arrive; it never sees the true camera. Per tick and per frame nothing is allocated; the
//! camera estimates (at the end of a calibration pass or of a camera-move recovery) allocate
//! and take milliseconds, so they are requests served off the control tick
//! ([`super::estimate`]).

use nalgebra::{Vector2, Vector3};

use super::calibration::{CalibrationError, Correspondence, Estimate};
use super::camera::CameraIntrinsics;
use super::estimate::{EstimateRequest, EstimateResult, EstimateStatus};
use super::image::GreyImage;
use super::perception::{
    Blob, BlobClass, MarkerMap, Perception, PerceptionConfig, PerceptionError, ToolObservation,
    Tracker,
};
use super::planner::{planned_velocity, predict_tip_pixel, ImagePath, PlannerParams, Target};

/// Which point of the tool follows the path in the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
pub enum ToolPoint {
    /// The tip, its image predicted from the marker's and the kinematics (SPEC §4 default).
    Tip,
    /// The marker itself, as the paper did (its offset from the tip becomes path error;
    /// `"paper"` in a scenario file).
    #[cfg_attr(feature = "serde", serde(rename = "paper"))]
    Marker,
}

/// Settings of the vision loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VisionParams {
    pub intrinsics: CameraIntrinsics,
    pub perception: PerceptionConfig,
    pub planner: PlannerParams,
    /// The tool marker in the flange frame, m (SPEC §1 `t_mark`).
    pub marker_in_flange: Vector3<f64>,
    pub tool_point: ToolPoint,
    /// Free-space calibration pattern: a square of this half size, m, traced at
    /// `pattern_lift_m` above the start and again `layer_gap_m` higher, at `pattern_speed_m_s`.
    pub pattern_half_size_m: f64,
    pub pattern_lift_m: f64,
    pub layer_gap_m: f64,
    pub pattern_speed_m_s: f64,
    /// A camera move: the static markers' residual above this, px, for `move_frames` frames.
    pub move_threshold_px: f64,
    pub move_frames: usize,
}

impl Default for VisionParams {
    fn default() -> Self {
        Self {
            intrinsics: CameraIntrinsics::default(),
            perception: PerceptionConfig {
                // 8 mm markers and a 12 mm tool marker seen from ≈ 2 m: 3.1 and 4.7 px.
                path_marker_diameter_px: 3.1,
                tool_marker_diameter_px: 4.7,
                ..PerceptionConfig::default()
            },
            planner: PlannerParams::default(),
            marker_in_flange: Vector3::new(0.0, 0.0, 0.05),
            tool_point: ToolPoint::Tip,
            pattern_half_size_m: 0.05,
            pattern_lift_m: 0.03,
            layer_gap_m: 0.05,
            pattern_speed_m_s: 0.1,
            move_threshold_px: 2.5,
            move_frames: 5,
        }
    }
}

/// The calibration pass whose points a camera estimate is made from (SPEC §4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationPass {
    /// Pass (1): the pattern traced in free space, in two layers.
    FreeSpace,
    /// Passes (1) and (2): the free-space points with the pattern traced on the surface.
    OnSurface,
    /// The camera-move recovery: the tool turned about its tip, with the static markers.
    Recovery,
}

impl std::fmt::Display for CalibrationPass {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            CalibrationPass::FreeSpace => "free-space pass",
            CalibrationPass::OnSurface => "on-surface pass",
            CalibrationPass::Recovery => "camera-move recovery",
        })
    }
}

/// What the frames of a calibration pass showed, counted since its points were last cleared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PassFrames {
    /// Frames processed while collecting.
    pub frames: usize,
    /// Frames showing exactly one tool-marker blob.
    pub tool_seen: usize,
    /// Of those, the frames where it touched no dark blob (a centroid fit to calibrate with).
    pub clean: usize,
    /// Of those, the frames paired with the kinematics of their capture time: the points.
    pub points: usize,
}

/// Why the vision loop cannot go on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VisionError {
    /// A frame could not be analysed.
    #[error("perception: {0}")]
    Perception(#[from] PerceptionError),
    /// No frame arrived while the pass collected points.
    #[error("camera estimation after the {pass}: no frame arrived during the pass")]
    NoFrames {
        /// The pass.
        pass: CalibrationPass,
    },
    /// Frames arrived, but none showed the tool marker.
    #[error("camera estimation after the {pass}: the tool marker was never found in the frames (got 0 points of {frames} frames)")]
    ToolMarkerNotFound {
        /// The pass.
        pass: CalibrationPass,
        /// Frames of the pass.
        frames: usize,
    },
    /// The tool marker was seen, but always touching a dark blob (over a path marker or
    /// beside the stylus), so that its centroid is biased and no point was kept.
    #[error("camera estimation after the {pass}: the tool marker was seen in {seen} of {frames} frames but always touching a dark blob (got 0 points)")]
    ToolMarkerNeverClean {
        /// The pass.
        pass: CalibrationPass,
        /// Frames of the pass.
        frames: usize,
        /// Frames in which the tool marker was seen.
        seen: usize,
    },
    /// The tool marker was seen cleanly, but no kinematics were recorded within 2 ms of any
    /// of those frames' capture times.
    #[error("camera estimation after the {pass}: no kinematics recorded within 2 ms of the capture times of the {clean} frames with a clean tool marker (got 0 points of {frames} frames)")]
    NoKinematics {
        /// The pass.
        pass: CalibrationPass,
        /// Frames of the pass.
        frames: usize,
        /// Frames with a clean tool marker.
        clean: usize,
    },
    /// The points were collected, but the camera estimate from them failed.
    #[error("camera estimation after the {pass} ({} points from {} frames): {error}", .seen.points, .seen.frames)]
    Calibration {
        /// The pass.
        pass: CalibrationPass,
        /// What the pass's frames showed.
        seen: PassFrames,
        /// Why the estimate failed.
        error: CalibrationError,
    },
    /// The reference image showed no path.
    #[error("no marker map: the reference image showed no path")]
    NoMap,
    /// No marker's image lies near the image of the approach line.
    #[error("the path's first marker is not found near the approach line")]
    NoStart,
    /// The frame showed none of the map's markers and nothing like a marker elsewhere: the
    /// view is blocked (the frame is not used; the plan of the last good frame ages).
    #[error("view blocked: none of the {markers} markers seen")]
    ViewBlocked {
        /// Markers in the map.
        markers: usize,
    },
    /// The estimate fits its own points too badly to come from one camera pose (a camera that
    /// moved while the points were collected): refused.
    #[error("camera estimation after the {pass}: reprojection RMS {rms_px:.3} px exceeds {limit_px} px, the points do not come from one camera pose")]
    Inconsistent {
        /// The pass.
        pass: CalibrationPass,
        /// The estimate's RMS reprojection error, px.
        rms_px: f64,
        /// The most accepted, px.
        limit_px: f64,
    },
    /// The camera-move recovery's tool turns would drive the wrist into its singularity:
    /// refused before any joint limit is reached.
    #[error("camera-move recovery refused: the tool turns would drive the wrist near its singularity (predicted σ_min(J) {sigma_min:.3}, joint {joint} at {speed:.2} rad/s; limits σ_min ≥ {sigma_floor}, {speed_limit:.2} rad/s)")]
    RecoveryNearSingularity {
        /// Smallest σ_min(J) predicted over the turns.
        sigma_min: f64,
        /// The fastest joint (from 1) and its predicted speed, rad/s.
        joint: usize,
        speed: f64,
        /// The least σ_min(J) and the highest joint speed a turn may reach.
        sigma_floor: f64,
        speed_limit: f64,
    },
}

/// A plan older than this (4.5 frame periods at 30 Hz), counted from the delivery of its
/// frame, is not used, s.
pub const PLAN_MAX_AGE_S: f64 = 0.15;

/// The largest RMS reprojection error of an accepted camera estimate, px: a static camera
/// gives ≈ 0.02 px, 0.3 px with the strongest lens distortion modelled (k₁ = 2); points mixed
/// from two camera poses a few px.
pub const MAX_REPROJECTION_RMS_PX: f64 = 1.0;

/// Kinematics kept for pairing frames with their capture time (1 s at 1 kHz).
const HISTORY: usize = 1024;
/// Most correspondences one calibration pass keeps.
const MAX_POINTS: usize = 4096;

/// Most correspondences in an [`EstimateRequest`] (a pass's, and the recovery's markers): the
/// capacity a buffer that requests are handed over in needs.
pub const ESTIMATE_CAPACITY: usize = MAX_POINTS + MarkerMap::CAPACITY;

/// What the latest frame said.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FrameOutcome {
    /// Measured tool-marker image, px.
    pub marker_pixel: Option<Vector2<f64>>,
    /// The tool point's image (predicted tip, or the marker), px.
    pub tool_pixel: Option<Vector2<f64>>,
    /// The look-ahead target, px.
    pub target_pixel: Option<Vector2<f64>>,
    /// Static markers' residual, px.
    pub static_residual_px: Option<f64>,
}

/// The vision loop's state.
#[derive(Debug, Clone)]
pub struct VisionGuidance {
    params: VisionParams,
    perception: Perception,
    reference: Option<MarkerMap>,
    tracker: Option<Tracker>,
    path: Option<ImagePath>,
    estimate: Option<Estimate>,
    history: [(f64, Vector3<f64>, Vector3<f64>); HISTORY],
    history_len: usize,
    history_head: usize,
    points: Vec<Correspondence>,
    pass_frames: PassFrames,
    collecting: bool,
    progress_px: f64,
    velocity: Vector3<f64>,
    finished: bool,
    over_threshold: usize,
    /// The camera estimate no longer describes the camera: it moved since the estimate.
    moved: bool,
    /// A move was detected that the controller has not yet answered ([`Self::take_move`]).
    move_pending: bool,
    /// The tracker's map still shows the markers where they were before the last move.
    map_stale: bool,
    /// The markers' images when the current estimate was made (they go with it).
    map_of_estimate: Option<MarkerMap>,
    last: FrameOutcome,
    frames: u64,
    /// When the frame the current plan came from was delivered (the latest kinematics then).
    plan_time: f64,
    /// When the last frame that showed the markers was delivered.
    view_time: f64,
    /// Camera-move recovery: the markers' base-frame positions, back-projected with the old
    /// estimate onto the surface's tangent plane at the contact.
    marker_points: [Vector3<f64>; MarkerMap::CAPACITY],
    recovering: bool,
    recalibrations: u32,
    /// The camera estimate requested off the tick, its epoch and where it stands; the
    /// recovery's marker matches, kept for installing its estimate.
    request: EstimateRequest,
    epoch: u64,
    estimate_state: EstimateState,
    recovery_matched: [Option<Vector2<f64>>; MarkerMap::CAPACITY],
}

/// Where the requested estimate stands.
#[derive(Debug, Clone, PartialEq)]
enum EstimateState {
    Idle,
    Pending { since: f64, sent: bool },
    Done(Result<(), VisionError>),
}

impl VisionGuidance {
    /// A vision loop with its buffers allocated.
    pub fn new(params: VisionParams) -> Result<Self, VisionError> {
        let k = params.intrinsics;
        Ok(Self {
            perception: Perception::new(params.perception, k.width, k.height)?,
            params,
            reference: None,
            tracker: None,
            path: None,
            estimate: None,
            history: [(f64::NEG_INFINITY, Vector3::zeros(), Vector3::zeros()); HISTORY],
            history_len: 0,
            history_head: 0,
            points: Vec::with_capacity(MAX_POINTS),
            pass_frames: PassFrames::default(),
            collecting: false,
            progress_px: 0.0,
            velocity: Vector3::zeros(),
            finished: false,
            over_threshold: 0,
            moved: false,
            move_pending: false,
            map_stale: false,
            map_of_estimate: None,
            last: FrameOutcome::default(),
            frames: 0,
            plan_time: f64::NEG_INFINITY,
            view_time: f64::NEG_INFINITY,
            marker_points: [Vector3::zeros(); MarkerMap::CAPACITY],
            recovering: false,
            recalibrations: 0,
            request: EstimateRequest::with_capacity(k, ESTIMATE_CAPACITY),
            epoch: 0,
            estimate_state: EstimateState::Idle,
            recovery_matched: [None; MarkerMap::CAPACITY],
        })
    }

    pub fn params(&self) -> &VisionParams {
        &self.params
    }

    /// The camera estimate, once made.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimate.as_ref()
    }

    /// The latest frame's outcome.
    pub fn last(&self) -> &FrameOutcome {
        &self.last
    }

    /// The plan at time `t`: zero when its frame is older than [`PLAN_MAX_AGE_S`] (the tool
    /// marker not seen, or no frames), so that the tool stops rather than slides on blind.
    pub fn velocity_at(&self, t: f64) -> Vector3<f64> {
        if t - self.plan_time > PLAN_MAX_AGE_S {
            Vector3::zeros()
        } else {
            self.velocity
        }
    }

    /// Whether the tool point reached the last marker (within `finish_px`).
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// Whether the view has been blocked at `t` for longer than [`PLAN_MAX_AGE_S`]: no frame
    /// delivered since showed the markers.
    pub fn blind(&self, t: f64) -> bool {
        t - self.view_time > PLAN_MAX_AGE_S
    }

    /// Whether a camera move has been detected (and not yet recovered).
    pub fn camera_moved(&self) -> bool {
        self.moved
    }

    /// Whether a camera move was detected and not yet taken ([`Self::take_move`]).
    pub fn move_pending(&self) -> bool {
        self.move_pending
    }

    /// Whether a camera move was detected since the last call: the points collected since
    /// then are void, and the pass collecting them must start again.
    pub fn take_move(&mut self) -> bool {
        std::mem::take(&mut self.move_pending)
    }

    /// Camera estimates made again after a detected move: free-space passes redone and
    /// completed recoveries.
    pub fn recalibrations(&self) -> u32 {
        self.recalibrations
    }

    /// Correspondences collected so far.
    pub fn point_count(&self) -> usize {
        self.points.len()
    }

    /// What the frames showed since the points were last cleared.
    pub fn pass_frames(&self) -> PassFrames {
        self.pass_frames
    }

    /// Stores this tick's tip and marker positions (base frame) for pairing with frames.
    pub fn record_kinematics(&mut self, t: f64, tip: &Vector3<f64>, marker: &Vector3<f64>) {
        self.history[self.history_head] = (t, *tip, *marker);
        self.history_head = (self.history_head + 1) % HISTORY;
        self.history_len = (self.history_len + 1).min(HISTORY);
    }

    /// The latest kinematics recorded: time, tip, marker.
    fn latest_kinematics(&self) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
        (self.history_len > 0).then(|| self.history[(self.history_head + HISTORY - 1) % HISTORY])
    }

    /// The kinematics recorded nearest `t`.
    fn kinematics_at(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        let mut best: Option<(f64, Vector3<f64>, Vector3<f64>)> = None;
        for k in 0..self.history_len {
            let (tk, tip, mark) = self.history[(self.history_head + HISTORY - 1 - k) % HISTORY];
            let d = (tk - t).abs();
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, tip, mark));
            }
            if tk < t - 0.01 {
                break;
            }
        }
        best.filter(|(d, _, _)| *d <= 0.002)
            .map(|(_, tip, mark)| (tip, mark))
    }

    /// The image taken before the arm covers the markers (SPEC §4 Path): the marker map, which
    /// the frames are checked against for a camera move from now on.
    pub fn set_reference_image(&mut self, image: &GreyImage) -> Result<usize, VisionError> {
        let blobs = self.perception.detect(image)?;
        let centre = Vector2::new(self.params.intrinsics.u0, self.params.intrinsics.v0);
        let map = MarkerMap::from_blobs(blobs, centre)?;
        let n = map.len();
        self.reference = Some(map);
        self.tracker = Some(Tracker::new(map, Tracker::DEFAULT_GATE_PX));
        Ok(n)
    }

    /// Starts (clearing the points collected so far) or stops collecting calibration
    /// correspondences.
    pub fn set_collecting(&mut self, on: bool) {
        if on {
            self.points.clear();
            self.pass_frames = PassFrames::default();
        }
        self.collecting = on;
    }

    /// Installs the free-space estimate, then orders the path: its first marker is the one
    /// whose image lies nearest the image of the approach line from `start` along
    /// `approach_dir`; the rest follow by nearest-neighbour chaining.
    fn install_free_space(
        &mut self,
        estimate: Estimate,
        start: &Vector3<f64>,
        approach_dir: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        self.estimate = Some(estimate);
        let map = self.reference.ok_or(VisionError::NoMap)?;
        let k = &self.params.intrinsics;
        let (a, b) = (
            estimate
                .pose
                .project(k, start)
                .ok_or(VisionError::NoStart)?,
            estimate
                .pose
                .project(k, &(start + approach_dir * 0.2))
                .ok_or(VisionError::NoStart)?,
        );
        let distance = |p: &Vector2<f64>| {
            let ab = b - a;
            let u = ((p - a).dot(&ab) / ab.norm_squared().max(1e-12)).clamp(0.0, 1.0);
            (a + ab * u - p).norm()
        };
        let first = map
            .positions()
            .iter()
            .min_by(|x, y| distance(x).total_cmp(&distance(y)))
            .copied()
            .ok_or(VisionError::NoStart)?;
        if distance(&first) > 6.0 {
            return Err(VisionError::NoStart);
        }
        let ordered = reorder_from(&map, first)?;
        self.path = ImagePath::new(ordered.positions());
        if self.path.is_none() {
            return Err(VisionError::NoMap);
        }
        self.tracker = Some(Tracker::new(ordered, Tracker::DEFAULT_GATE_PX));
        self.map_of_estimate = Some(ordered);
        // A pass made again after a camera move is a recalibration.
        self.recalibrations += u32::from(self.moved);
        self.moved = false;
        self.progress_px = 0.0;
        self.finished = false;
        Ok(())
    }

    /// Starts the recovery from a camera move (SPEC §4) with the tool resting on the surface at
    /// `contact` (a point of the undeformed surface) with normal `normal`: the markers' 3-D
    /// positions are the old estimate's rays through their old images met with that tangent
    /// plane (exact on a plane, an approximation on a curved surface); from now on the tool
    /// marker's images are collected while the controller turns the tool about its tip.
    pub fn begin_recovery(
        &mut self,
        contact: &Vector3<f64>,
        normal: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        let (Some(estimate), Some(map)) = (self.estimate, &self.map_of_estimate) else {
            return Err(VisionError::NoMap);
        };
        let k = &self.params.intrinsics;
        let centre = estimate.pose.centre();
        for (slot, pixel) in self.marker_points.iter_mut().zip(map.positions()) {
            let x = k.pixel_to_normalised(pixel);
            let ray = estimate.pose.rotation.transpose() * Vector3::new(x.x, x.y, 1.0);
            let along = ray.dot(normal);
            if along.abs() < 1e-9 {
                return Err(VisionError::NoStart);
            }
            *slot = centre + ray * ((contact - centre).dot(normal) / along);
        }
        self.recovering = true;
        self.set_collecting(true);
        Ok(())
    }

    /// The recovery's estimate request: matches the markers of the latest frame to the old
    /// map (the best similarity transform through a pair of consecutive markers); the camera is
    /// to be estimated from the matched markers (on the surface) and the tool-marker points
    /// (≈ 0.1 m above it — two layers, so the estimate is the non-coplanar DLT).
    fn fill_recovery_request(&mut self) -> Result<(), VisionError> {
        self.collecting = false;
        self.recovering = false;
        let Some(tracker) = &self.tracker else {
            return Err(VisionError::NoMap);
        };
        let old = *tracker.map();
        let n = old.len();
        let mut fresh = [Vector2::zeros(); MarkerMap::CAPACITY];
        let mut m = 0;
        for blob in self
            .perception
            .blobs()
            .iter()
            .filter(|b| b.class == BlobClass::PathMarker)
        {
            if m < fresh.len() {
                fresh[m] = blob.centroid;
                m += 1;
            }
        }
        let (matched, _) = match_markers(old.positions(), &fresh[..m], 3.0);
        self.recovery_matched = [None; MarkerMap::CAPACITY];
        for (slot, found) in self.recovery_matched.iter_mut().zip(matched.iter().take(n)) {
            *slot = *found;
        }
        let markers = self
            .recovery_matched
            .iter()
            .take(n)
            .zip(self.marker_points.iter())
            .filter_map(|(found, point)| {
                found.map(|pixel| Correspondence {
                    point: *point,
                    pixel,
                })
            });
        self.request.fill(
            self.epoch,
            CalibrationPass::Recovery,
            self.pass_frames,
            self.points.iter().copied().chain(markers),
        );
        self.points.clear();
        Ok(())
    }

    /// Installs the recovery's estimate and re-measures the map: matched markers from the
    /// image, hidden ones projected with the new estimate.
    fn install_recovery(&mut self, estimate: Estimate) -> Result<(), VisionError> {
        let Some(tracker) = &self.tracker else {
            return Err(VisionError::NoMap);
        };
        let n = tracker.map().len();
        let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
        let known = self.recovery_matched.iter().zip(&self.marker_points);
        for (slot, (found, point)) in positions.iter_mut().zip(known).take(n) {
            *slot = match found {
                Some(pixel) => *pixel,
                None => estimate
                    .pose
                    .project(&self.params.intrinsics, point)
                    .ok_or(VisionError::NoMap)?,
            };
        }
        let map = MarkerMap::from_positions(&positions[..n])?;
        let path = ImagePath::new(map.positions()).ok_or(VisionError::NoMap)?;
        // The progress is kept as the same place between the same two markers: a move other
        // than a turn about the optical axis changes the image path's lengths.
        if let Some(old_path) = &self.path {
            self.progress_px = path.same_place(old_path, self.progress_px);
        }
        self.path = Some(path);
        if let Some(tracker) = &mut self.tracker {
            tracker.set_map(map);
        }
        self.map_of_estimate = Some(map);
        self.map_stale = false;
        self.estimate = Some(estimate);
        self.moved = false;
        self.over_threshold = 0;
        self.recalibrations += 1;
        Ok(())
    }

    /// Requests the camera estimate of `pass` at `t` (SPEC §4 passes (1), (2) and the
    /// recovery): collecting stops and the pass's correspondences are snapshotted, without
    /// allocating, for [`Self::take_request`]. A request withdrawn by a camera move (a new
    /// epoch) is never installed.
    pub fn request_estimate(&mut self, pass: CalibrationPass, t: f64) -> Result<(), VisionError> {
        self.epoch += 1;
        match pass {
            CalibrationPass::Recovery => self.fill_recovery_request()?,
            CalibrationPass::FreeSpace | CalibrationPass::OnSurface => {
                self.collecting = false;
                self.request.fill(
                    self.epoch,
                    pass,
                    self.pass_frames,
                    self.points.iter().copied(),
                );
            }
        }
        self.estimate_state = EstimateState::Pending {
            since: t,
            sent: false,
        };
        Ok(())
    }

    /// The request to serve, once: `None` when there is none or it was handed out already.
    pub fn take_request(&mut self) -> Option<&EstimateRequest> {
        match &mut self.estimate_state {
            EstimateState::Pending { sent, .. } if !*sent => {
                *sent = true;
                Some(&self.request)
            }
            _ => None,
        }
    }

    /// Installs a served estimate: the free-space one also orders the path from `start` along
    /// `approach_dir` (the approach line's image), the recovery's re-measures the map. Returns
    /// whether it was taken: a result for a withdrawn or older request is discarded.
    pub fn install_estimate(
        &mut self,
        result: EstimateResult,
        start: &Vector3<f64>,
        approach_dir: &Vector3<f64>,
    ) -> bool {
        let current = matches!(self.estimate_state, EstimateState::Pending { .. })
            && result.epoch == self.epoch
            && result.pass == self.request.pass;
        if !current {
            return false;
        }
        let outcome = result.estimate.and_then(|estimate| match result.pass {
            CalibrationPass::FreeSpace => self.install_free_space(estimate, start, approach_dir),
            CalibrationPass::OnSurface => {
                self.estimate = Some(estimate);
                Ok(())
            }
            CalibrationPass::Recovery => self.install_recovery(estimate),
        });
        self.estimate_state = EstimateState::Done(outcome);
        true
    }

    /// Where the requested estimate stands.
    pub fn estimate_status(&self) -> EstimateStatus {
        match &self.estimate_state {
            EstimateState::Idle => EstimateStatus::Idle,
            EstimateState::Pending { since, .. } => EstimateStatus::Waiting { since: *since },
            EstimateState::Done(outcome) => EstimateStatus::Done(outcome.clone()),
        }
    }

    /// Requests, solves and installs the estimate of `pass` at once, returning its outcome:
    /// for tests and offline tools — it allocates and takes milliseconds, never on the tick.
    pub fn estimate_now(
        &mut self,
        pass: CalibrationPass,
        start: &Vector3<f64>,
        approach_dir: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        self.request_estimate(pass, 0.0)?;
        let result = self.request.solve();
        self.install_estimate(result, start, approach_dir);
        let outcome = match &self.estimate_state {
            EstimateState::Done(outcome) => outcome.clone(),
            _ => Err(VisionError::NoMap),
        };
        self.estimate_state = EstimateState::Idle;
        outcome
    }

    /// The pass whose estimate was last requested.
    pub fn requested_pass(&self) -> CalibrationPass {
        self.request.pass
    }

    /// Forgets the estimate's outcome (taken) or withdraws the request under way.
    pub fn clear_estimate(&mut self) {
        if matches!(self.estimate_state, EstimateState::Pending { .. }) {
            self.epoch += 1;
        }
        self.estimate_state = EstimateState::Idle;
    }

    /// Resumes collecting without clearing the points already collected (the on-surface pass
    /// after the free-space one).
    pub fn resume_collecting(&mut self) {
        self.collecting = true;
    }

    /// Processes one frame captured at `capture_t`. When `tracking`, plans the tangential
    /// velocity on the surface with normal `normal` (SPEC (S.4)/(S.5)). `tip_offset` moves the
    /// tip point whose image is predicted (the controller passes `n̂·δ̂`, so that the point on
    /// the undeformed surface above the penetrating tip follows the path).
    pub fn on_frame(
        &mut self,
        image: &GreyImage,
        capture_t: f64,
        tracking: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
    ) -> Result<&FrameOutcome, VisionError> {
        self.frames += 1;
        self.last = FrameOutcome::default();
        let blobs = self.perception.detect(image)?;
        let mut outcome = FrameOutcome::default();
        // The tool marker: the single bright blob of the right size. One touching a dark blob
        // (over a path marker or beside the stylus) has a centroid biased by a fraction of a
        // pixel: good enough to steer by — stopping instead could leave the tool parked in that
        // very spot — but not to calibrate with.
        let mut tool = None;
        let mut clean = false;
        let mut count = 0;
        for blob in blobs.iter().filter(|b| b.class == BlobClass::ToolMarker) {
            count += 1;
            tool = Some(blob.centroid);
            clean = !blob.touches_opposite;
        }
        if count != 1 {
            tool = None;
        }
        // What the static markers say about the camera: they moved (a residual jump, or most
        // of them gone from their places while as many marker blobs appear elsewhere), the
        // view is blocked (none seen and nothing like them anywhere: no evidence either way),
        // or they confirm the camera is where the map says.
        let (mut blocked, mut jumped, mut confirmed, mut markers) = (false, false, false, 0);
        if let Some(tracker) = &mut self.tracker {
            let report = tracker.update(blobs);
            outcome.static_residual_px = report.static_residual_px;
            if let ToolObservation::Seen {
                centroid,
                touches_opposite,
            } = report.tool
            {
                tool = Some(centroid);
                clean = !touches_opposite;
            }
            markers = tracker.map().len();
            let elsewhere = blobs
                .iter()
                .filter(|b| b.class == BlobClass::PathMarker)
                .count()
                .saturating_sub(report.seen);
            jumped = report
                .static_residual_px
                .is_some_and(|r| r > self.params.move_threshold_px)
                || (report.seen * 2 < markers && elsewhere * 2 >= markers);
            blocked = report.seen == 0 && !jumped;
            confirmed = !jumped && report.seen * 2 >= markers;
            if self.map_stale {
                // Re-measured from the first frame that matches the old map.
                if let Some(map) = remeasured(tracker.map(), blobs) {
                    tracker.set_map(map);
                    self.reference = Some(map);
                    self.map_stale = false;
                }
            } else if jumped {
                self.over_threshold += 1;
            } else if !blocked {
                self.over_threshold = 0;
            }
            if self.over_threshold >= self.params.move_frames {
                self.over_threshold = 0;
                self.moved = true;
                self.move_pending = true;
                self.map_stale = true;
                // An estimate under way, or not yet taken, is of the old camera.
                if matches!(self.estimate_state, EstimateState::Pending { .. }) {
                    self.epoch += 1;
                }
                self.estimate_state = EstimateState::Idle;
                if let Some(map) = remeasured(tracker.map(), blobs) {
                    tracker.set_map(map);
                    self.reference = Some(map);
                    self.map_stale = false;
                }
            }
        }
        outcome.marker_pixel = tool;
        let kinematics = self.kinematics_at(capture_t);
        // The frame is delivered now: the latest kinematics are this tick's (or the last).
        let latest = self.latest_kinematics();
        let delivered = latest.map_or(capture_t, |(t, _, _)| t);
        if !blocked {
            self.view_time = delivered;
        }
        if self.collecting {
            let seen = &mut self.pass_frames;
            seen.frames += 1;
            seen.tool_seen += usize::from(tool.is_some());
            seen.clean += usize::from(tool.is_some() && clean);
        }
        if let (true, true, Some(pixel), Some((_, mark))) =
            (self.collecting, clean, tool, kinematics)
        {
            if self.points.len() < MAX_POINTS {
                self.points.push(Correspondence { point: mark, pixel });
                self.pass_frames.points += 1;
            }
        }
        if let (Some(estimate), Some(path), Some((_, mark)), Some((_, tip_now, mark_now))) =
            (self.estimate, self.path, kinematics, latest)
        {
            let k = &self.params.intrinsics;
            // The tool marker's image; when it cannot be seen (lost against a saturated
            // background) but the static markers confirm the camera, its projection through the
            // estimate (SPEC (4.30)–(4.31) with R̂, Ŝ).
            let marker_pixel = tool.or_else(|| {
                (confirmed && !self.moved)
                    .then(|| estimate.pose.project(k, &mark))
                    .flatten()
            });
            // The tool point's image now, from the marker's at capture and the kinematics
            // since: m ≈ m_mark(t_c) + π(R̂ p(now) + Ŝ) − π(R̂ p_mark(t_c) + Ŝ) (SPEC §4 Tool
            // point, with the frame's latency compensated through its capture time stamp).
            let point_now = match self.params.tool_point {
                ToolPoint::Tip => tip_now + tip_offset,
                ToolPoint::Marker => mark_now,
            };
            let tool_pixel = marker_pixel
                .and_then(|pixel| predict_tip_pixel(k, &estimate.pose, &pixel, &point_now, &mark));
            outcome.tool_pixel = tool_pixel;
            // A frame that disagrees with the map (a move not yet confirmed) is not steered by:
            // its tool image would be read against the old path.
            if let (true, Some(tp)) = (tracking && !self.moved && !jumped, tool_pixel) {
                let projection = path.project(&tp, self.progress_px);
                self.progress_px = self.progress_px.max(projection.arc_length);
                let p = &self.params.planner;
                let Target {
                    pixel: target,
                    final_approach,
                } = path.lookahead(self.progress_px, p);
                outcome.target_pixel = Some(target);
                if final_approach && (tp - path.end()).norm() <= p.finish_px {
                    self.finished = true;
                }
                self.velocity = if self.finished {
                    Vector3::zeros()
                } else {
                    planned_velocity(k, &estimate.pose, normal, &tp, &target, p, final_approach)
                };
                // A plan's age counts from its frame's delivery, not its capture.
                self.plan_time = delivered;
            }
        }
        if !tracking || self.moved {
            self.velocity = Vector3::zeros();
        }
        self.last = outcome;
        if blocked {
            return Err(VisionError::ViewBlocked { markers });
        }
        Ok(&self.last)
    }
}

/// The map re-measured in a frame taken after a camera move (SPEC §4): each marker at the path
/// marker of `blobs` it matches under the best image similarity (see [`match_markers`]), a
/// hidden one carried over by that similarity — SPEC's homography restricted to a turn, scale
/// and shift, exact for a turn about the optical axis. `None` unless at least half the markers
/// (and two) are matched.
fn remeasured(map: &MarkerMap, blobs: &[Blob]) -> Option<MarkerMap> {
    let mut fresh = [Vector2::zeros(); 2 * MarkerMap::CAPACITY];
    let mut m = 0;
    for blob in blobs
        .iter()
        .filter(|b| b.class == BlobClass::PathMarker && !b.touches_opposite)
    {
        if let Some(slot) = fresh.get_mut(m) {
            *slot = blob.centroid;
            m += 1;
        }
    }
    let old = map.positions();
    let (matched, similarity) = match_markers(old, &fresh[..m], 3.0);
    let found = matched.iter().flatten().count();
    let similarity = similarity.filter(|_| found >= 2 && found * 2 >= old.len())?;
    let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
    for ((slot, p), found) in positions.iter_mut().zip(old).zip(&matched) {
        *slot = found.unwrap_or_else(|| similarity.apply(p));
    }
    MarkerMap::from_positions(&positions[..old.len()]).ok()
}

/// The map's markers re-chained by nearest neighbour from `first`.
fn reorder_from(map: &MarkerMap, first: Vector2<f64>) -> Result<MarkerMap, PerceptionError> {
    let mut remaining = [Vector2::zeros(); MarkerMap::CAPACITY];
    let n = map.len();
    remaining[..n].copy_from_slice(map.positions());
    let mut from = first;
    for k in 0..n {
        let nearest = (k..n)
            .min_by(|&a, &b| {
                (remaining[a] - from)
                    .norm_squared()
                    .total_cmp(&(remaining[b] - from).norm_squared())
            })
            .unwrap_or(k);
        remaining.swap(k, nearest);
        from = remaining[k];
    }
    MarkerMap::from_positions(&remaining[..n])
}

/// For each old marker, its match among `fresh` (a new frame's markers) under the similarity
/// transform, through some pair of consecutive old markers and some pair of fresh ones, that
/// brings the most old markers within `tolerance` px of a fresh one. A camera turned about its
/// optical axis moves the image by exactly such a transform.
fn match_markers(
    old: &[Vector2<f64>],
    fresh: &[Vector2<f64>],
    tolerance: f64,
) -> (
    [Option<Vector2<f64>>; MarkerMap::CAPACITY],
    Option<Similarity>,
) {
    let mut best: Option<(usize, f64, Similarity)> = None;
    let nearest = |p: &Vector2<f64>| {
        fresh
            .iter()
            .map(|q| (q - p).norm())
            .fold(f64::INFINITY, f64::min)
    };
    for pair in old.windows(2) {
        for (a, qa) in fresh.iter().enumerate() {
            for (b, qb) in fresh.iter().enumerate() {
                if a == b {
                    continue;
                }
                let Some(t) = Similarity::through(&pair[0], &pair[1], qa, qb) else {
                    continue;
                };
                let (mut inliers, mut residual) = (0, 0.0);
                for p in old {
                    let d = nearest(&t.apply(p));
                    if d < tolerance {
                        inliers += 1;
                        residual += d;
                    }
                }
                if best.is_none_or(|(i, r, _)| inliers > i || (inliers == i && residual < r)) {
                    best = Some((inliers, residual, t));
                }
            }
        }
    }
    let mut out = [None; MarkerMap::CAPACITY];
    if let Some((_, _, t)) = best {
        for (slot, p) in out.iter_mut().zip(old) {
            let predicted = t.apply(p);
            *slot = fresh
                .iter()
                .copied()
                .filter(|q| (q - predicted).norm() < tolerance)
                .min_by(|x, y| (x - predicted).norm().total_cmp(&(y - predicted).norm()));
        }
    }
    (out, best.map(|(_, _, t)| t))
}

/// `q = s R p + t` in the image.
#[derive(Debug, Clone, Copy)]
struct Similarity {
    a: f64,
    b: f64,
    t: Vector2<f64>,
}

impl Similarity {
    /// The similarity taking `p1 → q1`, `p2 → q2` (complex ratio); `None` for coincident points.
    fn through(
        p1: &Vector2<f64>,
        p2: &Vector2<f64>,
        q1: &Vector2<f64>,
        q2: &Vector2<f64>,
    ) -> Option<Self> {
        let dp = p2 - p1;
        let dq = q2 - q1;
        let d2 = dp.norm_squared();
        if d2 < 1e-9 {
            return None;
        }
        // (a + ib) = dq / dp as complex numbers.
        let a = (dq.x * dp.x + dq.y * dp.y) / d2;
        let b = (dq.y * dp.x - dq.x * dp.y) / d2;
        let scale = a.hypot(b);
        if !(0.8..1.25).contains(&scale) {
            return None;
        }
        let t = q1 - Vector2::new(a * p1.x - b * p1.y, b * p1.x + a * p1.y);
        Some(Self { a, b, t })
    }

    fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.a * p.x - self.b * p.y, self.b * p.x + self.a * p.y) + self.t
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vision::CameraPose;

    /// A mid-grey frame of the default camera's size with a bright tool marker (4.7 px across)
    /// at `tool` and, if given, a dark path marker (3.1 px) at `dark`.
    fn frame(tool: Option<Vector2<f64>>, dark: Option<Vector2<f64>>) -> GreyImage {
        let k = CameraIntrinsics::default();
        let mut image = GreyImage::new(k.width, k.height);
        image.pixels_mut().fill(150);
        for (centre, radius, level) in [(tool, 2.35, 250), (dark, 1.55, 40)] {
            let Some(c) = centre else { continue };
            for y in 0..k.height {
                for x in 0..k.width {
                    if (Vector2::new(x as f64, y as f64) - c).norm() <= radius {
                        image.set(x, y, level);
                    }
                }
            }
        }
        image
    }

    /// A guidance collecting the free-space pass over `frames` frames at 30 Hz, with the
    /// kinematics recorded at each capture time when `kinematics`.
    fn free_space_pass(frames: &[GreyImage], kinematics: bool) -> Result<(), VisionError> {
        let mut guidance = VisionGuidance::new(VisionParams::default())?;
        guidance.set_collecting(true);
        let marker = Vector3::new(0.6, 0.025, 0.3);
        for (i, image) in frames.iter().enumerate() {
            let t = i as f64 / 30.0;
            if kinematics {
                guidance.record_kinematics(t, &(marker - Vector3::z() * 0.1), &marker);
            }
            guidance.on_frame(image, t, false, &Vector3::z(), &Vector3::zeros())?;
        }
        let start = Vector3::new(0.6, 0.025, 0.25);
        guidance.estimate_now(CalibrationPass::FreeSpace, &start, &-Vector3::z())
    }

    #[test]
    fn an_estimate_is_handed_out_once_and_a_withdrawn_or_older_one_is_discarded() {
        let mut guidance = VisionGuidance::new(VisionParams::default()).unwrap();
        let (start, dir) = (Vector3::new(0.6, 0.0, 0.3), -Vector3::z());
        assert_eq!(guidance.estimate_status(), EstimateStatus::Idle);
        assert!(guidance.take_request().is_none());
        guidance
            .request_estimate(CalibrationPass::OnSurface, 2.0)
            .unwrap();
        assert_eq!(
            guidance.estimate_status(),
            EstimateStatus::Waiting { since: 2.0 }
        );
        let first = guidance.take_request().expect("the request").solve();
        assert!(guidance.take_request().is_none(), "handed out twice");
        // Withdrawn (as a camera move does): its result is discarded.
        guidance.clear_estimate();
        assert!(!guidance.install_estimate(first.clone(), &start, &dir));
        assert_eq!(guidance.estimate_status(), EstimateStatus::Idle);
        // A newer request: the older result is still discarded, the newer one taken.
        guidance
            .request_estimate(CalibrationPass::OnSurface, 3.0)
            .unwrap();
        assert!(!guidance.install_estimate(first, &start, &dir));
        let second = guidance.take_request().unwrap().solve();
        assert!(guidance.install_estimate(second.clone(), &start, &dir));
        // No points: refused, and it says what the pass lacked.
        assert_eq!(
            guidance.estimate_status(),
            EstimateStatus::Done(Err(VisionError::NoFrames {
                pass: CalibrationPass::OnSurface
            }))
        );
        assert_eq!(
            second.estimate.map(|_| ()),
            Err(VisionError::NoFrames {
                pass: CalibrationPass::OnSurface
            })
        );
    }

    #[test]
    fn a_pass_without_frames_says_so() {
        assert_eq!(
            free_space_pass(&[], true),
            Err(VisionError::NoFrames {
                pass: CalibrationPass::FreeSpace
            })
        );
    }

    #[test]
    fn a_pass_that_never_sees_the_tool_marker_counts_its_frames() {
        let blank = vec![frame(None, Some(Vector2::new(60.0, 60.0))); 4];
        let err = free_space_pass(&blank, true);
        assert_eq!(
            err,
            Err(VisionError::ToolMarkerNotFound {
                pass: CalibrationPass::FreeSpace,
                frames: 4
            })
        );
        assert_eq!(
            err.map_err(|e| e.to_string()),
            Err("camera estimation after the free-space pass: the tool marker was never found in the frames (got 0 points of 4 frames)".to_owned())
        );
    }

    #[test]
    fn a_tool_marker_always_over_a_dark_blob_gives_no_point() {
        let tool = Vector2::new(100.0, 100.0);
        let touching = vec![frame(Some(tool), Some(tool + Vector2::new(3.5, 0.0))); 3];
        assert_eq!(
            free_space_pass(&touching, true),
            Err(VisionError::ToolMarkerNeverClean {
                pass: CalibrationPass::FreeSpace,
                frames: 3,
                seen: 3
            })
        );
    }

    #[test]
    fn clean_sightings_without_kinematics_give_no_point() {
        let clean = vec![frame(Some(Vector2::new(100.0, 100.0)), None); 5];
        assert_eq!(
            free_space_pass(&clean, false),
            Err(VisionError::NoKinematics {
                pass: CalibrationPass::FreeSpace,
                frames: 5,
                clean: 5
            })
        );
    }

    #[test]
    fn an_estimate_that_fails_on_the_points_reports_the_counts() {
        let clean = vec![frame(Some(Vector2::new(100.0, 100.0)), None); 3];
        let err = free_space_pass(&clean, true);
        assert_eq!(
            err,
            Err(VisionError::Calibration {
                pass: CalibrationPass::FreeSpace,
                seen: PassFrames {
                    frames: 3,
                    tool_seen: 3,
                    clean: 3,
                    points: 3
                },
                error: CalibrationError::TooFewPoints {
                    got: 3,
                    required: 6
                },
            })
        );
        assert_eq!(
            err.map_err(|e| e.to_string()),
            Err("camera estimation after the free-space pass (3 points from 3 frames): too few points: got 3, required 6".to_owned())
        );
    }

    /// An S of six path markers about the image centre, turned by `deg` about it.
    fn s_markers(deg: f64) -> Vec<Vector2<f64>> {
        let (c, s) = (deg.to_radians().cos(), deg.to_radians().sin());
        [
            (-40.0, 30.0),
            (-25.0, 18.0),
            (-10.0, 12.0),
            (5.0, 0.0),
            (18.0, -14.0),
            (35.0, -22.0),
        ]
        .iter()
        .map(|&(x, y)| Vector2::new(127.5 + c * x - s * y, 127.5 + s * x + c * y))
        .collect()
    }

    /// A frame with dark markers (3.1 px, level 40) at `markers` and the bright tool marker
    /// (4.7 px, 250) at `tool` on a 150 background, every level then × `gain` (saturating).
    fn scene(markers: &[Vector2<f64>], tool: Option<Vector2<f64>>, gain: f64) -> GreyImage {
        let k = CameraIntrinsics::default();
        let mut image = GreyImage::new(k.width, k.height);
        for y in 0..k.height {
            for x in 0..k.width {
                let p = Vector2::new(x as f64, y as f64);
                let mut level = 150.0;
                if markers.iter().any(|m| (p - m).norm() <= 1.55) {
                    level = 40.0;
                }
                if tool.is_some_and(|t| (p - t).norm() <= 2.35) {
                    level = 250.0;
                }
                image.set(x, y, (level * gain).min(255.0) as u8);
            }
        }
        image
    }

    /// A guidance with the map of `s_markers(0)` from a reference image.
    fn watching() -> VisionGuidance {
        let mut guidance = VisionGuidance::new(VisionParams::default()).unwrap();
        assert_eq!(
            guidance.set_reference_image(&scene(&s_markers(0.0), None, 1.0)),
            Ok(6)
        );
        guidance
    }

    fn feed(guidance: &mut VisionGuidance, image: &GreyImage, k: usize) -> Result<(), VisionError> {
        let t = k as f64 / 30.0;
        guidance
            .on_frame(image, t, false, &Vector3::z(), &Vector3::zeros())
            .map(|_| ())
    }

    #[test]
    fn a_blocked_view_is_refused_and_is_no_camera_move() {
        let mut guidance = watching();
        let tool = Some(Vector2::new(100.0, 100.0));
        assert_eq!(
            feed(&mut guidance, &scene(&s_markers(0.0), tool, 1.0), 0),
            Ok(())
        );
        let blocked = scene(&[], None, 1.0);
        for k in 1..=30 {
            assert_eq!(
                feed(&mut guidance, &blocked, k),
                Err(VisionError::ViewBlocked { markers: 6 }),
                "frame {k}"
            );
        }
        assert!(!guidance.camera_moved() && !guidance.take_move());
        assert!(guidance.blind(1.0) && !guidance.blind(0.1));
        assert_eq!(
            feed(&mut guidance, &scene(&s_markers(0.0), tool, 1.0), 31),
            Ok(())
        );
        assert!(!guidance.blind(31.0 / 30.0) && !guidance.camera_moved());
    }

    #[test]
    fn a_brighter_or_darker_image_is_no_camera_move() {
        for gain in [0.5, 2.0] {
            let mut guidance = watching();
            let image = scene(&s_markers(0.0), Some(Vector2::new(100.0, 100.0)), gain);
            for k in 0..20 {
                assert_eq!(feed(&mut guidance, &image, k), Ok(()), "gain {gain}");
            }
            assert!(!guidance.camera_moved(), "gain {gain}");
            let residual = guidance.last().static_residual_px.unwrap();
            assert!(residual < 0.2, "gain {gain}: residual {residual} px");
        }
    }

    #[test]
    fn turned_markers_are_a_move_and_the_map_is_measured_again() {
        let mut guidance = watching();
        let turned = scene(&s_markers(10.0), None, 1.0);
        for k in 0..4 {
            feed(&mut guidance, &turned, k).unwrap();
            assert!(!guidance.camera_moved(), "frame {k}: not yet persistent");
        }
        feed(&mut guidance, &turned, 4).unwrap();
        assert!(guidance.camera_moved());
        assert!(
            guidance.take_move() && !guidance.take_move(),
            "one pending move"
        );
        // The map now shows the markers where they are: the next frame is no new move.
        feed(&mut guidance, &turned, 5).unwrap();
        let residual = guidance.last().static_residual_px.unwrap();
        assert!(residual < 0.1, "residual {residual} px against the new map");
        for k in 6..12 {
            feed(&mut guidance, &turned, k).unwrap();
        }
        assert!(!guidance.take_move(), "the same move counted twice");
    }

    #[test]
    fn points_from_two_camera_poses_are_refused_as_inconsistent() {
        // Looking down from 2 m above (0.6, 0, 0.2); every other point seen after a 10° turn
        // about the optical axis (defect 13's knock in the middle of a pass).
        let rotation = nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let pose = |deg: f64| {
            let turned =
                *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians())
                    .matrix()
                    * rotation;
            CameraPose {
                rotation: turned,
                translation: -(turned * Vector3::new(0.6, 0.0, 2.2)),
            }
        };
        let k = CameraIntrinsics::default();
        let mut points = Vec::new();
        for (i, z) in [0.25, 0.3].iter().enumerate() {
            for j in 0..25 {
                let p = Vector3::new(
                    0.55 + 0.025 * (j % 5) as f64,
                    -0.05 + 0.025 * (j / 5) as f64,
                    *z,
                );
                let camera = pose(if (j + i) % 2 == 0 { 0.0 } else { 10.0 });
                points.push(Correspondence {
                    point: p,
                    pixel: camera.project(&k, &p).unwrap(),
                });
            }
        }
        let seen = PassFrames {
            frames: points.len(),
            ..PassFrames::default()
        };
        let solve = |points: &[Correspondence]| {
            let mut request = EstimateRequest::with_capacity(k, points.len());
            request.fill(1, CalibrationPass::FreeSpace, seen, points.iter().copied());
            request.solve().estimate
        };
        match solve(&points) {
            Err(VisionError::Inconsistent { rms_px, .. }) => assert!(rms_px > 1.0, "{rms_px}"),
            other => panic!("{:?}", other.map(|e| e.reprojection_rms_px)),
        }
        // One pose: accepted.
        for c in &mut points {
            c.pixel = pose(0.0).project(&k, &c.point).unwrap();
        }
        let estimate = solve(&points).unwrap();
        assert!(estimate.reprojection_rms_px < 1e-6);
    }

    #[test]
    fn markers_are_matched_through_a_rotation_of_the_image_with_one_hidden() {
        let old: Vec<Vector2<f64>> = (0..9)
            .map(|k| {
                Vector2::new(
                    100.0 + 6.0 * k as f64,
                    170.0 - 9.0 * k as f64 + (k as f64 * 0.7).sin() * 4.0,
                )
            })
            .collect();
        let (c, s) = (10f64.to_radians().cos(), 10f64.to_radians().sin());
        let centre = Vector2::new(127.5, 127.5);
        let turn = |p: &Vector2<f64>| {
            let d = p - centre;
            centre + Vector2::new(c * d.x - s * d.y, s * d.x + c * d.y)
        };
        // Marker 4 hidden, a stray blob added, the rest shuffled.
        let mut fresh: Vec<Vector2<f64>> = old
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != 4)
            .map(|(_, p)| turn(p))
            .collect();
        fresh.push(Vector2::new(30.0, 40.0));
        fresh.reverse();
        let (matched, _) = match_markers(&old, &fresh, 3.0);
        for (k, p) in old.iter().enumerate() {
            match matched[k] {
                Some(q) => assert!((q - turn(p)).norm() < 1e-9, "marker {k}"),
                None => assert_eq!(k, 4),
            }
        }
    }
}
