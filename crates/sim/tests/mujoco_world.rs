//! MuJoCo's workcell against SPEC's (issue 10, `mujoco` feature: `eval "$(bash
//! scripts/setup-mujoco.sh --env)"` then `cargo test --release -p visforce-sim --features
//! mujoco --test mujoco_world -- --nocapture`): the F/T sensor's sign and reference point, the
//! cylinder's and the bump's contact, and the run-time changes of the surface (its drop, its
//! stiffness).
#![cfg(feature = "mujoco")]

use nalgebra::{Vector3, Vector6};
use visforce_model::{gravity_torque, tip_jacobian, Data, JointVector, Model};
use visforce_sim::arm::Arm;
use visforce_sim::contact::KelvinVoigt;
use visforce_sim::mujoco::{BumpGeom, MjcfOptions, MujocoPlant, CONTACT_IMPEDANCE, TIP_RADIUS_M};
use visforce_sim::plant::Plant;
use visforce_sim::sensors::{FlangeMotion, FtSensor, ToolInertia};
use visforce_sim::surface::{Bump, Cylinder, Plane, Surface, SurfaceShape};
use visforce_sim::workcell::tool_down;
use visforce_sim::Scenario;

const DT: f64 = 5e-4;

/// SPEC's foam: 5000 N/m, 30 N·s/m, frictionless.
fn foam() -> KelvinVoigt {
    KelvinVoigt {
        stiffness: 5e3,
        damping: 30.0,
        friction: 0.0,
    }
}

/// The scenario's arm `name` with its tool, at the pose putting the tip at `tip` pointing down.
fn arm_at(name: &str, tip: &Vector3<f64>) -> (Model, ToolInertia, JointVector) {
    let mut scenario = Scenario::builtin("flat").unwrap();
    scenario.set(&format!("robot.model={name}")).unwrap();
    let arm = Arm::of(&scenario.robot).unwrap();
    let seed = arm
        .home
        .unwrap_or_else(|| JointVector::from_column_slice(&[0.0, 0.7, -2.4, 0.0, -0.9, 0.0, 0.0]));
    let q = visforce_model::ik::solve_from(
        &arm.model,
        &mut Data::new(&arm.model),
        tip,
        &tool_down(),
        &seed,
    )
    .expect("reachable");
    (arm.model, arm.tool, q)
}

fn plant_on(
    model: &Model,
    q: &JointVector,
    surface: &SurfaceShape,
    law: &KelvinVoigt,
) -> MujocoPlant {
    plant_with(model, q, surface, BumpGeom::TangentPlane, law)
}

fn plant_with(
    model: &Model,
    q: &JointVector,
    surface: &SurfaceShape,
    bump: BumpGeom,
    law: &KelvinVoigt,
) -> MujocoPlant {
    let options = MjcfOptions {
        nearest_physical_inertia: true,
        ..MjcfOptions::default()
    };
    MujocoPlant::touching(
        model.clone(),
        *q,
        &options,
        surface,
        bump,
        law,
        CONTACT_IMPEDANCE,
        TIP_RADIUS_M,
    )
    .expect("MuJoCo loads the arm and the surface")
}

/// Steps `plant` for `seconds` under gravity compensation, joint damping and a push of
/// `press` N at the tip along `-direction`.
fn hold(
    plant: &mut MujocoPlant,
    model: &Model,
    surface: &SurfaceShape,
    law: &KelvinVoigt,
    press: f64,
    direction: &Vector3<f64>,
    seconds: f64,
) {
    let mut data = Data::new(model);
    for _ in 0..(seconds / DT).round() as usize {
        let state = plant.state();
        let g = *gravity_torque(model, &mut data, &state.q);
        let j = *tip_jacobian(model, &mut data, &state.q);
        let push = j.fixed_rows::<3>(0).transpose() * (-press * direction);
        plant.step(&(g + push - state.qd * 2.0), surface, law, DT);
    }
}

/// SPEC §1's wrench for the arm at rest: the tool's weight and the contact force.
fn spec_wrench(
    model: &Model,
    tool: &ToolInertia,
    q: &JointVector,
    contact: &Vector3<f64>,
) -> Vector6<f64> {
    let mut data = Data::new(model);
    visforce_model::forward_kinematics(model, &mut data, q);
    let motion = FlangeMotion {
        rotation: *data.base_from_flange().rotation.matrix(),
        com_acceleration: Vector3::zeros(),
        angular_velocity: Vector3::zeros(),
        angular_acceleration: Vector3::zeros(),
    };
    FtSensor::true_wrench(tool, &motion, model.gravity(), contact)
}

