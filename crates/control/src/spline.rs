//! A smooth move through waypoints that never stops on the way (the on-surface calibration
//! pass, issue 21): a centripetal Catmull–Rom curve through the points, traversed at one speed
//! with a smoothstep speed-up from rest and slow-down to rest. A tip pressed on a surface with
//! friction that stops at a waypoint and sets off in another direction swings its static
//! friction round at rest, a force spike of up to 15 % on a stiff surface; one that keeps
//! sliding turns its friction with it. Fixed capacity: neither building one nor sampling it
//! allocates.

use nalgebra::Vector3;

use crate::trajectory::WaypointSample;

/// Most waypoints of a smooth move.
pub const SPLINE_CAPACITY: usize = 12;
/// Arc-length samples per segment.
const SUB: usize = 32;
/// The curve's knot spacing exponent: centripetal (no cusps or loops between unequal legs).
const ALPHA: f64 = 0.5;

/// A smooth move (see the module).
#[derive(Debug, Clone, PartialEq)]
pub struct SplineMove {
    points: [Vector3<f64>; SPLINE_CAPACITY],
    len: usize,
    /// Arc length at each sub-sample: `lengths[i·SUB + j]` at segment `i`, parameter `j/SUB`.
    lengths: [f64; SPLINE_CAPACITY * SUB + 1],
    /// `dw/ds` at the start and end of each sub-sample's interval (`w = u·SUB`, the parameter
    /// in sub-samples; one-sided, as `p` is C¹ in arc length but not in `u` at a waypoint),
    /// 1/m: the arc length is inverted by cubic Hermite interpolation, so that the position is
    /// smooth in it.
    slopes: [[f64; 2]; SPLINE_CAPACITY * SUB],
    total: f64,
    speed: f64,
    ramp_s: f64,
    duration: f64,
}

