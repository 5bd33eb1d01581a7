//! A camera knocked round its optical centre (SPEC §7's envelope: up to ±15° about the optical
//! axis or the vertical, at any time). A pure turn `R_Δ` of the camera moves every image point
//! by the same rotation of its ray, `r' = R_Δ r`, whatever the point's depth: the markers' old
//! and new images give the turn (Wahba's problem, solved by the SVD), and the estimate turns with
//! it, `R̂' = R_Δ R̂`, `Ŝ' = R_Δ Ŝ` (the optical centre stays put), at once and with the tool
//! going on. A move that is not such a turn (the camera shifted too) leaves a residual, and the
//! full recovery of SPEC §4 follows as before. That recovery re-estimates from the markers
//! back-projected onto the tangent plane and the tool's turns about its tip, nearly one plane
//! seen from 2 m: with the camera tilted under 5° its R̂ was 0.19° off at the median, 42 of 94
//! draws past SPEC §7's 0.2°.

use nalgebra::{Matrix3, Vector2, Vector3};

use super::super::camera::{CameraIntrinsics, CameraPose};
use super::super::perception::MarkerMap;

/// The largest RMS residual of the turn's fit, px, at which the move is taken for a turn. The
/// markers' centroids shift by a few hundredths of a pixel as a turn moves them across pixels
/// (0.036 px at the median over the envelope's 349 turns, 0.05 at the 90th percentile), and the
/// turn is then good to about that over the markers' 40 px from the centre: at 0.097 px a 10°
/// turn read as 10.096°, and the path after it was off by 0.44 mm RMS. Above this the full
/// recovery re-estimates. A shift of the camera by 1 mm moves the markers, 2 m away, by
/// 0.024 px more at one depth than at another 0.1 m off — too little to show, but it then
/// moves the path's image and the tool's alike.
pub const TURN_RESIDUAL_PX: f64 = 0.06;
/// How far the tool marker's image may be from where the turned estimate puts it, px. The
/// markers lie nearly in one plane, 2 m away, and a shift of the camera moves them as a turn
/// would; the tool marker, 0.1 m nearer, moves 0.39 px more per 20 mm of shift (a 20 mm
/// shift taken for a turn left R̂ 0.58° off). The estimate itself predicts the tool marker to
/// ≈ 0.05 px.
pub const TURN_TOOL_RESIDUAL_PX: f64 = 0.15;
/// The frames a move confirmed while the tool's image is not clean (hidden, or touching a
/// marker) waits for a clean one to tell a turn from a shift: one second at 30 Hz. Taken at
/// once for a shift, a knock of 6.9° during the on-surface pass voided its points, and the
/// recovery's estimate from one nearly flat plane left R̂ 0.225° off.
pub const TURN_TOOL_WAIT_FRAMES: usize = 30;
/// How far a marker seen after a turn may lie from where the turn takes its old image and
/// still be mapped where it is seen, px (twice [`TURN_RESIDUAL_PX`], four times a centroid's
/// noise). One further off is biased — the stylus passing beside it pulled a marker 0.48 px,
/// and [`fit_turn`] left it out — and is mapped where the turn takes it: kept where it was
/// seen, it put the path's image 1.0–1.4 mm off at that marker for the rest of the run.
pub const TURN_SEEN_PX: f64 = 2.0 * TURN_RESIDUAL_PX;
/// The fewest matched markers a turn is fitted from.
pub const TURN_MIN_MARKERS: usize = 4;

/// The unit ray, camera frame, through `pixel`.
fn ray(k: &CameraIntrinsics, pixel: &Vector2<f64>) -> Vector3<f64> {
    let x = k.pixel_to_normalised(pixel);
    Vector3::new(x.x, x.y, 1.0).normalize()
}

/// The pixel a camera-frame direction `d` images at (`None` behind the camera).
fn pixel_of(k: &CameraIntrinsics, d: &Vector3<f64>) -> Option<Vector2<f64>> {
    (d.z > 1e-9).then(|| k.image_plane_to_pixel(&(Vector2::new(d.x, d.y) * (k.focal_m / d.z))))
}

/// The turn `R_Δ` (camera frame) that best takes the rays through `old[i]` to those through
/// `new[i]` where a marker is matched — `max Σ r'ᵢ·R rᵢ` (Wahba), `R = U diag(1, 1, det) Vᵀ` from
/// the SVD of `Σ r'ᵢ rᵢᵀ` — and its RMS reprojection residual, px. `None` with fewer than
/// [`TURN_MIN_MARKERS`] matches or a degenerate fit.
fn fit_once(
    k: &CameraIntrinsics,
    old: &[Vector2<f64>],
    new: &[Option<Vector2<f64>>],
) -> Option<(Matrix3<f64>, f64, usize)> {
    let pairs = || {
        old.iter()
            .zip(new)
            .enumerate()
            .filter_map(|(i, (o, n))| n.map(|n| (i, *o, n)))
    };
    if pairs().count() < TURN_MIN_MARKERS {
        return None;
    }
    let b: Matrix3<f64> = pairs()
        .map(|(_, o, n)| ray(k, &n) * ray(k, &o).transpose())
        .sum();
    let svd = b.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    let det = (u * v_t).determinant().signum();
    let turn = u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, det)) * v_t;
    let (mut sum, mut count, mut worst) = (0.0, 0.0, (0.0, 0));
    for (i, o, n) in pairs() {
        let e = (pixel_of(k, &(turn * ray(k, &o)))? - n).norm_squared();
        sum += e;
        count += 1.0;
        if e > worst.0 {
            worst = (e, i);
        }
    }
    let rms = (sum / count).sqrt();
    rms.is_finite().then_some((turn, rms, worst.1))
}

