//! The answers to faults: the safe stop of a failure, and the pause, resume and stop of a
//! silent F/T (issue 7).

use nalgebra::Vector3;

use super::task::SensorPause;
use super::{Controller, FailureReason, TaskState};
use crate::safe_stop::{SafeStop, SafeStopStart};
use crate::wrench_guard::Availability;
use crate::ControlError;

/// Whether the force sensing may still ramp the force down after `reason`: not when the fault
/// is the F/T itself (silent, or a reading refused).
fn force_trusted(reason: &FailureReason) -> bool {
    !matches!(
        reason,
        FailureReason::ForceSensorSilent { .. }
            | FailureReason::Input(ControlError::NonFinite {
                signal: "wrench",
                ..
            })
            | FailureReason::Input(ControlError::OutOfRange {
                signal: "wrench",
                ..
            })
    )
}

impl Controller {
    /// Whether the tool is on (or being pressed towards) the surface.
    pub(super) fn pressing(&self) -> bool {
        let lambda = self.output.telemetry.lambda_est;
        self.task.pressing(lambda, self.params.touch_force)
    }

    /// Stops the task (SPEC §3 `Failed`): the safe stop anchors at the last valid tip position
    /// (the first valid one, for a fault on the first tick), ramps the force down along the last
    /// normal when the tool was pressing and the force sensing is not the fault, and retracts.
    /// A task that has failed already keeps its first reason.
    pub(super) fn fail(&mut self, t: f64, reason: FailureReason) {
        if self.task.state == TaskState::Failed {
            return;
        }
        let telemetry = &self.output.telemetry;
        self.task.safe_stop = Some(SafeStop::new(SafeStopStart {
            t,
            anchor: self.task.last_tip,
            normal: telemetry.normal_est,
            lambda_ref: telemetry.lambda_ref.max(0.0),
            pressing: self.pressing(),
            trust_force: force_trusted(&reason),
        }));
        self.enter(TaskState::Failed, t);
        self.task.failure = Some(reason);
    }

    /// The answer to the F/T's availability (issue 7): ride through, pause the motion, stop; a
    /// fresh sample resumes a paused task where it stopped.
    pub(super) fn answer_silence(
        &mut self,
        t: f64,
        availability: Availability,
        tip: &Vector3<f64>,
    ) {
        match availability {
            Availability::Fresh => {
                if let Some(pause) = self.task.pause.take() {
                    // Every timed reference continues from where it was paused.
                    self.task.since += t - pause.since;
                    self.guidance.restart(tip);
                    self.task.lost_since = None;
                }
            }
            Availability::RideThrough => {}
            Availability::Pause => {
                if self.task.pause.is_none() && self.task.state != TaskState::Failed {
                    self.task.pause = Some(SensorPause {
                        since: t,
                        position: *tip,
                        lambda_ref: self.output.telemetry.lambda_ref,
                        force_active: self.pressing() && self.task.state != TaskState::Lost,
                    });
                }
            }
            Availability::Silent(after_s) => {
                self.task.pause = None;
                self.fail(t, FailureReason::ForceSensorSilent { after_s });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::fixtures::{at, controller, run};
    use super::*;

    #[test]
    fn a_failure_starts_the_safe_stop_at_the_last_tip_and_keeps_its_first_reason() {
        let mut c = controller();
        run(&mut c, 0, 10, &Vector3::zeros());
        let tip = c.output().telemetry.tip_position;
        c.fail(0.0105, FailureReason::NonFiniteCommand);
        assert_eq!(c.state(), TaskState::Failed);
        let stop = c.task.safe_stop.expect("a safe stop");
        assert_eq!(stop.anchor(), Some(tip));
        c.fail(0.011, FailureReason::ContactNotRegained { after_s: 1.0 });
        assert_eq!(c.failure(), Some(&FailureReason::NonFiniteCommand));
    }

    #[test]
    fn only_a_fault_of_the_force_sensing_distrusts_it() {
        assert!(!force_trusted(&FailureReason::ForceSensorSilent {
            after_s: 0.5
        }));
        let refused = ControlError::OutOfRange {
            signal: "wrench",
            index: 2,
            value: 200.0,
            limit: 100.0,
        };
        assert!(!force_trusted(&FailureReason::Input(refused)));
        let bad_q = ControlError::NonFinite {
            signal: "q",
            index: 0,
            value: f64::NAN,
        };
        assert!(force_trusted(&FailureReason::Input(bad_q)));
        assert!(force_trusted(&FailureReason::NonFiniteCommand));
    }

    #[test]
    fn a_silent_sensor_pauses_the_task_and_a_fresh_sample_resumes_it_where_it_stopped() {
        let mut c = controller();
        run(&mut c, 0, 5, &Vector3::zeros());
        let since = c.task.since;
        let tip = Vector3::new(0.5, 0.1, 0.2);
        c.answer_silence(0.1, Availability::Pause, &tip);
        let pause = c.task.pause.expect("paused");
        assert_eq!((pause.since, pause.position), (0.1, tip));
        assert!(!pause.force_active, "not pressing in the tare");
        // A second pause tick keeps the first pause.
        c.answer_silence(0.2, Availability::Pause, &Vector3::zeros());
        assert_eq!(c.task.pause.unwrap().since, 0.1);
        c.answer_silence(0.3, Availability::Fresh, &tip);
        assert!(c.task.pause.is_none());
        assert!(
            (c.task.since - (since + 0.2)).abs() < 1e-15,
            "timers move on by the pause"
        );
    }

    #[test]
    fn a_sensor_silent_for_too_long_stops_the_task_distrusting_the_force() {
        let mut c = controller();
        run(&mut c, 0, 5, &Vector3::zeros());
        c.answer_silence(0.1, Availability::Pause, &Vector3::zeros());
        c.answer_silence(0.6, Availability::Silent(0.5), &Vector3::zeros());
        assert!(c.task.pause.is_none());
        assert_eq!(
            c.failure(),
            Some(&FailureReason::ForceSensorSilent { after_s: 0.5 })
        );
        // The stop's first command holds in free space: no force loop.
        let out = c.step(&at(5, &Vector3::zeros())).unwrap();
        assert_eq!(out.telemetry.state, TaskState::Failed);
    }
}
