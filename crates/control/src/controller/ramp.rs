//! The ramp's plan (SPEC §3 `Ramp`, with a slide added for friction, issue 21): how the force
//! reference rises from the touch to λ_d, and, on a first contact, the short slide that finds
//! the normal before the force is raised the rest of the way.
//!
//! Static friction holds the contact force anywhere in its cone (atan μ: 31° at μ = 0.6), so
//! a tool at rest cannot tell the surface's normal from the force's direction; it takes the
//! force's, which an approach down a slope leaves tilted by up to the cone. The first move
//! along the surface then shows the normal (friction acts against the slide, the normal
//! across it) and the estimate swings by that angle while the tip moves along a tangent plane
//! tilted as much: 28 % of λ_d on a 20 kN/m surface at μ = 0.3 when the calibration pass set
//! off. A slide out and back at part of λ_d, inside the ramp, finds the normal first; the
//! force then rises at rest along it, and sticking keeps it ([`crate::force`]).

use nalgebra::Vector3;
use std::f64::consts::PI;

use super::force_loop::ForceRamp;

/// The slide that opens a first ramp.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RampSlideParams {
    /// How far the tip slides out (and then back), m; 0: no slide.
    pub distance_m: f64,
    /// How long the out-and-back takes, s.
    pub duration_s: f64,
    /// The force it slides with, as a fraction of λ_d (the touch's force if that is higher).
    pub force_fraction: f64,
    /// How long the force takes to rise from the touch to the slide's, s.
    pub press_s: f64,
}

impl Default for RampSlideParams {
    /// 5 mm out and back in 1.5 s (10.5 mm/s at the fastest: past the normal estimate's
    /// sliding speed for 60 % of the time) at half of λ_d, reached in 0.5 s.
    fn default() -> Self {
        Self {
            distance_m: 5e-3,
            duration_s: 1.5,
            force_fraction: 0.5,
            press_s: 0.5,
        }
    }
}

/// The share of the slide's force below which its rate falls (full above it).
const SLIDE_PRESS_FULL: f64 = 0.8;
/// The share of the slide's force at and below which the slide is held.
const SLIDE_PRESS_HELD: f64 = 0.5;

/// How fast the slide runs with λ̂ against its force `slide_force`: 1 at
/// [`SLIDE_PRESS_FULL`] of it and above, down to 0 at [`SLIDE_PRESS_HELD`], linear between.
/// It slides in the tangent plane of a normal that friction may still tilt by up to atan μ,
/// so it lifts the tip at up to μ times its speed: 7.6 µm of a 0.76 N press on 100 kN/m go
/// in 10 ms at 10 mm/s and μ 0.08. Held while the press lacks, the slide leaves the force
/// loop the time to press back (and the normal estimate stays meanwhile: slowed, not held,
/// a tip creeping in stiction turned it 10° the wrong way).
pub(super) fn slide_rate(lambda: f64, slide_force: f64) -> f64 {
    if !(slide_force > 0.0 && lambda.is_finite()) {
        return 1.0;
    }
    ((lambda / slide_force - SLIDE_PRESS_HELD) / (SLIDE_PRESS_FULL - SLIDE_PRESS_HELD))
        .clamp(0.0, 1.0)
}

/// Where the slide has the tip relative to the ramp's anchor: offset, velocity and
/// acceleration, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct SlideSample {
    pub offset: Vector3<f64>,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
}

/// The slide of one ramp: its settings and the base-frame direction it takes (laid onto the
/// tangent plane of each tick's normal).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slide {
    params: RampSlideParams,
    towards: Vector3<f64>,
}

/// One ramp's plan: the force from `from` to `to`, with a slide at `slide_force` first when
/// there is one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RampPlan {
    from: f64,
    to: f64,
    ramp_s: f64,
    slide: Option<Slide>,
    slide_force: f64,
}

impl RampPlan {
    /// A ramp from the touch's force `from` to `to` over `ramp_s`, without a slide.
    pub fn direct(from: f64, to: f64, ramp_s: f64) -> Self {
        Self {
            from,
            to,
            ramp_s,
            slide: None,
            slide_force: from,
        }
    }

    /// The force the ramp began at, N.
    pub fn from(&self) -> f64 {
        self.from
    }

