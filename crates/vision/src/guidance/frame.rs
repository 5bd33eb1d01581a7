//! One camera frame: perception, the calibration points (paired with the kinematics of the
//! capture time), the camera-move watch and the visual plan.

use super::*;
use nalgebra::Rotation3;

/// How far (RMS) a turn fitted to the markers' averaged offsets ([`Tracker::creep`]) must move
/// them to be followed, px: ten times their averaged noise (0.006 px), a sixth of the move
/// threshold, 0.13–0.18 mm on the table.
pub const CREEP_PX: f64 = 0.05;
/// The most of its own motion (RMS over the markers) a turn fitted to the averaged offsets may
/// leave in the fit's residual: a turn of 0.41° moved them 0.22 px RMS and fitted to
/// 0.026 px.
pub const CREEP_EXPLAINED: f64 = 0.4;
/// The smallest turn followed from the averaged offsets that counts as a recalibration, deg:
/// without a move the markers' averaged centroids drift by a few hundredths of a pixel as the
/// arm changes the scene, and were followed as turns of 0.002–0.03°.
pub const CREEP_COUNTED_DEG: f64 = 0.05;

impl VisionGuidance {
    /// Stores this tick's tip and marker positions (base frame) for pairing with frames.
    pub fn record_kinematics(&mut self, t: f64, tip: &Vector3<f64>, marker: &Vector3<f64>) {
        self.history[self.history_head] = (t, *tip, *marker);
        self.history_head = (self.history_head + 1) % HISTORY;
        self.history_len = (self.history_len + 1).min(HISTORY);
    }

    /// The frames' perception, as configured: a copy of it can run beside the control loop
    /// (a camera thread), its results handed to [`Self::on_perceived`].
    pub fn perception(&self) -> &Perception {
        &self.perception
    }

    /// The latest kinematics recorded: time, tip, marker.
    pub(super) fn latest_kinematics(&self) -> Option<(f64, Vector3<f64>, Vector3<f64>)> {
        (self.history_len > 0).then(|| self.history[(self.history_head + HISTORY - 1) % HISTORY])
    }

