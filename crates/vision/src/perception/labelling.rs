//! Connected components with 8-connectivity: the classical two-pass labelling (Rosenfeld &
//! Pfaltz 1966) with a union–find equivalence array, in arrays allocated once.
//!
//! Pixels carry a class (0: background, 1: dark, 2: bright, from a per-frame lookup table of
//! grey levels); two pixels are connected when they are 8-neighbours of the same nonzero class,
//! so both masks are labelled in one raster scan.
//!
//! Pass 1 gives each foreground pixel a provisional label from its already-visited neighbours
//! (W, NW, N, NE — the decision tree of Wu, Otoo & Suzuki 2009: an N neighbour of the same class
//! is adjacent to the other three, so it alone decides) and records equivalences in `parent`.
//! A union always makes the smaller label the root, so `parent[l] ≤ l`; one increasing sweep then
//! turns `parent` into provisional → final label. Pass 2 rewrites the label image.
//!
//! A pixel starts at most one provisional label, so `width·height + 1` entries of `parent` can
//! never overflow: the labeller has no failure mode other than more components than the caller's
//! limit.

/// Preallocated union–find for one image size.
#[derive(Debug, Clone)]
pub(super) struct Labeller {
    width: usize,
    height: usize,
    /// Provisional label → parent label (`≤` itself; 0 unused); after resolution → final label.
    parent: Vec<u32>,
    /// Per row of the last image: whether it may hold a label (a skipped row holds none).
    row_has_label: Vec<bool>,
}

impl Labeller {
    /// Allocates the equivalence array for `width × height` images; the caller guarantees
    /// `width·height < u32::MAX`.
    pub(super) fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            parent: vec![0; width * height + 1],
            row_has_label: vec![true; height],
        }
    }

    /// Per row of the last labelled image: whether it may hold a label (`false`: all 0).
    pub(super) fn rows_with_labels(&self) -> &[bool] {
        &self.row_has_label
    }

    /// Labels the 8-connected components of equal nonzero `class[pixel]` into `labels`
    /// (row-major, 0 for background, components numbered 1..=n in raster order of their first
    /// pixel) and returns `n`, or `None` if `n > limit` (then `labels` holds no final labels).
    /// `pixels` and `labels` must both have `width·height` entries.
    pub(super) fn label(
        &mut self,
        pixels: &[u8],
        class: &[u8; 256],
        labels: &mut [u32],
        limit: usize,
    ) -> Option<usize> {
        let (w, h) = (self.width, self.height);
        let n = w * h;
        if pixels.len() != n || labels.len() != n {
            return None;
        }
        let parent = &mut self.parent;
        // The background levels, when they form one interval (thresholds around a level): a
        // row with every pixel inside it has no foreground, is all 0, and is skipped by a test
        // that vectorises — the same labels as the pixel-by-pixel scan gives it.
        let background = background_interval(class);
        let mut next = 0u32;
        for y in 0..h {
            let row = y * w..(y + 1) * w;
            if let Some((lo, hi)) = background {
                // Every pixel of the row in the background levels? (One max reduction.)
                if all_within(&pixels[row.clone()], lo, hi) {
                    labels[row].fill(0);
                    self.row_has_label[y] = false;
                    continue;
                }
            }
            self.row_has_label[y] = true;
            // Within the row, runs of background pixels are skipped the same way, a chunk at
            // a time (a neighbour test reads the pixels, not the labels, so a skipped chunk
            // changes nothing for the next pixel).
            let chunk = if background.is_some() { CHUNK } else { w };
            for start in (0..w).step_by(chunk) {
                let end = (start + chunk).min(w);
                if let Some((lo, hi)) = background {
                    if all_within(&pixels[y * w + start..y * w + end], lo, hi) {
                        labels[y * w + start..y * w + end].fill(0);
                        continue;
                    }
                }
                let run = Run {
                    pixels,
                    class,
                    w,
                    y,
                };
                label_run(&run, start..end, labels, parent, &mut next);
            }
        }
        let count = resolve(parent, next);
        if count as usize > limit {
            return None;
        }
        for (row, _) in labels
            .chunks_exact_mut(w)
            .zip(&self.row_has_label)
            .filter(|(_, has)| **has)
        {
            for label in row.iter_mut().filter(|l| **l != 0) {
                *label = parent[*label as usize];
            }
        }
        Some(count as usize)
    }
}

