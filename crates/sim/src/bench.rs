//! What this machine does (issue 11, `visforce bench`): the per-call cost of the rigid-body
//! algorithms on a scenario's arm, timed in-process with a warm-up and the median of many
//! batches, and of the pipeline's parts — control tick, plant step, frame render, perception
//! pass — as they run in a whole `flat` scenario (vision guidance, built-in plant, no files
//! written), with its real-time factor.

use std::hint::black_box;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use visforce_control::TaskState;
use visforce_model::{
    aba, crba, forward_kinematics, point_bias_acceleration, rnea, tip_jacobian, AttachedPoint,
    Data, JointVector, Model,
};

use crate::arm::Arm;
use crate::record::NullSink;
use crate::runner::StepOutcome;
use crate::scenario::{Engine, Guidance};
use crate::{Scenario, SimError, Simulation};

/// How long and how often each algorithm is timed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchOptions {
    /// Calls before timing (caches, branch predictors, CPU clock), s.
    pub warmup_s: f64,
    /// Timed batches per algorithm; the figure is their median.
    pub samples: usize,
    /// Wall time of one batch, s (its call count follows from the warm-up's rate).
    pub batch_s: f64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            warmup_s: 0.05,
            samples: 51,
            batch_s: 0.004,
        }
    }
}

/// The figures, ns per call (the JSON keys of `visforce bench --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    pub robot: String,
    pub dof: usize,
    pub fk_ns: f64,
    pub jacobian_ns: f64,
    pub jdot_qd_ns: f64,
    pub rnea_ns: f64,
    pub crba_ns: f64,
    pub aba_ns: f64,
    /// The controller's step while tracking (median over the run's tracking ticks).
    pub control_tick_ns: f64,
    /// One built-in plant step (median over the run).
    pub plant_step_ns: f64,
    /// Rendering one camera frame (median over the run's frames).
    pub render_ns: f64,
    /// The controller's perception of one frame (median over the run's frames).
    pub perception_ns: f64,
    /// Simulated seconds per wall second of the whole run (the fastest of
    /// [`SCENARIO_RUNS`]; the medians above are that run's).
    pub realtime_factor: f64,
    /// The run: simulated and wall time, s.
    pub scenario_simulated_s: f64,
    pub scenario_wall_s: f64,
}

/// The median of `values` (NaN for none).
pub fn median(values: &mut [f64]) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n % 2 == 1 {
        values[n / 2]
    } else {
        0.5 * (values[n / 2 - 1] + values[n / 2])
    }
}

/// The median wall time of one call of `f`, ns: `f` is called for `options.warmup_s`, then in
/// `options.samples` batches of about `options.batch_s` each.
pub fn time_per_call(options: &BenchOptions, mut f: impl FnMut()) -> f64 {
    let warmup = Duration::from_secs_f64(options.warmup_s);
    let started = Instant::now();
    let mut calls = 0u64;
    while started.elapsed() < warmup || calls == 0 {
        f();
        calls += 1;
    }
    let per_call = started.elapsed().as_secs_f64() / calls as f64;
    let batch = ((options.batch_s / per_call.max(1e-12)) as u64).max(1);
    let mut samples: Vec<f64> = (0..options.samples.max(1))
        .map(|_| {
            let t0 = Instant::now();
            for _ in 0..batch {
                f();
            }
            t0.elapsed().as_nanos() as f64 / batch as f64
        })
        .collect();
    median(&mut samples)
}

/// States the algorithms are timed on, cycled through: seeded, uniform within the joint
/// limits (clamped to ±π), rates ±1 rad/s, accelerations ±2 rad/s².
fn states(model: &Model, count: usize) -> Vec<[JointVector; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let n = model.dof();
    (0..count)
        .map(|_| {
            let mut q = JointVector::zeros();
            let mut qd = JointVector::zeros();
            let mut qdd = JointVector::zeros();
            for i in 0..n {
                let lo = model.lower_limits()[i].max(-std::f64::consts::PI);
                let hi = model.upper_limits()[i].min(std::f64::consts::PI);
                q[i] = rng.random_range(lo..=hi);
                qd[i] = rng.random_range(-1.0..=1.0);
                qdd[i] = rng.random_range(-2.0..=2.0);
            }
            [q, qd, qdd]
        })
        .collect()
}

