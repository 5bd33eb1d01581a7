//! The references stage: the motion and force references of each state (SPEC §3) — the
//! guidance's while tracking, the safe stop's once failed, held while the F/T is silent.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

use super::patterns::{pass_rate, turn_speed_limit, PASS_TURN_SCALE_TIME_S};
use super::ramp::slide_rate;
use super::task::{SensorPause, Task};
use super::{ControllerParams, OrientationMode, TaskState};
use crate::force::ContactEstimate;
use crate::guidance::{clamp_to_tip, lift_to_tangent_plane, Anchor, Guidance, TrackContext};
use crate::law::{MotionReference, TipState};
use crate::safe_stop::{SafeStop, SafeStopStart};

/// What the hybrid law follows this tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct References {
    pub motion: MotionReference,
    /// The force reference λ_ref(t), N (0 when the force loop is off).
    pub lambda_ref: f64,
    /// Whether the force loop is on: the tool presses on the surface.
    pub force_active: bool,
}

impl References {
    /// Position control alone.
    fn free(motion: MotionReference) -> Self {
        Self {
            motion,
            lambda_ref: 0.0,
            force_active: false,
        }
    }

    /// Force control along the normal at `lambda_ref`, motion across it.
    fn pressing(motion: MotionReference, lambda_ref: f64) -> Self {
        Self {
            motion,
            lambda_ref,
            force_active: true,
        }
    }
}

/// What the references are made from.
#[derive(Debug, Clone, Copy)]
pub(super) struct ReferenceInputs<'a> {
    pub params: &'a ControllerParams,
    pub approach_dir: &'a Vector3<f64>,
    /// The stiffness that gives the tip's depth, N/m, once there is one
    /// ([`crate::stiffness::StiffnessEstimator::depth_stiffness`]).
    pub depth_stiffness: Option<f64>,
    pub t: f64,
    pub dt: f64,
    pub tip: &'a TipState,
    pub contact: &'a ContactEstimate,
    /// The camera loop's planned velocity (SPEC §4), m/s; zero without one.
    pub planned_velocity: Vector3<f64>,
}

/// The surface as the references see it this tick: the tip, the normal estimate, the shift of
/// a point of the undeformed surface to the tip sitting δ̂ inside it, the desired rotation.
struct Surface {
    tip: Vector3<f64>,
    normal: Vector3<f64>,
    shift: Vector2<f64>,
    rotation: Matrix3<f64>,
}

impl Surface {
    /// A reference at rest at `position`.
    fn hold(&self, position: Vector3<f64>) -> MotionReference {
        MotionReference {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            rotation: self.rotation,
        }
    }

    /// `xy` of the undeformed surface as the tip's target on the tangent plane.
    fn on_plane(&self, xy: Vector2<f64>) -> Vector3<f64> {
        lift_to_tangent_plane(xy - self.shift, &self.tip, &self.normal)
    }

    /// `xy` on the tangent plane through the tip, unshifted.
    fn here(&self, xy: Vector2<f64>) -> Vector3<f64> {
        lift_to_tangent_plane(xy, &self.tip, &self.normal)
    }

    /// The anchor the guidance gives for `phase`, or the held position's `xy`: while the
    /// force ramps, the held position is where the tip touched the undeformed surface, and the
    /// tip sinks along the normal below it (on a 32° slope, 11 mm into a soft surface sinking
    /// straight down would put its projection 6 mm off the touch); after the path it is the
    /// tip, already sunk.
    fn anchor(&self, guidance: &dyn Guidance, phase: Anchor, hold: &Vector3<f64>) -> Vector3<f64> {
        match (guidance.anchor(phase), phase) {
            (Some(xy), _) => self.on_plane(xy),
            (None, Anchor::Ramp) => self.on_plane(hold.xy()),
            (None, Anchor::Done) => self.here(hold.xy()),
        }
    }
}

