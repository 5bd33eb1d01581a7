//! What the controller takes in and gives out each tick, and the input's validation.

use nalgebra::{Vector3, Vector6};
use visforce_model::{JointVector, Model};

use super::{ControllerParams, TaskState};
use crate::law::Gains;
use crate::ControlError;

/// One tick's sensor input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    /// Time stamp, s (monotonic).
    pub t: f64,
    /// Joint angles from the encoders, rad.
    pub q: JointVector,
    /// Raw F/T reading in the flange frame: force N, then torque N·m; `None` when no new
    /// sample arrived this tick (the driver flagged it missing).
    pub wrench: Option<Vector6<f64>>,
}

/// What the controller reports every tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub state: TaskState,
    /// Tip position from the encoders, and the desired tip position.
    pub tip_position: Vector3<f64>,
    pub tip_desired: Vector3<f64>,
    /// λ estimate, the force reference λ_d(t) (ramped), and the command λ_cmd of (3.19).
    pub lambda_est: f64,
    pub lambda_ref: f64,
    pub lambda_cmd: f64,
    pub normal_est: Vector3<f64>,
    pub sigma_min: f64,
    /// Damped least squares in use this tick.
    pub damped: bool,
    /// Φ = GΛ⁻¹Gᵀ, the inverse effective mass along the normal.
    pub phi: f64,
    pub moment_residual: f64,
    /// Force-loop gains in use.
    pub kf: f64,
    pub kdn: f64,
    pub kpf: f64,
    /// Surface stiffness estimated since the first touch (final after the first ramp), N/m.
    pub stiffness_estimate: Option<f64>,
    pub qd_est: JointVector,
    /// Arc length covered along the known path, m.
    pub path_progress: f64,
    /// The tool point's image and the look-ahead target, px (vision guidance, latest frame).
    pub tool_pixel: Option<[f64; 2]>,
    pub target_pixel: Option<[f64; 2]>,
    /// F/T readings rejected as spikes so far.
    pub ft_spikes_rejected: u32,
    /// Encoder readings replaced as glitches so far.
    pub encoder_glitches: u32,
    /// The model residual: unexplained joint torque, low-passed, N·m.
    pub joint_residual: JointVector,
    /// The bias observer's correction of the tared Fz so far, N.
    pub ft_bias_correction: f64,
    /// Stiffness probes started so far (after changes of the contact).
    pub stiffness_probes: u32,
}

/// Torques and telemetry of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    pub tau: JointVector,
    pub telemetry: Telemetry,
}

impl Telemetry {
    /// Before the first tick: tare, nothing measured, the normal against the approach and the
    /// fixed gains.
    pub(super) fn initial(normal: Vector3<f64>, gains: &Gains) -> Self {
        Self {
            state: TaskState::Tare,
            tip_position: Vector3::zeros(),
            tip_desired: Vector3::zeros(),
            lambda_est: 0.0,
            lambda_ref: 0.0,
            lambda_cmd: 0.0,
            normal_est: normal,
            sigma_min: 0.0,
            damped: false,
            phi: 0.0,
            moment_residual: 0.0,
            kf: gains.kf,
            kpf: gains.kpf,
            kdn: gains.kdn,
            stiffness_estimate: None,
            qd_est: JointVector::zeros(),
            path_progress: 0.0,
            tool_pixel: None,
            target_pixel: None,
            ft_spikes_rejected: 0,
            encoder_glitches: 0,
            joint_residual: JointVector::zeros(),
            ft_bias_correction: 0.0,
            stiffness_probes: 0,
        }
    }
}

/// The F/T range of wrench component `index` (forces, then torques): a reading at or beyond
/// it is saturated.
pub(super) fn ft_limit(params: &ControllerParams, index: usize) -> f64 {
    if index < 3 {
        params.ft_range_force
    } else {
        params.ft_range_torque
    }
}

/// The input stage (SPEC §3 Safety): a measurement that is not finite, goes back in time,
/// comes too late or reads a saturated F/T is rejected before anything uses it. Owns the clock
/// the time stamps are checked against.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct InputCheck {
    last_t: Option<f64>,
}

impl InputCheck {
    /// The time stamp of the last accepted tick.
    #[cfg(test)]
    pub(super) fn last_t(&self) -> Option<f64> {
        self.last_t
    }

