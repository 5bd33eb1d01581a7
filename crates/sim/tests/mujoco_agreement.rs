//! The built-in plant against MuJoCo 3.17.0 on the same arm description (issue 10, `mujoco`
//! feature: `eval "$(bash scripts/setup-mujoco.sh --env)"` then
//! `cargo test --release -p visforce-sim --features mujoco --test mujoco_agreement`).
//!
//! Free space: 2 s of gravity-compensated chirp torques. With the same integrator scheme
//! (semi-implicit Euler) the joint trajectories differ only by how each engine solves the
//! dynamics; against MuJoCo's RK4 by the built-in plant's own integration error, which halves
//! as the step halves.
#![cfg(feature = "mujoco")]

use visforce_model::{gravity_torque, Data, JointVector, Model};
use visforce_sim::contact::KelvinVoigt;
use visforce_sim::mujoco::{MjcfOptions, MujocoPlant};
use visforce_sim::plant::{Plant, RigidBodyPlant};
use visforce_sim::surface::{Plane, SurfaceShape};
use visforce_sim::workcell::{stylus, surface_of};
use visforce_sim::Scenario;
use visforce_test_support::scenario as support;

/// Gravity compensation plus a chirp on every joint, 0.2 → 2 Hz over 2 s, amplitude
/// `0.5 D_ii` N·m (≈ 0.5 rad/s² each).
fn torque(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    t: f64,
    scale: &JointVector,
) -> JointVector {
    let g = *gravity_torque(model, data, q);
    let phase = std::f64::consts::TAU * (0.2 * t + 0.45 * t * t);
    let mut tau = g;
    for i in 0..model.dof() {
        tau[i] += scale[i] * (phase + i as f64).sin();
    }
    tau
}

/// The largest joint-angle difference between the two plants over 2 s at time step `dt`.
fn max_difference(
    model: &Model,
    q0: &JointVector,
    dt: f64,
    integrator: &'static str,
    nearest_physical_inertia: bool,
) -> f64 {
    let scenario = Scenario::default();
    let surface = surface_of(&scenario);
    let law = KelvinVoigt {
        stiffness: 0.0,
        damping: 0.0,
        friction: 0.0,
    };
    let mut builtin = RigidBodyPlant::new(model.clone(), *q0);
    let options = MjcfOptions {
        timestep: dt,
        integrator,
        nearest_physical_inertia,
        contact: None,
    };
    let mut mujoco = MujocoPlant::new(model.clone(), *q0, &options).expect("MuJoCo loads the arm");
    let (mut a, mut b) = (Data::new(model), Data::new(model));
    let d = *visforce_model::crba(model, &mut a, q0);
    let scale = JointVector::from_fn(|i, _| {
        if i < model.dof() {
            0.5 * d[(i, i)]
        } else {
            0.0
        }
    });
    let steps = (2.0 / dt).round() as usize;
    let mut worst: f64 = 0.0;
    for k in 0..steps {
        let t = k as f64 * dt;
        let tau_a = torque(model, &mut a, &builtin.state().q, t, &scale);
        let tau_b = torque(model, &mut b, &mujoco.state().q, t, &scale);
        builtin.step(&tau_a, &surface, &law, dt);
        mujoco.step(&tau_b, &surface, &law, dt);
        let diff = (builtin.state().q - mujoco.state().q).amax();
        worst = worst.max(diff);
    }
    worst
}

#[test]
fn both_plants_follow_the_same_free_space_trajectory() {
    let (_, stylus) = stylus();
    let arms = [
        (
            "puma560",
            visforce_model::puma560().with_tool(stylus).unwrap(),
            JointVector::from_column_slice(&[0.1, 0.7, -2.4, 0.2, 0.5, -0.3, 0.0]),
        ),
        (
            "ur5",
            visforce_model::ur5().with_tool(stylus).unwrap(),
            JointVector::from_column_slice(&[0.0, -1.57, 1.57, -1.57, -1.57, 0.0, 0.0]),
        ),
        (
            "panda",
            visforce_model::panda().with_tool(stylus).unwrap(),
            JointVector::from_column_slice(&[0.0, -0.78, 0.0, -2.36, 0.0, 1.57, 0.78]),
        ),
    ];
    for (name, model, q0) in arms {
        // SPEC §8's PUMA link 3 is not a physical inertia: MuJoCo gets the nearest physical
        // one, and the trajectories differ by what that changes (reported, not bounded).
        let puma = name == "puma560";
        let same = max_difference(&model, &q0, 5e-4, "Euler", puma);
        // MuJoCo's RK4 against the built-in semi-implicit Euler: the difference is the
        // built-in plant's first-order error, so it halves with the step.
        let coarse = max_difference(&model, &q0, 5e-4, "RK4", puma);
        let fine = max_difference(&model, &q0, 2.5e-4, "RK4", puma);
        eprintln!(
            "{name}: max |Δq| over 2 s: {same:.3e} rad (both semi-implicit Euler, 0.5 ms); against MuJoCo's RK4 {coarse:.3e} rad at 0.5 ms, {fine:.3e} at 0.25 ms (ratio {:.2})",
            coarse / fine
        );
        if puma {
            continue;
        }
        // The same scheme agrees to round-off.
        assert!(same < 1e-12, "{name}: {same:e}");
        // Against RK4: the built-in plant's first-order error (3.7 mrad over this chirp at
        // 2 kHz on the UR5), halving with the step.
        let ratio = coarse / fine;
        assert!((1.7..2.3).contains(&ratio), "{name}: ratio {ratio}");
        // Issue 10's two conditions together — within 1e-4 rad, and halving as both steps
        // halve — hold once the steps are small enough for the first-order error to be below
        // 1e-4 rad: 10 µs and 5 µs.
        let at_10us = max_difference(&model, &q0, 1e-5, "RK4", false);
        let at_5us = max_difference(&model, &q0, 5e-6, "RK4", false);
        eprintln!(
            "{name}: against MuJoCo's RK4 {at_10us:.3e} rad at 10 µs, {at_5us:.3e} at 5 µs (ratio {:.2})",
            at_10us / at_5us
        );
        assert!(at_10us < 1e-4, "{name}: {at_10us:e}");
        assert!((1.8..2.2).contains(&(at_10us / at_5us)), "{name}");
    }
}