    /// A ramp that first presses to the slide's force, slides out and back along the tangent
    /// of `normal` nearer the base x or y axis, then ramps to `to` at rest; without a slide
    /// (`params.distance_m` 0) as [`RampPlan::direct`].
    pub fn with_slide(
        from: f64,
        to: f64,
        ramp_s: f64,
        params: &RampSlideParams,
        normal: &Vector3<f64>,
    ) -> Self {
        if params.distance_m <= 0.0 || params.duration_s <= 0.0 {
            return Self::direct(from, to, ramp_s);
        }
        let across = |axis: Vector3<f64>| axis - normal * normal.dot(&axis);
        let (x, y) = (across(Vector3::x()), across(Vector3::y()));
        let towards = if x.norm() >= y.norm() { x } else { y };
        let Some(towards) = towards.try_normalize(1e-6) else {
            return Self::direct(from, to, ramp_s);
        };
        Self {
            from,
            to,
            ramp_s,
            slide: Some(Slide {
                params: *params,
                towards,
            }),
            slide_force: from.max(params.force_fraction * to),
        }
    }

    /// When the slide starts and ends, s into the ramp (both 0 without one).
    fn slide_window(&self) -> (f64, f64) {
        self.slide.map_or((0.0, 0.0), |s| {
            (s.params.press_s, s.params.press_s + s.params.duration_s)
        })
    }

    /// How long the whole ramp lasts, s.
    pub fn duration(&self) -> f64 {
        self.slide_window().1 + self.ramp_s
    }

    /// Whether the ramp is sliding `elapsed` s in (the stiffness fit, which reads the tip's
    /// travel along the normal, leaves the slide out).
    pub fn sliding(&self, elapsed: f64) -> bool {
        let (start, end) = self.slide_window();
        self.slide.is_some() && (start..end).contains(&elapsed)
    }

    /// The force reference `elapsed` s in and its rate and acceleration: a smoothstep to the
    /// slide's force, held through the slide, a smoothstep to `to` (SPEC §3's ramp).
    pub fn force(&self, elapsed: f64) -> (f64, f64, f64) {
        let (start, end) = self.slide_window();
        let (ramp, since) = if self.slide.is_some() && elapsed < end {
            let press = ForceRamp {
                from: self.from,
                to: self.slide_force,
                duration: start,
            };
            (press, elapsed)
        } else {
            let ramp = ForceRamp {
                from: self.slide_force,
                to: self.to,
                duration: self.ramp_s,
            };
            (ramp, elapsed - end)
        };
        let (rate, accel) = ramp.rates(since);
        let settled = since >= ramp.duration;
        let (rate, accel) = if settled { (0.0, 0.0) } else { (rate, accel) };
        (ramp.value(since), rate, accel)
    }

