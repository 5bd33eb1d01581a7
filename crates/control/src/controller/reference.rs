//! The motion and force references of each state.

use super::*;
use crate::guidance::{clamp_to_tip, lift_to_tangent_plane, Anchor, TrackContext};

impl Controller {
    /// The motion reference, the force reference and whether the force loop is active.
    pub(super) fn reference(
        &mut self,
        t: f64,
        dt: f64,
        tip: &TipState,
        contact: &ContactEstimate,
    ) -> (MotionReference, f64, bool) {
        let rotation = self.desired_rotation(&contact.normal);
        let hold = |position: Vector3<f64>| MotionReference {
            position,
            velocity: Vector3::zeros(),
            acceleration: Vector3::zeros(),
            rotation,
        };
        let elapsed = t - self.state_since;
        let lambda_d = self.params.force;
        let n = contact.normal;
        // The tip sits δ inside a compliant surface; aim it so that its projection along the
        // normal onto the undeformed surface — where the path is drawn — lies on the path:
        // shift the target by −n_xy·δ̂ with δ̂ = λ̂/k̂ from the approach's stiffness estimate.
        let depth = self
            .stiffness
            .estimate()
            .map_or(0.0, |k| (contact.lambda / k).clamp(0.0, 0.01));
        let shift = nalgebra::Vector2::new(n.x, n.y) * depth;
        self.surface_offset = n * depth;
        let on_plane =
            |xy: nalgebra::Vector2<f64>| lift_to_tangent_plane(xy - shift, &tip.position, &n);
        let here = |xy: nalgebra::Vector2<f64>| lift_to_tangent_plane(xy, &tip.position, &n);
        if let (Some(pause), false) = (&self.pause, self.state == TaskState::Failed) {
            // The F/T is silent: everything stops where it is; on the surface the normal is
            // left to the force loop (riding on the model), the force reference kept.
            let position = if pause.force_active {
                pause.position + n * n.dot(&(tip.position - pause.position))
            } else {
                pause.position
            };
            return (hold(position), pause.lambda_ref, pause.force_active);
        }
        match self.state {
            TaskState::Tare => (hold(self.hold_position), 0.0, false),
            TaskState::Calibrate => match &self.pattern {
                Some(pattern) if self.pattern_on_surface => {
                    // Traced on the surface under force control: the pattern's points lifted
                    // onto the measured tangent plane, the normal left to the force loop.
                    let s = pattern.sample(elapsed);
                    let onto = |v: Vector3<f64>| v - n * n.dot(&v);
                    let mut r = hold(tip.position + onto(s.position - tip.position));
                    r.velocity = onto(s.velocity);
                    r.acceleration = onto(s.acceleration);
                    (self.clamp_error(r, tip), lambda_d, true)
                }
                Some(pattern) => {
                    let s = pattern.sample(elapsed);
                    let mut r = hold(s.position);
                    r.velocity = s.velocity;
                    r.acceleration = s.acceleration;
                    (r, 0.0, false)
                }
                None => (hold(self.hold_position), 0.0, false),
            },
            TaskState::Approach => {
                let mut r = hold(
                    self.hold_position + self.approach_dir * (self.params.approach_speed * elapsed),
                );
                r.velocity = self.approach_dir * self.params.approach_speed;
                (r, 0.0, false)
            }
            TaskState::Lost => {
                let dir = -n;
                let mut r = hold(self.hold_position + dir * (self.params.approach_speed * elapsed));
                r.velocity = dir * self.params.approach_speed;
                (r, 0.0, false)
            }
            TaskState::Ramp => {
                let x = (elapsed / self.params.ramp_s).clamp(0.0, 1.0);
                let smooth = x * x * (3.0 - 2.0 * x);
                let lambda_ref = self.ramp_from + (lambda_d - self.ramp_from) * smooth;
                let anchor = match self.guidance.anchor(Anchor::Ramp) {
                    Some(xy) => on_plane(xy),
                    None => here(self.hold_position.xy()),
                };
                (hold(anchor), lambda_ref, true)
            }
            TaskState::Track => {
                let ctx = TrackContext {
                    t,
                    dt,
                    tip: tip.position,
                    normal: n,
                    shift,
                    hold: self.hold_position,
                    rotation,
                    max_position_error: self.params.max_position_error,
                    max_accel: self.params.vision_max_accel,
                };
                (self.guidance.track(&ctx), lambda_d, true)
            }
            TaskState::Done => {
                let anchor = match self.guidance.anchor(Anchor::Done) {
                    Some(xy) => on_plane(xy),
                    None => here(self.hold_position.xy()),
                };
                (hold(anchor), lambda_d, true)
            }
            TaskState::Hold => {
                let mut r = hold(here(self.hold_position.xy()));
                if let Some(since) = self.recovery_since {
                    r.rotation = self.recovery_turns.rotation(t - since) * r.rotation;
                }
                (r, lambda_d, true)
            }
            TaskState::Failed => {
                let stop = self.safe_stop.get_or_insert_with(|| {
                    SafeStop::new(SafeStopStart {
                        t,
                        anchor: None,
                        normal: n,
                        lambda_ref: 0.0,
                        pressing: false,
                        trust_force: false,
                    })
                });
                let c = stop.command(t, &tip.position);
                let mut r = hold(c.position);
                r.velocity = c.velocity;
                r.acceleration = c.acceleration;
                (r, c.lambda_ref, c.force_active)
            }
        }
    }

    pub(super) fn clamp_error(
        &self,
        reference: MotionReference,
        tip: &TipState,
    ) -> MotionReference {
        clamp_to_tip(reference, &tip.position, self.params.max_position_error)
    }

    pub(super) fn desired_rotation(&self, normal: &Vector3<f64>) -> Matrix3<f64> {
        match self.params.orientation {
            OrientationMode::Constant => self.start_rotation,
            OrientationMode::AlignNormal => {
                // The smallest rotation taking the start tool axis onto −n̂.
                let axis = self.start_rotation.column(2).into_owned();
                let target = -normal;
                match nalgebra::Rotation3::rotation_between(&axis, &target) {
                    Some(r) => r.matrix() * self.start_rotation,
                    None => self.start_rotation,
                }
            }
        }
    }
}