/// The references of `task`'s state at `x.t`. Also records the contact offset `n̂·δ̂` (tip to
/// the undeformed surface) in the task, and starts the safe stop of a failure that had none.
#[inline]
pub(super) fn references(
    task: &mut Task,
    guidance: &mut dyn Guidance,
    x: &ReferenceInputs,
) -> References {
    let p = x.params;
    let n = x.contact.normal;
    // The tip sits δ inside a compliant surface; aim it so that its projection along the
    // normal onto the undeformed surface — where the path is drawn — lies on the path: shift
    // the target by −n_xy·δ̂ with δ̂ = λ̂/k̂, k̂ the first ramp's secant (the depth it held
    // at the force it reached) or the latest estimate.
    let depth = x.depth_stiffness.map_or(0.0, |k| {
        (x.contact.lambda / k).clamp(0.0, p.max_penetration_m)
    });
    task.surface_offset = n * depth;
    let surface = Surface {
        tip: x.tip.position,
        normal: n,
        shift: Vector2::new(n.x, n.y) * depth,
        rotation: desired_rotation(p.orientation, &task.start_rotation, &n),
    };
    if let (Some(pause), false) = (&task.pause, task.state == TaskState::Failed) {
        return paused(pause, &surface);
    }
    let elapsed = task.elapsed(x.t);
    let lambda_d = p.force;
    match task.state {
        TaskState::Tare => References::free(surface.hold(task.hold_position)),
        TaskState::Calibrate => calibration(task, &surface, x),
        TaskState::Approach => {
            let dir = *x.approach_dir;
            let mut r = surface.hold(task.hold_position + dir * (p.approach_speed * elapsed));
            r.velocity = dir * p.approach_speed;
            References::free(r)
        }
        TaskState::Lost => {
            let dir = -n;
            let mut r = surface.hold(task.hold_position + dir * (p.approach_speed * elapsed));
            r.velocity = dir * p.approach_speed;
            References::free(r)
        }
        TaskState::Ramp => {
            let anchor = surface.anchor(guidance, Anchor::Ramp, &task.hold_position);
            // The slide runs only while the tip presses: one that lifts it off (its
            // tangent plane a normal still tilted by friction) is held back.
            let mut at = task.ramp_time(x.t);
            let mut rate = 1.0;
            if task.ramp.sliding(at) {
                rate = slide_rate(x.contact.lambda, task.ramp.force(at).0);
                task.ramp_held_s += (1.0 - rate) * x.dt;
                at = task.ramp_time(x.t);
            }
            task.slide_rate = rate;
            let slide = task.ramp.slide(at, &n);
            let mut r = surface.hold(anchor + slide.offset);
            r.velocity = slide.velocity * rate;
            r.acceleration = slide.acceleration * (rate * rate);
            References::pressing(r, task.ramp.force(at).0)
        }
        TaskState::Track => References::pressing(track(task, guidance, &surface, x), lambda_d),
        TaskState::Done => {
            let anchor = surface.anchor(guidance, Anchor::Done, &task.hold_position);
            References::pressing(surface.hold(anchor), lambda_d)
        }
        TaskState::Hold => {
            let mut r = surface.hold(surface.here(task.hold_position.xy()));
            if let Some(turn) = task.recovery.rotation(x.t) {
                r.rotation = turn * r.rotation;
            }
            References::pressing(r, lambda_d)
        }
        TaskState::Failed => safe_stop(task, &surface, x.t),
    }
}

/// A silent F/T: everything stops where it is; on the surface the normal is left to the force
/// loop (riding on the model), the force reference kept.
fn paused(pause: &SensorPause, surface: &Surface) -> References {
    let n = surface.normal;
    let position = if pause.force_active {
        pause.position + n * n.dot(&(surface.tip - pause.position))
    } else {
        pause.position
    };
    References {
        motion: surface.hold(position),
        lambda_ref: pause.lambda_ref,
        force_active: pause.force_active,
    }
}

/// `Track`: the guidance's reference along the surface.
fn track(
    task: &Task,
    guidance: &mut dyn Guidance,
    surface: &Surface,
    x: &ReferenceInputs,
) -> MotionReference {
    let ctx = TrackContext {
        t: x.t,
        dt: x.dt,
        tip: x.tip.position,
        normal: surface.normal,
        shift: surface.shift,
        hold: task.hold_position,
        rotation: surface.rotation,
        max_position_error: x.params.max_position_error,
        max_accel: x.params.vision_max_accel,
        planned_velocity: x.planned_velocity,
    };
    guidance.track(&ctx)
}