    /// The slide `elapsed` s into the ramp, on the tangent plane of `normal`: `a (1 − cos
    /// 2πτ/T)/2` along it (out to `a` and back, at rest at both ends and at the turn), zero
    /// outside the slide.
    pub fn slide(&self, elapsed: f64, normal: &Vector3<f64>) -> SlideSample {
        let zero = SlideSample {
            offset: Vector3::zeros(),
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
        };
        let Some(slide) = self.slide.filter(|_| self.sliding(elapsed)) else {
            return zero;
        };
        let along = slide.towards - normal * normal.dot(&slide.towards);
        let Some(along) = along.try_normalize(1e-6) else {
            return zero;
        };
        let (a, period) = (slide.params.distance_m, slide.params.duration_s);
        let w = 2.0 * PI / period;
        let phase = w * (elapsed - slide.params.press_s);
        SlideSample {
            offset: along * (a * (1.0 - phase.cos()) / 2.0),
            velocity: along * (a * w * phase.sin() / 2.0),
            acceleration: along * (a * w * w * phase.cos() / 2.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn normal() -> Vector3<f64> {
        Vector3::new(0.3, -0.2, 1.0).normalize()
    }

    fn plan() -> RampPlan {
        RampPlan::with_slide(1.0, 10.0, 1.0, &RampSlideParams::default(), &normal())
    }

    #[test]
    fn the_slide_runs_while_the_tip_presses_and_is_held_when_it_lifts() {
        assert_eq!(slide_rate(1.0, 1.0), 1.0);
        assert_eq!(slide_rate(0.8, 1.0), 1.0);
        assert!((slide_rate(0.65, 1.0) - 0.5).abs() < 1e-12);
        assert_eq!(slide_rate(0.5, 1.0), 0.0);
        assert_eq!(slide_rate(0.0, 1.0), 0.0);
        assert_eq!(slide_rate(-1.0, 1.0), 0.0);
        // No force to compare with, or no reading: the plan's own pace.
        assert_eq!(slide_rate(0.3, 0.0), 1.0);
        assert_eq!(slide_rate(f64::NAN, 1.0), 1.0);
    }

    #[test]
    fn without_a_slide_the_ramp_is_spec_s_smoothstep() {
        let p = RampPlan::direct(1.0, 10.0, 1.0);
        let r = ForceRamp {
            from: 1.0,
            to: 10.0,
            duration: 1.0,
        };
        assert_eq!(p.duration(), 1.0);
        for e in [0.0, 0.2, 0.5, 0.9, 1.0, 1.5] {
            assert_relative_eq!(p.force(e).0, r.value(e), epsilon = 1e-12);
            assert!(!p.sliding(e));
            assert_eq!(p.slide(e, &normal()).offset, Vector3::zeros());
        }
        let none = RampSlideParams {
            distance_m: 0.0,
            ..RampSlideParams::default()
        };
        assert_eq!(RampPlan::with_slide(1.0, 10.0, 1.0, &none, &normal()), p);
    }

    #[test]
    fn the_force_presses_to_half_holds_through_the_slide_then_ramps_to_the_setpoint() {
        let p = plan();
        assert_relative_eq!(p.duration(), 3.0, epsilon = 1e-12);
        assert_relative_eq!(p.force(0.0).0, 1.0, epsilon = 1e-12);
        for e in [0.5, 1.0, 1.9, 1.999] {
            assert_relative_eq!(p.force(e).0, 5.0, epsilon = 1e-12);
            assert_eq!((p.force(e).1, p.force(e).2), (0.0, 0.0));
        }
        assert_relative_eq!(p.force(2.5).0, 7.5, epsilon = 1e-12);
        assert_relative_eq!(p.force(3.0).0, 10.0, epsilon = 1e-12);
        assert_relative_eq!(p.force(4.0).0, 10.0, epsilon = 1e-12);
        // A touch already past half of λ_d slides with its own force.
        let hard = RampPlan::with_slide(7.0, 10.0, 1.0, &RampSlideParams::default(), &normal());
        assert_relative_eq!(hard.force(1.0).0, 7.0, epsilon = 1e-12);
    }

    #[test]
    fn the_force_rates_are_the_derivatives_of_the_force() {
        let p = plan();
        let h = 1e-6;
        for e in [0.1, 0.3, 0.45, 2.1, 2.5, 2.9] {
            let (_, rate, accel) = p.force(e);
            let fd = (p.force(e + h).0 - p.force(e - h).0) / (2.0 * h);
            let fdd = (p.force(e + h).1 - p.force(e - h).1) / (2.0 * h);
            assert_relative_eq!(rate, fd, epsilon = 1e-5);
            assert_relative_eq!(accel, fdd, epsilon = 1e-3);
        }
    }

    #[test]
    fn the_slide_goes_out_along_the_tangent_plane_and_comes_back_at_rest() {
        let p = plan();
        let n = normal();
        assert!(!p.sliding(0.4) && p.sliding(0.5) && p.sliding(1.99) && !p.sliding(2.0));
        let out = p.slide(1.25, &n);
        assert_relative_eq!(out.offset.norm(), 5e-3, epsilon = 1e-12);
        assert_relative_eq!(out.velocity.norm(), 0.0, epsilon = 1e-12);
        for e in [0.5, 1.9999999] {
            let s = p.slide(e, &n);
            assert!(
                s.offset.norm() < 1e-9 && s.velocity.norm() < 1e-8,
                "{e}: {s:?}"
            );
        }
        let h = 1e-6;
        for e in [0.6, 0.9, 1.25, 1.7] {
            let s = p.slide(e, &n);
            for v in [s.offset, s.velocity, s.acceleration] {
                assert!(v.dot(&n).abs() < 1e-12, "off the tangent plane: {v:?}");
            }
            let fd = (p.slide(e + h, &n).offset - p.slide(e - h, &n).offset) / (2.0 * h);
            let fdd = (p.slide(e + h, &n).velocity - p.slide(e - h, &n).velocity) / (2.0 * h);
            assert_relative_eq!(s.velocity, fd, epsilon = 1e-7);
            assert_relative_eq!(s.acceleration, fdd, epsilon = 1e-5);
        }
        // Fastest a quarter of the way: a·π/T.
        let fastest = p.slide(0.875, &n).velocity.norm();
        assert_relative_eq!(fastest, 5e-3 * PI / 1.5, epsilon = 1e-9);
    }

    #[test]
    fn the_slide_takes_the_base_axis_more_across_the_normal() {
        let p = RampPlan::with_slide(
            1.0,
            10.0,
            1.0,
            &RampSlideParams::default(),
            &Vector3::new(0.6, 0.0, 0.8),
        );
        let s = p.slide(0.875, &Vector3::new(0.6, 0.0, 0.8));
        assert!(s.velocity.normalize().y.abs() > 0.999, "{s:?}");
    }
}
