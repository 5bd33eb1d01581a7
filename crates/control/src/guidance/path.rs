//! Known-path guidance (SPEC §4 "Path", `task.guidance = "known_path"`): the blended, timed
//! marker polyline of [`KnownPath`], followed from the start of tracking.

use nalgebra::{Vector2, Vector3};

use super::{lift_vector, Anchor, DoneCriteria, Guidance, TrackContext};
use crate::law::MotionReference;
use crate::path::KnownPath;

/// Follows a [`KnownPath`] in time from the first tracking tick.
#[derive(Debug, Clone)]
pub struct PathGuidance {
    path: KnownPath,
    /// Time tracked so far, s, and the path's sampling cursor.
    elapsed: f64,
    cursor: usize,
}

impl PathGuidance {
    pub fn new(path: KnownPath) -> Self {
        Self {
            path,
            elapsed: 0.0,
            cursor: 0,
        }
    }

    /// The path followed.
    pub fn path(&self) -> &KnownPath {
        &self.path
    }
}

impl Guidance for PathGuidance {
    fn anchor(&self, phase: Anchor) -> Option<Vector2<f64>> {
        match phase {
            // Where tracking will start (the path's point at the time tracked so far).
            Anchor::Ramp => {
                let mut cursor = self.cursor;
                Some(self.path.sample(self.elapsed, &mut cursor).position)
            }
            Anchor::Done => self.path.markers().last().copied(),
        }
    }

    fn track(&mut self, ctx: &TrackContext) -> MotionReference {
        self.elapsed += ctx.dt;
        let s = self.path.sample(self.elapsed, &mut self.cursor);
        let mut r = ctx.at(ctx.on_surface(s.position));
        r.velocity = lift_vector(s.velocity, &ctx.normal);
        r.acceleration = lift_vector(s.acceleration, &ctx.normal);
        ctx.clamp(r)
    }

    fn finished(&self, tip: &Vector3<f64>, criteria: &DoneCriteria) -> bool {
        let mut cursor = self.cursor;
        let sample = self.path.sample(self.elapsed, &mut cursor);
        let markers = self.path.markers();
        let end = markers[markers.len() - 1];
        let close = (tip.xy() - end).norm() < criteria.tolerance;
        let settled = self.elapsed > self.path.duration() + criteria.settle_s;
        sample.finished && (close || settled)
    }

    fn progress(&self) -> Option<f64> {
        let mut cursor = self.cursor;
        Some(self.path.sample(self.elapsed, &mut cursor).arc_length)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn guidance() -> PathGuidance {
        let markers = [[0.6, 0.0], [0.6, 0.05]];
        PathGuidance::new(KnownPath::new(&markers, 0.005, 0.02, 0.2).expect("path"))
    }

    fn ctx(tip: Vector3<f64>) -> TrackContext {
        TrackContext::resting(tip)
    }

    #[test]
    fn tracking_advances_along_the_path_and_finishes_at_its_end() {
        let mut g = guidance();
        let criteria = DoneCriteria {
            tolerance: 3e-4,
            settle_s: 1.0,
        };
        assert_eq!(g.anchor(Anchor::Ramp), Some(Vector2::new(0.6, 0.0)));
        assert_eq!(g.anchor(Anchor::Done), Some(Vector2::new(0.6, 0.05)));
        let mut tip = Vector3::new(0.6, 0.0, 0.2);
        assert!(!g.finished(&tip, &criteria));
        let mut last = 0.0;
        for _ in 0..10_000 {
            let r = g.track(&ctx(tip));
            tip = r.position;
            let progress = g.progress().unwrap();
            assert!(progress >= last);
            last = progress;
            if g.finished(&tip, &criteria) {
                break;
            }
        }
        assert!(g.finished(&tip, &criteria), "not finished at {tip}");
        assert!((last - 0.05).abs() < 1e-6, "{last}");
    }

    #[test]
    fn a_tip_left_behind_finishes_once_the_path_has_settled() {
        let mut g = guidance();
        let criteria = DoneCriteria {
            tolerance: 3e-4,
            settle_s: 0.5,
        };
        let stuck = Vector3::new(0.6, 0.0, 0.2);
        let duration = g.path().duration();
        let ticks = ((duration + 0.5) / 1e-3) as usize + 2;
        for _ in 0..ticks {
            g.track(&ctx(stuck));
        }
        assert!(g.finished(&stuck, &criteria));
    }
}
