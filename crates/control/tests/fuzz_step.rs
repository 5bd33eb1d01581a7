//! `Controller::step` under arbitrary measurement sequences (issue 7, fuzzing): NaN, ±inf,
//! 1e308, jumps in the joint angles and the wrench, time standing still or going backwards.
//! Never a panic, never a non-finite torque, and every rejection a typed error that leaves the
//! task in `Failed`.

mod common;

use nalgebra::Vector6;
use proptest::prelude::*;
use visforce_control::{Measurement, TaskState};
use visforce_model::GRAVITY;

use common::{controller, flange_and_tip, model, pose, TOOL_MASS};

/// Cases per property (each a sequence of up to 400 ticks); stated in the README.
const CASES: u32 = 1000;

/// A value that is sometimes ordinary and sometimes hostile.
fn hostile(ordinary: std::ops::Range<f64>) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => ordinary,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
        1 => Just(1e308),
        1 => Just(-1e308),
        1 => Just(0.0),
        1 => -1e4..1e4f64,
    ]
}

/// One tick's disturbance of an otherwise plausible measurement.
#[derive(Debug, Clone)]
enum Tick {
    /// Nominal: the next time step, the pose with small noise, the tool's weight.
    Nominal { dq: [f64; 6], df: [f64; 3] },
    /// A joint reading replaced by an arbitrary value.
    Joint { joint: usize, value: f64 },
    /// A wrench axis replaced by an arbitrary value.
    Wrench { axis: usize, value: f64 },
    /// The clock jumps by an arbitrary amount (zero, backwards, huge, NaN).
    Clock { dt: f64 },
    /// No F/T sample this tick.
    Missing,
}

fn tick() -> impl Strategy<Value = Tick> {
    prop_oneof![
        6 => (prop::array::uniform6(-1e-3..1e-3f64), prop::array::uniform3(-5.0..5.0f64))
            .prop_map(|(dq, df)| Tick::Nominal { dq, df }),
        1 => (0..6usize, hostile(-4.0..4.0)).prop_map(|(joint, value)| Tick::Joint { joint, value }),
        1 => (0..6usize, hostile(-150.0..150.0)).prop_map(|(axis, value)| Tick::Wrench { axis, value }),
        1 => hostile(-0.02..0.02).prop_map(|dt| Tick::Clock { dt }),
        2 => Just(Tick::Missing),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn arbitrary_measurements_never_panic_or_give_a_non_finite_torque(
        ticks in prop::collection::vec(tick(), 1..400)
    ) {
        let model = model();
        let mut ctl = controller(&model, &pose());
        let (rotation, _) = flange_and_tip(&model, &pose());
        let weight = rotation.transpose() * (GRAVITY * TOOL_MASS);
        let nominal_wrench = Vector6::new(weight.x, weight.y, weight.z, 0.0, 0.0, 0.0);
        let mut t = 0.0;
        for tick in &ticks {
            let mut m = Measurement { t: t + 1e-3, q: pose(), wrench: Some(nominal_wrench) };
            match *tick {
                Tick::Nominal { dq, df } => {
                    for (i, step) in dq.iter().enumerate() {
                        m.q[i] += step;
                    }
                    m.wrench = Some(nominal_wrench + Vector6::new(df[0], df[1], df[2], 0.0, 0.0, 0.0));
                }
                Tick::Joint { joint, value } => m.q[joint] = value,
                Tick::Wrench { axis, value } => {
                    let mut w = nominal_wrench;
                    w[axis] = value;
                    m.wrench = Some(w);
                }
                Tick::Missing => m.wrench = None,
                Tick::Clock { dt } => m.t = t + dt,
            }
            if m.t.is_finite() && m.t > t {
                t = m.t;
            }
            match ctl.step(&m) {
                Ok(out) => {
                    prop_assert!(out.tau.iter().all(|v| v.is_finite()), "tau {:?}", out.tau);
                }
                Err(err) => {
                    // A typed error with a message, the task stopped, the torque still finite.
                    prop_assert!(!err.to_string().is_empty());
                    prop_assert_eq!(ctl.state(), TaskState::Failed);
                    prop_assert!(ctl.failure().is_some());
                }
            }
            prop_assert!(
                ctl.output().tau.iter().all(|v| v.is_finite()),
                "tau {:?}", ctl.output().tau
            );
            for limit in ctl.params().safety.torque.iter().zip(ctl.output().tau.iter()) {
                prop_assert!(limit.1.abs() <= *limit.0 + 1e-9, "torque over the limit");
            }
        }
    }
}
