//! Why the vision loop cannot go on: one variant per cause, each naming what it saw.

use crate::calibration::CalibrationError;
use crate::pass::{CalibrationPass, PassFrames};
use crate::perception::PerceptionError;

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
    /// A camera-move recovery began before any camera estimate was made: there is nothing
    /// to back-project the markers' images with.
    #[error("camera-move recovery: no camera estimate to back-project the markers with")]
    NoEstimate,
    /// The reference image showed no path.
    #[error("no marker map: the reference image showed no path")]
    NoMap,
    /// The free-space estimate puts a point of the approach line (the start, or the end of
    /// the line drawn from it) behind the camera: it cannot be the camera that saw the pass.
    #[error("the free-space estimate puts the approach line's point ({:.3}, {:.3}, {:.3}) m behind the camera", .point[0], .point[1], .point[2])]
    ApproachLineBehindCamera {
        /// The point, base frame, m.
        point: [f64; 3],
    },
    /// No marker's image lies near the image of the approach line: the path's first marker
    /// is not where the arm starts.
    #[error("the path's first marker is not found near the approach line: the nearest marker's image is {distance_px:.1} px from the line's image (at most {limit_px} px)")]
    StartNotNearApproachLine {
        /// The nearest marker's image from the line's image, px.
        distance_px: f64,
        /// `start_gate_px`.
        limit_px: f64,
    },
    /// Camera-move recovery: a marker's ray from the old estimate runs along the surface's
    /// tangent plane at the contact, so that its point cannot be back-projected onto it.
    #[error("camera-move recovery: marker {marker}'s ray from the old camera estimate runs along the surface's tangent plane; its point cannot be back-projected")]
    MarkerRayAlongSurface {
        /// The marker, counted from 0 in the map's order.
        marker: usize,
    },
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
