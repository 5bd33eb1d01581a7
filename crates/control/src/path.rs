//! Known-path guidance (SPEC §4 "Path", `task.guidance = "known_path"`): the markers' (x, y)
//! polyline with circular blends at the corners, timed by an acceleration-limited speed profile.
//! Built once (this allocates); sampling it each tick does not.

use nalgebra::Vector2;

use crate::ControlError;

/// One piece of the blended path in the (x, y) plane.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Piece {
    Line {
        start: Vector2<f64>,
        dir: Vector2<f64>,
        length: f64,
    },
    Arc {
        center: Vector2<f64>,
        radius: f64,
        start_angle: f64,
        /// Signed sweep, rad (positive: counter-clockwise).
        sweep: f64,
    },
}

impl Piece {
    fn length(&self) -> f64 {
        match *self {
            Piece::Line { length, .. } => length,
            Piece::Arc { radius, sweep, .. } => radius * sweep.abs(),
        }
    }

    /// Position, unit tangent and signed curvature at arc length `s` into the piece.
    fn sample(&self, s: f64) -> (Vector2<f64>, Vector2<f64>, f64) {
        match *self {
            Piece::Line { start, dir, .. } => (start + dir * s, dir, 0.0),
            Piece::Arc {
                center,
                radius,
                start_angle,
                sweep,
            } => {
                let sign = sweep.signum();
                let angle = start_angle + sign * s / radius;
                let radial = Vector2::new(angle.cos(), angle.sin());
                let tangent = Vector2::new(-radial.y, radial.x) * sign;
                (center + radial * radius, tangent, sign / radius)
            }
        }
    }

    fn curvature_radius(&self) -> f64 {
        match *self {
            Piece::Line { .. } => f64::INFINITY,
            Piece::Arc { radius, .. } => radius,
        }
    }
}

/// A sample of the reference: position, velocity and acceleration in the (x, y) plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
    pub acceleration: Vector2<f64>,
    /// Arc length covered, m, and the path's total length.
    pub arc_length: f64,
    pub total_length: f64,
    /// Whether the end of the timed profile has been reached.
    pub finished: bool,
}

/// The timed known path.
#[derive(Debug, Clone, PartialEq)]
pub struct KnownPath {
    pieces: Vec<Piece>,
    /// Cumulative arc length at the start of each piece.
    piece_start: Vec<f64>,
    /// Speed profile on a uniform arc-length grid: `s_k = k·ds`, speed `v_k`, time `t_k`.
    ds: f64,
    speed: Vec<f64>,
    time: Vec<f64>,
    total_length: f64,
    markers: Vec<Vector2<f64>>,
}