/// A row of the image being labelled.
struct Run<'a> {
    pixels: &'a [u8],
    class: &'a [u8; 256],
    w: usize,
    y: usize,
}

/// Labels the pixels `xs` of row `run.y`: background 0, the rest provisionally from their
/// neighbours ([`provisional`]).
#[inline(always)]
fn label_run(
    run: &Run,
    xs: std::ops::Range<usize>,
    labels: &mut [u32],
    parent: &mut [u32],
    next: &mut u32,
) {
    let (pixels, class, w, y) = (run.pixels, run.class, run.w, run.y);
    let same = |i: usize, c: u8| class[usize::from(pixels[i])] == c;
    for x in xs {
        let i = y * w + x;
        let c = class[usize::from(pixels[i])];
        if c == 0 {
            labels[i] = 0;
            continue;
        }
        let west = x > 0 && same(i - 1, c);
        let near = if y > 0 {
            let up = i - w;
            Neighbours {
                west,
                north_west: x > 0 && same(up - 1, c),
                north: same(up, c),
                north_east: x + 1 < w && same(up + 1, c),
            }
        } else {
            Neighbours {
                west,
                north_west: false,
                north: false,
                north_east: false,
            }
        };
        labels[i] = provisional(labels, parent, next, i, w, near);
    }
}

/// Which of a pixel's already scanned neighbours share its class.
#[derive(Debug, Clone, Copy)]
struct Neighbours {
    west: bool,
    north_west: bool,
    north: bool,
    north_east: bool,
}

/// The provisional label of pixel `i` (row width `w`) from its neighbours of the same class:
/// the north one's, or the north-east one's joined with the west or north-west one's, or
/// either of those, or a new label `next + 1` (then `next` is it).
#[inline(always)]
fn provisional(
    labels: &[u32],
    parent: &mut [u32],
    next: &mut u32,
    i: usize,
    w: usize,
    near: Neighbours,
) -> u32 {
    if near.north {
        labels[i - w]
    } else if near.north_east {
        let ne = labels[i - w + 1];
        if near.west {
            union(parent, ne, labels[i - 1])
        } else if near.north_west {
            union(parent, ne, labels[i - w - 1])
        } else {
            ne
        }
    } else if near.north_west {
        labels[i - w - 1]
    } else if near.west {
        labels[i - 1]
    } else {
        *next += 1;
        parent[*next as usize] = *next;
        *next
    }
}

/// Numbers the roots of labels `1..=next` 1, 2, … in increasing order, each label's entry
/// becoming its component's number (a non-root's parent is smaller, hence resolved first);
/// returns the number of components.
fn resolve(parent: &mut [u32], next: u32) -> u32 {
    let mut count = 0u32;
    for l in 1..=next as usize {
        let p = parent[l];
        parent[l] = if p as usize == l {
            count += 1;
            count
        } else {
            parent[p as usize]
        };
    }
    count
}

/// Pixels a label row is tested in for a run of background to skip.
const CHUNK: usize = 32;

/// Whether every one of `pixels` lies in `lo..=hi` (`lo ≤ hi`): the largest `p − lo`, wrapping
/// (a pixel below `lo` wraps past `hi − lo`), is at most `hi − lo` — one max reduction, no
/// early exit, which vectorises.
fn all_within(pixels: &[u8], lo: u8, hi: u8) -> bool {
    let width = hi.wrapping_sub(lo);
    pixels.iter().fold(0u8, |m, &p| m.max(p.wrapping_sub(lo))) <= width
}

/// `(lo, hi)` when the levels of class 0 are exactly `lo..=hi`.
fn background_interval(class: &[u8; 256]) -> Option<(u8, u8)> {
    let lo = class.iter().position(|&c| c == 0)?;
    let hi = class.iter().rposition(|&c| c == 0)?;
    class[lo..=hi]
        .iter()
        .all(|&c| c == 0)
        .then_some((lo as u8, hi as u8))
}

/// The root of `a`, halving the path on the way (every parent stays `≤` its child).
fn find(parent: &mut [u32], mut a: u32) -> u32 {
    while parent[a as usize] != a {
        let grandparent = parent[parent[a as usize] as usize];
        parent[a as usize] = grandparent;
        a = grandparent;
    }
    a
}

