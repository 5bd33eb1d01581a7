//! The camera calibration patterns (SPEC §4 (1), (2)).

use nalgebra::Vector3;

use crate::spline::SplineMove;
use crate::trajectory::{PassMove, WaypointMove};

/// The free-space calibration pattern (SPEC §4 (1)): from `from` to `start` (when they
/// differ: a pass started again after a camera move), then from `start` away from the surface
/// (against the approach direction) by `pattern_lift_m`, a square of half size
/// `pattern_half_size_m` in the plane across the approach, again `layer_gap_m` further away,
/// and back to `start`. Moving away from the surface is always safe; the first layer is lifted
/// because a 10 cm square at the start height would meet a 20° slope (and at 30 mm above the
/// start, a 36° one).
pub(super) fn calibration_pattern(
    from: &Vector3<f64>,
    start: &Vector3<f64>,
    approach_dir: &Vector3<f64>,
    params: &visforce_vision::guidance::VisionParams,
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

/// How far before the path's first marker the on-surface pass turns onto the path's
/// direction, m.
pub(super) const LEAD_IN_M: f64 = 15e-3;
/// The on-surface pass's speed, m/s, and its speed-up from rest and slow-down to rest, s.
pub(super) const SURFACE_PASS_SPEED_M_S: f64 = 0.015;
pub(super) const SURFACE_PASS_RAMP_S: f64 = 0.5;

/// The on-surface calibration pattern (SPEC §4 (2), the paper's procedure): a square of half
/// size `0.8·pattern_half_size_m` around `start` in the tangent plane of `normal`, traced at
/// 1.5 cm/s under force control (the force metric includes it), and back to `start` — or,
/// when `path` (its first two markers) is given and the first marker lies within the
/// square's half size of `start`, on to the first marker, arriving along the path's first
/// leg from [`LEAD_IN_M`] before it. Additions to SPEC §4: the square's corners are rounded
/// and the tip never stops on the way ([`SplineMove`]); the touch lies up to the start gate's
/// 6 px off the marker, and tracking from there began up to 5 mm off the path; and a tip that
/// stops with its static friction against one direction and sets off in another swings that
/// friction round, a force spike of up to 15 % on a stiff surface.
pub(super) fn surface_pattern(
    start: &Vector3<f64>,
    normal: &Vector3<f64>,
    path: Option<&[Vector3<f64>; 2]>,
    params: &visforce_vision::guidance::VisionParams,
) -> SplineMove {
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
    let onto = |p: &Vector3<f64>| p - normal * normal.dot(&(p - start));
    let lead_in = path.and_then(|[first, second]| {
        let (first, second) = (onto(first), onto(second));
        let along = (second - first).try_normalize(1e-9)?;
        ((first - start).norm() <= h).then(|| (first - along * LEAD_IN_M, first))
    });
    // The square, then on to the first marker by way of the lead-in, or back to `start`.
    let (last_but_one, last) = lead_in.unwrap_or((start + e1 * h, *start));
    let points = [
        *start,
        start + e1 * h,
        start + e1 * h + e2 * h,
        start - e1 * h + e2 * h,
        start - e1 * h - e2 * h,
        start + e1 * h - e2 * h,
        last_but_one,
        last,
    ];
    SplineMove::new(&points, SURFACE_PASS_SPEED_M_S, SURFACE_PASS_RAMP_S)
}

/// The tip's lag behind the on-surface pass's reference (along the surface) up to which the
/// pass runs at full speed, and from which it waits, m.
pub(super) const PASS_LAG_FREE_M: f64 = 0.05e-3;
pub(super) const PASS_LAG_HELD_M: f64 = 0.15e-3;

/// A tip moving at this fraction of the pass's own speed follows it: the clock runs at least
/// twice as fast as the tip's share of that speed.
pub(super) const PASS_FOLLOW_FRACTION: f64 = 0.5;
/// The slowest the on-surface pass's clock runs while the tip lags.
pub(super) const PASS_RATE_MIN: f64 = 0.25;

/// How fast the on-surface pass's clock runs with the tip `lag` m behind its reference and
/// moving at `tip_speed` along the surface against the reference's `speed`, m/s: 1 up to
/// [`PASS_LAG_FREE_M`], [`PASS_RATE_MIN`] from [`PASS_LAG_HELD_M`], linear between, but never
/// slower than the tip's speed over [`PASS_FOLLOW_FRACTION`] of the pass's: a tip dragging
/// steadily behind a soft surface's reference is not held, and one following a slowed clock
/// speeds it up (on MuJoCo at 1 kN/m a sliding tip lags 0.9 mm at any speed: 12 passes of 300
/// slowed to a quarter timed out on the lag alone, 5 when the clock ran as fast as the tip
/// did, which then settled at a quarter too). Static friction holds the tip when the pass
/// sets off; a reference that ran on wound up its error (0.86 mm and the pass's 15 mm/s on a
/// PUMA at 100 kN/m, μ = 0.59), and the tip, breaking away, was thrown after it (−14 % of
/// λ_d). Held back, the reference creeps on at a quarter of its speed: its error grows slowly
/// to what breaks the tip away (a reference that stopped left a Panda's tip held 0.6 mm
/// behind by its joints' friction until the run timed out; at a tenth, 3 of 300 envelope
/// draws did). The tip lags 0.05–0.08 mm (median) sliding on the built-in plant, where the
/// clock follows it. Held from 0.05 mm rather than 0.25 mm, a stuck tip breaks away with less
/// of the reference's error wound up: a PUMA's force max at 1e5 N/m and μ = 0.47 went from
/// 10.1 % to 5.9 % as the pass set off.
pub(super) fn pass_rate(lag: f64, tip_speed: f64, speed: f64) -> f64 {
    let held =
        ((PASS_LAG_HELD_M - lag) / (PASS_LAG_HELD_M - PASS_LAG_FREE_M)).clamp(PASS_RATE_MIN, 1.0);
    let moving = if speed > 0.0 {
        (tip_speed / (PASS_FOLLOW_FRACTION * speed)).min(1.0)
    } else {
        0.0
    };
    held.max(moving)
}

/// The fastest the on-surface pass turns its slide's direction, rad/s, and how far ahead of
/// its clock it looks for a turn, s ([`turn_speed_limit`]).
pub(super) const PASS_TURN_RATE_MAX: f64 = 2.0;
pub(super) const PASS_TURN_LOOKAHEAD_S: f64 = 0.3;
/// Time constant with which the pass's speed follows its turn limit, s.
pub(super) const PASS_TURN_SCALE_TIME_S: f64 = 0.05;

/// How fast `pattern` turns its direction at `t`, rad/s: `|v × a|/|v|²` (none at rest).
fn turn_rate_at(pattern: &PassMove, t: f64) -> f64 {
    let s = pattern.sample(t);
    let v2 = s.velocity.norm_squared();
    if v2 <= 1e-12 {
        return 0.0;
    }
    s.velocity.cross(&s.acceleration).norm() / v2
}

/// The fraction of its speed at which the on-surface pass may run at clock `t`: at most
/// [`PASS_TURN_RATE_MAX`] over its sharpest turn within [`PASS_TURN_LOOKAHEAD_S`] ahead (six
/// samples). The normal under friction is the force turned back towards the slide's
/// direction ([`crate::force`]), seen through the velocity's 20 ms low-pass against the
/// force's 5 ms: a turn at ω leaves the normal about `ω·15 ms·sin(atan μ)` off across the
/// slide. The lead-in onto the path turned at up to 14 rad/s (the square's corners 2): the
/// normal 2.6° off, the force 6–7 % low on four envelope draws with μ ≥ 0.38 at 20–50 kN/m.
pub(super) fn turn_speed_limit(pattern: &PassMove, t: f64) -> f64 {
    let sharpest = (0..6)
        .map(|k| turn_rate_at(pattern, t + PASS_TURN_LOOKAHEAD_S * f64::from(k) / 5.0))
        .fold(0.0, f64::max);
    if sharpest <= PASS_TURN_RATE_MAX {
        1.0
    } else {
        PASS_TURN_RATE_MAX / sharpest
    }
}

/// A pass is traced this long after its last waypoint's time, s, once the tip is there.
pub(super) const PATTERN_SETTLE_S: f64 = 0.1;
/// How close to the pattern's end the tip must be, m (along the surface on the on-surface
/// pass, whose points are laid onto the tangent plane).
pub(super) const PATTERN_END_TOLERANCE_M: f64 = 1e-3;
/// The longest a pass waits past its last waypoint for the tip, s.
pub(super) const PATTERN_WAIT_MAX_S: f64 = 5.0;

/// Whether `pattern` is traced with its clock `elapsed` s in ([`super::task::Task::pattern_clock`])
/// and the tip at `tip`: its time is over and the
/// tip has reached its end (across `normal` only, when on the surface), or waiting for the
/// tip has run out. A tip held back by friction on a soft surface ended an on-surface pass
/// 42 mm from its end, and tracking started there, 51 mm off the path.
pub(super) fn pattern_traced(
    pattern: &PassMove,
    elapsed: f64,
    tip: &Vector3<f64>,
    normal: Option<&Vector3<f64>>,
) -> bool {
    let over = elapsed - (pattern.duration() + PATTERN_SETTLE_S);
    if over < 0.0 {
        return false;
    }
    let mut off = pattern.sample(pattern.duration()).position - tip;
    if let Some(n) = normal {
        off -= n * n.dot(&off);
    }
    off.norm() <= PATTERN_END_TOLERANCE_M || over >= PATTERN_WAIT_MAX_S
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_vision::guidance::VisionParams;

    #[test]
    fn the_pass_slows_for_its_sharp_turns_only() {
        let at = |x: f64, y: f64| Vector3::new(x, y, 0.0);
        // A straight pass never turns: full speed all along.
        let straight = PassMove::Smooth(SplineMove::new(
            &[at(0.0, 0.0), at(0.02, 0.0), at(0.04, 0.0)],
            SURFACE_PASS_SPEED_M_S,
            SURFACE_PASS_RAMP_S,
        ));
        let mut t = 0.0;
        while t < straight.duration() {
            assert_eq!(turn_speed_limit(&straight, t), 1.0, "at {t} s");
            t += 0.01;
        }
        // A hairpin (the lead-in turning back onto the path): slowed ahead of it, so that its
        // sharpest turn runs at the limit, and at full speed again well after.
        let hairpin = PassMove::Smooth(SplineMove::new(
            &[at(0.0, 0.0), at(0.02, 0.0), at(0.02, 0.004), at(0.0, 0.004)],
            SURFACE_PASS_SPEED_M_S,
            SURFACE_PASS_RAMP_S,
        ));
        let (mut slowest, mut t) = (1.0f64, 0.0);
        let mut sharpest = 0.0f64;
        while t < hairpin.duration() {
            slowest = slowest.min(turn_speed_limit(&hairpin, t));
            sharpest = sharpest.max(turn_rate_at(&hairpin, t));
            t += 0.005;
        }
        assert!(sharpest > 2.0 * PASS_TURN_RATE_MAX, "{sharpest} rad/s");
        assert!(
            (slowest - PASS_TURN_RATE_MAX / sharpest).abs() < 0.05,
            "{slowest}"
        );
        let end = hairpin.duration() - 0.05;
        assert_eq!(turn_speed_limit(&hairpin, end), 1.0);
        // Looking ahead: slowed before the turn is reached.
        let turn_at = (0..200)
            .map(|k| k as f64 * 0.01)
            .find(|&t| turn_rate_at(&hairpin, t) > PASS_TURN_RATE_MAX)
            .expect("the hairpin turns");
        assert!(turn_speed_limit(&hairpin, turn_at - 0.5 * PASS_TURN_LOOKAHEAD_S) < 1.0);
    }

    #[test]
    fn the_free_space_pattern_starts_and_ends_at_the_start_and_only_moves_away_from_the_surface() {
        let params = VisionParams::default();
        let start = Vector3::new(0.6, 0.0, 0.2);
        let approach = -Vector3::z();
        let m = calibration_pattern(&start, &start, &approach, &params);
        assert!((m.sample(0.0).position - start).norm() < 1e-12);
        assert!((m.sample(m.duration()).position - start).norm() < 1e-12);
        let mut highest: f64 = 0.0;
        let steps = 200;
        for k in 0..=steps {
            let p = m
                .sample(m.duration() * f64::from(k) / f64::from(steps))
                .position;
            assert!(p.z >= start.z - 1e-12, "below the start at {p}");
            highest = highest.max(p.z - start.z);
            let across = (p - start).xy().amax();
            assert!(across <= params.pattern_half_size_m + 1e-12, "{p}");
        }
        let top = params.pattern_lift_m + params.layer_gap_m;
        assert!((highest - top).abs() < 1e-9, "{highest} vs {top}");
    }

    #[test]
    fn the_free_space_pattern_clears_the_steepest_slope_of_the_envelope() {
        // The start 20 mm above the first marker (the scenarios' `task.start_height_m`), the
        // surface through the marker tilted by 40° about any horizontal axis: every point of
        // the pattern stays 15 mm above it (the start itself is 15.3 mm from such a plane).
        let params = VisionParams::default();
        let marker = Vector3::new(0.6, 0.0, 0.1);
        let start = marker + Vector3::z() * 0.02;
        let m = calibration_pattern(&start, &start, &-Vector3::z(), &params);
        for azimuth_deg in (0..360).step_by(15) {
            let a = f64::from(azimuth_deg).to_radians();
            let axis = nalgebra::Unit::new_normalize(Vector3::new(a.cos(), a.sin(), 0.0));
            let n = nalgebra::Rotation3::from_axis_angle(&axis, 40f64.to_radians()) * Vector3::z();
            let steps = 400;
            let lowest = (0..=steps)
                .map(|k| {
                    let p = m
                        .sample(m.duration() * f64::from(k) / f64::from(steps))
                        .position;
                    n.dot(&(p - marker))
                })
                .fold(f64::INFINITY, f64::min);
            assert!(lowest >= 0.015, "azimuth {azimuth_deg}°: {lowest:.4} m");
        }
    }

    #[test]
    fn the_on_surface_pass_slows_as_the_tip_lags_but_never_stops() {
        // A tip at rest (held by static friction) behind a reference moving at 15 mm/s.
        let held = |lag| pass_rate(lag, 0.0, 0.015);
        assert_eq!(held(0.0), 1.0);
        assert_eq!(held(PASS_LAG_FREE_M), 1.0);
        let mid = 0.5 * (PASS_LAG_FREE_M + PASS_LAG_HELD_M);
        assert!((held(mid) - 0.5).abs() < 1e-12);
        assert_eq!(held(PASS_LAG_HELD_M), PASS_RATE_MIN);
        assert_eq!(held(0.01), PASS_RATE_MIN);
        // Monotone in between.
        let mut last = 1.0;
        for k in 0..=100 {
            let r = held(PASS_LAG_HELD_M * 1.2 * f64::from(k) / 100.0);
            assert!(r <= last + 1e-15 && r >= PASS_RATE_MIN);
            last = r;
        }
        // A tip that follows at half the pass's speed or more, however far behind, keeps it
        // running; one following a clock slowed to a quarter, twice as fast as that.
        assert_eq!(pass_rate(0.01, 0.0075, 0.015), 1.0);
        let quarter = PASS_RATE_MIN * 0.015;
        let r = pass_rate(0.01, quarter, 0.015);
        assert!(
            (r - PASS_RATE_MIN / PASS_FOLLOW_FRACTION).abs() < 1e-12,
            "{r}"
        );
        // A reference at rest: the lag alone.
        assert_eq!(pass_rate(0.01, 0.001, 0.0), PASS_RATE_MIN);
    }

    #[test]
    fn a_pass_started_again_goes_back_to_its_start_first() {
        let params = VisionParams::default();
        let start = Vector3::new(0.6, 0.0, 0.2);
        let from = Vector3::new(0.62, 0.01, 0.25);
        let m = calibration_pattern(&from, &start, &-Vector3::z(), &params);
        assert!((m.sample(0.0).position - from).norm() < 1e-12);
        let again = calibration_pattern(&start, &start, &-Vector3::z(), &params);
        assert!(m.duration() > again.duration());
    }

    #[test]
    fn the_surface_pattern_stays_in_the_tangent_plane_never_stops_and_returns() {
        let params = VisionParams::default();
        let start = Vector3::new(0.6, 0.0, 0.1);
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let m = surface_pattern(&start, &n, None, &params);
        let d = m.duration();
        for k in 0..=400 {
            let t = d * f64::from(k) / 400.0;
            let s = m.sample(t);
            assert!(
                n.dot(&(s.position - start)).abs() < 1e-9,
                "off the plane at {t}"
            );
            if t > SURFACE_PASS_RAMP_S && t < d - SURFACE_PASS_RAMP_S {
                let v = s.velocity.norm();
                assert!((v - SURFACE_PASS_SPEED_M_S).abs() < 5e-4, "{v} at {t}");
            }
        }
        assert!((m.sample(d).position - start).norm() < 1e-9);
        // It spans the square: its corners' neighbourhoods are visited.
        let h = 0.8 * params.pattern_half_size_m;
        let e1 = (Vector3::x() - n * n.x).normalize();
        let e2 = n.cross(&e1);
        let corner = start - e1 * h - e2 * h;
        let nearest = (0..=400)
            .map(|k| (m.sample(d * f64::from(k) / 400.0).position - corner).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(nearest < 1e-3, "{nearest}");
    }

    #[test]
    fn the_surface_pattern_ends_on_the_paths_first_marker_arriving_along_the_path() {
        let params = VisionParams::default();
        let start = Vector3::new(0.6, 0.0, 0.1);
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let along = Vector3::x();
        // 4 mm off along the surface, 2 mm above it: the end is laid onto the tangent plane;
        // the path goes on across `along`.
        let across = n.cross(&along);
        let marker = start + along * 4e-3 + n * 2e-3;
        let path = [marker, marker + across * 0.03];
        let m = surface_pattern(&start, &n, Some(&path), &params);
        let on_plane = start + along * 4e-3;
        let end = m.sample(m.duration()).position;
        assert!((end - on_plane).norm() < 1e-9, "{end}");
        // It arrives along the path's direction.
        let v = m.sample(m.duration() - 0.05).velocity.normalize();
        assert!((v - across).norm() < 0.05, "{v}");
        // A marker further than the square's half size is an estimate not to follow.
        let far = [start + along * 0.05, start + along * 0.08];
        let m = surface_pattern(&start, &n, Some(&far), &params);
        assert!((m.sample(m.duration()).position - start).norm() < 1e-9);
    }

    #[test]
    fn a_pass_is_traced_once_its_time_is_over_and_the_tip_is_at_its_end() {
        let end = Vector3::new(0.6, 0.1, 0.2);
        let m = PassMove::Waypoints(WaypointMove::new(
            &[Vector3::new(0.5, 0.1, 0.2), end],
            0.05,
            0.1,
        ));
        let d = m.duration();
        assert!(!pattern_traced(&m, d, &end, None));
        assert!(pattern_traced(&m, d + PATTERN_SETTLE_S, &end, None));
        // 5 mm short: it waits, until the wait runs out.
        let short = end - Vector3::x() * 5e-3;
        assert!(!pattern_traced(&m, d + 1.0, &short, None));
        assert!(pattern_traced(
            &m,
            d + PATTERN_SETTLE_S + PATTERN_WAIT_MAX_S,
            &short,
            None
        ));
        // On the surface only the offset across the normal counts: 5 mm sunk along it is there.
        let sunk = end - Vector3::z() * 5e-3;
        assert!(pattern_traced(&m, d + 1.0, &sunk, Some(&Vector3::z())));
        assert!(!pattern_traced(&m, d + 1.0, &short, Some(&Vector3::z())));
    }
}