#[test]
fn the_ft_sensor_reads_the_tools_weight_and_the_contact_as_spec_says() {
    let far = SurfaceShape::Plane(Plane {
        point: Vector3::new(0.0, 0.0, -1.0),
        normal: Vector3::z(),
    });
    let law = foam();
    for name in ["ur5", "panda", "puma560"] {
        let tip = Vector3::new(0.55, 0.05, 0.25);
        let (model, tool, q) = arm_at(name, &tip);
        // At rest in free space: the tool's weight, about the flange, in the flange frame.
        let mut plant = plant_on(&model, &q, &far, &law);
        hold(&mut plant, &model, &far, &law, 0.0, &Vector3::z(), 0.01);
        let mujoco = plant.ft_wrench().unwrap();
        let spec = spec_wrench(&model, &tool, &plant.state().q, &Vector3::zeros());
        eprintln!(
            "{name} at rest: MuJoCo's F/T {:.4?}, SPEC's {:.4?} (tool {:.3} kg)",
            mujoco.as_slice(),
            spec.as_slice(),
            tool.mass
        );
        assert!((mujoco - spec).amax() < 1e-6, "{name}: {mujoco} vs {spec}");
        // Pressing 3 N on a plane through the tip: weight and contact at the tip.
        let plane = SurfaceShape::Plane(Plane {
            point: tip,
            normal: Vector3::z(),
        });
        let mut plant = plant_on(&model, &q, &plane, &law);
        hold(&mut plant, &model, &plane, &law, 3.0, &Vector3::z(), 3.0);
        let mujoco = plant.ft_wrench().unwrap();
        let contact = plant.contact().force;
        let spec = spec_wrench(&model, &tool, &plant.state().q, &contact);
        eprintln!(
            "{name} pressing {:.3} N: MuJoCo's F/T {:.4?}, SPEC's {:.4?}",
            contact.z,
            mujoco.as_slice(),
            spec.as_slice()
        );
        assert!((contact.z - 3.0).abs() < 0.03, "{name}: {contact}");
        assert!((mujoco - spec).amax() < 1e-3, "{name}: {mujoco} vs {spec}");
    }
}

/// Presses 3 N along the normal at `tip` on `surface` for 3 s on the UR5: the contact MuJoCo
/// settles to, its stiffness against SPEC's penetration at the final tip, how far its normal is
/// from SPEC's there, and how many contacts MuJoCo has.
fn press_at(
    surface: &SurfaceShape,
    bump: BumpGeom,
    tip: &Vector3<f64>,
    press: f64,
) -> (f64, f64, f64, usize) {
    let law = foam();
    let (model, _, q) = arm_at("ur5", tip);
    let mut plant = plant_with(&model, &q, surface, bump, &law);
    let n = surface.normal(tip);
    hold(&mut plant, &model, surface, &law, press, &n, 3.0);
    let (pose, _) = plant.tip();
    let at = pose.translation.vector;
    let depth = -surface.signed_distance(&at);
    let c = plant.contact();
    let off = (c.normal - surface.normal(&at)).norm();
    (
        c.force.norm(),
        c.force.norm() / depth,
        off,
        plant.contact_count(),
    )
}

#[test]
fn the_cylinder_holds_the_specs_stiffness_along_its_radial_normal() {
    let cylinder = Cylinder {
        axis_point: Vector3::new(0.55, 0.0, 0.05),
        radius: 0.2,
    };
    let surface = SurfaceShape::Cylinder(cylinder);
    for angle_deg in [0.0_f64, 15.0] {
        let a = angle_deg.to_radians();
        let tip = cylinder.axis_point + Vector3::new(a.sin(), 0.05, a.cos()) * 0.2;
        let tip = Vector3::new(tip.x, 0.05, tip.z);
        let (force, stiffness, off, count) = press_at(&surface, BumpGeom::TangentPlane, &tip, 3.0);
        eprintln!(
            "cylinder at {angle_deg}°: {force:.4} N, {stiffness:.1} N/m, normal {off:.1e} from the radial, {count} contact(s)"
        );
        assert_eq!(count, 1);
        assert!((force - 3.0).abs() < 0.03, "{force}");
        assert!((stiffness / 5e3 - 1.0).abs() < 0.02, "{stiffness}");
        assert!(off < 1e-3, "{off}");
    }
}

/// SPEC's default bump (2 cm high, σ 5 cm) centred in front of the UR5.
fn test_bump() -> Bump {
    Bump {
        center_xy: [0.55, 0.05],
        base: 0.2,
        height: 0.02,
        width: 0.05,
    }
}

