//! Compliant contact (SPEC §1): Kelvin–Voigt along the normal, no adhesion, no force before
//! touching; and Coulomb friction with stiction (not in the paper), an elasto-plastic
//! ("bristle") model: while the tip sticks, the surface holds it with a stiff tangential spring
//! and damper anchored where it stuck; once that force would exceed `μ f_n` the tip slides
//! against `μ f_n`, the anchor dragged along. The tip so holds still below the breakaway force
//! and slides at `μ f_n` at any speed.

use nalgebra::Vector3;

use crate::surface::Surface;

/// Stiffness of the tangential spring that holds a sticking tip, N/m: `μ f_n` is reached within
/// 0.12 mm at 12 N and μ = 0.6, the envelope's largest friction force.
pub const STICK_STIFFNESS_N_PER_M: f64 = 1e5;
/// Damping of a sticking tip, N·s/m (about a third of critical for 1 kg at the tip).
pub const STICK_DAMPING_NS_PER_M: f64 = 200.0;

/// Contact law parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KelvinVoigt {
    /// Stiffness `k`, N/m.
    pub stiffness: f64,
    /// Damping `b`, N·s/m.
    pub damping: f64,
    /// Coulomb friction coefficient μ (0: frictionless).
    pub friction: f64,
}

/// The contact's tangential state: the stretch of the spring holding a sticking tip, in the
/// tangent plane, from the anchor to the tip, m (zero out of contact and without friction).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Stick {
    pub stretch: Vector3<f64>,
}

/// The contact at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// Force of the surface on the tool tip, base frame, N.
    pub force: Vector3<f64>,
    /// Normal force magnitude `f_n ≥ 0`, N.
    pub normal_force: f64,
    /// Penetration `δ = −signed distance` (negative: not touching), m.
    pub penetration: f64,
    /// Outward normal at the contact.
    pub normal: Vector3<f64>,
}

impl KelvinVoigt {
    /// The contact without friction: `f_n = max(0, kδ + bδ̇)` for `δ > 0`, else 0, with
    /// `δ̇ = −n·v` (SPEC §1).
    pub fn normal_contact(
        &self,
        surface: &impl Surface,
        tip: &Vector3<f64>,
        tip_velocity: &Vector3<f64>,
    ) -> ContactState {
        let penetration = -surface.signed_distance(tip);
        let normal = surface.normal(tip);
        if penetration <= 0.0 {
            return ContactState {
                force: Vector3::zeros(),
                normal_force: 0.0,
                penetration,
                normal,
            };
        }
        let rate = -normal.dot(tip_velocity);
        let normal_force = (self.stiffness * penetration + self.damping * rate).max(0.0);
        ContactState {
            force: normal * normal_force,
            normal_force,
            penetration,
            normal,
        }
    }

    /// One integration step of `dt` s: the contact with the tip at `tip` moving at
    /// `tip_velocity`, and the stick advanced (the tip's tangential motion stretches it; past
    /// `μ f_n` it slides).
    pub fn step(
        &self,
        surface: &impl Surface,
        tip: &Vector3<f64>,
        tip_velocity: &Vector3<f64>,
        stick: &mut Stick,
        dt: f64,
    ) -> ContactState {
        let (contact, after) = self.held(surface, tip, tip_velocity, stick, dt);
        *stick = after;
        contact
    }

    /// The contact with the tip at `tip` moving at `tip_velocity` and held by `stick`, which
    /// is left as it is (what a sensor sees between steps).
    pub fn at(
        &self,
        surface: &impl Surface,
        tip: &Vector3<f64>,
        tip_velocity: &Vector3<f64>,
        stick: &Stick,
    ) -> ContactState {
        self.held(surface, tip, tip_velocity, stick, 0.0).0
    }