impl KnownPath {
    /// Builds the path through `markers` with corner blends of `blend_radius` m (limited to
    /// 40 % of the adjacent segments), top speed `v_max` and acceleration bound `a_max`.
    pub fn new(
        markers: &[[f64; 2]],
        blend_radius: f64,
        v_max: f64,
        a_max: f64,
    ) -> Result<Self, ControlError> {
        if markers.len() < 2 {
            return Err(ControlError::InvalidParameter {
                name: "markers",
                value: markers.len() as f64,
                requirement: "at least 2 markers",
            });
        }
        for (name, value) in [("v_max", v_max), ("a_max", a_max)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ControlError::InvalidParameter {
                    name,
                    value,
                    requirement: "must be finite and > 0",
                });
            }
        }
        let points: Vec<Vector2<f64>> = markers.iter().map(|m| Vector2::new(m[0], m[1])).collect();
        for w in points.windows(2) {
            if (w[1] - w[0]).norm() < 1e-6 {
                return Err(ControlError::InvalidParameter {
                    name: "markers",
                    value: (w[1] - w[0]).norm(),
                    requirement: "consecutive markers must be distinct",
                });
            }
        }
        let pieces = blend(&points, blend_radius);
        let mut piece_start = Vec::with_capacity(pieces.len());
        let mut total = 0.0;
        for p in &pieces {
            piece_start.push(total);
            total += p.length();
        }
        let n = ((total / 2e-4).ceil() as usize).max(2);
        let ds = total / n as f64;
        let mut path = Self {
            pieces,
            piece_start,
            ds,
            speed: Vec::new(),
            time: Vec::new(),
            total_length: total,
            markers: points,
        };
        path.build_profile(v_max, a_max);
        Ok(path)
    }

    /// The markers (x, y) the path was built from.
    pub fn markers(&self) -> &[Vector2<f64>] {
        &self.markers
    }

    /// Total arc length, m.
    pub fn total_length(&self) -> f64 {
        self.total_length
    }

    /// Duration of the timed profile with its soft start, s.
    pub fn duration(&self) -> f64 {
        *self.time.last().unwrap_or(&0.0) + 0.5 * SOFT_START_S
    }

    fn piece_at(&self, s: f64) -> (usize, f64) {
        let s = s.clamp(0.0, self.total_length);
        let index = match self
            .piece_start
            .binary_search_by(|start| start.total_cmp(&s))
        {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        };
        (index, s - self.piece_start[index])
    }

    fn build_profile(&mut self, v_max: f64, a_max: f64) {
        // Tangential acceleration and centripetal acceleration share the bound (0.7 each keeps
        // the total below a_max).
        let a_t = 0.7 * a_max;
        let n = (self.total_length / self.ds).round() as usize;
        let mut v: Vec<f64> = (0..=n)
            .map(|k| {
                // The tightest piece touching the cells on either side of grid point k.
                let s = k as f64 * self.ds;
                let (first, _) = self.piece_at(s - self.ds);
                let (last, _) = self.piece_at(s + self.ds);
                self.pieces[first..=last]
                    .iter()
                    .map(Piece::curvature_radius)
                    .fold(v_max, |v, r| v.min((0.7 * a_max * r).sqrt()))
            })
            .collect();
        v[0] = 0.0;
        v[n] = 0.0;
        for k in 1..=n {
            v[k] = v[k].min((v[k - 1] * v[k - 1] + 2.0 * a_t * self.ds).sqrt());
        }
        for k in (0..n).rev() {
            v[k] = v[k].min((v[k + 1] * v[k + 1] + 2.0 * a_t * self.ds).sqrt());
        }
        let mut time = Vec::with_capacity(n + 1);
        time.push(0.0);
        for k in 0..n {
            let mean = 0.5 * (v[k] + v[k + 1]);
            let prev = time[k];
            time.push(prev + self.ds / mean.max(1e-9));
        }
        self.speed = v;
        self.time = time;
    }

    /// The reference `elapsed` s after the start of tracking. `cursor` is the caller's grid
    /// index (start at 0; it only moves forward, so a tick costs O(1)).
    pub fn sample(&self, elapsed: f64, cursor: &mut usize) -> PathSample {
        let (tau, rate, accel) = soft_start(elapsed, SOFT_START_S);
        let mut p = self.sample_profile(tau, cursor);
        // Chain rule through the warp: v = s′ τ̇, a = s″ τ̇² + s′ τ̈.
        p.acceleration = p.acceleration * (rate * rate) + p.velocity * accel;
        p.velocity *= rate;
        p
    }

    /// The profile's sample at profile time `elapsed` (no soft start).
    fn sample_profile(&self, elapsed: f64, cursor: &mut usize) -> PathSample {
        let last = self.time.len() - 1;
        while *cursor < last && self.time[*cursor + 1] <= elapsed {
            *cursor += 1;
        }
        let k = *cursor;
        let (s, v, a_t, finished) = if k >= last {
            (self.total_length, 0.0, 0.0, true)
        } else {
            let tau = (elapsed - self.time[k]).max(0.0);
            let (v0, v1) = (self.speed[k], self.speed[k + 1]);
            let a = (v1 * v1 - v0 * v0) / (2.0 * self.ds);
            let v = (v0 + a * tau).max(0.0);
            let s = (k as f64 * self.ds + v0 * tau + 0.5 * a * tau * tau).min(self.total_length);
            (s, v, a, false)
        };
        let (i, local) = self.piece_at(s);
        let (position, tangent, curvature) = self.pieces[i].sample(local);
        let normal = Vector2::new(-tangent.y, tangent.x);
        PathSample {
            position,
            velocity: tangent * v,
            acceleration: tangent * a_t + normal * (curvature * v * v),
            arc_length: s,
            total_length: self.total_length,
            finished,
        }
    }
}

/// How long the path's start takes to reach the profile's acceleration, s.
pub const SOFT_START_S: f64 = 0.25;

