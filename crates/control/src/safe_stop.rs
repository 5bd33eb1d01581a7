//! The reaction to every fault (SPEC §3 `Failed`): hold the tangential pose measured at the
//! failure, bring the contact force to zero along the last normal and retract; in free space,
//! hold the measured pose.
//!
//! On the surface, when the force sensing is still trusted, the force reference is ramped from
//! its value at the failure to zero along a smoothstep over [`FORCE_RAMP_S`] under force control
//! (the tip's tangential position held); then, under position control, the tip is drawn back
//! [`RETRACT_M`] along the last normal over [`RETRACT_S`] and held there. When the fault is in
//! the force sensing itself, the ramp is skipped: the retract starts at once, and the surface's
//! own compliance unloads the tool within the first fraction of a millimetre.

use nalgebra::Vector3;

/// Duration of the force ramp-down, s.
pub const FORCE_RAMP_S: f64 = 0.5;
/// Distance of the retract along the last normal, m.
pub const RETRACT_M: f64 = 0.005;
/// Duration of the retract, s.
pub const RETRACT_S: f64 = 0.5;

/// `3x² − 2x³` on `[0, 1]` and its derivative.
fn smoothstep(x: f64) -> (f64, f64) {
    let x = x.clamp(0.0, 1.0);
    (x * x * (3.0 - 2.0 * x), 6.0 * x * (1.0 - x))
}

/// What the safe stop asks of the hybrid law this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeStopCommand {
    /// Tip position reference, m (base frame), with its velocity and acceleration.
    pub position: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    /// Force reference λ_d(t), N; meaningful only when `force_active`.
    pub lambda_ref: f64,
    /// The force loop is on (the ramp-down phase).
    pub force_active: bool,
}

/// How the stop began.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeStopStart {
    /// Time of the failure, s.
    pub t: f64,
    /// The tip position measured at (or last before) the failure; `None` when no valid
    /// measurement exists yet (a fault on the first tick): the first valid one is taken.
    pub anchor: Option<Vector3<f64>>,
    /// The last surface normal estimate (unit, outward).
    pub normal: Vector3<f64>,
    /// The force reference in use at the failure, N.
    pub lambda_ref: f64,
    /// The tool was on (or being pressed towards) the surface.
    pub pressing: bool,
    /// The force sensing can still be used to ramp the force down.
    pub trust_force: bool,
}

/// The state of one safe stop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafeStop {
    start: SafeStopStart,
    /// Where the retract begins (the tip when the ramp ended), once it has begun.
    retract_from: Option<(f64, Vector3<f64>)>,
}

impl SafeStop {
    /// A stop that begins as `start` says.
    pub fn new(start: SafeStopStart) -> Self {
        let normal = start.normal.try_normalize(1e-9).unwrap_or_else(Vector3::z);
        Self {
            start: SafeStopStart { normal, ..start },
            retract_from: None,
        }
    }

    /// The anchor: the measured tip position the stop holds (tangentially).
    pub fn anchor(&self) -> Option<Vector3<f64>> {
        self.start.anchor
    }

    /// Whether the stop ramps the force down before retracting.
    fn ramps_force(&self) -> bool {
        self.start.pressing && self.start.trust_force && self.start.lambda_ref > 0.0
    }

