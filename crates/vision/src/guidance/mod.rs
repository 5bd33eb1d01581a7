//! Vision guidance (SPEC §4): the camera frames turned into a path, a camera estimate and a
//! tangential velocity. The controller feeds it kinematics every tick and frames as they
//! arrive; it never sees the true camera. Per tick and per frame nothing is allocated; the
//! camera estimates (at the end of a calibration pass or of a camera-move recovery) allocate
//! and take milliseconds, so they are requests served off the control tick
//! ([`super::estimate`]).

use nalgebra::{Vector2, Vector3};

use super::calibration::{Correspondence, Estimate};
use super::camera::CameraIntrinsics;
use super::estimate::{EstimateRequest, EstimateResult, EstimateStatus};
use super::image::GreyImage;
use super::perception::{
    Blob, BlobClass, MarkerMap, Perception, PerceptionConfig, PerceptionError, ToolObservation,
    Tracker,
};
use super::planner::{
    planned_velocity, predict_tip_pixel, CrossTrack, ImagePath, PlannerParams, Target,
};

pub use crate::error::VisionError;
pub use crate::estimate::MAX_REPROJECTION_RMS_PX;
pub use crate::pass::{CalibrationPass, PassFrames};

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
    /// The first layer clears a plane through the first marker tilted by 40° (SPEC §7's
    /// steepest) with the start 20 mm above it: its corners are `√2 · 0.05 m` out, where such a
    /// plane rises 59 mm, and the layer is 80 mm up. At 30 mm the tool struck 36–40° slopes
    /// during the free-space pass (18 of the envelope's 300 draws lost contact only there).
    pub pattern_half_size_m: f64,
    pub pattern_lift_m: f64,
    pub layer_gap_m: f64,
    pub pattern_speed_m_s: f64,
    /// A camera move: the static markers' residual above this, px, for `move_frames` frames
    /// (0.3 px; SPEC §4 says 2.5 px). A turn θ of the camera about its optical axis moves the
    /// markers, some 40 px from the image centre, by 40θ px: 2.5 px let knocks of up to 3.5°
    /// go unseen and R̂ stay that far off (1 of 29 envelope draws with a knock under 3° passed,
    /// R̂ off by 1.6° at the median). The residual's noise is ≈ 0.03 px; no run of the paper
    /// or the fault catalogue sees a move at 0.3 px that was not made.
    pub move_threshold_px: f64,
    pub move_frames: usize,
    /// The path's first marker is the one whose image lies nearest the image of the approach
    /// line (from the start, this long along the approach direction, m), and no farther from
    /// it than `start_gate_px`, px.
    pub start_line_m: f64,
    pub start_gate_px: f64,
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
            pattern_lift_m: 0.06,
            layer_gap_m: 0.05,
            pattern_speed_m_s: 0.1,
            move_threshold_px: 0.3,
            move_frames: 5,
            start_line_m: 0.2,
            start_gate_px: 6.0,
        }
    }
}

/// A plan older than this (4.5 frame periods at 30 Hz), counted from the delivery of its
/// frame, is not used, s.
pub const PLAN_MAX_AGE_S: f64 = 0.15;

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
    /// The blobs of the latest frame perceived, here or elsewhere (room for `max_blobs`: no
    /// allocation per frame; empty after a frame perception refused).
    latest_blobs: Vec<Blob>,
    reference: Option<MarkerMap>,
    tracker: Option<Tracker>,
    path: Option<ImagePath>,
    estimate: Option<Estimate>,
    history: [(f64, Vector3<f64>, Vector3<f64>); HISTORY],
    history_len: usize,
    history_head: usize,
    points: Vec<Correspondence>,
    /// How many of `points` came from frames before the move now being confirmed.
    points_before_move: usize,
    pass_frames: PassFrames,
    collecting: bool,
    progress_px: f64,
    /// The cross-track offset learned along the path.
    cross_track: CrossTrack,
    velocity: Vector3<f64>,
    finished: bool,
    over_threshold: usize,
    /// The markers' averaged offsets showed a small turn; the next window's confirms it.
    creep_armed: bool,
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
            latest_blobs: Vec::with_capacity(params.perception.max_blobs),
            params,
            reference: None,
            tracker: None,
            path: None,
            estimate: None,
            history: [(f64::NEG_INFINITY, Vector3::zeros(), Vector3::zeros()); HISTORY],
            history_len: 0,
            history_head: 0,
            points: Vec::with_capacity(MAX_POINTS),
            points_before_move: 0,
            pass_frames: PassFrames::default(),
            collecting: false,
            progress_px: 0.0,
            cross_track: CrossTrack::default(),
            velocity: Vector3::zeros(),
            finished: false,
            over_threshold: 0,
            creep_armed: false,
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
}

