//! The safety limits (SPEC §3 Safety): joint torques, joint speeds, the tip's speed and the
//! contact force. The first limit exceeded stops the task; a torque beyond its limit is clamped
//! in the same tick.

use nalgebra::Vector3;
use visforce_model::JointVector;

use super::{FailureReason, SafetyLimits};

/// What the limits judge of one tick.
#[derive(Debug, Clone, Copy)]
pub(super) struct LimitInputs<'a> {
    pub dof: usize,
    pub qd: &'a JointVector,
    pub tip_velocity: &'a Vector3<f64>,
    /// λ̂ and the desired force λ_d, N.
    pub lambda: f64,
    pub lambda_d: f64,
}

/// Checks `tau` and the tick's state against `limits`: every torque beyond its limit is
/// clamped to it, and the first limit exceeded — in the order joint torques and speeds (joint
/// by joint), tip speed, force — is returned.
#[inline]
pub(super) fn check_limits(
    limits: &SafetyLimits,
    tau: &mut JointVector,
    x: &LimitInputs,
) -> Option<FailureReason> {
    let mut reason = None;
    for i in 0..x.dof {
        let limit = limits.torque[i];
        if tau[i].abs() > limit {
            reason.get_or_insert(FailureReason::TorqueLimit {
                joint: i + 1,
                value: tau[i],
                limit,
            });
            tau[i] = tau[i].clamp(-limit, limit);
        }
        if x.qd[i].abs() > limits.joint_speed {
            reason.get_or_insert(FailureReason::JointSpeedLimit {
                joint: i + 1,
                value: x.qd[i],
                limit: limits.joint_speed,
            });
        }
    }
    let speed = x.tip_velocity.norm();
    if speed > limits.tip_speed {
        reason.get_or_insert(FailureReason::TipSpeedLimit {
            value: speed,
            limit: limits.tip_speed,
        });
    }
    let force_limit = limits.force_factor * x.lambda_d;
    if x.lambda > force_limit {
        reason.get_or_insert(FailureReason::ForceLimit {
            value: x.lambda,
            limit: force_limit,
        });
    }
    reason
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quiet<'a>(qd: &'a JointVector, v: &'a Vector3<f64>) -> LimitInputs<'a> {
        LimitInputs {
            dof: 6,
            qd,
            tip_velocity: v,
            lambda: 3.0,
            lambda_d: 3.0,
        }
    }

    #[test]
    fn within_every_limit_nothing_happens() {
        let limits = SafetyLimits::default();
        let (qd, v) = (JointVector::repeat(0.1), Vector3::new(0.01, 0.0, 0.0));
        let mut tau = JointVector::repeat(1.0);
        assert_eq!(check_limits(&limits, &mut tau, &quiet(&qd, &v)), None);
        assert_eq!(tau, JointVector::repeat(1.0));
    }

    #[test]
    fn a_torque_beyond_its_limit_is_clamped_and_stops_the_task() {
        let limits = SafetyLimits::default();
        let (qd, v) = (JointVector::zeros(), Vector3::zeros());
        let mut tau = JointVector::zeros();
        tau[1] = -400.0;
        tau[4] = 31.0;
        let reason = check_limits(&limits, &mut tau, &quiet(&qd, &v));
        assert_eq!(
            reason,
            Some(FailureReason::TorqueLimit {
                joint: 2,
                value: -400.0,
                limit: 250.0
            })
        );
        assert_eq!((tau[1], tau[4]), (-250.0, 30.0), "every torque is clamped");
    }

    #[test]
    fn joint_speed_tip_speed_and_force_each_stop_the_task() {
        let limits = SafetyLimits::default();
        let zero = JointVector::zeros();
        let still = Vector3::zeros();
        let mut qd = zero;
        qd[3] = -2.5;
        let mut tau = zero;
        assert!(matches!(
            check_limits(&limits, &mut tau, &quiet(&qd, &still)),
            Some(FailureReason::JointSpeedLimit { joint: 4, value, .. }) if value == -2.5
        ));
        let fast = Vector3::new(0.3, 0.0, 0.0);
        assert!(matches!(
            check_limits(&limits, &mut tau, &quiet(&zero, &fast)),
            Some(FailureReason::TipSpeedLimit { limit, .. }) if limit == 0.25
        ));
        let mut pressing = quiet(&zero, &still);
        pressing.lambda = 15.1;
        assert_eq!(
            check_limits(&limits, &mut tau, &pressing),
            Some(FailureReason::ForceLimit {
                value: 15.1,
                limit: 15.0
            })
        );
    }

    #[test]
    fn joints_past_the_arms_dof_are_not_judged() {
        let limits = SafetyLimits::default();
        let (qd, v) = (JointVector::zeros(), Vector3::zeros());
        let mut tau = JointVector::zeros();
        tau[6] = 1.0; // the 7th entry's limit is 0 on a 6-joint arm
        assert_eq!(check_limits(&limits, &mut tau, &quiet(&qd, &v)), None);
    }

    #[test]
    fn the_first_limit_exceeded_is_the_reason() {
        let limits = SafetyLimits::default();
        let mut qd = JointVector::zeros();
        qd[0] = 3.0;
        let v = Vector3::new(1.0, 0.0, 0.0);
        let mut tau = JointVector::zeros();
        tau[2] = 500.0;
        let mut x = quiet(&qd, &v);
        x.lambda = 100.0;
        // Joint 1's speed comes before joint 3's torque (joint by joint).
        assert!(matches!(
            check_limits(&limits, &mut tau, &x),
            Some(FailureReason::JointSpeedLimit { joint: 1, .. })
        ));
        assert_eq!(tau[2], 120.0);
    }
}