    /// The command at time `t` with the tip measured at `tip`.
    pub fn command(&mut self, t: f64, tip: &Vector3<f64>) -> SafeStopCommand {
        let anchor = *self.start.anchor.get_or_insert(*tip);
        let n = self.start.normal;
        let still = |position| SafeStopCommand {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            lambda_ref: 0.0,
            force_active: false,
        };
        if !self.start.pressing {
            return still(anchor);
        }
        let elapsed = t - self.start.t;
        if self.ramps_force() && elapsed < FORCE_RAMP_S && self.retract_from.is_none() {
            let (s, _) = smoothstep(elapsed / FORCE_RAMP_S);
            // The anchor's tangential position on the plane through the tip: the normal is
            // left to the force loop.
            let position = anchor + n * n.dot(&(tip - anchor));
            return SafeStopCommand {
                lambda_ref: self.start.lambda_ref * (1.0 - s),
                force_active: true,
                ..still(position)
            };
        }
        let (since, from) = *self.retract_from.get_or_insert_with(|| {
            // The retract starts from the anchor's tangential position at the tip's depth.
            (t, anchor + n * n.dot(&(tip - anchor)))
        });
        let x = (t - since) / RETRACT_S;
        let (s, ds) = smoothstep(x);
        let dds = if (0.0..=1.0).contains(&x) {
            6.0 - 12.0 * x
        } else {
            0.0
        };
        SafeStopCommand {
            position: from + n * (RETRACT_M * s),
            velocity: n * (RETRACT_M * ds / RETRACT_S),
            acceleration: n * (RETRACT_M * dds / (RETRACT_S * RETRACT_S)),
            lambda_ref: 0.0,
            force_active: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn start(pressing: bool, trust_force: bool) -> SafeStopStart {
        SafeStopStart {
            t: 10.0,
            anchor: Some(Vector3::new(0.6, 0.0, 0.2)),
            normal: Vector3::z(),
            lambda_ref: 3.0,
            pressing,
            trust_force,
        }
    }

    #[test]
    fn in_free_space_the_measured_pose_is_held() {
        let mut stop = SafeStop::new(start(false, true));
        for t in [10.0, 10.3, 11.0, 20.0] {
            let c = stop.command(t, &Vector3::new(0.61, 0.01, 0.25));
            assert_eq!(c.position, Vector3::new(0.6, 0.0, 0.2));
            assert!(!c.force_active);
            assert_eq!(c.velocity, Vector3::zeros());
        }
    }

    #[test]
    fn a_first_tick_fault_takes_the_first_valid_measurement_as_anchor() {
        let mut stop = SafeStop::new(SafeStopStart {
            anchor: None,
            ..start(false, false)
        });
        let tip = Vector3::new(0.52, -0.1, 0.22);
        assert_eq!(stop.command(0.001, &tip).position, tip);
        assert_eq!(stop.command(0.5, &Vector3::zeros()).position, tip);
        assert_eq!(stop.anchor(), Some(tip));
    }

    #[test]
    fn on_the_surface_the_force_ramps_to_zero_then_the_tip_retracts_5_mm() {
        let mut stop = SafeStop::new(start(true, true));
        let tip = Vector3::new(0.605, 0.002, 0.1994);
        let c = stop.command(10.0, &tip);
        assert!(c.force_active);
        assert_relative_eq!(c.lambda_ref, 3.0);
        // Tangentially at the anchor, normally where the tip is.
        assert_relative_eq!(c.position, Vector3::new(0.6, 0.0, 0.1994), epsilon = 1e-12);
        let mid = stop.command(10.25, &tip);
        assert_relative_eq!(mid.lambda_ref, 1.5, epsilon = 1e-12);
        let mut last = f64::INFINITY;
        for k in 0..50 {
            let c = stop.command(10.0 + k as f64 * 0.01, &tip);
            assert!(c.lambda_ref <= last + 1e-12, "the ramp goes up");
            last = c.lambda_ref;
        }
        let c = stop.command(10.5, &tip);
        assert!(!c.force_active);
        assert_relative_eq!(c.position.z, 0.1994, epsilon = 1e-12);
        let end = stop.command(11.2, &tip);
        assert_relative_eq!(
            end.position,
            Vector3::new(0.6, 0.0, 0.1994 + RETRACT_M),
            epsilon = 1e-12
        );
        assert_eq!(end.velocity, Vector3::zeros());
    }

    #[test]
    fn an_untrusted_force_sensor_skips_the_ramp_and_retracts_at_once() {
        let mut stop = SafeStop::new(start(true, false));
        let tip = Vector3::new(0.6, 0.0, 0.1994);
        let c = stop.command(10.0, &tip);
        assert!(!c.force_active);
        assert_eq!(c.position, tip);
        let half = stop.command(10.25, &tip);
        assert_relative_eq!(half.position.z, 0.1994 + 0.5 * RETRACT_M, epsilon = 1e-12);
        assert!(half.velocity.z > 0.0);
        let done = stop.command(12.0, &tip);
        assert_relative_eq!(done.position.z, 0.1994 + RETRACT_M, epsilon = 1e-12);
    }

    #[test]
    fn the_retract_follows_the_last_normal_and_its_velocity_is_the_derivative() {
        let n = Vector3::new(0.0, -0.34202, 0.93969).normalize();
        let mut stop = SafeStop::new(SafeStopStart {
            normal: n * 3.0,
            ..start(true, false)
        });
        let tip = Vector3::new(0.6, 0.0, 0.2);
        let h = 1e-6;
        let a = stop.command(10.2, &tip);
        let b = stop.command(10.2 + h, &tip);
        assert_relative_eq!((b.position - a.position) / h, a.velocity, epsilon = 1e-6);
        let end = stop.command(11.0, &tip);
        assert_relative_eq!((end.position - tip).normalize(), n, epsilon = 1e-9);
        assert_relative_eq!((end.position - tip).norm(), RETRACT_M, epsilon = 1e-12);
    }
}
