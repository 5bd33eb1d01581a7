//! The path markers' image positions in path order, measured once from an image taken before
//! the arm covers them (SPEC §4, Path).

use nalgebra::Vector2;

use super::{Blob, BlobClass, PerceptionError};

/// Path markers' image positions in visiting order, px. Fixed capacity
/// ([`MarkerMap::CAPACITY`]), no heap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerMap {
    positions: [Vector2<f64>; MarkerMap::CAPACITY],
    len: usize,
}

impl MarkerMap {
    /// The most markers a map holds.
    pub const CAPACITY: usize = 32;
    /// The fewest markers that make a path.
    pub const MIN_MARKERS: usize = 2;

    /// The map of the [`BlobClass::PathMarker`] blobs of a first image, in path order.
    ///
    /// Order: the marker nearest `start` (the tool's image at the start, from the caller) comes
    /// first; each next one is the unvisited marker nearest the last one (nearest-neighbour
    /// chaining). This recovers the path when consecutive markers are closer to each other
    /// than to any non-adjacent marker, which holds for the evenly spaced paths of SPEC §5
    /// (turns ≤ 20°); a path that folds back within one marker spacing of itself needs
    /// [`MarkerMap::from_positions`] with an order from elsewhere.
    pub fn from_blobs(blobs: &[Blob], start: Vector2<f64>) -> Result<Self, PerceptionError> {
        let mut unordered = [Vector2::zeros(); Self::CAPACITY];
        let mut found = 0;
        for blob in blobs.iter().filter(|b| b.class == BlobClass::PathMarker) {
            if let Some(slot) = unordered.get_mut(found) {
                *slot = blob.centroid;
            }
            found += 1;
        }
        Self::check_count(found)?;
        let remaining = &mut unordered[..found];
        let mut map = Self::empty();
        let mut from = start;
        for k in 0..found {
            // `remaining[k..]` are the unvisited markers; move the nearest to slot k.
            let nearest = (k..found)
                .min_by(|&a, &b| {
                    (remaining[a] - from)
                        .norm_squared()
                        .total_cmp(&(remaining[b] - from).norm_squared())
                })
                .unwrap_or(k);
            remaining.swap(k, nearest);
            from = remaining[k];
            map.positions[k] = from;
        }
        map.len = found;
        Ok(map)
    }

    /// A map of positions already in path order (e.g. re-measured after a camera move).
    pub fn from_positions(positions: &[Vector2<f64>]) -> Result<Self, PerceptionError> {
        Self::check_count(positions.len())?;
        let mut map = Self::empty();
        map.positions[..positions.len()].copy_from_slice(positions);
        map.len = positions.len();
        Ok(map)
    }

    /// The markers' positions in path order, px.
    pub fn positions(&self) -> &[Vector2<f64>] {
        &self.positions[..self.len]
    }

    /// The number of markers (≥ 2).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Always `false`: a map has at least [`MarkerMap::MIN_MARKERS`] markers.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn empty() -> Self {
        Self {
            positions: [Vector2::zeros(); Self::CAPACITY],
            len: 0,
        }
    }

    fn check_count(found: usize) -> Result<(), PerceptionError> {
        if found < Self::MIN_MARKERS {
            Err(PerceptionError::TooFewMarkers {
                found,
                required: Self::MIN_MARKERS,
            })
        } else if found > Self::CAPACITY {
            Err(PerceptionError::TooManyMarkers {
                found,
                limit: Self::CAPACITY,
            })
        } else {
            Ok(())
        }
    }
}
