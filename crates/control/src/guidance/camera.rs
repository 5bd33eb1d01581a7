//! Camera guidance (SPEC §4): the visual planner's velocity, once per frame, turned into a
//! smooth reference on the surface.

use nalgebra::{Vector2, Vector3};

use super::{Anchor, DoneCriteria, Guidance, TrackContext};
use crate::law::MotionReference;
use crate::path::SOFT_START_S;

/// The tracking reference the camera loop's plan drives ([`TrackContext::planned_velocity`]),
/// for a controller made with [`crate::Controller::with_camera`]: the loop itself (perception,
/// the camera estimate, the plan) is the controller's, and says when the path is done.
#[derive(Debug, Clone, Default)]
pub(crate) struct CameraGuidance {
    /// The tracking reference: position and velocity, rate-limited towards the plan.
    position: Vector3<f64>,
    velocity: Vector3<f64>,
    /// Time since the last restart, s (the soft start's clock).
    since_restart: f64,
}

/// The acceleration bound's share `elapsed` s after a restart: `x²(3 − 2x)`, `x =
/// elapsed/T` (T = [`SOFT_START_S`]), so that the reference leaves rest with its acceleration
/// growing from zero, as the known path's soft start does ([`crate::path::soft_start`]): a
/// tip held by static friction cannot follow a step of it (a PUMA on a 50 kN/m cylinder at
/// 1 N dipped 21 % of λ_d at the start of tracking).
fn soft_start_share(elapsed: f64) -> f64 {
    let x = (elapsed / SOFT_START_S).clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

impl Guidance for CameraGuidance {
    fn anchor(&self, _phase: Anchor) -> Option<Vector2<f64>> {
        None
    }

    /// The plan holds for a frame; the reference approaches it at `max_accel` (SPEC §4:
    /// ≈ 0.2 m/s²; after a restart the bound grows from zero over the soft start,
    /// [`soft_start_share`]) and is integrated to a position on the measured tangent plane.
    fn track(&mut self, ctx: &TrackContext) -> MotionReference {
        let (n, dt) = (ctx.normal, ctx.dt);
        let planned = ctx.planned_velocity;
        let planned = planned - n * n.dot(&planned);
        let change = planned - self.velocity;
        self.since_restart += dt;
        let limit = ctx.max_accel * soft_start_share(self.since_restart) * dt;
        let step = if change.norm() > limit {
            change * (limit / change.norm())
        } else {
            change
        };
        let accel = step / dt;
        self.velocity += step;
        self.position += self.velocity * dt;
        // Keep the reference on the measured tangent plane through the tip.
        let offset = self.position - ctx.tip;
        self.position -= n * n.dot(&offset);
        let mut r = ctx.at(self.position);
        r.velocity = self.velocity;
        r.acceleration = accel - n * n.dot(&accel);
        let r = ctx.clamp(r);
        self.position = r.position;
        r
    }

    fn restart(&mut self, tip: &Vector3<f64>) {
        self.position = *tip;
        self.velocity = Vector3::zeros();
        self.since_restart = 0.0;
    }

    /// Never by itself: the camera loop reports the end of its path.
    fn finished(&self, _tip: &Vector3<f64>, _criteria: &DoneCriteria) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_plan_the_reference_rests_at_the_restart_point_on_the_tangent_plane() {
        let mut g = CameraGuidance::default();
        let tip = Vector3::new(0.6, 0.02, 0.2);
        g.restart(&tip);
        let normal = Vector3::new(0.0, -0.34, 0.94).normalize();
        let ctx = TrackContext {
            t: 5.0,
            normal,
            ..TrackContext::resting(tip)
        };
        for _ in 0..100 {
            let r = g.track(&ctx);
            assert_eq!(r.velocity, Vector3::zeros());
            assert!((r.position - tip).norm() < 1e-15);
        }
        let criteria = DoneCriteria {
            tolerance: 1.0,
            settle_s: 0.0,
        };
        assert!(!g.finished(&tip, &criteria));
        assert_eq!(g.anchor(Anchor::Done), None);
    }

    #[test]
    fn after_a_restart_the_reference_leaves_rest_with_a_growing_acceleration() {
        let mut g = CameraGuidance::default();
        let tip = Vector3::new(0.6, 0.02, 0.2);
        g.restart(&tip);
        let dt = 1e-3;
        let ctx = TrackContext {
            dt,
            planned_velocity: Vector3::new(0.02, 0.0, 0.0),
            ..TrackContext::resting(tip)
        };
        let mut last = 0.0;
        for k in 1..=100 {
            let a = g.track(&ctx).acceleration.norm();
            // Below the full bound, growing, and the share's at this tick.
            let share = soft_start_share(f64::from(k) * dt);
            assert!((a - 0.2 * share).abs() < 1e-9, "tick {k}: {a}");
            assert!(a >= last);
            last = a;
        }
        assert!(last < 0.2 * 0.5, "{last}");
        // Past the soft start the bound is the whole of it.
        for _ in 0..200 {
            g.track(&ctx);
        }
        assert_eq!(soft_start_share(SOFT_START_S), 1.0);
    }
}
