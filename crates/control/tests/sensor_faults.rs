//! The controller's answer to F/T faults (issue 7's fault catalogue): a one-sample spike on
//! every force axis is rejected; a real step is taken one tick late.

mod common;

use nalgebra::{Vector3, Vector6};
use visforce_control::{Controller, Measurement, TaskState};

use common::{controller, flange_and_tip, model, pose, reading};

/// Runs `ticks` ticks from `t0` with the contact force `contact(t)` (base frame) and returns
/// the λ estimates.
fn drive(
    ctl: &mut Controller,
    t0: f64,
    ticks: usize,
    wrench: &dyn Fn(f64) -> Vector6<f64>,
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
