//! The camera estimate as a request off the control tick (issue 8): at the end of a
//! calibration pass or of a camera-move recovery the vision loop snapshots the pass's
//! correspondences into an [`EstimateRequest`] (a buffer allocated once); whoever serves it —
//! a worker thread on a robot, the simulator after a set latency — calls
//! [`EstimateRequest::solve`] (the slow part: Levenberg–Marquardt from several starts, which
//! allocates) and hands the [`EstimateResult`] back. A result carries the request's epoch: one
//! for a request since withdrawn (the camera moved meanwhile) is discarded.

use super::calibration::{estimate_camera_on, Correspondence, Estimate};
use super::camera::CameraIntrinsics;
use crate::error::VisionError;
use crate::pass::{CalibrationPass, PassFrames};

/// The largest RMS reprojection error of an accepted camera estimate, px: a static camera
/// gives ≈ 0.02 px, 0.3 px with the strongest lens distortion modelled (k₁ = 2); points mixed
/// from two camera poses a few px.
pub const MAX_REPROJECTION_RMS_PX: f64 = 1.0;

/// A camera estimate to make: the correspondences of one pass and what its frames showed.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateRequest {
    /// Counts every request and every withdrawal; a result is for this epoch only.
    pub epoch: u64,
    pub pass: CalibrationPass,
    pub intrinsics: CameraIntrinsics,
    pub pass_frames: PassFrames,
    points: Vec<Correspondence>,
}

/// A served request: its epoch and pass, and the estimate or why there is none.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateResult {
    pub epoch: u64,
    pub pass: CalibrationPass,
    pub estimate: Result<Estimate, VisionError>,
}

impl EstimateRequest {
    /// An empty request with room for `capacity` correspondences (allocated here, once): a
    /// buffer to hand requests over in ([`Self::copy_from`]).
    pub fn with_capacity(intrinsics: CameraIntrinsics, capacity: usize) -> Self {
        Self {
            epoch: 0,
            pass: CalibrationPass::FreeSpace,
            intrinsics,
            pass_frames: PassFrames::default(),
            points: Vec::with_capacity(capacity),
        }
    }

    /// Refills the request (within its capacity: no allocation; points beyond it are left
    /// out).
    pub(crate) fn fill(
        &mut self,
        epoch: u64,
        pass: CalibrationPass,
        pass_frames: PassFrames,
        points: impl Iterator<Item = Correspondence>,
    ) {
        self.epoch = epoch;
        self.pass = pass;
        self.pass_frames = pass_frames;
        self.points.clear();
        let room = self.points.capacity();
        self.points.extend(points.take(room));
    }

    /// The correspondences.
    pub fn points(&self) -> &[Correspondence] {
        &self.points
    }

    /// How many correspondences the request has room for.
    pub fn capacity(&self) -> usize {
        self.points.capacity()
    }

    /// Becomes a copy of `other` within its own capacity — no allocation, so that a real-time
    /// thread can hand a request over in a preallocated buffer (points beyond the capacity are
    /// left out; give the buffer `other.capacity()`).
    pub fn copy_from(&mut self, other: &Self) {
        self.intrinsics = other.intrinsics;
        self.fill(
            other.epoch,
            other.pass,
            other.pass_frames,
            other.points.iter().copied(),
        );
    }

    /// Makes the estimate (slow, allocating: never on the control tick). The free-space pass
    /// has two layers of points (the non-coplanar DLT); the others mix surface and lifted
    /// points. An estimate that fits its own points worse than [`MAX_REPROJECTION_RMS_PX`] is
    /// refused; without one, the error names what the pass's frames lacked.
    pub fn solve(&self) -> EstimateResult {
        self.solve_on(1)
    }

    /// [`Self::solve`] with the calibration's multi-start refinements shared among `threads`
    /// threads ([`estimate_camera_on`]): the same result to the bit, sooner on a machine with
    /// cores to spare.
    pub fn solve_on(&self, threads: usize) -> EstimateResult {
        let k = &self.intrinsics;
        let pass = self.pass;
        let layered = pass == CalibrationPass::FreeSpace;
        let estimate = estimate_camera_on(k, &self.points, layered, threads);
        let estimate = match estimate {
            Ok(e)
                if e.reprojection_rms_px.is_nan()
                    || e.reprojection_rms_px > MAX_REPROJECTION_RMS_PX =>
            {
                Err(VisionError::Inconsistent {
                    pass,
                    rms_px: e.reprojection_rms_px,
                    limit_px: MAX_REPROJECTION_RMS_PX,
                })
            }
            Ok(e) => Ok(e),
            Err(error) => Err(match self.pass_frames {
                PassFrames { frames: 0, .. } => VisionError::NoFrames { pass },
                PassFrames {
                    frames,
                    tool_seen: 0,
                    ..
                } => VisionError::ToolMarkerNotFound { pass, frames },
                PassFrames {
                    frames,
                    tool_seen,
                    clean: 0,
                    ..
                } => VisionError::ToolMarkerNeverClean {
                    pass,
                    frames,
                    seen: tool_seen,
                },
                PassFrames {
                    frames,
                    clean,
                    points: 0,
                    ..
                } => VisionError::NoKinematics {
                    pass,
                    frames,
                    clean,
                },
                seen => VisionError::Calibration { pass, seen, error },
            }),
        };
        EstimateResult {
            epoch: self.epoch,
            pass,
            estimate,
        }
    }
}

/// Where the vision loop's estimate stands, for the task machine.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimateStatus {
    /// No request.
    Idle,
    /// Requested at `since` (s), not yet served.
    Waiting { since: f64 },
    /// Served and installed (`Ok`), or refused with the reason.
    Done(Result<(), VisionError>),
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector3};

    #[test]
    fn a_copy_keeps_the_buffer_and_solves_to_the_same_result() {
        let k = CameraIntrinsics::default();
        let mut request = EstimateRequest::with_capacity(k, 8);
        let points = (0..5).map(|i| Correspondence {
            point: Vector3::new(0.6, 0.01 * f64::from(i), 0.2),
            pixel: Vector2::new(100.0 + f64::from(i), 120.0),
        });
        let seen = PassFrames {
            frames: 5,
            ..PassFrames::default()
        };
        request.fill(7, CalibrationPass::OnSurface, seen, points);
        let mut buffer = EstimateRequest::with_capacity(k, request.capacity());
        let before = buffer.points().as_ptr();
        buffer.copy_from(&request);
        assert_eq!(buffer, request);
        assert_eq!(buffer.points().as_ptr(), before, "the copy reallocated");
        assert_eq!(buffer.solve(), request.solve());
        assert_eq!(buffer.solve().epoch, 7);
    }

    #[test]
    fn a_fill_beyond_the_capacity_keeps_what_fits() {
        let mut request = EstimateRequest::with_capacity(CameraIntrinsics::default(), 3);
        let many = (0..10).map(|_| Correspondence {
            point: Vector3::zeros(),
            pixel: Vector2::zeros(),
        });
        request.fill(1, CalibrationPass::FreeSpace, PassFrames::default(), many);
        assert_eq!(request.points().len(), 3);
        assert_eq!(request.capacity(), 3);
    }
}