/// Joins the sets of `a` and `b` under the smaller root and returns that root.
fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let (ra, rb) = (find(parent, a), find(parent, b));
    let (low, high) = if ra < rb { (ra, rb) } else { (rb, ra) };
    parent[high as usize] = low;
    low
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lut() -> [u8; 256] {
        let mut class = [0u8; 256];
        class[1] = 1;
        class[2] = 2;
        class
    }

    #[test]
    fn all_within_agrees_with_testing_each_pixel() {
        for n in 0..70usize {
            let pixels: Vec<u8> = (0..n).map(|i| (i * 37 % 251) as u8).collect();
            for (lo, hi) in [
                (0u8, 255u8),
                (10, 200),
                (100, 150),
                (0, 0),
                (255, 255),
                (37, 37),
            ] {
                let expected = pixels.iter().all(|p| (lo..=hi).contains(p));
                assert_eq!(
                    all_within(&pixels, lo, hi),
                    expected,
                    "{n} pixels, {lo}..={hi}"
                );
            }
        }
    }

    #[test]
    fn a_u_shape_joins_through_a_later_union() {
        // The two arms get different provisional labels and meet on the last row.
        #[rustfmt::skip]
        let pixels = [
            1, 0, 1,
            1, 0, 1,
            1, 1, 1,
        ];
        let mut labeller = Labeller::new(3, 3);
        let mut labels = [0u32; 9];
        assert_eq!(labeller.label(&pixels, &lut(), &mut labels, 8), Some(1));
        assert!(labels
            .iter()
            .zip(pixels)
            .all(|(&l, p)| (l == 1) == (p == 1)));
    }

    #[test]
    fn diagonal_neighbours_connect_only_within_a_class() {
        // A dark diagonal and a bright anti-diagonal cross without joining.
        #[rustfmt::skip]
        let pixels = [
            1, 0, 2,
            0, 1, 0,
            2, 0, 1,
        ];
        let mut labeller = Labeller::new(3, 3);
        let mut labels = [0u32; 9];
        assert_eq!(labeller.label(&pixels, &lut(), &mut labels, 8), Some(3));
        assert_eq!((labels[0], labels[4], labels[8]), (1, 1, 1));
        assert_ne!(labels[2], labels[6]);
    }

    #[test]
    fn more_components_than_the_limit_is_reported() {
        let pixels = [1, 0, 1, 0, 1];
        let mut labeller = Labeller::new(5, 1);
        let mut labels = [0u32; 5];
        assert_eq!(labeller.label(&pixels, &lut(), &mut labels, 2), None);
        assert_eq!(labeller.label(&pixels, &lut(), &mut labels, 3), Some(3));
    }

    #[test]
    fn skipping_background_rows_and_chunks_labels_as_the_pixel_by_pixel_scan_does() {
        // A mid-grey frame with dark and bright patches (levels 1..=255 only); thresholds give
        // one background interval (the fast path); the same table with level 0 also background
        // breaks the interval (the pixel-by-pixel path) without changing any pixel's class.
        // 100 columns: three whole chunks and a short one, with patches across their edges.
        let (w, h) = (100, 48);
        let mut pixels = vec![150u8; w * h];
        let mut state = 12345u64;
        let mut rand = |n: usize| {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 33) as usize % n
        };
        for k in 0..30 {
            let (x, y, dx, dy) = if k < 3 {
                (30 + k, 5 + 12 * k, 4, 3)
            } else {
                (rand(w - 4), rand(h - 4), 1 + rand(4), 1 + rand(4))
            };
            let level = if rand(2) == 0 {
                1 + rand(60)
            } else {
                220 + rand(36)
            } as u8;
            for yy in y..y + dy {
                for xx in x..x + dx {
                    pixels[yy * w + xx] = level;
                }
            }
        }
        let mut interval = [0u8; 256];
        for (level, c) in interval.iter_mut().enumerate() {
            *c = if level < 100 {
                1
            } else if level > 200 {
                2
            } else {
                0
            };
        }
        let mut broken = interval;
        broken[0] = 0;
        assert!(background_interval(&interval).is_some());
        assert!(background_interval(&broken).is_none());
        let mut labeller = Labeller::new(w, h);
        let (mut fast, mut slow) = (vec![7u32; w * h], vec![7u32; w * h]);
        let n_fast = labeller.label(&pixels, &interval, &mut fast, 100);
        let n_slow = labeller.label(&pixels, &broken, &mut slow, 100);
        assert!(n_fast.is_some_and(|n| n > 3), "{n_fast:?}");
        assert_eq!(n_fast, n_slow);
        assert_eq!(fast, slow);
    }
}