/// The UR5 with the stylus pointing down, its tip at `tip` (IK), and that pose.
fn ur5_tool_down_at(tip: &nalgebra::Vector3<f64>) -> (Model, JointVector) {
    let (_, stylus) = stylus();
    let model = visforce_model::ur5().with_tool(stylus).unwrap();
    let home = JointVector::from_column_slice(&[0.0, -1.57, 1.57, -1.57, -1.57, -1.57, 0.0]);
    let q = visforce_model::ik::solve_from(
        &model,
        &mut Data::new(&model),
        tip,
        &visforce_sim::workcell::tool_down(),
        &home,
    )
    .expect("reachable");
    (model, q)
}

/// SPEC's foam: 5000 N/m, 30 N·s/m, frictionless.
fn foam() -> KelvinVoigt {
    KelvinVoigt {
        stiffness: 5e3,
        damping: 30.0,
        friction: 0.0,
    }
}

/// The horizontal plane through `tip`.
fn horizontal_plane(tip: &nalgebra::Vector3<f64>) -> SurfaceShape {
    SurfaceShape::Plane(Plane {
        point: *tip,
        normal: nalgebra::Vector3::z(),
    })
}

/// MuJoCo's `model` at rest at `q`, its tip on the horizontal plane through `tip`.
fn on_horizontal_plane(
    model: &Model,
    q: &JointVector,
    tip: &nalgebra::Vector3<f64>,
    law: &KelvinVoigt,
    impedance: f64,
) -> MujocoPlant {
    let plane = horizontal_plane(tip);
    MujocoPlant::touching(
        model.clone(),
        *q,
        &MjcfOptions::default(),
        &plane,
        visforce_sim::mujoco::BumpGeom::TangentPlane,
        law,
        impedance,
        visforce_sim::mujoco::TIP_RADIUS_M,
    )
    .expect("MuJoCo loads the arm and the plane")
}

#[test]
fn a_static_press_on_the_plane_holds_the_specs_stiffness() {
    let tip = nalgebra::Vector3::new(0.55, 0.0, 0.30);
    let (model, q0) = ur5_tool_down_at(&tip);
    let law = foam();
    let press = 3.0;
    for impedance in [visforce_sim::mujoco::CONTACT_IMPEDANCE, 0.1, 0.5] {
        let mut plant = on_horizontal_plane(&model, &q0, &tip, &law, impedance);
        let surface = horizontal_plane(&tip);
        let mut data = Data::new(&model);
        for _ in 0..6000 {
            let state = plant.state();
            let g = *gravity_torque(&model, &mut data, &state.q);
            let j = *visforce_model::tip_jacobian(&model, &mut data, &state.q);
            let push = j.fixed_rows::<3>(0).transpose() * nalgebra::Vector3::new(0.0, 0.0, -press);
            let tau = g + push - state.qd * 2.0;
            plant.step(&tau, &surface, &law, 5e-4);
        }
        let c = *plant.contact();
        let stiffness = c.normal_force / c.penetration;
        eprintln!(
            "d = {impedance}: normal force {:.4} N at {:.4} mm: {stiffness:.1} N/m (SPEC k {})",
            c.normal_force,
            c.penetration * 1e3,
            law.stiffness
        );
        assert!((c.normal_force - press).abs() < 0.01 * press, "{c:?}");
        assert!(
            (stiffness / law.stiffness - 1.0).abs() < 0.02,
            "{stiffness}"
        );
    }
}

