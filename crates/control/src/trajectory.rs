//! Point-to-point moves through waypoints with a smoothstep profile on each leg (zero velocity
//! and continuous acceleration-free starts at every waypoint): the calibration patterns and the
//! returns of SPEC §4. Fixed capacity ([`WaypointMove::CAPACITY`] waypoints): neither building
//! one nor sampling it allocates, so the controller plans them on the tick.

use nalgebra::Vector3;

/// A sample: position, velocity, acceleration (base frame), and whether the move is over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaypointSample {
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub finished: bool,
}

/// Legs between waypoints, each timed for a mean speed `speed`.
#[derive(Debug, Clone, PartialEq)]
pub struct WaypointMove {
    points: [Vector3<f64>; WaypointMove::CAPACITY],
    /// Start time of each leg, and the end time at the last index.
    times: [f64; WaypointMove::CAPACITY],
    len: usize,
}

impl WaypointMove {
    /// Most waypoints of a move (the calibration patterns use at most 17).
    pub const CAPACITY: usize = 24;

    /// A move through `points` (the first [`Self::CAPACITY`]; at least one, or it stays at the
    /// origin) at mean speed `speed` m/s per leg (a leg of length L takes
    /// `max(L/speed, min_leg_s)`).
    pub fn new(points: &[Vector3<f64>], speed: f64, min_leg_s: f64) -> Self {
        let len = points.len().clamp(1, Self::CAPACITY);
        let mut m = Self {
            points: [Vector3::zeros(); Self::CAPACITY],
            times: [0.0; Self::CAPACITY],
            len,
        };
        for (slot, p) in m.points.iter_mut().zip(points) {
            *slot = *p;
        }
        for i in 1..len {
            let duration =
                ((m.points[i] - m.points[i - 1]).norm() / speed.max(1e-6)).max(min_leg_s);
            m.times[i] = m.times[i - 1] + duration;
        }
        m
    }

    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        self.times[self.len - 1]
    }

    /// The reference `t` s after the start: on leg `a → b` of duration `T`,
    /// `p = a + (b − a)·σ(τ)`, `σ = 3τ² − 2τ³`, `τ = (t − t₀)/T`.
    pub fn sample(&self, t: f64) -> WaypointSample {
        let last = self.len - 1;
        if last == 0 || t >= self.duration() {
            return WaypointSample {
                position: self.points[last],
                velocity: Vector3::zeros(),
                acceleration: Vector3::zeros(),
                finished: true,
            };
        }
        let t = t.max(0.0);
        let leg = self.times[..self.len]
            .partition_point(|&start| start <= t)
            .clamp(1, last)
            - 1;
        let (a, b) = (self.points[leg], self.points[leg + 1]);
        let duration = self.times[leg + 1] - self.times[leg];
        let tau = ((t - self.times[leg]) / duration).clamp(0.0, 1.0);
        let s = tau * tau * (3.0 - 2.0 * tau);
        let ds = 6.0 * tau * (1.0 - tau) / duration;
        let dds = (6.0 - 12.0 * tau) / (duration * duration);
        WaypointSample {
            position: a + (b - a) * s,
            velocity: (b - a) * ds,
            acceleration: (b - a) * dds,
            finished: false,
        }
    }
}

/// A calibration pass's move: waypoint to waypoint, stopping at each (the free-space pass),
/// or smooth through them, never stopping on the way (the on-surface pass, where a stop that
/// turns swings the static friction round).
// The smooth move's arc-length table makes it some 9 kB; it lives once in the task, and a box
// would allocate on the tick that plans the pass.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, PartialEq)]
pub enum PassMove {
    Waypoints(WaypointMove),
    Smooth(crate::spline::SplineMove),
}

impl PassMove {
    /// Total duration, s.
    pub fn duration(&self) -> f64 {
        match self {
            Self::Waypoints(m) => m.duration(),
            Self::Smooth(m) => m.duration(),
        }
    }

    /// The reference `t` s after the start.
    pub fn sample(&self, t: f64) -> WaypointSample {
        match self {
            Self::Waypoints(m) => m.sample(t),
            Self::Smooth(m) => m.sample(t),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_through_the_waypoints_with_consistent_derivatives() {
        let pts = [
            Vector3::zeros(),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.1, 0.1, 0.05),
        ];
        let m = WaypointMove::new(&pts, 0.05, 0.5);
        // Legs of 0.1 m and √(0.1² + 0.05²) m at 0.05 m/s.
        assert!((m.duration() - (2.0 + 0.1f64.hypot(0.05) / 0.05)).abs() < 1e-12);
        assert!((m.sample(2.0).position - pts[1]).norm() < 1e-12);
        let h = 1e-6;
        for t in [0.3, 1.7, 2.5, 3.9] {
            let fd = (m.sample(t + h).position - m.sample(t - h).position) / (2.0 * h);
            assert!((fd - m.sample(t).velocity).norm() < 1e-6);
            let fa = (m.sample(t + h).velocity - m.sample(t - h).velocity) / (2.0 * h);
            assert!((fa - m.sample(t).acceleration).norm() < 1e-5);
        }
        assert!(m.sample(100.0).finished && (m.sample(100.0).position - pts[2]).norm() < 1e-15);
    }

    #[test]
    fn extra_waypoints_are_left_out_and_a_single_one_holds() {
        let many: Vec<Vector3<f64>> = (0..40).map(|i| Vector3::x() * f64::from(i)).collect();
        let m = WaypointMove::new(&many, 1.0, 0.0);
        let end = m.sample(1e9);
        assert!(end.finished);
        assert_eq!(end.position, many[WaypointMove::CAPACITY - 1]);
        let still = WaypointMove::new(&many[..1], 1.0, 0.0);
        assert_eq!(still.duration(), 0.0);
        assert_eq!(still.sample(0.5).position, many[0]);
    }
}
