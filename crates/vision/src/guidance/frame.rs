//! One camera frame: perception, the calibration points (paired with the kinematics of the
//! capture time), the camera-move watch and the visual plan.

use super::*;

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
        let watch = self.watch_markers(blobs, &mut outcome, &mut tool, mark, tracking);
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
    /// reported, and the map re-measured (but for a turn of the camera, followed at once:
    /// `follow_turn`). The tracker's view of the tool marker replaces `tool`'s.
    fn watch_markers(
        &mut self,
        blobs: &[Blob],
        outcome: &mut FrameOutcome,
        tool: &mut Option<(Vector2<f64>, bool)>,
        mark: Option<Vector3<f64>>,
        tracking: bool,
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
            // Only the tool's clean image tells a turn from a shift (`follow_turn`): a move
            // confirmed while it is hidden or beside a marker waits for it a while — not
            // while tracking, whose frames steer the tool (a second unsteered put the path
            // 0.5 mm off after a knock the recovery then answered anyway).
            let wait = self.params.move_frames + knock::TURN_TOOL_WAIT_FRAMES;
            let followable = self.estimate.is_some() && !self.recovering && !tracking;
            if followable && tool_seen.is_none() && self.over_threshold < wait {
                return watch;
            }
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