    /// The tick's period `dt` (1 ms on the first tick), or why `input` is rejected. `holding`:
    /// the task has failed and holds, so any finite joint angles will do and the wrench is not
    /// checked (a bad one is replaced by the last good one). The joint limits are checked
    /// later, on the screened reading (a one-tick glitch is no violation).
    #[inline]
    pub(super) fn check(
        &self,
        input: &Measurement,
        params: &ControllerParams,
        holding: bool,
    ) -> Result<f64, ControlError> {
        if !input.t.is_finite() {
            return Err(ControlError::NonFinite {
                signal: "t",
                index: 0,
                value: input.t,
            });
        }
        let dt = match self.last_t {
            None => 1e-3,
            Some(prev) => {
                let dt = input.t - prev;
                if !(dt > 0.0 && dt <= params.max_dt) {
                    return Err(ControlError::BadTimeStep {
                        t: input.t,
                        previous: prev,
                        max_step: params.max_dt,
                    });
                }
                dt
            }
        };
        Model::check_finite("q", &input.q)?;
        if holding {
            return Ok(dt);
        }
        for (index, value) in input.wrench.iter().flatten().enumerate() {
            if !value.is_finite() {
                return Err(ControlError::NonFinite {
                    signal: "wrench",
                    index,
                    value: *value,
                });
            }
            let limit = ft_limit(params, index);
            if value.abs() >= limit {
                return Err(ControlError::OutOfRange {
                    signal: "wrench",
                    index,
                    value: *value,
                    limit,
                });
            }
        }
        Ok(dt)
    }

    /// The tick at `t` was accepted.
    pub(super) fn accept(&mut self, t: f64) {
        self.last_t = Some(t);
    }

    /// A tick at `t` was rejected: the clock still moves on (when `t` is finite and later), so
    /// that one late or bad tick does not make every later one look late.
    pub(super) fn pass(&mut self, t: f64) {
        if t.is_finite() && self.last_t.is_none_or(|prev| t > prev) {
            self.last_t = Some(t);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params() -> ControllerParams {
        super::super::fixtures::plain_params()
    }

    fn input(t: f64) -> Measurement {
        Measurement {
            t,
            q: JointVector::zeros(),
            wrench: Some(Vector6::new(1.0, 0.0, -2.0, 0.0, 0.1, 0.0)),
        }
    }

    #[test]
    fn the_first_tick_takes_a_millisecond_and_later_ones_their_stamps() {
        let p = params();
        let mut check = InputCheck::default();
        assert_eq!(check.check(&input(5.0), &p, false), Ok(1e-3));
        check.accept(5.0);
        assert_eq!(check.last_t(), Some(5.0));
        let dt = check.check(&input(5.004), &p, false).unwrap();
        assert!((dt - 0.004).abs() < 1e-12);
    }

    #[test]
    fn a_stamp_that_stands_still_goes_back_or_comes_too_late_is_rejected() {
        let p = params();
        let mut check = InputCheck::default();
        check.accept(1.0);
        for t in [1.0, 0.999, 1.0 + p.max_dt * 1.01] {
            assert!(
                matches!(
                    check.check(&input(t), &p, false),
                    Err(ControlError::BadTimeStep { previous: 1.0, .. })
                ),
                "{t}"
            );
        }
        assert!(matches!(
            check.check(&input(f64::NAN), &p, false),
            Err(ControlError::NonFinite { signal: "t", .. })
        ));
    }

    #[test]
    fn a_non_finite_joint_angle_is_rejected_even_while_holding() {
        let p = params();
        let mut m = input(0.0);
        m.q[2] = f64::INFINITY;
        for holding in [false, true] {
            assert!(check_err(&InputCheck::default(), &m, &p, holding));
        }
    }

    fn check_err(c: &InputCheck, m: &Measurement, p: &ControllerParams, holding: bool) -> bool {
        c.check(m, p, holding).is_err()
    }

    #[test]
    fn a_saturated_or_non_finite_wrench_is_rejected_unless_holding() {
        let p = params();
        let check = InputCheck::default();
        let mut m = input(0.0);
        m.wrench = Some(Vector6::new(0.0, p.ft_range_force, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(
            check.check(&m, &p, false),
            Err(ControlError::OutOfRange {
                signal: "wrench",
                index: 1,
                value: p.ft_range_force,
                limit: p.ft_range_force,
            })
        );
        assert_eq!(check.check(&m, &p, true), Ok(1e-3));
        m.wrench = Some(Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, f64::NAN));
        assert!(matches!(
            check.check(&m, &p, false),
            Err(ControlError::NonFinite {
                signal: "wrench",
                index: 5,
                ..
            })
        ));
        // Just under the torque range, and no sample at all, are accepted.
        m.wrench = Some(Vector6::new(
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            p.ft_range_torque * 0.999,
        ));
        assert!(check.check(&m, &p, false).is_ok());
        m.wrench = None;
        assert!(check.check(&m, &p, false).is_ok());
    }

    #[test]
    fn a_rejected_tick_moves_the_clock_on_only_forwards() {
        let mut check = InputCheck::default();
        check.accept(2.0);
        check.pass(1.0);
        assert_eq!(check.last_t(), Some(2.0));
        check.pass(f64::NAN);
        assert_eq!(check.last_t(), Some(2.0));
        check.pass(2.5);
        assert_eq!(check.last_t(), Some(2.5));
    }
}