mod calibration;
#[cfg(test)]
mod fixtures;
mod frame;
mod knock;
mod matching;
mod recovery;
mod task_link;
mod turns;

pub use task_link::{EstimateEvent, Kinematics, VisionAction, VisionEvents};

use matching::{match_clean_markers, match_markers, remeasured, reorder_from};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibration::CalibrationError;
    use crate::CameraPose;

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

    /// `s_markers(0)` scaled by `scale` about the image centre: the camera moved along its
    /// axis, which no turn about its centre does.
    fn s_markers_scaled(scale: f64) -> Vec<Vector2<f64>> {
        let centre = Vector2::new(127.5, 127.5);
        s_markers(0.0)
            .iter()
            .map(|p| centre + (p - centre) * scale)
            .collect()
    }

    #[test]
    fn a_knock_of_one_degree_is_a_move_and_still_markers_are_not() {
        // Markers 15–50 px from the centre turned by 1° move 0.26–0.87 px. (Without an
        // estimate and a view of the tool there is no turn to follow: a move.)
        let mut guidance = watching();
        let still = scene(&s_markers(0.0), None, 1.0);
        for k in 0..20 {
            feed(&mut guidance, &still, k).unwrap();
        }
        assert!(!guidance.camera_moved());
        let turned = scene(&s_markers(1.0), None, 1.0);
        for k in 20..25 {
            feed(&mut guidance, &turned, k).unwrap();
        }
        assert!(guidance.camera_moved());
    }

    /// As [`scene`] at unit gain, each disk's edge antialiased (its coverage of 8 × 8
    /// subsamples): centroids true to a few hundredths of a pixel.
    fn smooth_scene(markers: &[Vector2<f64>], tool: Option<Vector2<f64>>) -> GreyImage {
        let k = CameraIntrinsics::default();
        let mut image = GreyImage::new(k.width, k.height);
        let cover = |p: Vector2<f64>, c: &Vector2<f64>, r: f64| {
            let mut inside = 0.0;
            for i in 0..8 {
                for j in 0..8 {
                    let q = p + Vector2::new(f64::from(i) + 0.5, f64::from(j) + 0.5) / 8.0
                        - Vector2::new(0.5, 0.5);
                    inside += f64::from(u8::from((q - c).norm() <= r));
                }
            }
            inside / 64.0
        };
        for y in 0..k.height {
            for x in 0..k.width {
                let p = Vector2::new(x as f64, y as f64);
                let dark: f64 = markers.iter().map(|m| cover(p, m, 1.55)).sum();
                let bright = tool.map_or(0.0, |t| cover(p, &t, 2.35));
                let level = 150.0 - 110.0 * dark.min(1.0) + 100.0 * bright;
                image.set(x, y, level.round().clamp(0.0, 255.0) as u8);
            }
        }
        image
    }

    /// A turn of the camera by `deg` about its optical axis.
    fn optical_turn(deg: f64) -> nalgebra::Matrix3<f64> {
        *nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), deg.to_radians()).matrix()
    }

    /// `s_markers(0)` where the camera's `turn` takes them.
    fn turned_markers(turn: &nalgebra::Matrix3<f64>) -> Vec<Vector2<f64>> {
        let k = CameraIntrinsics::default();
        s_markers(0.0)
            .iter()
            .map(|p| knock::turned_pixel(&k, turn, p).unwrap())
            .collect()
    }

    /// A loop watching `s_markers(0)` with the overhead estimate, after 20 frames of the tool
    /// marker (at `mark`, 0.1 m above the table) seen where the estimate puts it.
    fn watching_with_estimate(mark: &Vector3<f64>) -> VisionGuidance {
        let mut guidance = VisionGuidance::new(VisionParams::default()).unwrap();
        assert_eq!(
            guidance.set_reference_image(&smooth_scene(&s_markers(0.0), None)),
            Ok(6)
        );
        guidance.estimate = Some(fixtures::overhead());
        let k = CameraIntrinsics::default();
        let tool = fixtures::overhead().pose.project(&k, mark);
        for i in 0..20 {
            guidance.record_kinematics(i as f64 / 30.0, &(mark - Vector3::z() * 0.1), mark);
            feed(&mut guidance, &smooth_scene(&s_markers(0.0), tool), i).unwrap();
        }
        assert!(!guidance.camera_moved());
        guidance
    }

    #[test]
    fn a_turn_confirmed_while_the_tool_is_hidden_waits_for_its_image_and_is_followed() {
        let k = CameraIntrinsics::default();
        let mark = Vector3::new(0.6, -0.06, 0.3);
        let turn = optical_turn(2.0);
        let markers = turned_markers(&turn);
        let turned_pose = knock::turned(&fixtures::overhead().pose, &turn);
        let tool = turned_pose.project(&k, &mark);
        let mut guidance = watching_with_estimate(&mark);
        // Knocked: the markers turned, the tool hidden for the move's frames and 20 more.
        for i in 20..45 {
            guidance.record_kinematics(i as f64 / 30.0, &(mark - Vector3::z() * 0.1), &mark);
            feed(&mut guidance, &smooth_scene(&markers, None), i).unwrap();
            assert!(!guidance.camera_moved(), "frame {i}");
        }
        // Seen again where the turned estimate puts it: the turn is followed, no recovery.
        guidance.record_kinematics(45.0 / 30.0, &(mark - Vector3::z() * 0.1), &mark);
        feed(&mut guidance, &smooth_scene(&markers, tool), 45).unwrap();
        assert!(!guidance.camera_moved() && !guidance.take_move());
        assert_eq!(guidance.recalibrations(), 1);
        let r = guidance.estimate.unwrap().pose.rotation;
        let off = nalgebra::Rotation3::from_matrix(&(r * turned_pose.rotation.transpose()));
        assert!(
            off.angle().to_degrees() < 0.05,
            "{}",
            off.angle().to_degrees()
        );
    }

    #[test]
    fn a_move_whose_tool_stays_hidden_is_a_move_after_the_wait() {
        let mark = Vector3::new(0.6, -0.06, 0.3);
        let turn = optical_turn(2.0);
        let markers = turned_markers(&turn);
        let mut guidance = watching_with_estimate(&mark);
        let wait = guidance.params.move_frames + knock::TURN_TOOL_WAIT_FRAMES;
        for i in 20..20 + wait - 1 {
            guidance.record_kinematics(i as f64 / 30.0, &(mark - Vector3::z() * 0.1), &mark);
            feed(&mut guidance, &smooth_scene(&markers, None), i).unwrap();
            assert!(!guidance.camera_moved(), "frame {i}");
        }
        feed(&mut guidance, &smooth_scene(&markers, None), 20 + wait).unwrap();
        assert!(guidance.camera_moved());
        assert_eq!(guidance.recalibrations(), 0);
    }

    #[test]
    fn a_move_that_is_no_turn_is_a_move_and_the_map_is_measured_again() {
        let mut guidance = watching();
        let moved = scene(&s_markers_scaled(1.03), None, 1.0);
        for k in 0..4 {
            feed(&mut guidance, &moved, k).unwrap();
            assert!(!guidance.camera_moved(), "frame {k}: not yet persistent");
        }
        feed(&mut guidance, &moved, 4).unwrap();
        assert!(guidance.camera_moved());
        assert!(
            guidance.take_move() && !guidance.take_move(),
            "one pending move"
        );
        // The map now shows the markers where they are: the next frame is no new move.
        feed(&mut guidance, &moved, 5).unwrap();
        let residual = guidance.last().static_residual_px.unwrap();
        assert!(residual < 0.1, "residual {residual} px against the new map");
        for k in 6..12 {
            feed(&mut guidance, &moved, k).unwrap();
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