#[test]
fn the_bump_as_a_tangent_plane_holds_the_specs_stiffness_and_normal_everywhere() {
    let bump = test_bump();
    let surface = SurfaceShape::Bump(bump);
    for (x, y) in [
        (0.55, 0.05),
        (0.58, 0.0503),
        (0.6, 0.05),
        (0.57, 0.071),
        (0.68, 0.14),
    ] {
        let tip = Vector3::new(x, y, bump.height_at(x, y).unwrap());
        for press in [1.0, 3.0, 12.0] {
            let (force, stiffness, off, count) =
                press_at(&surface, BumpGeom::TangentPlane, &tip, press);
            eprintln!(
                "bump (tangent plane) at ({x}, {y}), slope {:.1}°, {press} N: {force:.4} N, {stiffness:.1} N/m, normal {off:.1e} off, {count} contact(s)",
                surface.normal(&tip).z.acos().to_degrees()
            );
            assert_eq!(count, 1);
            assert!((stiffness / 5e3 - 1.0).abs() < 0.02, "{stiffness}");
            assert!(off < 1e-3, "{off}");
        }
    }
}

/// Why `sim.engine = "mujoco"` stands for a bump by a tangent plane, not MuJoCo's height
/// field (the suggestion): its contact
/// (the bump sampled every 2 mm, the 1 mm tip sphere, each prism a contact of SPEC's `k`) is
/// not one Kelvin–Voigt surface. On the field's flat part the sphere touches 4 to 7 prisms at
/// once, the stiffness changes with the load (≈ 1.0 k at 1 N, 1.5 k at 2 N, 1.9 k at 4 N),
/// and pressed harder the sphere passes through. This test holds while that is so; when a
/// MuJoCo release makes it fail, the height field can be used.
#[test]
fn a_bump_as_a_height_field_is_not_yet_a_kelvin_voigt_surface() {
    let bump = test_bump();
    let surface = SurfaceShape::Bump(bump);
    let (x, y) = (0.68, 0.14);
    let tip = Vector3::new(x, y, bump.height_at(x, y).unwrap());
    let mut ratios = Vec::new();
    for press in [1.0, 2.0, 4.0, 12.0] {
        let (force, stiffness, off, count) =
            press_at(&surface, BumpGeom::HeightField { half: 0.15 }, &tip, press);
        eprintln!(
            "bump's flat part pressed {press} N: {force:.4} N, {stiffness:.1} N/m ({:.3} k), {count} contact(s), normal {off:.1e} off",
            stiffness / 5e3
        );
        ratios.push(stiffness / 5e3);
    }
    let (lo, hi) = ratios[..3]
        .iter()
        .fold((f64::INFINITY, 0.0_f64), |(lo, hi), &r| {
            (lo.min(r), hi.max(r))
        });
    assert!(
        hi / lo > 1.2,
        "stiffness {lo:.3}–{hi:.3} k: as one surface now?"
    );
    assert_eq!(ratios[3], 0.0, "12 N no longer passes through");
}

#[test]
fn the_surface_drops_and_stiffens_as_the_run_says() {
    let law = foam();
    let tip = Vector3::new(0.55, 0.05, 0.25);
    let (model, _, q) = arm_at("ur5", &tip);
    let plane = SurfaceShape::Plane(Plane {
        point: tip,
        normal: Vector3::z(),
    });
    let mut plant = plant_on(&model, &q, &plane, &law);
    hold(&mut plant, &model, &plane, &law, 3.0, &Vector3::z(), 2.0);
    let before = *plant.contact();
    assert!((before.penetration - 0.6e-3).abs() < 1e-5, "{before:?}");
    // Twice as stiff: the same press settles at half the depth.
    let stiff = KelvinVoigt {
        stiffness: 2.0 * law.stiffness,
        ..law
    };
    hold(&mut plant, &model, &plane, &stiff, 3.0, &Vector3::z(), 2.0);
    let stiffer = *plant.contact();
    eprintln!(
        "at 5000 N/m: {:.4} mm; at 10000 N/m: {:.4} mm",
        before.penetration * 1e3,
        stiffer.penetration * 1e3
    );
    assert!((stiffer.penetration - 0.3e-3).abs() < 1e-5, "{stiffer:?}");
    assert!((stiffer.normal_force - 3.0).abs() < 0.01);
    // The surface drops 5 mm away from the tip: the contact is gone on the next step.
    let dropped = plane.translated(&Vector3::new(0.0, 0.0, -5e-3));
    hold(&mut plant, &model, &dropped, &stiff, 3.0, &Vector3::z(), DT);
    assert_eq!(plant.contact().normal_force, 0.0, "{:?}", plant.contact());
    assert_eq!(plant.contact_count(), 0);
}

