//! Guidance: how the tip moves along the surface while the task presses on it (SPEC §3–§4).
//! The task state machine is one; what it follows is a [`Guidance`]: a known path
//! ([`PathGuidance`]), holding the contact point ([`HoldContact`]), or anything a user plugs
//! in — a waypoint list, a trajectory from their own planner. The uncalibrated camera's
//! reference (`CameraGuidance`) is the controller's own, made with
//! [`crate::Controller::with_camera`] and fed the camera loop's plan through
//! [`TrackContext::planned_velocity`]. Each implementation owns its state; none may allocate
//! per tick.

mod camera;
mod path;

pub(crate) use camera::CameraGuidance;
pub use path::PathGuidance;

use nalgebra::{Matrix3, Vector2, Vector3};

use crate::law::MotionReference;

/// When the task asks for an anchor: while the force ramps up, or after the path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    Ramp,
    Done,
}

/// When the path counts as finished at its end: the tip within `tolerance` (m, in x, y) of
/// the last point, or `settle_s` after the end of the path's timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DoneCriteria {
    pub tolerance: f64,
    pub settle_s: f64,
}

/// What a tick of tracking knows: the time, the measured tip, the surface's estimated normal
/// and the offset from the tip to the undeformed surface, the held position and orientation,
/// and the limits of the reference.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackContext {
    pub t: f64,
    pub dt: f64,
    pub tip: Vector3<f64>,
    pub normal: Vector3<f64>,
    /// `n_xy·δ̂`: the (x, y) shift from the undeformed surface to the tip sitting δ̂ inside it.
    pub shift: Vector2<f64>,
    /// The position the task holds (the contact's, when tracking has not moved it).
    pub hold: Vector3<f64>,
    pub rotation: Matrix3<f64>,
    /// `|p_d − p|` is limited to this, m.
    pub max_position_error: f64,
    /// Rate limit of a velocity plan, m/s² (SPEC §4: ≈ 0.2).
    pub max_accel: f64,
    /// The camera loop's planned velocity (SPEC §4), m/s; zero without a camera loop.
    pub planned_velocity: Vector3<f64>,
}

impl TrackContext {
    /// A reference at rest at `position`, with the held orientation.
    pub fn at(&self, position: Vector3<f64>) -> MotionReference {
        MotionReference {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            rotation: self.rotation,
        }
    }

    /// A point `(x, y)` of the undeformed surface, as the tip's target: shifted by the
    /// penetration and lifted onto the tangent plane through the tip.
    pub fn on_surface(&self, xy: Vector2<f64>) -> Vector3<f64> {
        lift_to_tangent_plane(xy - self.shift, &self.tip, &self.normal)
    }

    /// `(x, y)` lifted onto the tangent plane through the tip, unshifted.
    pub fn here(&self, xy: Vector2<f64>) -> Vector3<f64> {
        lift_to_tangent_plane(xy, &self.tip, &self.normal)
    }

    /// The reference with its position limited to `max_position_error` from the tip.
    pub fn clamp(&self, reference: MotionReference) -> MotionReference {
        clamp_to_tip(reference, &self.tip, self.max_position_error)
    }
}

/// `reference` with its position at most `limit` (m) from `tip`: `|p_d − p|` clamped.
pub fn clamp_to_tip(
    mut reference: MotionReference,
    tip: &Vector3<f64>,
    limit: f64,
) -> MotionReference {
    let error = reference.position - tip;
    if error.norm() > limit {
        reference.position = tip + error * (limit / error.norm());
    }
    reference
}

/// The tip's guidance along the surface, as the task state machine sees it.
pub trait Guidance: std::fmt::Debug + Send {
    /// Where the tip is held while the force ramps, or after the path, as (x, y) on the
    /// undeformed surface; `None` holds the (x, y) of the held position.
    fn anchor(&self, phase: Anchor) -> Option<Vector2<f64>>;

    /// One tick of tracking: the reference, limited by [`TrackContext::clamp`].
    fn track(&mut self, ctx: &TrackContext) -> MotionReference;

    /// Tracking (re)starts at `tip`: after the ramp, a calibration pass, a recovery.
    fn restart(&mut self, _tip: &Vector3<f64>) {}

    /// Whether the path is complete with the tip at `tip`.
    fn finished(&self, tip: &Vector3<f64>, criteria: &DoneCriteria) -> bool;

