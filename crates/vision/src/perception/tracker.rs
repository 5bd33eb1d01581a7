//! Frame-to-frame association of blobs with the marker map, and the tool marker.

use nalgebra::Vector2;

use super::{Blob, BlobClass, MarkerMap, Polarity};

/// What became of one map marker in the latest frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MarkerState {
    /// A clean [`BlobClass::PathMarker`] blob within the gate of the map position.
    Seen {
        /// Its centroid this frame, px.
        centroid: Vector2<f64>,
    },
    /// No usable blob: hidden (by the tool or the arm), or only partly visible — a path-marker
    /// blob touching a bright blob has a biased centroid and is not used.
    Lost,
    /// No path-marker blob, but a dark [`BlobClass::Merged`] blob covers the map position.
    Merged,
}

/// The tool marker in the latest frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ToolObservation {
    /// Exactly one [`BlobClass::ToolMarker`] blob.
    Seen {
        /// Its centroid, px.
        centroid: Vector2<f64>,
        /// It touches a dark blob (it is over a path marker): the centroid is biased.
        touches_opposite: bool,
    },
    /// No tool-marker blob.
    Lost,
    /// Several tool-marker blobs: none is trusted.
    Ambiguous {
        /// How many.
        count: usize,
    },
}

/// The summary of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameReport {
    /// Markers seen.
    pub seen: usize,
    /// Markers lost.
    pub lost: usize,
    /// Markers inside a merged blob.
    pub merged: usize,
    /// The tool marker.
    pub tool: ToolObservation,
    /// RMS distance between the seen markers and their map positions, px: `√(Σ‖cᵢ − mᵢ‖²/n)`
    /// over the `n` seen markers; `None` when none is seen. The markers are static, so this
    /// stays at the centroid noise (≈ 0.03 px) until the camera moves (SPEC §4: a persistent
    /// jump above `VisionParams::move_threshold_px`, 0.3 px). A move larger than the gate
    /// loses the markers instead.
    pub static_residual_px: Option<f64>,
}

/// Associates each frame's blobs with a [`MarkerMap`] and finds the tool marker. Fixed
/// capacity, no heap.
#[derive(Debug, Clone)]
pub struct Tracker {
    map: MarkerMap,
    gate_px: f64,
    states: [MarkerState; MarkerMap::CAPACITY],
    /// Scratch: the nearest path-marker blob of each marker, (blob index, squared distance).
    nearest: [Option<(usize, f64)>; MarkerMap::CAPACITY],
    /// Each marker's offset from its map position, averaged over the frames it was seen in
    /// (the last [`Tracker::CREEP_FRAMES`] of them, exponentially beyond), and how many.
    creep: [(Vector2<f64>, u32); MarkerMap::CAPACITY],
}

impl Tracker {
    /// The default association gate, px.
    pub const DEFAULT_GATE_PX: f64 = 4.0;
    /// The frames a marker's averaged offset ([`Self::creep`]) runs over: one second at 30 Hz
    /// takes the centroid noise (≈ 0.03 px a frame) to ≈ 0.006 px.
    pub const CREEP_FRAMES: u32 = 30;

    /// A tracker for `map`; a blob is associated with a marker when its centroid lies within
    /// `gate_px` of the marker's map position. Every marker starts [`MarkerState::Lost`].
    pub fn new(map: MarkerMap, gate_px: f64) -> Self {
        Self {
            map,
            gate_px,
            states: [MarkerState::Lost; MarkerMap::CAPACITY],
            nearest: [None; MarkerMap::CAPACITY],
            creep: [(Vector2::zeros(), 0); MarkerMap::CAPACITY],
        }
    }

    /// Each marker's offset from its map position averaged over the last
    /// [`Self::CREEP_FRAMES`] frames it was seen in, once it has been seen in that many since
    /// the map was set (or [`Self::reset_creep`]): a move of the camera too small to jump the
    /// residual over the move threshold still shows here, above the centroid noise.
    pub fn creep(&self) -> [Option<Vector2<f64>>; MarkerMap::CAPACITY] {
        let mut out = [None; MarkerMap::CAPACITY];
        for (slot, (mean, frames)) in out.iter_mut().zip(&self.creep).take(self.map.len()) {
            if *frames >= Self::CREEP_FRAMES {
                *slot = Some(*mean);
            }
        }
        out
    }

