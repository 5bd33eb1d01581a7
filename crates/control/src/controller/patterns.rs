//! The camera calibration patterns (SPEC §4 (1), (2)).

use nalgebra::Vector3;

use crate::trajectory::WaypointMove;

/// The free-space calibration pattern (SPEC §4 (1)): from `from` to `start` (when they
/// differ: a pass started again after a camera move), then from `start` away from the surface
/// (against the approach direction) by `pattern_lift_m`, a square of half size
/// `pattern_half_size_m` in the plane across the approach, again `layer_gap_m` further away,
/// and back to `start`. Moving away from the surface is always safe; the first layer is lifted
/// because a 10 cm square at the start height would meet a 20° slope.
pub(super) fn calibration_pattern(
    from: &Vector3<f64>,
    start: &Vector3<f64>,
    approach_dir: &Vector3<f64>,
    params: &crate::vision::guidance::VisionParams,
) -> WaypointMove {
    let up = -approach_dir;
    let e1 = {
        let guess = if up.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (guess - up * up.dot(&guess)).normalize()
    };
    let e2 = up.cross(&e1);
    let h = params.pattern_half_size_m;
    let corners = [
        e1 * h + e2 * h,
        -e1 * h + e2 * h,
        -e1 * h - e2 * h,
        e1 * h - e2 * h,
        e1 * h + e2 * h,
    ];
    // At most 2 + 2 × 7 + 1 = 17 waypoints, in a fixed buffer (planned on the tick).
    let mut points = [Vector3::zeros(); WaypointMove::CAPACITY];
    let mut n = 0;
    let mut push = |p: Vector3<f64>| {
        if let Some(slot) = points.get_mut(n) {
            *slot = p;
            n += 1;
        }
    };
    push(*from);
    if (from - start).norm() > 1e-6 {
        push(*start);
    }
    for lift in [
        params.pattern_lift_m,
        params.pattern_lift_m + params.layer_gap_m,
    ] {
        let centre = start + up * lift;
        push(centre);
        for c in &corners {
            push(centre + c);
        }
        push(centre);
    }
    push(*start);
    WaypointMove::new(&points[..n], params.pattern_speed_m_s, 0.3)
}

/// The on-surface calibration pattern (SPEC §4 (2), the paper's procedure): a square of half
/// size `0.8·pattern_half_size_m` around `start` in the tangent plane of `normal`, traced at
/// 1.5 cm/s under force control (the force metric includes it), and back to `start`.
pub(super) fn surface_pattern(
    start: &Vector3<f64>,
    normal: &Vector3<f64>,
    params: &crate::vision::guidance::VisionParams,
) -> WaypointMove {
    let e1 = {
        let guess = if normal.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        (guess - normal * normal.dot(&guess)).normalize()
    };
    let e2 = normal.cross(&e1);
    let h = 0.8 * params.pattern_half_size_m;
    let points = [
        *start,
        start + e1 * h,
        start + e1 * h + e2 * h,
        start - e1 * h + e2 * h,
        start - e1 * h - e2 * h,
        start + e1 * h - e2 * h,
        start + e1 * h,
        *start,
    ];
    WaypointMove::new(&points, 0.015, 0.5)
}