/// The soft start's warp of time: profile time `τ(t)` with its rate and acceleration, where
/// `τ̇ = x²(3 − 2x)` (`x = t/T`, clamped) rises from 0 to 1 over `T`, so the reference's
/// acceleration grows from zero instead of stepping to the profile's bound (an addition to
/// SPEC §4). A tip held by static friction cannot follow a step: the contact takes the
/// push, and the wrist sensor's 5 ms filter lags the friction stage's cancelling of it by
/// that much, which moved the force on a 50 kN/m cylinder by 6.9 % of λ_d at μ = 0.2. Past
/// `T`, `τ = t − T/2`.
pub fn soft_start(t: f64, duration: f64) -> (f64, f64, f64) {
    if t >= duration {
        return (t - 0.5 * duration, 1.0, 0.0);
    }
    let x = (t / duration).max(0.0);
    let rate = x * x * (3.0 - 2.0 * x);
    let tau = duration * (x * x * x - 0.5 * x * x * x * x);
    let accel = (6.0 * x - 6.0 * x * x) / duration;
    (tau, rate, accel)
}

/// Replaces each interior corner by a tangent circular arc of radius `r` (shrunk where the
/// segments are short).
fn blend(points: &[Vector2<f64>], r: f64) -> Vec<Piece> {
    let mut pieces = Vec::new();
    let mut cursor = points[0];
    for k in 1..points.len() {
        let corner = points[k];
        let dir_in = (corner - points[k - 1]).normalize();
        if k + 1 == points.len() {
            pieces.push(line(cursor, corner));
            break;
        }
        let dir_out = (points[k + 1] - corner).normalize();
        let turn = dir_in.perp(&dir_out).atan2(dir_in.dot(&dir_out));
        if turn.abs() < 1e-9 || r <= 0.0 {
            pieces.push(line(cursor, corner));
            cursor = corner;
            continue;
        }
        let len_in = (corner - points[k - 1]).norm();
        let len_out = (points[k + 1] - corner).norm();
        let half = 0.5 * turn.abs();
        let max_cut = 0.4 * len_in.min(len_out);
        let radius = r.min(max_cut / half.tan());
        let cut = radius * half.tan();
        let arc_start = corner - dir_in * cut;
        let arc_end = corner + dir_out * cut;
        pieces.push(line(cursor, arc_start));
        let sign = turn.signum();
        let to_center = Vector2::new(-dir_in.y, dir_in.x) * sign;
        let center = arc_start + to_center * radius;
        let start = arc_start - center;
        pieces.push(Piece::Arc {
            center,
            radius,
            start_angle: start.y.atan2(start.x),
            sweep: turn,
        });
        cursor = arc_end;
    }
    pieces.retain(|p| p.length() > 1e-12);
    pieces
}

