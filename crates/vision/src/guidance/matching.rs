//! Marker matching after a camera move: the best image similarity through pairs of markers.

use super::*;

/// The map re-measured in a frame taken after a camera move (SPEC §4): each marker at the path
/// marker of `blobs` it matches under the best image similarity (see [`match_markers`]), a
/// hidden one carried over by that similarity — SPEC's homography restricted to a turn, scale
/// and shift, exact for a turn about the optical axis. `None` unless at least half the markers
/// (and two) are matched.
pub(super) fn remeasured(map: &MarkerMap, blobs: &[Blob]) -> Option<MarkerMap> {
    let old = map.positions();
    let (matched, similarity) = match_clean_markers(old, blobs);
    let found = matched.iter().flatten().count();
    let similarity = similarity.filter(|_| found >= 2 && found * 2 >= old.len())?;
    let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
    for ((slot, p), found) in positions.iter_mut().zip(old).zip(&matched) {
        *slot = found.unwrap_or_else(|| similarity.apply(p));
    }
    MarkerMap::from_positions(&positions[..old.len()]).ok()
}

/// [`match_markers`] of the map positions `old` against the clean path-marker blobs of a frame
/// (none touching a bright blob, whose centroid would be pulled), at 3 px.
pub(super) fn match_clean_markers(
    old: &[Vector2<f64>],
    blobs: &[Blob],
) -> (
    [Option<Vector2<f64>>; MarkerMap::CAPACITY],
    Option<Similarity>,
) {
    let mut fresh = [Vector2::zeros(); 2 * MarkerMap::CAPACITY];
    let mut m = 0;
    for blob in blobs
        .iter()
        .filter(|b| b.class == BlobClass::PathMarker && !b.touches_opposite)
    {
        if let Some(slot) = fresh.get_mut(m) {
            *slot = blob.centroid;
            m += 1;
        }
    }
    match_markers(old, &fresh[..m], 3.0)
}

/// The map's markers re-chained by nearest neighbour from `first`.
pub(super) fn reorder_from(
    map: &MarkerMap,
    first: Vector2<f64>,
) -> Result<MarkerMap, PerceptionError> {
    let mut remaining = [Vector2::zeros(); MarkerMap::CAPACITY];
    let n = map.len();
    remaining[..n].copy_from_slice(map.positions());
    let mut from = first;
    for k in 0..n {
        let nearest = (k..n)
            .min_by(|&a, &b| {
                (remaining[a] - from)
                    .norm_squared()
                    .total_cmp(&(remaining[b] - from).norm_squared())
            })
            .unwrap_or(k);
        remaining.swap(k, nearest);
        from = remaining[k];
    }
    MarkerMap::from_positions(&remaining[..n])
}

/// For each old marker, its match among `fresh` (a new frame's markers) under the similarity
/// transform, through some pair of consecutive old markers and some pair of fresh ones, that
/// brings the most old markers within `tolerance` px of a fresh one. A camera turned about its
/// optical axis moves the image by exactly such a transform.
pub(super) fn match_markers(
    old: &[Vector2<f64>],
    fresh: &[Vector2<f64>],
    tolerance: f64,
) -> (
    [Option<Vector2<f64>>; MarkerMap::CAPACITY],
    Option<Similarity>,
) {
    let mut best: Option<(usize, f64, Similarity)> = None;
    let nearest = |p: &Vector2<f64>| {
        fresh
            .iter()
            .map(|q| (q - p).norm())
            .fold(f64::INFINITY, f64::min)
    };
    for pair in old.windows(2) {
        for (a, qa) in fresh.iter().enumerate() {
            for (b, qb) in fresh.iter().enumerate() {
                if a == b {
                    continue;
                }
                let Some(t) = Similarity::through(&pair[0], &pair[1], qa, qb) else {
                    continue;
                };
                let (mut inliers, mut residual) = (0, 0.0);
                for p in old {
                    let d = nearest(&t.apply(p));
                    if d < tolerance {
                        inliers += 1;
                        residual += d;
                    }
                }
                if best.is_none_or(|(i, r, _)| inliers > i || (inliers == i && residual < r)) {
                    best = Some((inliers, residual, t));
                }
            }
        }
    }
    let mut out = [None; MarkerMap::CAPACITY];
    if let Some((_, _, t)) = best {
        for (slot, p) in out.iter_mut().zip(old) {
            let predicted = t.apply(p);
            *slot = fresh
                .iter()
                .copied()
                .filter(|q| (q - predicted).norm() < tolerance)
                .min_by(|x, y| (x - predicted).norm().total_cmp(&(y - predicted).norm()));
        }
    }
    (out, best.map(|(_, _, t)| t))
}

/// `q = s R p + t` in the image.
#[derive(Debug, Clone, Copy)]
pub(super) struct Similarity {
    a: f64,
    b: f64,
    t: Vector2<f64>,
}

impl Similarity {
    /// The similarity taking `p1 → q1`, `p2 → q2` (complex ratio); `None` for coincident points.
    fn through(
        p1: &Vector2<f64>,
        p2: &Vector2<f64>,
        q1: &Vector2<f64>,
        q2: &Vector2<f64>,
    ) -> Option<Self> {
        let dp = p2 - p1;
        let dq = q2 - q1;
        let d2 = dp.norm_squared();
        if d2 < 1e-9 {
            return None;
        }
        // (a + ib) = dq / dp as complex numbers.
        let a = (dq.x * dp.x + dq.y * dp.y) / d2;
        let b = (dq.y * dp.x - dq.x * dp.y) / d2;
        let scale = a.hypot(b);
        if !(0.8..1.25).contains(&scale) {
            return None;
        }
        let t = q1 - Vector2::new(a * p1.x - b * p1.y, b * p1.x + a * p1.y);
        Some(Self { a, b, t })
    }

    fn apply(&self, p: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(self.a * p.x - self.b * p.y, self.b * p.x + self.a * p.y) + self.t
    }
}