/// `Calibrate`: the pattern traced in free space, or on the surface under force control (its
/// points lifted onto the measured tangent plane, the normal left to the force loop). On the
/// surface the pattern's clock runs at [`pass_rate`] of the tip's lag behind it, slowed for
/// its sharp turns ([`turn_speed_limit`]), its velocity and acceleration scaled to match.
fn calibration(task: &mut Task, surface: &Surface, x: &ReferenceInputs) -> References {
    let Some(pattern) = &task.pattern else {
        return References::free(surface.hold(task.hold_position));
    };
    let s = pattern.sample(task.pattern_clock);
    if !task.pattern_on_surface {
        task.pattern_clock += x.dt;
        let mut r = surface.hold(s.position);
        r.velocity = s.velocity;
        r.acceleration = s.acceleration;
        return References::free(r);
    }
    let n = surface.normal;
    let tip = x.tip.position;
    let onto = |v: Vector3<f64>| v - n * n.dot(&v);
    let lag = onto(s.position - tip).norm();
    let limit = turn_speed_limit(pattern, task.pattern_clock);
    let follow = (x.dt / PASS_TURN_SCALE_TIME_S).min(1.0);
    task.pattern_turn_scale += (limit - task.pattern_turn_scale) * follow;
    let rate = pass_rate(lag, onto(x.tip.velocity).norm(), onto(s.velocity).norm())
        .min(task.pattern_turn_scale);
    task.pattern_clock += x.dt * rate;
    let mut r = surface.hold(tip + onto(s.position - tip));
    r.velocity = onto(s.velocity) * rate;
    r.acceleration = onto(s.acceleration) * (rate * rate);
    let r = clamp_to_tip(r, &tip, x.params.max_position_error);
    References::pressing(r, x.params.force)
}

/// `Failed`: the safe stop's command (SPEC §3); a failure without a stop under way (none can
/// happen but through [`super::Controller::fail`], which starts one) holds in free space.
fn safe_stop(task: &mut Task, surface: &Surface, t: f64) -> References {
    let stop = task.safe_stop.get_or_insert_with(|| {
        SafeStop::new(SafeStopStart {
            t,
            anchor: None,
            normal: surface.normal,
            lambda_ref: 0.0,
            pressing: false,
            trust_force: false,
        })
    });
    let c = stop.command(t, &surface.tip);
    let mut r = surface.hold(c.position);
    r.velocity = c.velocity;
    r.acceleration = c.acceleration;
    References {
        motion: r,
        lambda_ref: c.lambda_ref,
        force_active: c.force_active,
    }
}

