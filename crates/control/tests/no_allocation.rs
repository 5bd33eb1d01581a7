//! `Controller::step` runs without touching the heap (a counting global allocator proves it,
//! SPEC §7), and rejected inputs give typed errors while the torque stays finite.

mod common;

use nalgebra::Vector3;
use visforce_control::{ControlError, FailureReason, Measurement, TaskState};
use visforce_model::ModelError;
use visforce_test_support::alloc::{on_this_thread, Counting};

use common::{controller, controller_sliding, flange_and_tip, model, pose, reading, FORCE};

// Counted per thread, so that the harness and the binary's other tests, running on their own
// threads, do not disturb the count.
#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn controller_step_does_not_allocate() {
    let model = model();
    let q = pose();
    let (rotation, tip) = flange_and_tip(&model, &q);
    eprintln!(
        "pose: tip at {:?}, tool axis {:?}",
        tip.as_slice(),
        (rotation * Vector3::z()).as_slice()
    );
    assert!(
        (rotation * Vector3::z()).z < -0.99,
        "the tool should point down"
    );
    let built = on_this_thread();
    let mut ctl = controller_sliding(&model, &q, 5e-3);
    // The counter is live: building the controller (the path) allocates.
    assert!(
        on_this_thread() > built,
        "the counting allocator saw nothing"
    );
    // Free space, then (after the tare and some approach) the surface pushing up with λ_d.
    let free = reading(&rotation, &Vector3::zeros());
    let pressed = reading(&rotation, &Vector3::new(0.0, 0.0, FORCE));

    let mut checksum = 0.0;
    let mut reached_track = false;
    let before = on_this_thread();
    // The ramp lasts 3 s (0.5 s press, 1.5 s slide, 1 s ramp): 4.5 s reach tracking.
    for tick in 0..4500u32 {
        let input = Measurement {
            t: f64::from(tick) * 1e-3,
            q,
            wrench: Some(if tick < 500 { free } else { pressed }),
        };
        let out = ctl.step(&input).expect("valid input");
        checksum += out.tau.sum();
        reached_track |= out.telemetry.state == TaskState::Track;
    }
    let after = on_this_thread();
    assert!(checksum.is_finite());
    assert_eq!(ctl.failure(), None);
    assert!(
        reached_track,
        "the steps should cover Tare → Approach → Ramp → Track (now {:?})",
        ctl.state()
    );
    assert_eq!(after - before, 0, "heap allocations in Controller::step");
}

/// Steps `ctl` through 50 good ticks, then gives it `bad` and checks the aftermath.
fn after_bad_input(bad: impl Fn(&mut Measurement)) -> ControlError {
    let model = model();
    let q = pose();
    let (rotation, _) = flange_and_tip(&model, &q);
    let mut ctl = controller(&model, &q);
    let free = reading(&rotation, &Vector3::zeros());
    let mut input = Measurement {
        t: 0.0,
        q,
        wrench: Some(free),
    };
    for tick in 0..50u32 {
        input.t = f64::from(tick) * 1e-3;
        ctl.step(&input).expect("valid input");
    }
    let mut wrong = input;
    wrong.t += 1e-3;
    bad(&mut wrong);
    let err = ctl.step(&wrong).expect_err("the input should be rejected");
    assert_eq!(ctl.state(), TaskState::Failed, "{err}");
    assert!(
        // By message: a NaN payload never compares equal.
        matches!(ctl.failure(), Some(FailureReason::Input(e)) if e.to_string() == err.to_string()),
        "{:?}",
        ctl.failure()
    );
    assert!(
        ctl.output().tau.iter().all(|v| v.is_finite()),
        "{:?}",
        ctl.output().tau
    );
    // Good input again: still Failed, still a finite torque.
    let mut next = input;
    next.t = wrong.t.max(input.t) + 1e-3;
    let out = ctl.step(&next).expect("valid input after the failure");
    assert!(out.tau.iter().all(|v| v.is_finite()), "{:?}", out.tau);
    assert_eq!(ctl.state(), TaskState::Failed);
    err
}

#[test]
fn bad_inputs_give_typed_errors_and_a_finite_torque() {
    let err = after_bad_input(|m| {
        if let Some(w) = &mut m.wrench {
            w[2] = f64::NAN;
        }
    });
    assert!(
        matches!(
            err,
            ControlError::NonFinite {
                signal: "wrench",
                index: 2,
                ..
            }
        ),
        "{err:?}"
    );

    // The joint check is the model's: a NaN angle comes back as the model's NonFinite, wrapped.
    let err = after_bad_input(|m| m.q[3] = f64::NAN);
    assert!(
        matches!(
            err,
            ControlError::NonFinite {
                signal: "q",
                index: 3,
                ..
            } | ControlError::Model(ModelError::NonFinite {
                signal: "q",
                index: 3,
                ..
            })
        ),
        "{err:?}"
    );

    let err = after_bad_input(|m| {
        if let Some(w) = &mut m.wrench {
            w[0] = 100.0;
        }
    });
    assert!(
        matches!(
            err,
            ControlError::OutOfRange {
                signal: "wrench",
                index: 0,
                ..
            }
        ),
        "{err:?}"
    );

    // The same time stamp again.
    let err = after_bad_input(|m| m.t -= 1e-3);
    assert!(matches!(err, ControlError::BadTimeStep { .. }), "{err:?}");
    // A time stamp going backwards.
    let err = after_bad_input(|m| m.t -= 0.01);
    assert!(matches!(err, ControlError::BadTimeStep { .. }), "{err:?}");
}

#[test]
fn after_a_late_tick_the_controller_keeps_running_and_holds_from_fresh_input() {
    let model = model();
    let q = pose();
    let (rotation, _) = flange_and_tip(&model, &q);
    let mut ctl = controller(&model, &q);
    let free = reading(&rotation, &Vector3::zeros());
    for tick in 0..100u32 {
        let input = Measurement {
            t: f64::from(tick) * 1e-3,
            q,
            wrench: Some(free),
        };
        ctl.step(&input).expect("valid input");
    }
    // A 50 ms stall: rejected, the task fails…
    let late = Measurement {
        t: 0.149,
        q,
        wrench: Some(free),
    };
    assert!(matches!(
        ctl.step(&late),
        Err(ControlError::BadTimeStep { .. })
    ));
    assert_eq!(ctl.state(), TaskState::Failed);
    // …but the next ticks are accepted and the hold torque follows the arm, even with a
    // saturated F/T reading, which is replaced by the last good one while failed.
    let moved =
        q + visforce_model::JointVector::from_column_slice(&[0.0, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let mut saturated = free;
    saturated[2] = 1e3;
    let first = *ctl
        .step(&Measurement {
            t: 0.150,
            q: moved,
            wrench: Some(saturated),
        })
        .expect("accepted");
    let second = *ctl
        .step(&Measurement {
            t: 0.151,
            q: moved,
            wrench: Some(free),
        })
        .expect("accepted");
    assert!(first.tau.iter().all(|v| v.is_finite()) && second.tau.iter().all(|v| v.is_finite()));
    assert_ne!(first.tau, ctl.output().tau * 0.0, "a real torque");
    assert_eq!(ctl.state(), TaskState::Failed);
}
