//! The controller's answer to F/T faults (issue 7's fault catalogue): a one-sample spike on
//! every force axis is rejected; a real step is taken one tick late.

mod common;

use nalgebra::{Vector3, Vector6};
use visforce_control::{Controller, Measurement, TaskState};

use common::{controller, flange_and_tip, model, pose, reading};

/// Runs `ticks` ticks from `t0` with the F/T reading `wrench(t)` (`None`: no sample) and
/// returns the λ estimates.
fn drive_maybe(
    ctl: &mut Controller,
    t0: f64,
    ticks: usize,
    wrench: &dyn Fn(f64) -> Option<Vector6<f64>>,
) -> Vec<f64> {
    (0..ticks)
        .map(|k| {
            let t = t0 + k as f64 * 1e-3;
            let m = Measurement {
                t,
                q: pose(),
                wrench: wrench(t),
            };
            ctl.step(&m)
                .expect("a valid measurement")
                .telemetry
                .lambda_est
        })
        .collect()
}

/// As [`drive_maybe`], a sample every tick.
fn drive(
    ctl: &mut Controller,
    t0: f64,
    ticks: usize,
    wrench: &dyn Fn(f64) -> Vector6<f64>,
) -> Vec<f64> {
    drive_maybe(ctl, t0, ticks, &|t| Some(wrench(t)))
}

/// A controller pressing with λ_d at the frozen pose, past its ramp (from 2.5 s).
fn pressing() -> (Controller, Vector6<f64>) {
    let model = model();
    let mut ctl = controller(&model, &pose());
    let (rotation, _) = flange_and_tip(&model, &pose());
    let free = reading(&rotation, &Vector3::zeros());
    let pressed = reading(&rotation, &Vector3::new(0.0, 0.0, common::FORCE));
    drive(&mut ctl, 0.0, 500, &|_| free);
    drive(&mut ctl, 0.5, 2000, &|_| pressed);
    assert_eq!(ctl.state(), TaskState::Track);
    (ctl, pressed)
}

#[test]
fn a_dropout_up_to_50_ms_is_ridden_through_on_the_model() {
    let (mut ctl, pressed) = pressing();
    let lambdas = drive_maybe(&mut ctl, 2.5, 100, &|t| {
        (!(2.52..2.57).contains(&t)).then_some(pressed)
    });
    // Through the dropout λ̂ stays where the readings had it. (The arm here is frozen: what
    // the controller predicts of its acceleration moves λ̂ off λ_d by the tool's inertial
    // load, 0.2 N since the ramp starts from the unfiltered force.)
    let before = lambdas[0];
    assert!((before - common::FORCE).abs() < 0.3, "{before}");
    assert!(
        lambdas.iter().all(|l| (l - before).abs() < 0.1),
        "{lambdas:?}"
    );
    assert_eq!(ctl.state(), TaskState::Track);
    assert_eq!(ctl.output().telemetry.state, TaskState::Track);
}

#[test]
fn a_longer_dropout_pauses_in_hold_and_the_task_resumes_when_samples_return() {
    let (mut ctl, pressed) = pressing();
    let mut states = Vec::new();
    for k in 0..400 {
        let t = 2.5 + k as f64 * 1e-3;
        let wrench = (!(2.52..2.72).contains(&t)).then_some(pressed);
        let out = ctl
            .step(&Measurement {
                t,
                q: pose(),
                wrench,
            })
            .expect("valid");
        states.push((t, out.telemetry.state));
    }
    let held: Vec<f64> = states
        .iter()
        .filter(|(_, s)| *s == TaskState::Hold)
        .map(|(t, _)| *t)
        .collect();
    assert!(!held.is_empty(), "never paused");
    assert!(held[0] > 2.565 && held[0] < 2.575, "paused at {}", held[0]);
    assert!(
        *held.last().unwrap() < 2.721,
        "still held at {}",
        held.last().unwrap()
    );
    assert_eq!(ctl.state(), TaskState::Track);
    assert_eq!(ctl.output().telemetry.state, TaskState::Track);
}

#[test]
fn a_silence_of_half_a_second_stops_the_task_with_a_named_reason() {
    let (mut ctl, _) = pressing();
    drive_maybe(&mut ctl, 2.5, 600, &|_| None);
    assert_eq!(ctl.state(), TaskState::Failed);
    let reason = ctl.failure().unwrap().to_string();
    assert!(reason.contains("F/T sensor silent"), "{reason}");
    assert!(ctl.output().tau.iter().all(|v| v.is_finite()));
}

#[test]
fn a_spike_on_every_force_axis_is_rejected() {
    let model = model();
    let mut ctl = controller(&model, &pose());
    let (rotation, _) = flange_and_tip(&model, &pose());
    let free = reading(&rotation, &Vector3::zeros());
    // Tare and the start of the approach in free space.
    drive(&mut ctl, 0.0, 400, &|_| free);
    assert_eq!(ctl.state(), TaskState::Approach);
    let spike_at = 0.45;
    let lambdas = drive(&mut ctl, 0.4, 100, &|t| {
        if (t - spike_at).abs() < 1e-6 {
            free + Vector6::new(80.0, 80.0, 80.0, 0.0, 0.0, 0.0)
        } else {
            free
        }
    });
    let worst = lambdas.iter().fold(0.0_f64, |m, l| m.max(l.abs()));
    assert!(
        worst < 0.05,
        "the spike reached the force estimate: λ̂ up to {worst} N"
    );
    assert_eq!(ctl.output().telemetry.ft_spikes_rejected, 1);
    // Still approaching: the spike did not read as a touch.
    assert_eq!(ctl.state(), TaskState::Approach);
}

#[test]
fn a_real_force_step_is_taken_one_tick_late() {
    let model = model();
    let mut ctl = controller(&model, &pose());
    let (rotation, _) = flange_and_tip(&model, &pose());
    let free = reading(&rotation, &Vector3::zeros());
    drive(&mut ctl, 0.0, 400, &|_| free);
    let pressed = reading(&rotation, &Vector3::new(0.0, 0.0, 3.0));
    let lambdas = drive(&mut ctl, 0.4, 50, &|t| {
        if t >= 0.42 - 1e-9 {
            pressed
        } else {
            free
        }
    });
    assert_eq!(ctl.output().telemetry.ft_spikes_rejected, 0);
    // 5 ms low-pass: within 2 % of 3 N some 25 ms after the step.
    let last = *lambdas.last().unwrap();
    assert!((last - 3.0).abs() < 0.06, "λ̂ = {last}");
}