/// [`fit_once`], and again without the worst-fitting marker while the residual is above
/// [`TURN_RESIDUAL_PX`] (twice at most, never below [`TURN_MIN_MARKERS`]): a marker the
/// tool half covers has its centroid pulled by a pixel.
pub(super) fn fit_turn(
    k: &CameraIntrinsics,
    old: &[Vector2<f64>],
    new: &[Option<Vector2<f64>>],
) -> Option<(Matrix3<f64>, f64)> {
    let mut kept = [None; MarkerMap::CAPACITY];
    let n = new.len().min(kept.len());
    kept[..n].copy_from_slice(&new[..n]);
    let mut fit = fit_once(k, old, &kept[..n])?;
    for _ in 0..2 {
        if fit.1 <= TURN_RESIDUAL_PX {
            break;
        }
        kept[fit.2] = None;
        match fit_once(k, old, &kept[..n]) {
            Some(better) => fit = better,
            None => break,
        }
    }
    Some((fit.0, fit.1))
}

/// The pose turned by `R_Δ` about the optical centre: `R̂' = R_Δ R̂`, `Ŝ' = R_Δ Ŝ`.
pub(super) fn turned(pose: &CameraPose, turn: &Matrix3<f64>) -> CameraPose {
    CameraPose {
        rotation: turn * pose.rotation,
        translation: turn * pose.translation,
    }
}

/// Where the marker imaged at `old` is after the turn (for a marker hidden in the new frame).
pub(super) fn turned_pixel(
    k: &CameraIntrinsics,
    turn: &Matrix3<f64>,
    old: &Vector2<f64>,
) -> Option<Vector2<f64>> {
    pixel_of(k, &(turn * ray(k, old)))
}