    /// Forgets the averaged offsets.
    pub fn reset_creep(&mut self) {
        self.creep = [(Vector2::zeros(), 0); MarkerMap::CAPACITY];
    }

    /// The map.
    pub fn map(&self) -> &MarkerMap {
        &self.map
    }

    /// Replaces the map (markers re-measured after a camera move); every marker becomes lost
    /// until the next update.
    pub fn set_map(&mut self, map: MarkerMap) {
        self.map = map;
        self.states = [MarkerState::Lost; MarkerMap::CAPACITY];
        self.reset_creep();
    }

    /// The state of each map marker after the last update, in path order.
    pub fn markers(&self) -> &[MarkerState] {
        &self.states[..self.map.len()]
    }

    /// Associates one frame's blobs (from [`super::Perception::detect`]) with the map.
    ///
    /// Each marker takes the nearest [`BlobClass::PathMarker`] blob within the gate that does
    /// not touch a bright blob; a blob nearest to several markers goes to the closest (ties to
    /// the earlier marker) and the others are not seen. Markers against the static map
    /// positions, not the last frame's: the markers do not move unless the camera does, and the
    /// residual must see that move rather than follow it. Allocation-free.
    pub fn update(&mut self, blobs: &[Blob]) -> FrameReport {
        let n = self.map.len();
        let gate_sq = self.gate_px * self.gate_px;
        let positions = self.map.positions();
        for (nearest, position) in self.nearest.iter_mut().zip(positions) {
            *nearest = blobs
                .iter()
                .enumerate()
                .filter(|(_, b)| b.class == BlobClass::PathMarker && !b.touches_opposite)
                .map(|(k, b)| (k, (b.centroid - position).norm_squared()))
                .filter(|&(_, d)| d <= gate_sq)
                .min_by(|a, b| a.1.total_cmp(&b.1));
        }
        let (mut seen, mut lost, mut merged) = (0, 0, 0);
        let mut residual_sq = 0.0;
        for (i, &position) in positions.iter().enumerate() {
            let claimed = self.nearest[i].filter(|&(blob, d)| {
                !self.nearest[..n].iter().enumerate().any(|(j, other)| {
                    j != i
                        && other.is_some_and(|(b, dj)| b == blob && (dj < d || (dj == d && j < i)))
                })
            });
            self.states[i] = if let Some((blob, d)) = claimed {
                seen += 1;
                residual_sq += d;
                let (mean, frames) = &mut self.creep[i];
                *frames = frames.saturating_add(1);
                *mean += (blobs[blob].centroid - position - *mean)
                    / f64::from((*frames).min(Self::CREEP_FRAMES));
                MarkerState::Seen {
                    centroid: blobs[blob].centroid,
                }
            } else if blobs.iter().any(|b| {
                b.class == BlobClass::Merged
                    && b.polarity == Polarity::Dark
                    && b.bbox.contains(&position, 0.0)
            }) {
                merged += 1;
                MarkerState::Merged
            } else {
                lost += 1;
                MarkerState::Lost
            };
        }
        let mut tools = blobs.iter().filter(|b| b.class == BlobClass::ToolMarker);
        let tool = match (tools.next(), tools.count()) {
            (None, _) => ToolObservation::Lost,
            (Some(blob), 0) => ToolObservation::Seen {
                centroid: blob.centroid,
                touches_opposite: blob.touches_opposite,
            },
            (Some(_), others) => ToolObservation::Ambiguous { count: others + 1 },
        };
        FrameReport {
            seen,
            lost,
            merged,
            tool,
            static_residual_px: (seen > 0).then(|| (residual_sq / seen as f64).sqrt()),
        }
    }
}