/// Runs built-in `name` (with `overrides`) on `engine`: the same workcell, controller,
/// sensors and metrics; the plant the engine's arm against the scenario's surface.
fn run_on(engine: &str, name: &str, overrides: &[&str]) -> visforce_sim::Summary {
    let engine_key = format!("sim.engine={engine}");
    let scenario = support::builtin(name, &[&[engine_key.as_str()], overrides].concat());
    let mut sim = visforce_sim::Simulation::new(&scenario).unwrap();
    assert_eq!(
        matches!(sim.plant(), visforce_sim::engine::EnginePlant::Mujoco(_)),
        engine == "mujoco"
    );
    sim.run(
        &mut visforce_sim::NullSink,
        &mut |_| {},
        &std::sync::atomic::AtomicBool::new(false),
    )
    .unwrap()
}

#[test]
fn the_paper_loop_meets_its_targets_on_both_plants() {
    // The controller, camera, sensors and metrics unchanged; the arm and the contact each
    // engine's. Sloped on both (issue 10); a plane, the cylinder and the bump (its tangent
    // plane) on MuJoCo.
    for (name, arm, kind) in [
        ("sloped", "panda", "plane"),
        ("flat", "ur5", "plane"),
        ("curved", "puma560", "cylinder"),
        ("flat", "panda", "bump"),
    ] {
        for engine in ["builtin", "mujoco"] {
            if engine == "builtin" && name != "sloped" {
                continue;
            }
            let model = format!("robot.model={arm}");
            let surface = format!("surface.kind={kind}");
            let s = run_on(engine, name, &[&model, &surface]);
            eprintln!(
                "{arm} {name} ({kind}) on {engine}: completed {}, force RMS {:.3?} %, max {:.3?} %, path RMS {:.4?} mm, max {:.4?} mm, losses {}, {:?}",
                s.completed, s.force_rms_pct, s.force_max_pct, s.path_rms_mm, s.path_max_mm, s.contact_losses, s.plant_notes
            );
            assert!(s.completed, "{arm} {name} {engine}");
            assert_eq!(s.contact_losses, 0, "{arm} {name} {engine}");
            let missed = visforce_sim::targets::misses(
                &s,
                visforce_sim::targets::FORCE,
                visforce_sim::targets::VISION_PATH,
            );
            assert!(missed.is_empty(), "{arm} {name} {engine}: {missed:?}");
            // SPEC §8's PUMA link 3 is the one arm MuJoCo gets changed, and the run says so.
            assert_eq!(
                s.plant_notes.len(),
                usize::from(engine == "mujoco" && arm == "puma560"),
                "{:?}",
                s.plant_notes
            );
        }
    }
}

#[test]
fn the_contact_is_a_kelvin_voigt_spring_and_damper_with_a_small_added_mass() {
    // A 3 N ± 0.5 N press at 2 Hz on the plane; the contact force regressed on the penetration,
    // its rate and its acceleration: f = k δ + b δ̇ + m δ̈ (m the apparent normal mass MuJoCo's
    // regularisation adds).
    let tip = nalgebra::Vector3::new(0.55, 0.0, 0.30);
    let (model, q0) = ur5_tool_down_at(&tip);
    let law = foam();
    let dt = 5e-4;
    for impedance in [0.1, visforce_sim::mujoco::CONTACT_IMPEDANCE] {
        let mut plant = on_horizontal_plane(&model, &q0, &tip, &law, impedance);
        let surface = horizontal_plane(&tip);
        let mut data = Data::new(&model);
        let mut samples = Vec::new();
        for k in 0..6000 {
            let t = k as f64 * dt;
            let state = plant.state();
            let g = *gravity_torque(&model, &mut data, &state.q);
            let j = *visforce_model::tip_jacobian(&model, &mut data, &state.q);
            let press = 3.0 + 0.5 * (std::f64::consts::TAU * 2.0 * t).sin();
            let push = j.fixed_rows::<3>(0).transpose() * nalgebra::Vector3::new(0.0, 0.0, -press);
            plant.step(&(g + push - state.qd * 2.0), &surface, &law, dt);
            let c = plant.contact();
            samples.push((c.penetration, c.normal_force));
        }
        // Rates by central differences, from 1 s on.
        let mut ata = nalgebra::Matrix3::<f64>::zeros();
        let mut atb = nalgebra::Vector3::<f64>::zeros();
        let touching = samples[2000..].iter().filter(|s| s.0 > 0.0).count();
        assert_eq!(touching, samples.len() - 2000, "the tip left the plane");
        for w in samples[2000..].windows(3) {
            let (d0, d1, d2) = (w[0].0, w[1].0, w[2].0);
            let row = nalgebra::Vector3::new(
                d1,
                (d2 - d0) / (2.0 * dt),
                (d2 - 2.0 * d1 + d0) / (dt * dt),
            );
            ata += row * row.transpose();
            atb += row * w[1].1;
        }
        let fit = ata.lu().solve(&atb).unwrap();
        eprintln!(
        "MuJoCo contact at d = {impedance}: k {:.1} N/m (SPEC {}), b {:.2} N·s/m (SPEC {}), added normal mass {:.4} kg",
        fit[0], law.stiffness, fit[1], law.damping, fit[2]
    );
        assert!((fit[0] / law.stiffness - 1.0).abs() < 0.02, "k {}", fit[0]);
        assert!((fit[1] / law.damping - 1.0).abs() < 0.10, "b {}", fit[1]);
    }
}