impl SplineMove {
    /// A move through `points` (the first [`SPLINE_CAPACITY`]; a point within 1 µm of the one
    /// before is left out) at `speed` m/s, reached from rest in `ramp_s` s and left to rest
    /// in as long (slower when the curve is too short for the ramps).
    pub fn new(points: &[Vector3<f64>], speed: f64, ramp_s: f64) -> Self {
        let mut m = Self {
            points: [Vector3::zeros(); SPLINE_CAPACITY],
            len: 0,
            lengths: [0.0; SPLINE_CAPACITY * SUB + 1],
            slopes: [[0.0; 2]; SPLINE_CAPACITY * SUB],
            total: 0.0,
            speed: 0.0,
            ramp_s: ramp_s.max(1e-3),
            duration: 0.0,
        };
        for p in points {
            let fresh = m.len == 0 || (p - m.points[m.len - 1]).norm() > 1e-6;
            if fresh && m.len < SPLINE_CAPACITY {
                m.points[m.len] = *p;
                m.len += 1;
            }
        }
        let segments = m.len.saturating_sub(1);
        let mut previous = m.points[0];
        let mut length = 0.0;
        for k in 1..=segments * SUB {
            let p = m.point(k as f64 / SUB as f64);
            length += (p - previous).norm();
            m.lengths[k] = length;
            previous = p;
        }
        m.total = length;
        let du = 1e-7;
        let slope = |m: &Self, u: f64, inward: f64| {
            let speed = (m.point(u + inward * du) - m.point(u)).norm() / du;
            SUB as f64 / speed.max(1e-9)
        };
        for k in 0..segments * SUB {
            let (a, b) = (k as f64 / SUB as f64, (k + 1) as f64 / SUB as f64);
            m.slopes[k] = [slope(&m, a, 1.0), slope(&m, b, -1.0)];
        }
        let speed = speed.max(1e-6);
        // The two ramps cover speed × ramp_s between them.
        m.speed = speed.min(m.total / m.ramp_s);
        m.duration = if m.total > 0.0 {
            m.total / m.speed + m.ramp_s
        } else {
            0.0
        };
        m
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The curve's length, m.
    pub fn length(&self) -> f64 {
        self.total
    }

    /// Waypoint `i`, with the ends continued by reflection.
    fn waypoint(&self, i: isize) -> Vector3<f64> {
        let last = self.len as isize - 1;
        let at = |i: isize| self.points[i.clamp(0, last) as usize];
        if i < 0 {
            at(0) * 2.0 - at(1)
        } else if i > last {
            at(last) * 2.0 - at(last - 1)
        } else {
            at(i)
        }
    }

    /// The curve at parameter `u` ∈ [0, len − 1] (segment `⌊u⌋`): the centripetal
    /// Catmull–Rom point, Barry and Goldman's pyramid.
    fn point(&self, u: f64) -> Vector3<f64> {
        if self.len < 2 {
            return self.points[0];
        }
        let segments = self.len - 1;
        let u = u.clamp(0.0, segments as f64);
        let i = (u.floor() as usize).min(segments - 1);
        let f = u - i as f64;
        let i = i as isize;
        let p = [
            self.waypoint(i - 1),
            self.waypoint(i),
            self.waypoint(i + 1),
            self.waypoint(i + 2),
        ];
        let gap = |a: &Vector3<f64>, b: &Vector3<f64>| (b - a).norm().max(1e-12).powf(ALPHA);
        let t0 = 0.0;
        let t1 = t0 + gap(&p[0], &p[1]);
        let t2 = t1 + gap(&p[1], &p[2]);
        let t3 = t2 + gap(&p[2], &p[3]);
        let t = t1 + (t2 - t1) * f;
        let lerp = |a: &Vector3<f64>, b: &Vector3<f64>, ta: f64, tb: f64| {
            a * ((tb - t) / (tb - ta)) + b * ((t - ta) / (tb - ta))
        };
        let a1 = lerp(&p[0], &p[1], t0, t1);
        let a2 = lerp(&p[1], &p[2], t1, t2);
        let a3 = lerp(&p[2], &p[3], t2, t3);
        let b1 = lerp(&a1, &a2, t0, t2);
        let b2 = lerp(&a2, &a3, t1, t3);
        lerp(&b1, &b2, t1, t2)
    }

    /// The curve at arc length `s` (the sub-samples' lengths interpolated).
    fn at_length(&self, s: f64) -> Vector3<f64> {
        let n = (self.len.saturating_sub(1)) * SUB;
        if n == 0 {
            return self.points[0];
        }
        let s = s.clamp(0.0, self.total);
        let k = self.lengths[..=n].partition_point(|&l| l <= s).clamp(1, n);
        let (a, b) = (self.lengths[k - 1], self.lengths[k]);
        let span = b - a;
        if span <= 0.0 {
            return self.point((k - 1) as f64 / SUB as f64);
        }
        // w between the nodes: cubic Hermite with their slopes dw/ds.
        let x = (s - a) / span;
        let (x2, x3) = (x * x, x * x * x);
        let [m0, m1] = self.slopes[k - 1];
        let along = (3.0 * x2 - 2.0 * x3) + (x3 - 2.0 * x2 + x) * span * m0 + (x3 - x2) * span * m1;
        self.point((k as f64 - 1.0 + along) / SUB as f64)
    }

    /// Arc length, speed and its rate at `t`: `v = V(3x² − 2x³)` on the ramp from rest
    /// (`x = t/T_r`), `V` on the way, the ramp mirrored to rest.
    fn profile(&self, t: f64) -> (f64, f64, f64) {
        let (v, tr) = (self.speed, self.ramp_s);
        let ramp = |t: f64| {
            let x = (t / tr).clamp(0.0, 1.0);
            (
                v * tr * (x * x * x - 0.5 * x * x * x * x),
                v * x * x * (3.0 - 2.0 * x),
                v * 6.0 * x * (1.0 - x) / tr,
            )
        };
        let t = t.clamp(0.0, self.duration);
        if t <= tr {
            ramp(t)
        } else if t >= self.duration - tr {
            let (s, sd, sdd) = ramp(self.duration - t);
            (self.total - s, sd, -sdd)
        } else {
            (0.5 * v * tr + v * (t - tr), v, 0.0)
        }
    }

    /// The reference `t` s after the start: the curve at the profile's arc length, its
    /// velocity `p′ ṡ` and acceleration `p″ ṡ² + p′ s̈` (the curve's derivatives in arc length
    /// by central differences over 0.1 mm).
    pub fn sample(&self, t: f64) -> WaypointSample {
        let end = self.at_length(self.total);
        if self.total <= 0.0 || t >= self.duration {
            return WaypointSample {
                position: end,
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                finished: true,
            };
        }
        let (s, sd, sdd) = self.profile(t);
        let h = 1e-4_f64.min(0.25 * self.total);
        let (a, b) = ((s - h).max(0.0), (s + h).min(self.total));
        let (pa, p, pb) = (self.at_length(a), self.at_length(s), self.at_length(b));
        let tangent = (pb - pa) / (b - a);
        let curvature = if s - h >= 0.0 && s + h <= self.total {
            (pb - p * 2.0 + pa) / (h * h)
        } else {
            Vector3::zeros()
        };
        WaypointSample {
            position: p,
            velocity: tangent * sd,
            acceleration: curvature * (sd * sd) + tangent * sdd,
            finished: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> [Vector3<f64>; 7] {
        let h = 0.016;
        [
            Vector3::zeros(),
            Vector3::new(h, 0.0, 0.0),
            Vector3::new(h, h, 0.0),
            Vector3::new(-h, h, 0.0),
            Vector3::new(-h, -h, 0.0),
            Vector3::new(h, -h, 0.0),
            Vector3::new(0.004, 0.001, 0.0),
        ]
    }

    #[test]
    fn it_passes_through_the_waypoints_and_starts_and_ends_at_rest() {
        let pts = square();
        let m = SplineMove::new(&pts, 0.015, 0.5);
        for (i, p) in pts.iter().enumerate() {
            assert!((m.point(i as f64) - p).norm() < 1e-12, "waypoint {i}");
        }
        let first = m.sample(0.0);
        assert!((first.position - pts[0]).norm() < 1e-9);
        assert!(first.velocity.norm() < 1e-12);
        let last = m.sample(m.duration());
        assert!(last.finished && (last.position - pts[6]).norm() < 1e-9);
        // The arc length is the curve's: a little more than the polyline's 1 + 2 + 2 + 2 + …
        let polyline: f64 = pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum();
        assert!(
            m.length() > polyline && m.length() < 1.2 * polyline,
            "{}",
            m.length()
        );
    }

    #[test]
    fn on_the_way_it_never_stops_and_keeps_to_its_speed() {
        let m = SplineMove::new(&square(), 0.015, 0.5);
        let d = m.duration();
        for k in 1..1000 {
            let t = d * f64::from(k) / 1000.0;
            let v = m.sample(t).velocity.norm();
            if t > 0.5 && t < d - 0.5 {
                assert!((v - 0.015).abs() < 2e-4, "{v} at {t}");
            }
            assert!(v > 0.0 && v < 0.0152, "{v} at {t}");
        }
    }

    #[test]
    fn its_velocity_and_acceleration_are_the_positions_derivatives() {
        let m = SplineMove::new(&square(), 0.015, 0.5);
        let dt = 1e-4;
        for k in 1..200 {
            let t = m.duration() * f64::from(k) / 200.0;
            let (a, s, b) = (m.sample(t - dt), m.sample(t), m.sample(t + dt));
            let v = (b.position - a.position) / (2.0 * dt);
            // Within 1 % of the speed (the arc length is inverted through a table of 32
            // samples a segment).
            assert!(
                (v - s.velocity).norm() < 1.5e-4,
                "{v} vs {} at {t}",
                s.velocity
            );
            // The velocity's change over ±10 ms is the acceleration's mean over that window
            // (the table's kinks average out).
            let w = 0.01;
            let dv = m.sample(t + w).velocity - m.sample(t - w).velocity;
            let mean = (0..=20)
                .map(|j| m.sample(t - w + w * f64::from(j) / 10.0).acceleration)
                .sum::<Vector3<f64>>()
                / 21.0;
            let (t_lo, t_hi) = (w, m.duration() - w);
            if t > t_lo && t < t_hi {
                let acc = dv / (2.0 * w);
                assert!((acc - mean).norm() < 3e-3, "{acc} vs {mean} at {t}");
            }
        }
    }

    #[test]
    fn it_arrives_along_its_last_leg() {
        let pts = [
            Vector3::zeros(),
            Vector3::new(0.01, 0.01, 0.0),
            Vector3::new(0.005, 0.0, 0.0),
            Vector3::new(0.010, 0.0, 0.0),
        ];
        let m = SplineMove::new(&pts, 0.015, 0.5);
        let v = m.sample(m.duration() - 0.05).velocity.normalize();
        assert!((v - Vector3::x()).norm() < 0.02, "{v}");
    }

    #[test]
    fn a_single_point_or_repeated_points_stay_put() {
        let p = Vector3::new(0.1, 0.2, 0.3);
        let m = SplineMove::new(&[p, p, p], 0.015, 0.5);
        assert_eq!(m.duration(), 0.0);
        let s = m.sample(0.3);
        assert!(s.finished && s.position == p && s.velocity == Vector3::zeros());
    }
}