    /// The contact held by `stick` after the tip's tangential motion has stretched it for
    /// `dt` s (0: as it is), and the stick after (none out of contact or without friction).
    fn held(
        &self,
        surface: &impl Surface,
        tip: &Vector3<f64>,
        tip_velocity: &Vector3<f64>,
        stick: &Stick,
        dt: f64,
    ) -> (ContactState, Stick) {
        let mut contact = self.normal_contact(surface, tip, tip_velocity);
        if self.friction <= 0.0 || contact.normal_force <= 0.0 {
            return (contact, Stick::default());
        }
        let n = contact.normal;
        let slide = tip_velocity - n * n.dot(tip_velocity);
        let stretched = stick.stretch + slide * dt;
        let stretched = stretched - n * n.dot(&stretched);
        let (friction, stretch) = self.friction_of(contact.normal_force, &stretched, &slide);
        contact.force += friction;
        (contact, Stick { stretch })
    }

    /// The friction force on a tip held by a spring stretched by `stretch` while it slides at
    /// `slide` (both tangent), and the stretch after: the spring and damper's force
    /// `−(k_s s + b_s v)` while it is within `μ f_n` (sticking); past it, `μ f_n` along it and the
    /// anchor dragged to where the spring alone carries `μ f_n` (sliding: the return to the
    /// cone), so that a tip that stops is held back, never pushed on.
    fn friction_of(
        &self,
        normal_force: f64,
        stretch: &Vector3<f64>,
        slide: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let trial = -(stretch * STICK_STIFFNESS_N_PER_M + slide * STICK_DAMPING_NS_PER_M);
        let limit = self.friction * normal_force;
        let size = trial.norm();
        if size <= limit {
            return (trial, *stretch);
        }
        let force = trial * (limit / size);
        (force, -force / STICK_STIFFNESS_N_PER_M)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::Plane;

    fn table() -> Plane {
        Plane {
            point: Vector3::zeros(),
            normal: Vector3::z(),
        }
    }

    fn law(friction: f64) -> KelvinVoigt {
        KelvinVoigt {
            stiffness: 5e3,
            damping: 30.0,
            friction,
        }
    }

    #[test]
    fn no_force_before_touching_and_no_adhesion_when_leaving_fast() {
        let plane = table();
        let law = law(0.0);
        let above = law.normal_contact(&plane, &Vector3::new(0.0, 0.0, 1e-6), &Vector3::zeros());
        assert_eq!(above.normal_force, 0.0);
        let pressing = law.normal_contact(
            &plane,
            &Vector3::new(0.0, 0.0, -1e-3),
            &Vector3::new(0.0, 0.0, -0.01),
        );
        assert!((pressing.normal_force - (5.0 + 0.3)).abs() < 1e-12);
        let leaving = law.normal_contact(
            &plane,
            &Vector3::new(0.0, 0.0, -1e-4),
            &Vector3::new(0.0, 0.0, 0.1),
        );
        assert_eq!(leaving.normal_force, 0.0, "kδ + bδ̇ < 0 must not pull");
    }

    /// A 1 kg slider pressed 1 mm into the table (5 N), pushed along x from rest by a force
    /// that grows to `push` N over the first second and then stays (a load applied, not
    /// struck), for `seconds` s, integrated as the plant does (semi-implicit Euler at 2 kHz):
    /// its position and speed along x at the end.
    fn slide(friction: f64, push: f64, seconds: f64) -> (f64, f64) {
        let (law, plane, dt, mass) = (law(friction), table(), 5e-4, 1.0);
        let mut stick = Stick::default();
        let (mut x, mut v) = (0.0, 0.0);
        for k in 0..(seconds / dt).round() as usize {
            let tip = Vector3::new(x, 0.0, -1e-3);
            let c = law.step(&plane, &tip, &Vector3::new(v, 0.0, 0.0), &mut stick, dt);
            let load = push * (k as f64 * dt).min(1.0);
            v += (load + c.force.x) / mass * dt;
            x += v * dt;
        }
        (x, v)
    }

    #[test]
    fn below_the_breakaway_force_the_slider_holds_still() {
        for mu in [0.1, 0.3, 0.6] {
            let limit = mu * 5.0;
            for push in [0.2 * limit, 0.5 * limit, 0.95 * limit] {
                let (x, v) = slide(mu, push, 3.0);
                // Only the holding spring's stretch, and no creep.
                assert!(
                    x.abs() <= 1.01 * push / STICK_STIFFNESS_N_PER_M,
                    "μ {mu}: x {x}"
                );
                assert!(v.abs() < 1e-9, "μ {mu}, {push} N: still moving at {v} m/s");
            }
        }
    }

    #[test]
    fn past_the_breakaway_force_the_slider_accelerates_against_mu_fn() {
        for mu in [0.1, 0.3, 0.6] {
            let limit = mu * 5.0;
            let push = 1.5 * limit;
            // Sliding from when the load passes μ f_n (at 1/1.5 s), then at `push` from 1 s.
            let (_, v) = slide(mu, push, 2.0);
            let expected = (push - limit) * (0.5 * (1.0 - 1.0 / 1.5) + 1.0);
            assert!(((v - expected) / expected).abs() < 0.01, "μ {mu}: {v} m/s");
        }
    }

    #[test]
    fn sliding_at_any_speed_the_friction_is_mu_fn_against_the_motion() {
        let (law, plane, dt) = (law(0.4), table(), 5e-4);
        for speed in [0.5e-3, 2e-3, 10e-3, 50e-3] {
            let mut stick = Stick::default();
            let v = Vector3::new(speed * 0.6, speed * 0.8, 0.0);
            let mut c = law.normal_contact(&plane, &Vector3::zeros(), &v);
            for k in 0..2000 {
                let tip = Vector3::new(0.0, 0.0, -1e-3) + v * (k as f64 * dt);
                c = law.step(&plane, &tip, &v, &mut stick, dt);
            }
            let tangential = Vector3::new(c.force.x, c.force.y, 0.0);
            let limit = 0.4 * c.normal_force;
            assert!(
                ((tangential.norm() - limit) / limit).abs() < 1e-9,
                "{speed} m/s"
            );
            assert!((tangential.normalize() + v.normalize()).norm() < 1e-9);
        }
    }

    #[test]
    fn a_slider_that_stops_is_held_back_not_pushed_on() {
        let (law, plane, dt) = (law(0.3), table(), 5e-4);
        let mut stick = Stick::default();
        let tip = |x: f64| Vector3::new(x, 0.0, -1e-3);
        let v = Vector3::new(0.02, 0.0, 0.0);
        for k in 0..400 {
            law.step(&plane, &tip(0.02 * k as f64 * dt), &v, &mut stick, dt);
        }
        let stopped = law.step(&plane, &tip(0.004), &Vector3::zeros(), &mut stick, dt);
        assert!(stopped.force.x < 0.0, "{}", stopped.force.x);
        assert!(-stopped.force.x <= 0.3 * stopped.normal_force * (1.0 + 1e-12));
        // What a sensor sees between steps is the same hold.
        let seen = law.at(&plane, &tip(0.004), &Vector3::zeros(), &stick);
        assert!((seen.force - stopped.force).norm() < 1e-12);
    }

    #[test]
    fn without_friction_or_out_of_contact_there_is_no_stick() {
        let plane = table();
        let mut stick = Stick {
            stretch: Vector3::new(1e-4, 0.0, 0.0),
        };
        let tip = Vector3::new(0.0, 0.0, -1e-3);
        let v = Vector3::new(0.01, 0.0, 0.0);
        let c = law(0.0).step(&plane, &tip, &v, &mut stick, 5e-4);
        assert_eq!(c, law(0.0).normal_contact(&plane, &tip, &v));
        assert_eq!(stick, Stick::default());
        let mut stick = Stick {
            stretch: Vector3::new(1e-4, 0.0, 0.0),
        };
        let above = Vector3::new(0.0, 0.0, 1e-3);
        let c = law(0.5).step(&plane, &above, &v, &mut stick, 5e-4);
        assert_eq!((c.force, stick), (Vector3::zeros(), Stick::default()));
    }
}