/// The desired tool orientation on the surface: the start's (SPEC §3 default), or the
/// smallest rotation taking the start tool axis onto −n̂.
pub(super) fn desired_rotation(
    mode: OrientationMode,
    start: &Matrix3<f64>,
    normal: &Vector3<f64>,
) -> Matrix3<f64> {
    match mode {
        OrientationMode::Constant => *start,
        OrientationMode::AlignNormal => {
            let axis = start.column(2).into_owned();
            match Rotation3::rotation_between(&axis, &-normal) {
                Some(r) => r.matrix() * start,
                None => *start,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::ramp::RampPlan;
    use visforce_model::puma560;

    use super::super::fixtures::{tip_at, touching};
    use super::*;
    use crate::guidance::HoldContact;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    fn task(state: TaskState) -> Task {
        let mut task = Task::new(&puma560());
        task.state = state;
        task.since = 1.0;
        task.hold_position = Vector3::new(0.6, 0.0, 0.12);
        task
    }

    fn refs(task: &mut Task, t: f64, stiffness: Option<f64>, lambda: f64) -> References {
        let p = params();
        let approach = -Vector3::z();
        let (tip, contact) = (tip_at(Vector3::new(0.6, 0.0, 0.1)), touching(lambda));
        references(
            task,
            &mut HoldContact,
            &ReferenceInputs {
                params: &p,
                approach_dir: &approach,
                depth_stiffness: stiffness,
                t,
                dt: 1e-3,
                tip: &tip,
                contact: &contact,
                planned_velocity: Vector3::zeros(),
            },
        )
    }

    #[test]
    fn the_on_surface_pass_waits_for_a_tip_held_back_and_runs_with_one_that_follows() {
        use super::super::patterns::{PASS_LAG_FREE_M, PASS_RATE_MIN};
        use crate::trajectory::{PassMove, WaypointMove};
        // A straight leg along x through the tip (at (0.6, 0, 0.1)), its midpoint there at
        // 2.5 s.
        let tip = Vector3::new(0.6, 0.0, 0.1);
        let ends = [tip - Vector3::x() * 0.025, tip + Vector3::x() * 0.025];
        let line = WaypointMove::new(&ends, 0.01, 0.0);
        let mut t = task(TaskState::Calibrate);
        t.pattern = Some(PassMove::Waypoints(line));
        t.pattern_on_surface = true;
        // The reference at the tip: the clock runs with time, the velocity in full.
        t.pattern_clock = 2.5;
        let r = refs(&mut t, 2.0, None, 1.0);
        assert!((t.pattern_clock - 2.501).abs() < 1e-12);
        assert!(r.force_active);
        let full = r.motion.velocity.norm();
        assert!(full > 0.0);
        // Far ahead of the tip (the tip held back): a quarter of the rate and of the velocity.
        t.pattern_clock = 3.0;
        let r = refs(&mut t, 2.1, None, 1.0);
        assert!((t.pattern_clock - (3.0 + 1e-3 * PASS_RATE_MIN)).abs() < 1e-12);
        let ahead = (r.motion.position - tip).norm();
        assert!(ahead > 10.0 * PASS_LAG_FREE_M, "{ahead}");
        let own = t.pattern.as_ref().unwrap().sample(3.0).velocity.norm();
        let slowed = r.motion.velocity.norm();
        assert!(
            (slowed / own - PASS_RATE_MIN).abs() < 1e-9,
            "{slowed} against {own}"
        );
        // In free space the clock is the time.
        t.pattern_on_surface = false;
        t.pattern_clock = 0.2;
        let _ = refs(&mut t, 2.2, None, 0.0);
        assert!((t.pattern_clock - 0.201).abs() < 1e-12);
    }

    #[test]
    fn the_approach_moves_from_the_hold_along_its_direction_at_its_speed() {
        let mut t = task(TaskState::Approach);
        let r = refs(&mut t, 3.0, None, 0.0);
        let speed = params().approach_speed;
        assert_eq!(
            r.motion.position,
            t.hold_position - Vector3::z() * (speed * 2.0)
        );
        assert_eq!(r.motion.velocity, -Vector3::z() * speed);
        assert!(!r.force_active && r.lambda_ref == 0.0);
    }

    #[test]
    fn the_ramp_presses_along_the_smoothstep_at_the_held_point() {
        let mut t = task(TaskState::Ramp);
        let lambda_d = params().force;
        t.ramp = RampPlan::direct(0.5, lambda_d, params().ramp_s);
        let r = refs(&mut t, 1.5, None, 1.0);
        assert!(r.force_active);
        assert_eq!(r.lambda_ref, 0.5 + (lambda_d - 0.5) * 0.5);
        // On the tangent plane through the tip, at the held (x, y).
        assert_eq!(r.motion.position, Vector3::new(0.6, 0.0, 0.1));
        let after = refs(&mut t, 9.0, None, 3.0);
        assert_eq!(after.lambda_ref, lambda_d);
    }

    #[test]
    fn a_first_ramp_slides_out_and_back_on_the_tangent_plane_at_half_the_force() {
        let mut t = task(TaskState::Ramp);
        let p = params();
        let n = Vector3::z();
        t.ramp = RampPlan::with_slide(0.5, p.force, p.ramp_s, &p.ramp_slide, &n);
        let s = p.ramp_slide;
        let turn = 1.0 + s.press_s + s.duration_s / 2.0;
        // The tip presses with the slide's force.
        let pressed = 0.5 * p.force;
        let r = refs(&mut t, turn, None, pressed);
        assert_eq!(r.lambda_ref, 0.5 * p.force);
        let out = r.motion.position - Vector3::new(0.6, 0.0, 0.1);
        assert!(
            (out.norm() - s.distance_m).abs() < 1e-12 && out.z == 0.0,
            "{out:?}"
        );
        let mid = refs(&mut t, turn - s.duration_s / 4.0, None, pressed);
        assert!(mid.motion.velocity.norm() > 0.01 && mid.motion.velocity.z == 0.0);
        let back = refs(&mut t, 1.0 + s.press_s + s.duration_s, None, pressed);
        assert!((back.motion.position - Vector3::new(0.6, 0.0, 0.1)).norm() < 1e-12);
        assert_eq!(t.ramp_held_s, 0.0);
    }

    #[test]
    fn a_slide_that_lifts_the_tip_is_held_and_the_ramp_waits_for_it() {
        let mut t = task(TaskState::Ramp);
        let p = params();
        let n = Vector3::z();
        t.ramp = RampPlan::with_slide(0.5, p.force, p.ramp_s, &p.ramp_slide, &n);
        let s = p.ramp_slide;
        let pressed = 0.5 * p.force;
        let mut tick = 1.0 + s.press_s + s.duration_s / 4.0;
        let moving = refs(&mut t, tick, None, pressed);
        assert!(moving.motion.velocity.norm() > 0.01);
        // The force falls to 40 % of the slide's for 0.3 s: the slide stands where it was,
        // and the ramp's plan runs 0.3 s late.
        for _ in 0..300 {
            tick += 1e-3;
            let held = refs(&mut t, tick, None, 0.4 * pressed);
            assert_eq!(held.motion.velocity, Vector3::zeros());
            assert!((held.motion.position - moving.motion.position).norm() < 1e-12);
        }
        assert!((t.ramp_held_s - 0.3).abs() < 1e-9, "{}", t.ramp_held_s);
        assert!((t.ramp_time(tick) - (tick - 1.0 - 0.3)).abs() < 1e-9);
        // At 65 % it slides at half its pace.
        let half = refs(&mut t, tick + 1e-3, None, 0.65 * pressed);
        let ratio = half.motion.velocity.norm() / moving.motion.velocity.norm();
        assert!((ratio - 0.5).abs() < 0.01, "{ratio}");
    }

    #[test]
    fn the_target_allows_for_the_penetration_up_to_its_cap() {
        let mut t = task(TaskState::Track);
        refs(&mut t, 2.0, Some(1e3), 3.0);
        assert!((t.surface_offset - Vector3::z() * 3e-3).norm() < 1e-15);
        refs(&mut t, 2.0, Some(10.0), 3.0);
        assert_eq!(t.surface_offset, Vector3::z() * params().max_penetration_m);
        refs(&mut t, 2.0, None, 3.0);
        assert_eq!(t.surface_offset, Vector3::zeros());
    }

    #[test]
    fn a_pause_holds_where_it_began_leaving_the_normal_to_the_force_loop() {
        let mut t = task(TaskState::Track);
        let at = Vector3::new(0.59, 0.01, 0.2);
        t.pause = Some(SensorPause {
            since: 1.5,
            position: at,
            lambda_ref: 2.0,
            force_active: true,
        });
        let r = refs(&mut t, 2.0, None, 3.0);
        // Tangentially at the pause's point, along the normal at the tip's height.
        assert_eq!(r.motion.position, Vector3::new(0.59, 0.01, 0.1));
        assert_eq!((r.lambda_ref, r.force_active), (2.0, true));
        t.pause.as_mut().unwrap().force_active = false;
        assert_eq!(refs(&mut t, 2.0, None, 3.0).motion.position, at);
    }

    #[test]
    fn a_failure_without_a_stop_starts_one_holding_in_free_space() {
        let mut t = task(TaskState::Failed);
        let r = refs(&mut t, 2.0, None, 0.0);
        assert!(t.safe_stop.is_some());
        assert!(!r.force_active);
        assert_eq!(
            r.motion.position,
            tip_at(Vector3::new(0.6, 0.0, 0.1)).position
        );
    }

    #[test]
    fn aligned_to_the_normal_the_tool_axis_turns_onto_minus_n() {
        let start = Matrix3::identity();
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let r = desired_rotation(OrientationMode::AlignNormal, &start, &n);
        assert!((r.column(2) + n).norm() < 1e-12);
        assert_eq!(
            desired_rotation(OrientationMode::Constant, &start, &n),
            start
        );
    }
}
