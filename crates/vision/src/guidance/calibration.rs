//! The calibration passes (SPEC §4 (1), (2)): the marker map, collecting correspondences,
//! and the camera estimate requested off the tick and installed.

use super::*;

impl VisionGuidance {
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
    pub(super) fn install_free_space(
        &mut self,
        estimate: Estimate,
        start: &Vector3<f64>,
        approach_dir: &Vector3<f64>,
    ) -> Result<(), VisionError> {
        self.estimate = Some(estimate);
        let map = self.reference.ok_or(VisionError::NoMap)?;
        let k = &self.params.intrinsics;
        let image_of = |point: Vector3<f64>| {
            estimate
                .pose
                .project(k, &point)
                .ok_or(VisionError::ApproachLineBehindCamera {
                    point: point.into(),
                })
        };
        let line_end = start + approach_dir * self.params.start_line_m;
        let (a, b) = (image_of(*start)?, image_of(line_end)?);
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
            .ok_or(VisionError::NoMap)?;
        let limit_px = self.params.start_gate_px;
        if distance(&first) > limit_px {
            return Err(VisionError::StartNotNearApproachLine {
                distance_px: distance(&first),
                limit_px,
            });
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
        self.cross_track.reset();
        self.finished = false;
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
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{overhead, with_markers};
    use super::*;

    const DOWN: Vector3<f64> = Vector3::new(0.0, 0.0, -1.0);

    #[test]
    fn the_path_starts_at_the_marker_under_the_approach_line() {
        let start = Vector3::new(0.6, 0.0, 0.25);
        let mut v = with_markers(Vector3::new(0.6, 0.0, 0.0));
        assert_eq!(v.install_free_space(overhead(), &start, &DOWN), Ok(()));
        assert!(v.path.is_some() && v.estimate.is_some());
    }

    #[test]
    fn a_first_marker_away_from_the_approach_line_is_refused_with_its_distance() {
        let start = Vector3::new(0.6, 0.0, 0.25);
        // 5 cm from the line on the table: 20 px from its image at 2 m.
        let mut v = with_markers(Vector3::new(0.65, 0.0, 0.0));
        let Err(VisionError::StartNotNearApproachLine {
            distance_px,
            limit_px,
        }) = v.install_free_space(overhead(), &start, &DOWN)
        else {
            panic!("accepted a start 5 cm off the approach line");
        };
        assert_eq!(limit_px, VisionParams::default().start_gate_px);
        assert!((distance_px - 20.0).abs() < 0.5, "{distance_px} px");
    }

    #[test]
    fn an_approach_line_behind_the_camera_is_refused_naming_the_point() {
        let mut v = with_markers(Vector3::new(0.6, 0.0, 0.0));
        // The start above the camera.
        let start = Vector3::new(0.6, 0.0, 2.5);
        assert_eq!(
            v.install_free_space(overhead(), &start, &DOWN),
            Err(VisionError::ApproachLineBehindCamera {
                point: [0.6, 0.0, 2.5]
            })
        );
    }

    #[test]
    fn without_a_reference_image_there_is_no_map() {
        let mut v = VisionGuidance::new(VisionParams::default()).expect("vision");
        let start = Vector3::new(0.6, 0.0, 0.25);
        assert_eq!(
            v.install_free_space(overhead(), &start, &DOWN),
            Err(VisionError::NoMap)
        );
    }
}
