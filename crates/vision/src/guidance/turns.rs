//! Following a camera that turned about its optical centre (`knock.rs` fits the turn): a
//! confirmed move that is such a turn, and one too small to jump the move threshold, seen in
//! the markers' averaged offsets ([`Tracker::creep`]).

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
    /// A confirmed move that is a turn of the camera about its optical centre (`knock.rs`):
    /// the map, the path's image, the calibration points collected so far and the estimate
    /// turned with it, and no recovery; its fit's residual at most `max_residual_px`. The markers lie nearly in
    /// one plane, and a shift of the camera reads on them as a turn; the tool marker, 0.1 m
    /// above them, tells the two apart: its clean image (`tool`, with its kinematic position)
    /// must be within [`knock::TURN_TOOL_RESIDUAL_PX`] of where the turned estimate puts it.
    /// Not without an estimate or a clean view of the tool, with an estimate requested (it is
    /// of the old camera) or the recovery under way. The turn's angle (deg) if it was; the
    /// caller counts the recalibration.
    pub(super) fn follow_turn(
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
        // Seen markers where they are seen, hidden or pulled ones where the turn takes them.
        let positions = knock::turned_map(&k, &turn, old, &matched[..old.len()])?;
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
    pub(super) fn follow_creep(&mut self, tool: Option<(Vector2<f64>, Vector3<f64>)>) {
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
}