/// The rigid-body algorithms on `model` (with its tool), ns per call:
/// `(fk, jacobian, jdot_qd, rnea, crba, aba)`, each including the kinematics it needs.
pub fn kernels(model: &Model, options: &BenchOptions) -> [f64; 6] {
    let states = states(model, 16);
    let mut data = Data::new(model);
    let tip = AttachedPoint::tip(model);
    let mut k = 0usize;
    let mut next = || {
        k = (k + 1) % states.len();
        &states[k]
    };
    let fk = time_per_call(options, || {
        let [q, _, _] = next();
        black_box(forward_kinematics(model, &mut data, black_box(q)));
    });
    let jacobian = time_per_call(options, || {
        let [q, _, _] = next();
        black_box(tip_jacobian(model, &mut data, black_box(q)));
    });
    let jdot_qd = time_per_call(options, || {
        let [q, qd, _] = next();
        black_box(point_bias_acceleration(
            model,
            &mut data,
            black_box(q),
            qd,
            &tip,
        ));
    });
    let rnea_ns = time_per_call(options, || {
        let [q, qd, qdd] = next();
        black_box(rnea(model, &mut data, black_box(q), qd, qdd));
    });
    let crba_ns = time_per_call(options, || {
        let [q, _, _] = next();
        black_box(crba(model, &mut data, black_box(q)));
    });
    let aba_ns = time_per_call(options, || {
        let [q, qd, tau] = next();
        black_box(aba(model, &mut data, black_box(q), qd, tau));
    });
    [fk, jacobian, jdot_qd, rnea_ns, crba_ns, aba_ns]
}