/// The map after the turn `R_Δ`: each marker where it is seen (`new`) if that is within
/// [`TURN_SEEN_PX`] of where the turn takes its `old` image, else (hidden, or its centroid
/// pulled) where the turn takes it. `None` if an image turns behind the camera.
pub(super) fn turned_map(
    k: &CameraIntrinsics,
    turn: &Matrix3<f64>,
    old: &[Vector2<f64>],
    new: &[Option<Vector2<f64>>],
) -> Option<[Vector2<f64>; MarkerMap::CAPACITY]> {
    let mut positions = [Vector2::zeros(); MarkerMap::CAPACITY];
    for ((slot, o), seen) in positions.iter_mut().zip(old).zip(new) {
        let predicted = turned_pixel(k, turn, o)?;
        *slot = match seen {
            Some(p) if (p - predicted).norm() <= TURN_SEEN_PX => *p,
            _ => predicted,
        };
    }
    Some(positions)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Rotation3, Unit};

    fn markers() -> Vec<Vector3<f64>> {
        (0..9)
            .map(|i| {
                let s = i as f64 / 8.0;
                Vector3::new(
                    0.52 + 0.16 * s,
                    -0.10 + 0.22 * s,
                    0.2 + 0.02 * (3.0 * s).sin(),
                )
            })
            .collect()
    }

    fn camera(tilt_deg: f64) -> CameraPose {
        // Looking down from 2 m, tilted about x.
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let tilt = *Rotation3::from_axis_angle(&Vector3::x_axis(), tilt_deg.to_radians()).matrix();
        let rotation = tilt * down;
        let centre = Vector3::new(0.6, 0.0, 2.2);
        CameraPose {
            rotation,
            translation: -(rotation * centre),
        }
    }

    #[test]
    fn a_turn_about_the_optical_centre_is_recovered_from_the_markers_alone() {
        let k = CameraIntrinsics::default();
        for (tilt, axis, deg) in [
            (0.0, Vector3::z(), 1.0),
            (2.0, Vector3::z(), -14.0),
            (15.0, Vector3::new(0.1, 0.3, 1.0), 8.0),
            (5.0, Vector3::new(1.0, 0.0, 0.2), 0.3),
        ] {
            let old_pose = camera(tilt);
            let knock =
                *Rotation3::from_axis_angle(&Unit::new_normalize(axis), f64::to_radians(deg))
                    .matrix();
            let new_pose = turned(&old_pose, &knock);
            let old: Vec<_> = markers()
                .iter()
                .map(|p| old_pose.project(&k, p).unwrap())
                .collect();
            let mut new: Vec<_> = markers().iter().map(|p| new_pose.project(&k, p)).collect();
            // One marker hidden by the tool.
            new[4] = None;
            let (turn, rms) = fit_turn(&k, &old, &new).unwrap();
            assert!(rms < 1e-9, "{rms}");
            let error = (turn - knock).norm();
            assert!(error < 1e-9, "tilt {tilt}, {deg}°: {error}");
            // The hidden marker's image predicted by the turn.
            let hidden = turned_pixel(&k, &turn, &old[4]).unwrap();
            let truth = new_pose.project(&k, &markers()[4]).unwrap();
            assert!((hidden - truth).norm() < 1e-9);
        }
    }

    #[test]
    fn a_camera_that_shifted_leaves_a_residual_and_too_few_markers_give_none() {
        let k = CameraIntrinsics::default();
        let pose = camera(10.0);
        // The camera shifted 50 mm sideways and turned 3°: nearer markers move more.
        let knock = *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.05).matrix();
        let mut moved = turned(&pose, &knock);
        moved.translation += Vector3::new(0.05, 0.0, 0.0);
        let points = [
            Vector3::new(0.5, -0.1, 0.0),
            Vector3::new(0.7, 0.1, 0.0),
            Vector3::new(0.5, 0.1, 0.5),
            Vector3::new(0.7, -0.1, 0.5),
            Vector3::new(0.6, 0.0, 0.25),
        ];
        let old: Vec<_> = points
            .iter()
            .map(|p| pose.project(&k, p).unwrap())
            .collect();
        let new: Vec<_> = points.iter().map(|p| moved.project(&k, p)).collect();
        let (_, rms) = fit_turn(&k, &old, &new).unwrap();
        assert!(rms > TURN_RESIDUAL_PX, "{rms}");
        let few = [new[0], new[1], None, None, new[4]];
        assert!(fit_turn(&k, &old, &few).is_none());
    }

    #[test]
    fn a_marker_the_tool_half_covers_is_left_out_of_the_turn() {
        let k = CameraIntrinsics::default();
        let pose = camera(3.0);
        let knock = *Rotation3::from_axis_angle(&Vector3::z_axis(), 0.1).matrix();
        let moved = turned(&pose, &knock);
        let old: Vec<_> = markers()
            .iter()
            .map(|p| pose.project(&k, p).unwrap())
            .collect();
        let mut new: Vec<_> = markers().iter().map(|p| moved.project(&k, p)).collect();
        new[2] = new[2].map(|p| p + Vector2::new(1.2, -0.4));
        let (turn, rms) = fit_turn(&k, &old, &new).unwrap();
        assert!(rms < 1e-9 && (turn - knock).norm() < 1e-9, "{rms}");
    }

    #[test]
    fn the_turned_map_keeps_markers_seen_where_the_turn_puts_them_and_turns_the_others() {
        let k = CameraIntrinsics::default();
        let pose = camera(12.0);
        let knock = *Rotation3::from_axis_angle(&Vector3::z_axis(), -0.2).matrix();
        let moved = turned(&pose, &knock);
        let old: Vec<_> = markers()
            .iter()
            .map(|p| pose.project(&k, p).unwrap())
            .collect();
        let truth: Vec<_> = markers()
            .iter()
            .map(|p| moved.project(&k, p).unwrap())
            .collect();
        let mut new: Vec<_> = truth.iter().map(|p| Some(*p)).collect();
        // Marker 0 seen with noise, marker 1 pulled half a pixel by the stylus, 4 hidden.
        let noise = Vector2::new(0.03, -0.02);
        new[0] = Some(truth[0] + noise);
        new[1] = Some(truth[1] + Vector2::new(0.22, 0.43));
        new[4] = None;
        let (turn, _) = fit_turn(&k, &old, &new).unwrap();
        let map = turned_map(&k, &turn, &old, &new).unwrap();
        // The noisy one is kept as seen; the pulled and the hidden ones are where they are.
        assert_eq!(map[0], truth[0] + noise);
        for i in [1, 4] {
            let error = (map[i] - truth[i]).norm();
            assert!(error < 0.01, "marker {i}: {error} px");
        }
        // Just inside the bound, seen; just outside, turned.
        let predicted = turned_pixel(&k, &turn, &old[1]).unwrap();
        let mut near = new.clone();
        near[1] = Some(predicted + Vector2::new(0.99 * TURN_SEEN_PX, 0.0));
        assert_eq!(
            turned_map(&k, &turn, &old, &near).unwrap()[1],
            near[1].unwrap()
        );
        near[1] = Some(predicted + Vector2::new(1.01 * TURN_SEEN_PX, 0.0));
        assert_eq!(turned_map(&k, &turn, &old, &near).unwrap()[1], predicted);
    }
}