fn line(a: Vector2<f64>, b: Vector2<f64>) -> Piece {
    let d = b - a;
    let length = d.norm();
    Piece::Line {
        start: a,
        dir: if length > 0.0 {
            d / length
        } else {
            Vector2::x()
        },
        length,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_test_support::S_PATH;

    #[test]
    fn s_path_length_is_the_polyline_length_minus_the_blend_cuts() {
        let path = KnownPath::new(&S_PATH, 1e-3, 0.02, 0.2).unwrap();
        let polyline: f64 = S_PATH
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .sum();
        assert!((polyline - 0.277).abs() < 1e-3, "{polyline}");
        assert!(path.total_length() < polyline && polyline - path.total_length() < 1e-4);
    }

    #[test]
    fn reference_is_continuous_starts_and_ends_at_the_markers_and_respects_bounds() {
        let path = KnownPath::new(&S_PATH, 1e-3, 0.02, 0.2).unwrap();
        let mut cursor = 0;
        let dt = 1e-3;
        let start = path.sample(0.0, &mut cursor);
        assert!((start.position - Vector2::new(0.52, -0.10)).norm() < 1e-12);
        let mut prev = start;
        let mut t = 0.0;
        let mut worst_accel: f64 = 0.0;
        let mut worst_speed: f64 = 0.0;
        while !prev.finished {
            t += dt;
            let s = path.sample(t, &mut cursor);
            // Finite-difference velocity agrees with the reported velocity.
            let fd = (s.position - prev.position) / dt;
            assert!(
                (fd - (s.velocity + prev.velocity) * 0.5).norm() < 2e-4,
                "t={t}"
            );
            worst_accel = worst_accel.max(s.acceleration.norm());
            worst_speed = worst_speed.max(s.velocity.norm());
            prev = s;
            assert!(t < 60.0);
        }
        assert!((prev.position - Vector2::new(0.68, 0.12)).norm() < 1e-9);
        assert!(worst_accel <= 0.2 + 1e-9, "{worst_accel}");
        assert!(worst_speed <= 0.02 + 1e-12);
        // 0.277 m at ≤ 20 mm/s.
        assert!(
            path.duration() > 13.8 && path.duration() < 16.0,
            "{}",
            path.duration()
        );
    }

    #[test]
    fn corner_blend_stays_within_a_few_micrometres_of_the_polyline() {
        let path = KnownPath::new(&S_PATH, 1e-3, 0.02, 0.2).unwrap();
        let mut cursor = 0;
        let mut worst: f64 = 0.0;
        let mut t = 0.0;
        loop {
            let s = path.sample(t, &mut cursor);
            let d = S_PATH
                .windows(2)
                .map(|w| {
                    let (a, b) = (
                        Vector2::new(w[0][0], w[0][1]),
                        Vector2::new(w[1][0], w[1][1]),
                    );
                    let u =
                        ((s.position - a).dot(&(b - a)) / (b - a).norm_squared()).clamp(0.0, 1.0);
                    (a + (b - a) * u - s.position).norm()
                })
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(d);
            if s.finished {
                break;
            }
            t += 0.01;
        }
        assert!(worst < 2e-5, "{worst}");
    }

    #[test]
    fn the_soft_start_is_smooth_and_its_derivatives_are_consistent() {
        let d = SOFT_START_S;
        assert_eq!(soft_start(0.0, d), (0.0, 0.0, 0.0));
        // Joins `τ = t − T/2` with matching rate and acceleration at `T`.
        let (tau, rate, accel) = soft_start(d - 1e-12, d);
        assert!((tau - 0.5 * d).abs() < 1e-9 && (rate - 1.0).abs() < 1e-9 && accel.abs() < 1e-9);
        assert_eq!(soft_start(d + 1.0, d), (1.0 + 0.5 * d, 1.0, 0.0));
        let h = 1e-6;
        let mut last_rate = 0.0;
        for k in 1..100 {
            let t = d * f64::from(k) / 100.0;
            let (tau, rate, accel) = soft_start(t, d);
            let (before, rate_before, _) = soft_start(t - h, d);
            let (after, rate_after, _) = soft_start(t + h, d);
            assert!(((after - before) / (2.0 * h) - rate).abs() < 1e-6, "t={t}");
            assert!(
                ((rate_after - rate_before) / (2.0 * h) - accel).abs() < 1e-5,
                "t={t}"
            );
            assert!(rate >= last_rate && (0.0..=1.0).contains(&rate) && tau <= t);
            last_rate = rate;
        }
    }

    #[test]
    fn the_path_starts_with_no_acceleration_and_grows_it_smoothly() {
        let path = KnownPath::new(&S_PATH, 1e-3, 0.02, 0.2).unwrap();
        let mut cursor = 0;
        let start = path.sample(0.0, &mut cursor);
        assert_eq!(start.acceleration.norm(), 0.0);
        assert_eq!(start.velocity.norm(), 0.0);
        // The profile's acceleration (0.7 a_max on a straight start) is reached at the end of
        // the soft start, not at once: the jerk is at most 3·0.7 a_max/T, and the acceleration
        // peaks 16 % over the profile's on the way (`τ̇² + τ τ̈` ≤ 1.164), within a_max.
        let dt = 1e-3;
        let mut last = start.acceleration.norm();
        let mut t = 0.0;
        while t < SOFT_START_S {
            t += dt;
            let a = path.sample(t, &mut cursor).acceleration.norm();
            assert!(
                (a - last).abs() < 0.14 * 3.0 / SOFT_START_S * dt * 1.01,
                "t={t}"
            );
            assert!(a <= 0.14 * 1.165, "t={t}: {a}");
            last = a;
        }
        assert!((last - 0.14).abs() < 1e-3, "{last}");
    }

    #[test]
    fn fewer_than_two_markers_is_an_error() {
        assert!(KnownPath::new(&[[0.5, 0.0]], 1e-3, 0.02, 0.2).is_err());
        assert!(KnownPath::new(&[[0.5, 0.0], [0.5, 0.0]], 1e-3, 0.02, 0.2).is_err());
    }
}