    /// Arc length along the path so far, m, where the guidance knows it.
    fn progress(&self) -> Option<f64> {
        None
    }
}

/// No path: after the ramp, hold the contact point (force control only).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HoldContact;

impl Guidance for HoldContact {
    fn anchor(&self, _phase: Anchor) -> Option<Vector2<f64>> {
        None
    }

    fn track(&mut self, ctx: &TrackContext) -> MotionReference {
        ctx.clamp(ctx.at(ctx.here(ctx.hold.xy())))
    }

    fn finished(&self, _tip: &Vector3<f64>, _criteria: &DoneCriteria) -> bool {
        true
    }
}

/// `(x, y)` lifted onto the plane through `p` with normal `n`: `z = p_z − (n_x Δx + n_y Δy)/n_z`.
pub fn lift_to_tangent_plane(xy: Vector2<f64>, p: &Vector3<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    let nz = if n.z.abs() < 1e-3 {
        1e-3f64.copysign(n.z)
    } else {
        n.z
    };
    let z = p.z - (n.x * (xy.x - p.x) + n.y * (xy.y - p.y)) / nz;
    Vector3::new(xy.x, xy.y, z)
}

/// A horizontal `(v_x, v_y)` lifted into the tangent plane with normal `n`.
pub fn lift_vector(v: Vector2<f64>, n: &Vector3<f64>) -> Vector3<f64> {
    let nz = if n.z.abs() < 1e-3 {
        1e-3f64.copysign(n.z)
    } else {
        n.z
    };
    Vector3::new(v.x, v.y, -(n.x * v.x + n.y * v.y) / nz)
}

#[cfg(test)]
impl TrackContext {
    /// A tick's context for the guidances' tests: the tip at `tip` on a horizontal surface,
    /// holding there, no plan (a test overrides what it needs with `..`).
    pub(crate) fn resting(tip: Vector3<f64>) -> Self {
        Self {
            t: 0.0,
            dt: 1e-3,
            tip,
            normal: Vector3::z(),
            shift: Vector2::zeros(),
            hold: tip,
            rotation: Matrix3::identity(),
            max_position_error: 0.005,
            max_accel: 0.2,
            planned_velocity: Vector3::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx() -> TrackContext {
        TrackContext {
            t: 1.0,
            dt: 1e-3,
            tip: Vector3::new(0.6, 0.0, 0.2),
            normal: Vector3::new(0.0, -0.34, 0.94).normalize(),
            shift: Vector2::new(0.0, -1e-4),
            hold: Vector3::new(0.61, 0.01, 0.3),
            rotation: Matrix3::identity(),
            max_position_error: 0.005,
            max_accel: 0.2,
            planned_velocity: Vector3::zeros(),
        }
    }

    #[test]
    fn lifted_points_and_vectors_lie_in_the_tangent_plane() {
        let c = ctx();
        for xy in [Vector2::new(0.62, 0.03), Vector2::new(0.5, -0.1)] {
            let p = c.here(xy);
            assert!(c.normal.dot(&(p - c.tip)).abs() < 1e-12);
            assert_eq!(p.xy(), xy);
            let v = lift_vector(xy, &c.normal);
            assert!(c.normal.dot(&v).abs() < 1e-12);
        }
        // The shift moves the target by −shift in (x, y).
        let xy = Vector2::new(0.62, 0.03);
        assert!((c.on_surface(xy).xy() - (xy - c.shift)).norm() < 1e-15);
    }

    #[test]
    fn the_clamp_limits_the_position_error_only() {
        let c = ctx();
        let far = c.at(c.tip + Vector3::new(0.1, 0.0, 0.0));
        let clamped = c.clamp(far);
        assert!(((clamped.position - c.tip).norm() - 0.005).abs() < 1e-12);
        let near = c.at(c.tip + Vector3::new(0.001, 0.0, 0.0));
        assert_eq!(c.clamp(near), near);
    }

    #[test]
    fn holding_the_contact_stays_at_the_held_xy_and_is_finished_at_once() {
        let c = ctx();
        let mut g = HoldContact;
        let r = g.track(&c);
        assert_eq!(r, c.clamp(c.at(c.here(c.hold.xy()))));
        assert!(g.finished(
            &c.tip,
            &DoneCriteria {
                tolerance: 0.0,
                settle_s: 0.0
            }
        ));
        assert_eq!(g.anchor(Anchor::Ramp), None);
        assert!(g.progress().is_none());
    }
}