    /// The kinematics recorded nearest `t`.
    pub(super) fn kinematics_at(&self, t: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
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

    /// Processes one frame captured at `capture_t`: its perception, then
    /// [`Self::on_perceived`].
    pub fn on_frame(
        &mut self,
        image: &GreyImage,
        capture_t: f64,
        tracking: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
    ) -> Result<&FrameOutcome, VisionError> {
        let detected = self.perception.detect(image);
        let latest = &mut self.latest_blobs;
        latest.clear();
        let detected = detected.map(|blobs| latest.extend_from_slice(blobs));
        self.on_latest(detected, capture_t, tracking, normal, tip_offset)
    }

    /// Processes what perception found in the frame captured at `capture_t` — by
    /// [`Self::perception`]'s copy, run elsewhere (a camera thread), on every frame in order —
    /// or why it refused the frame: the rest of [`Self::on_frame`].
    pub fn on_perceived(
        &mut self,
        perceived: Result<&[Blob], PerceptionError>,
        capture_t: f64,
        tracking: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
    ) -> Result<&FrameOutcome, VisionError> {
        let latest = &mut self.latest_blobs;
        latest.clear();
        let perceived = perceived.map(|blobs| {
            let room = latest.capacity();
            latest.extend_from_slice(&blobs[..blobs.len().min(room)]);
        });
        self.on_latest(perceived, capture_t, tracking, normal, tip_offset)
    }

    /// The frame whose blobs are in `latest_blobs` (or perception's reason to refuse it). When
    /// `tracking`, plans the tangential velocity on the surface with normal `normal` (SPEC
    /// (S.4)/(S.5)). `tip_offset` moves the tip point whose image is predicted (the controller
    /// passes `n̂·δ̂`, so that the point on the undeformed surface above the penetrating tip
    /// follows the path).
    fn on_latest(
        &mut self,
        perceived: Result<(), PerceptionError>,
        capture_t: f64,
        tracking: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
    ) -> Result<&FrameOutcome, VisionError> {
        self.frames += 1;
        self.last = FrameOutcome::default();
        perceived?;
        // Taken out for the frame (and put back: no allocation), as `self` is changed below.
        let latest = std::mem::take(&mut self.latest_blobs);
        let result = self.on_blobs(&latest, capture_t, tracking, normal, tip_offset);
        self.latest_blobs = latest;
        result?;
        Ok(&self.last)
    }

    fn on_blobs(
        &mut self,
        blobs: &[Blob],
        capture_t: f64,
        tracking: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        let mut outcome = FrameOutcome::default();
        let mut tool = tool_marker(blobs);
        let kinematics = self.kinematics_at(capture_t);
        let mark = kinematics.map(|(_, mark)| mark);
        let watch = self.watch_markers(blobs, &mut outcome, &mut tool, mark);
        outcome.marker_pixel = tool.map(|(pixel, _)| pixel);
        // The frame is delivered now: the latest kinematics are this tick's (or the last).
        let latest = self.latest_kinematics();
        let delivered = latest.map_or(capture_t, |(t, _, _)| t);
        if !watch.blocked {
            self.view_time = delivered;
        }
        self.collect(tool, kinematics.map(|(_, mark)| mark));
        if let (Some(estimate), Some(path), Some((_, mark)), Some((_, tip_now, mark_now))) =
            (self.estimate, self.path, kinematics, latest)
        {
            let frame = PlanFrame {
                estimate,
                path,
                mark,
                tip_now,
                mark_now,
                delivered,
            };
            let steer = tracking && !self.moved && !watch.jumped;
            let tool = tool.map(|(pixel, _)| pixel);
            self.plan(
                &frame,
                tool,
                watch.confirmed,
                steer,
                normal,
                tip_offset,
                &mut outcome,
            );
        }
        if !tracking || self.moved {
            self.velocity = Vector3::zeros();
        }
        self.last = outcome;
        if watch.blocked {
            return Err(VisionError::ViewBlocked {
                markers: watch.markers,
            });
        }
        Ok(())
    }

    /// What the static markers say about the camera: they moved (a residual jump, or most of
    /// them gone from their places while as many marker blobs appear elsewhere), the view is
    /// blocked (none seen and nothing like them anywhere: no evidence either way), or they
    /// confirm the camera is where the map says. A move confirmed over `move_frames` frames is
    /// reported, and the map re-measured. The tracker's view of the tool marker replaces
    /// `tool`'s.
    fn watch_markers(
        &mut self,
        blobs: &[Blob],
        outcome: &mut FrameOutcome,
        tool: &mut Option<(Vector2<f64>, bool)>,
        mark: Option<Vector3<f64>>,
    ) -> MarkerWatch {
        let mut watch = MarkerWatch::default();
        let Some(tracker) = &mut self.tracker else {
            return watch;
        };
        let report = tracker.update(blobs);
        outcome.static_residual_px = report.static_residual_px;
        if let ToolObservation::Seen {
            centroid,
            touches_opposite,
        } = report.tool
        {
            *tool = Some((centroid, !touches_opposite));
        }
        let markers = tracker.map().len();
        let elsewhere = blobs
            .iter()
            .filter(|b| b.class == BlobClass::PathMarker)
            .count()
            .saturating_sub(report.seen);
        let jumped = report
            .static_residual_px
            .is_some_and(|r| r > self.params.move_threshold_px)
            || (report.seen * 2 < markers && elsewhere * 2 >= markers);
        watch = MarkerWatch {
            blocked: report.seen == 0 && !jumped,
            jumped,
            confirmed: !jumped && report.seen * 2 >= markers,
            markers,
        };
        if self.map_stale {
            // Re-measured from the first frame that matches the old map.
            if let Some(map) = remeasured(tracker.map(), blobs) {
                tracker.set_map(map);
                self.reference = Some(map);
                self.map_stale = false;
            }
        } else if jumped {
            if self.over_threshold == 0 {
                // The calibration points from before the move (this frame's comes after).
                self.points_before_move = self.points.len();
            }
            self.over_threshold += 1;
        } else if !watch.blocked {
            self.over_threshold = 0;
        }
        let tool_seen = tool.filter(|(_, clean)| *clean).map(|(pixel, _)| pixel);
        if !jumped && !self.map_stale && self.over_threshold == 0 {
            self.follow_creep(tool_seen.zip(mark));
        }
        if self.over_threshold >= self.params.move_frames {
            self.over_threshold = 0;
            let matched = self
                .tracker
                .as_ref()
                .map(|t| match_clean_markers(t.map().positions(), blobs).0);
            let fits = knock::TURN_RESIDUAL_PX;
            let followed = matched.and_then(|m| self.follow_turn(&m, tool_seen.zip(mark), fits));
            if followed.is_some() {
                self.recalibrations += 1;
                return MarkerWatch {
                    jumped: false,
                    confirmed: true,
                    ..watch
                };
            }
            self.moved = true;
            self.move_pending = true;
            self.map_stale = true;
            // An estimate under way, or not yet taken, is of the old camera.
            if matches!(self.estimate_state, EstimateState::Pending { .. }) {
                self.epoch += 1;
            }
            self.estimate_state = EstimateState::Idle;
            if let Some(tracker) = &mut self.tracker {
                if let Some(map) = remeasured(tracker.map(), blobs) {
                    tracker.set_map(map);
                    self.reference = Some(map);
                    self.map_stale = false;
                }
            }
        }
        watch
    }

    /// A confirmed move that is a turn of the camera about its optical centre (`knock.rs`):
    /// the map, the path's image, the calibration points collected so far and the estimate
    /// turned with it, and no recovery; its fit's residual at most `max_residual_px`. The markers lie nearly in
    /// one plane, and a shift of the camera reads on them as a turn; the tool marker, 0.1 m
    /// above them, tells the two apart: its clean image (`tool`, with its kinematic position)
    /// must be within [`knock::TURN_TOOL_RESIDUAL_PX`] of where the turned estimate puts it.
    /// Not without an estimate or a clean view of the tool, with an estimate requested (it is
    /// of the old camera) or the recovery under way. The turn's angle (deg) if it was; the
    /// caller counts the recalibration.
    fn follow_turn(
        &mut self,
        matched: &[Option<Vector2<f64>>; MarkerMap::CAPACITY],
        tool: Option<(Vector2<f64>, Vector3<f64>)>,
        max_residual_px: f64,
    ) -> Option<f64> {
        let busy = self.recovering || matches!(self.estimate_state, EstimateState::Pending { .. });
        let (Some(tracker), Some(estimate), Some((tool_pixel, mark)), false) =
            (&self.tracker, self.estimate, tool, busy)
        else {
            return None;
        };
        let map = *tracker.map();
        let old = map.positions();
        let k = self.params.intrinsics;
        let (turn, rms) = knock::fit_turn(&k, old, &matched[..old.len()])?;
        if rms > max_residual_px {
            return None;
        }
        let pose = knock::turned(&estimate.pose, &turn);
        match pose.project(&k, &mark) {
            Some(p) if (p - tool_pixel).norm() <= knock::TURN_TOOL_RESIDUAL_PX => {}
            _ => return None,
        }
        let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
        // Seen markers where they are seen, hidden ones where the turn takes them.
        for ((slot, o), found) in positions.iter_mut().zip(old).zip(matched) {
            match found.or_else(|| knock::turned_pixel(&k, &turn, o)) {
                Some(p) => *slot = p,
                None => return None,
            }
        }
        let Ok(turned_map) = MarkerMap::from_positions(&positions[..old.len()]) else {
            return None;
        };
        let path = ImagePath::new(&positions[..old.len()]);
        if self.path.is_some() && path.is_none() {
            return None;
        }
        // The points from the frames before the move; those since are of the turned camera.
        let before = self.points_before_move.min(self.points.len());
        for c in self.points[..before].iter_mut() {
            if let Some(p) = knock::turned_pixel(&k, &turn, &c.pixel) {
                c.pixel = p;
            }
        }
        self.estimate = Some(Estimate { pose, ..estimate });
        if let Some(tracker) = &mut self.tracker {
            tracker.set_map(turned_map);
        }
        self.reference = Some(turned_map);
        if self.map_of_estimate.is_some() {
            self.map_of_estimate = Some(turned_map);
            self.path = path;
        }
        self.map_stale = false;
        Some(Rotation3::from_matrix(&turn).angle().to_degrees())
    }

    /// A camera move too small to jump the static residual over the move threshold (a turn
    /// of 0.4° moves markers 40 px from the centre by 0.28 px, and left the path's image
    /// 1 mm off for the rest of the run): once the markers' offsets averaged over a second
    /// ([`Tracker::creep`]) reach [`CREEP_PX`] RMS, the move is followed as a turn
    /// ([`Self::follow_turn`]) from the positions it turns the map to, averaged again over a
    /// window all after the move; one that is no turn is left to average again (a shift of
    /// the camera this small moves the path's image and the tool's alike).
    fn follow_creep(&mut self, tool: Option<(Vector2<f64>, Vector3<f64>)>) {
        let Some(tracker) = &self.tracker else {
            return;
        };
        let creep = tracker.creep();
        let old = tracker.map().positions();
        let mut now = [None; MarkerMap::CAPACITY];
        for ((slot, c), p) in now.iter_mut().zip(&creep).zip(old) {
            *slot = c.map(|c| p + c);
        }
        let k = self.params.intrinsics;
        let Some((turn, rms)) = knock::fit_turn(&k, old, &now[..old.len()]) else {
            return;
        };
        // How far the turn moves the markers: one marker's centroid pulled by the tool
        // passing next to it (0.15–0.5 px) is no turn, and moves them little.
        let mut turned = [None; MarkerMap::CAPACITY];
        let (mut moved, mut count) = (0.0, 0.0);
        for (slot, o) in turned.iter_mut().zip(old) {
            let Some(p) = knock::turned_pixel(&k, &turn, o) else {
                return;
            };
            moved += (p - o).norm_squared();
            count += 1.0;
            *slot = Some(p);
        }
        let moved = (moved / count).sqrt();
        let explained = rms <= knock::TURN_RESIDUAL_PX.min(CREEP_EXPLAINED * moved);
        let armed = std::mem::take(&mut self.creep_armed);
        if moved < CREEP_PX || !explained {
            if !explained {
                self.reset_creep();
            }
            return;
        }
        if !armed {
            // The move happened within the averages' window, which holds some frames from
            // before it: averaged afresh, all the next window's frames are from after it. The
            // calibration points of the window's first half are taken for before the move.
            let half = usize::try_from(Tracker::CREEP_FRAMES / 2).unwrap_or(0);
            self.points_before_move = self.points.len().saturating_sub(half);
            self.creep_armed = true;
            self.reset_creep();
            return;
        }
        // The map where the turn takes it: averaged centroids the tool pulled are left out.
        match self.follow_turn(&turned, tool, knock::TURN_RESIDUAL_PX) {
            // A turn this small is the averaged centroids' own drift, not a move.
            Some(angle) if angle >= CREEP_COUNTED_DEG => self.recalibrations += 1,
            Some(_) => {}
            None => self.reset_creep(),
        }
    }

    fn reset_creep(&mut self) {
        if let Some(tracker) = &mut self.tracker {
            tracker.reset_creep();
        }
    }

    /// While a calibration pass collects: the frame counted, and a clean view of the tool
    /// marker paired with the marker's position at the capture time.
    fn collect(&mut self, tool: Option<(Vector2<f64>, bool)>, mark: Option<Vector3<f64>>) {
        if !self.collecting {
            return;
        }
        let clean = tool.is_some_and(|(_, clean)| clean);
        let seen = &mut self.pass_frames;
        seen.frames += 1;
        seen.tool_seen += usize::from(tool.is_some());
        seen.clean += usize::from(clean);
        if let (true, Some((pixel, _)), Some(mark)) = (clean, tool, mark) {
            if self.points.len() < MAX_POINTS {
                self.points.push(Correspondence { point: mark, pixel });
                self.pass_frames.points += 1;
            }
        }
    }

    /// The tool point's image and, when the frame may steer (`steer`), the visual plan
    /// (SPEC (S.4)/(S.5)) towards the look-ahead target.
    #[allow(clippy::too_many_arguments)]
    fn plan(
        &mut self,
        frame: &PlanFrame,
        tool: Option<Vector2<f64>>,
        confirmed: bool,
        steer: bool,
        normal: &Vector3<f64>,
        tip_offset: &Vector3<f64>,
        outcome: &mut FrameOutcome,
    ) {
        let k = &self.params.intrinsics;
        let pose = &frame.estimate.pose;
        // The tool marker's image; when it cannot be seen (lost against a saturated
        // background) but the static markers confirm the camera, its projection through the
        // estimate (SPEC (4.30)–(4.31) with R̂, Ŝ).
        let marker_pixel = tool.or_else(|| {
            (confirmed && !self.moved)
                .then(|| pose.project(k, &frame.mark))
                .flatten()
        });
        // The tool point's image now, from the marker's at capture and the kinematics since:
        // m ≈ m_mark(t_c) + π(R̂ p(now) + Ŝ) − π(R̂ p_mark(t_c) + Ŝ) (SPEC §4 Tool point, with
        // the frame's latency compensated through its capture time stamp).
        let point_now = match self.params.tool_point {
            ToolPoint::Tip => frame.tip_now + tip_offset,
            ToolPoint::Marker => frame.mark_now,
        };
        let tool_pixel = marker_pixel
            .and_then(|pixel| predict_tip_pixel(k, pose, &pixel, &point_now, &frame.mark));
        outcome.tool_pixel = tool_pixel;
        // A frame that disagrees with the map (a move not yet confirmed) is not steered by:
        // its tool image would be read against the old path.
        let (true, Some(tp)) = (steer, tool_pixel) else {
            return;
        };
        let path = &frame.path;
        let projection = path.project(&tp, self.progress_px);
        let advanced = projection.arc_length - self.progress_px;
        self.progress_px = self.progress_px.max(projection.arc_length);
        let p = &self.params.planner;
        let Target {
            pixel: target,
            final_approach,
        } = path.lookahead(self.progress_px, p);
        // Off the final approach, the target corrects the steady offset learned (planner
        // [`CrossTrack`]); the final approach aims at the last marker itself.
        let target = if final_approach {
            target
        } else {
            self.cross_track.learn(projection.offset, advanced, p);
            self.cross_track
                .aim(&target, &path.direction_at(self.progress_px))
        };
        outcome.target_pixel = Some(target);
        if final_approach && (tp - path.end()).norm() <= p.finish_px {
            self.finished = true;
        }
        self.velocity = if self.finished {
            Vector3::zeros()
        } else {
            planned_velocity(k, pose, normal, &tp, &target, p, final_approach)
        };
        // A plan's age counts from its frame's delivery, not its capture.
        self.plan_time = frame.delivered;
    }
}

/// The tool marker: the single bright blob of the right size, and whether it is clean. One
/// touching a dark blob (over a path marker or beside the stylus) has a centroid biased by a
/// fraction of a pixel: good enough to steer by — stopping instead could leave the tool parked
/// in that very spot — but not to calibrate with.
fn tool_marker(blobs: &[Blob]) -> Option<(Vector2<f64>, bool)> {
    let mut tool = None;
    let mut count = 0;
    for blob in blobs.iter().filter(|b| b.class == BlobClass::ToolMarker) {
        count += 1;
        tool = Some((blob.centroid, !blob.touches_opposite));
    }
    if count == 1 {
        tool
    } else {
        None
    }
}

/// What the static markers said of one frame.
#[derive(Debug, Clone, Copy, Default)]
struct MarkerWatch {
    blocked: bool,
    jumped: bool,
    confirmed: bool,
    markers: usize,
}

/// What a frame is planned from: the camera estimate, the path in the image, the marker's
/// position at capture, the tip's and the marker's now, and when the frame was delivered.
struct PlanFrame {
    estimate: Estimate,
    path: ImagePath,
    mark: Vector3<f64>,
    tip_now: Vector3<f64>,
    mark_now: Vector3<f64>,
    delivered: f64,
}