/// Slides the UR5's tip along x on a plane of friction `mu`, pressing 3 N, with a velocity
/// servo on `speed` (and `mu·3 N` fed forward), or, with `push`, under a constant tangential
/// push of that many newtons and no servo: the mean friction ratio |f_t|/f_n and speed along x
/// over the last second of two.
fn slide(mu: f64, speed: f64, push: Option<f64>) -> (f64, f64) {
    let tip = Vector3::new(0.5, 0.05, 0.25);
    let plane = SurfaceShape::Plane(Plane {
        point: tip,
        normal: Vector3::z(),
    });
    let law = KelvinVoigt {
        friction: mu,
        ..foam()
    };
    let (model, _, q) = arm_at("ur5", &tip);
    let mut plant = plant_on(&model, &q, &plane, &law);
    hold(&mut plant, &model, &plane, &law, 3.0, &Vector3::z(), 0.5);
    let mut data = Data::new(&model);
    let (mut ratio, mut along, mut n) = (0.0, 0.0, 0.0);
    let steps = (2.0 / DT).round() as usize;
    for k in 0..steps {
        let state = plant.state();
        let g = *gravity_torque(&model, &mut data, &state.q);
        let j = *tip_jacobian(&model, &mut data, &state.q);
        let v = j.fixed_rows::<3>(0) * state.qd;
        let tangential = push.unwrap_or(mu * 3.0 + 200.0 * (speed - v.x));
        let f = Vector3::new(tangential, -50.0 * v.y, -3.0);
        let tau = g + j.fixed_rows::<3>(0).transpose() * f - state.qd * 0.5;
        plant.step(&tau, &plane, &law, DT);
        if k >= steps / 2 {
            let c = plant.contact().force;
            ratio += c.xy().norm() / c.z.max(1e-9);
            along += v.x;
            n += 1.0;
        }
    }
    (ratio / n, along / n)
}

#[test]
fn friction_is_coulombs_while_sliding_and_holds_the_tip_still_below_it() {
    for mu in [0.2, 0.6] {
        for speed in [2e-3, 10e-3, 40e-3] {
            let (ratio, v) = slide(mu, speed, None);
            eprintln!(
                "μ {mu}, {:.0} mm/s: |f_t|/f_n {ratio:.4} at {:.2} mm/s",
                speed * 1e3,
                v * 1e3
            );
            assert!((ratio / mu - 1.0).abs() < 0.1, "μ {mu} at {speed}: {ratio}");
            assert!((v / speed - 1.0).abs() < 0.1, "{v} for {speed}");
        }
        for share in [0.5, 0.9] {
            let (ratio, v) = slide(mu, 0.0, Some(share * mu * 3.0));
            eprintln!(
                "μ {mu}, pushed with {share} μ f_n: creeps at {:.4} mm/s",
                v * 1e3
            );
            assert!(v.abs() < 1e-5, "creeps at {v} m/s");
            assert!((ratio / (share * mu) - 1.0).abs() < 0.1, "{ratio}");
        }
    }
}

#[test]
fn a_state_mujoco_resets_is_a_divergence_not_a_sane_state() {
    let law = foam();
    let tip = Vector3::new(0.55, 0.05, 0.25);
    let (model, _, q) = arm_at("ur5", &tip);
    let far = SurfaceShape::Plane(Plane {
        point: Vector3::new(0.0, 0.0, -1.0),
        normal: Vector3::z(),
    });
    let mut plant = plant_on(&model, &q, &far, &law);
    hold(&mut plant, &model, &far, &law, 0.0, &Vector3::z(), 0.01);
    assert_eq!(plant.divergence(), None);
    // A torque MuJoCo's acceleration check refuses: it resets the state to qpos0 (all
    // finite) and warns; the plant must report it.
    let mut tau = JointVector::zeros();
    tau[1] = 1e30;
    plant.step(&tau, &far, &law, DT);
    let state = plant.state();
    assert!(state.q.iter().all(|v| v.is_finite()), "{:?}", state.q);
    let why = plant
        .divergence()
        .expect("a reset state passed for a sane one");
    eprintln!("{why}");
    assert!(why.starts_with("MuJoCo found a bad acceleration"), "{why}");
}
