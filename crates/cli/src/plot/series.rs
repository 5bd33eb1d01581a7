//! The series of both figures before drawing: split into runs of finite points (a gap breaks
//! the line), decimated to a point budget, and their axis ranges.

/// Series longer than this are decimated before drawing.
pub(super) const MAX_POINTS: usize = 5000;

/// Splits the samples `(t[i], v[i])` into runs of finite points; a non-finite time or value
/// ends a run, so the line is broken there rather than drawn across the gap.
pub(super) fn finite_runs(t: &[f64], v: &[f64]) -> Vec<Vec<(f64, f64)>> {
    let mut runs = vec![];
    let mut run = vec![];
    for (&t, &v) in t.iter().zip(v) {
        if t.is_finite() && v.is_finite() && t.abs() <= 1e7 && v.abs() <= 1e9 {
            run.push((t, v));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// No workcell point is further than this from the base (m); beyond it a point is treated as
/// missing, so that a diverged or absurd value cannot stretch the axes without bound (plotters'
/// tick search does not end on an infinite range).
const PLOT_EXTENT_M: f64 = 100.0;

/// Splits 3-D points in m into runs of finite points in mm; a point that is not finite or lies
/// beyond [`PLOT_EXTENT_M`] ends a run.
pub(super) fn point_runs(points: &[[f64; 3]]) -> Vec<Vec<[f64; 3]>> {
    let mut runs = vec![];
    let mut run = vec![];
    for p in points {
        if p.iter().all(|c| c.is_finite() && c.abs() <= PLOT_EXTENT_M) {
            run.push(p.map(|c| 1e3 * c));
        } else if !run.is_empty() {
            runs.push(std::mem::take(&mut run));
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// Thins runs to about [`MAX_POINTS`] in all, keeping the lowest and the highest sample of
/// each bucket (in time order), so a one-sample spike still reaches its peak on the plot.
pub(super) fn decimate_min_max(runs: Vec<Vec<(f64, f64)>>) -> Vec<Vec<(f64, f64)>> {
    let total: usize = runs.iter().map(Vec::len).sum();
    if total <= MAX_POINTS {
        return runs;
    }
    let bucket = total.div_ceil(MAX_POINTS / 2);
    runs.into_iter()
        .map(|run| {
            let mut kept = Vec::with_capacity(2 * run.len() / bucket + 2);
            for chunk in run.chunks(bucket) {
                let (mut i_min, mut i_max) = (0, 0);
                for (i, p) in chunk.iter().enumerate() {
                    if p.1 < chunk[i_min].1 {
                        i_min = i;
                    }
                    if p.1 > chunk[i_max].1 {
                        i_max = i;
                    }
                }
                kept.push(chunk[i_min.min(i_max)]);
                if i_min != i_max {
                    kept.push(chunk[i_min.max(i_max)]);
                }
            }
            kept
        })
        .collect()
}

/// Thins runs of 3-D points to about [`MAX_POINTS`] in all by keeping every k-th point and
/// each run's last point.
pub(super) fn decimate_stride(runs: Vec<Vec<[f64; 3]>>) -> Vec<Vec<[f64; 3]>> {
    let total: usize = runs.iter().map(Vec::len).sum();
    if total <= MAX_POINTS {
        return runs;
    }
    let stride = total.div_ceil(MAX_POINTS);
    runs.into_iter()
        .map(|run| {
            let last = run.len() - 1;
            run.into_iter()
                .enumerate()
                .filter(|&(i, _)| i % stride == 0 || i == last)
                .map(|(_, p)| p)
                .collect()
        })
        .collect()
}

/// Drops the points of each run closer than `step` to the last point kept; keeps the ends.
pub(super) fn thin_to_spacing(runs: Vec<Vec<[f64; 3]>>, step: f64) -> Vec<Vec<[f64; 3]>> {
    let distance = |a: &[f64; 3], b: &[f64; 3]| {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    };
    runs.into_iter()
        .map(|run| {
            let mut kept: Vec<[f64; 3]> = Vec::with_capacity(run.len());
            for (i, p) in run.iter().enumerate() {
                let far = kept.last().is_none_or(|last| distance(last, p) >= step);
                if far || i + 1 == run.len() {
                    kept.push(*p);
                }
            }
            kept
        })
        .collect()
}

/// Smallest and largest value, or `None` for no values.
fn bounds(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    values.fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// The values' range widened by `pad` × its span on each side; never empty.
pub(super) fn padded_range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    match bounds(values) {
        None => (0.0, 1.0),
        Some((lo, hi)) if hi - lo <= 1e-9 * hi.abs().max(1.0) => (lo - 0.5, hi + 0.5),
        Some((lo, hi)) => (lo - pad * (hi - lo), hi + pad * (hi - lo)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_a_one_sample_spike_and_the_point_budget() {
        let t: Vec<f64> = (0..30_000).map(|i| f64::from(i) * 1e-3).collect();
        let mut v = vec![2.942; t.len()];
        v[12_345] = 9.0;
        v[20_000] = -1.0;
        let runs = decimate_min_max(finite_runs(&t, &v));
        let kept: Vec<(f64, f64)> = runs.into_iter().flatten().collect();
        assert!(kept.len() <= MAX_POINTS, "{} points kept", kept.len());
        assert!(kept.contains(&(t[12_345], 9.0)));
        assert!(kept.contains(&(t[20_000], -1.0)));
        assert!(kept.windows(2).all(|w| w[0].0 < w[1].0), "time order lost");
    }

    #[test]
    fn non_finite_samples_break_the_line() {
        let runs = finite_runs(
            &[0.0, 1.0, 2.0, 3.0, f64::NAN, 5.0],
            &[1.0, f64::NAN, 1.0, 1.0, 1.0, 1.0],
        );
        assert_eq!(
            runs,
            vec![
                vec![(0.0, 1.0)],
                vec![(2.0, 1.0), (3.0, 1.0)],
                vec![(5.0, 1.0)]
            ]
        );
    }
}
