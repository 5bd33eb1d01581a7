//! The calibration passes a camera estimate is made from (SPEC §4), and what their frames
//! showed.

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