/// The pipeline's parts as a whole run of `scenario` spends them: medians of the control tick
/// while tracking, the plant step, the frame render and the perception pass, and the run's
/// simulated and wall time. `progress` gets the simulated time every 0.1 s of it.
pub fn pipeline(
    scenario: &Scenario,
    progress: &mut dyn FnMut(f64),
    interrupt: &AtomicBool,
) -> Result<PipelineTimes, SimError> {
    let mut sim = Simulation::new(scenario)?;
    let mut sink = NullSink;
    let capacity = (scenario.sim.max_duration_s * 1000.0).min(2e6) as usize;
    let mut control = Vec::with_capacity(capacity);
    let mut plant = Vec::with_capacity(capacity);
    let (mut render, mut perception) = (Vec::new(), Vec::new());
    let started = Instant::now();
    let mut ticks = 0u64;
    loop {
        let outcome = sim.step(&mut sink)?;
        let timing = sim.last_timing();
        if sim.controller_mut().state() == TaskState::Track && timing.control_ns > 0.0 {
            control.push(timing.control_ns);
        }
        for (values, v) in [
            (&mut plant, timing.plant_ns),
            (&mut render, timing.render_ns),
            (&mut perception, timing.perception_ns),
        ] {
            if v > 0.0 {
                values.push(v);
            }
        }
        ticks += 1;
        if ticks.is_multiple_of(100) {
            progress(sim.time());
            if interrupt.load(std::sync::atomic::Ordering::Relaxed) {
                break;
            }
        }
        if outcome != StepOutcome::Running {
            break;
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    Ok(PipelineTimes {
        control_tick_ns: median(&mut control),
        plant_step_ns: median(&mut plant),
        render_ns: median(&mut render),
        perception_ns: median(&mut perception),
        simulated_s: sim.time(),
        wall_s,
    })
}

/// What [`pipeline`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineTimes {
    pub control_tick_ns: f64,
    pub plant_step_ns: f64,
    pub render_ns: f64,
    pub perception_ns: f64,
    pub simulated_s: f64,
    pub wall_s: f64,
}

/// How many times `visforce bench` runs its scenario; the figures are the fastest run's.
pub const SCENARIO_RUNS: usize = 3;

/// The scenario `visforce bench` runs: built-in `flat` on `robot`, vision guidance, the
/// built-in plant.
pub fn bench_scenario(robot: &str) -> Result<Scenario, SimError> {
    let mut scenario = Scenario::builtin("flat")?;
    scenario.set(&format!("robot.model={robot:?}"))?;
    scenario.task.guidance = Guidance::Vision;
    scenario.sim.engine = Engine::Builtin;
    Ok(scenario)
}

/// Every figure for `robot` (a `robot.model` value).
pub fn run(
    robot: &str,
    options: &BenchOptions,
    progress: &mut dyn FnMut(f64),
    interrupt: &AtomicBool,
) -> Result<BenchReport, SimError> {
    let scenario = bench_scenario(robot)?;
    let arm = Arm::of(&scenario.robot)?;
    let [fk_ns, jacobian_ns, jdot_qd_ns, rnea_ns, crba_ns, aba_ns] = kernels(&arm.model, options);
    // The fastest of a few runs: a busy machine only ever slows a run down.
    let mut fastest: Option<PipelineTimes> = None;
    for k in 0..SCENARIO_RUNS {
        let offset = k as f64 * scenario.sim.max_duration_s.min(70.0);
        let p = pipeline(&scenario, &mut |t| progress(offset + t), interrupt)?;
        // An interrupted run is cut short: kept only if no complete one came before it.
        let interrupted = interrupt.load(std::sync::atomic::Ordering::Relaxed);
        if fastest.is_none() || (!interrupted && fastest.is_some_and(|f| p.wall_s < f.wall_s)) {
            fastest = Some(p);
        }
        if interrupted {
            break;
        }
    }
    let Some(p) = fastest else {
        unreachable!("SCENARIO_RUNS ≥ 1");
    };
    Ok(BenchReport {
        robot: robot.to_string(),
        dof: arm.model.dof(),
        fk_ns,
        jacobian_ns,
        jdot_qd_ns,
        rnea_ns,
        crba_ns,
        aba_ns,
        control_tick_ns: p.control_tick_ns,
        plant_step_ns: p.plant_step_ns,
        render_ns: p.render_ns,
        perception_ns: p.perception_ns,
        realtime_factor: p.simulated_s / p.wall_s,
        scenario_simulated_s: p.simulated_s,
        scenario_wall_s: p.wall_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_is_the_middle_value_or_the_mean_of_the_middle_two() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&mut []).is_nan());
    }

    #[test]
    fn a_call_that_sleeps_is_timed_at_its_sleep() {
        let options = BenchOptions {
            warmup_s: 0.002,
            samples: 5,
            batch_s: 0.004,
        };
        let ns = time_per_call(&options, || std::thread::sleep(Duration::from_millis(1)));
        // At least the sleep; a loaded machine may add to it, never take away (so no upper
        // bound: a test never depends on how fast the machine is).
        assert!(ns.is_finite() && ns >= 1e6, "{ns}");
    }

    #[test]
    fn the_kernels_are_timed_on_states_within_the_limits() {
        let arm = Arm::of(&bench_scenario("ur5").unwrap().robot).unwrap();
        for [q, _, _] in states(&arm.model, 16) {
            assert!(arm.model.check_joint_limits(&q).is_ok(), "{q}");
        }
        let options = BenchOptions {
            warmup_s: 0.001,
            samples: 3,
            batch_s: 0.0005,
        };
        let times = kernels(&arm.model, &options);
        assert!(times.iter().all(|t| t.is_finite() && *t > 0.0), "{times:?}");
    }

    #[test]
    fn the_bench_scenario_is_flat_with_the_camera_on_the_builtin_plant() {
        let s = bench_scenario("panda").unwrap();
        assert_eq!(s.name, "flat");
        assert_eq!(s.task.guidance, Guidance::Vision);
        assert_eq!(s.sim.engine, Engine::Builtin);
        assert_eq!(s.robot.model, "panda");
        assert!(bench_scenario("no-such-arm").is_ok_and(|s| Arm::of(&s.robot).is_err()));
    }
}
