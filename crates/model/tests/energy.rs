//! The forward dynamics conserve energy: `E = T + U` constant with `τ = 0`, and `Ė = q̇ᵀτ`
//! with a torque applied. Integrated with classical RK4 at 0.1 ms from seeded random states.

mod common;

use common::{rigid, with_stylus};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use visforce_model::{
    aba, kinetic_energy, potential_energy, puma560, Data, JointVector, Model, RigidBody,
};

/// One RK4 step of `(q, q̇, W)` with `Ẇ = q̇ᵀτ` (the work done by τ).
fn rk4_step(
    model: &Model,
    data: &mut Data,
    state: (JointVector, JointVector, f64),
    tau: &JointVector,
    dt: f64,
) -> (JointVector, JointVector, f64) {
    let mut deriv =
        |q: &JointVector, qd: &JointVector| (*qd, *aba(model, data, q, qd, tau), qd.dot(tau));
    let (q, qd, w) = state;
    let k1 = deriv(&q, &qd);
    let k2 = deriv(&(q + k1.0 * (dt / 2.0)), &(qd + k1.1 * (dt / 2.0)));
    let k3 = deriv(&(q + k2.0 * (dt / 2.0)), &(qd + k2.1 * (dt / 2.0)));
    let k4 = deriv(&(q + k3.0 * dt), &(qd + k3.1 * dt));
    (
        q + (k1.0 + k2.0 * 2.0 + k3.0 * 2.0 + k4.0) * (dt / 6.0),
        qd + (k1.1 + k2.1 * 2.0 + k3.1 * 2.0 + k4.1) * (dt / 6.0),
        w + (k1.2 + 2.0 * k2.2 + 2.0 * k3.2 + k4.2) * (dt / 6.0),
    )
}

fn energy(model: &Model, data: &mut Data, q: &JointVector, qd: &JointVector) -> f64 {
    kinetic_energy(model, data, q, qd) + potential_energy(model, data, q)
}

fn random_state(rng: &mut ChaCha8Rng) -> (JointVector, JointVector) {
    let q = JointVector::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let qd = JointVector::from_fn(|_, _| rng.random_range(-1.5..1.5));
    (q, qd)
}

/// Drifts `E − E₀ − W` over 0.5 s, relative to the kinetic energy scale.
fn energy_drift(model: &Model, tau: &JointVector, seed: u64) -> f64 {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (q0, qd0) = random_state(&mut rng);
    let mut data = Data::new(model);
    let e0 = energy(model, &mut data, &q0, &qd0);
    let scale = kinetic_energy(model, &mut data, &q0, &qd0).max(1.0);
    let mut state = (q0, qd0, 0.0);
    let mut worst: f64 = 0.0;
    for _ in 0..5000 {
        state = rk4_step(model, &mut data, state, tau, 1e-4);
        let e = energy(model, &mut data, &state.0, &state.1);
        worst = worst.max((e - e0 - state.2).abs() / scale);
    }
    worst
}

#[test]
fn energy_is_conserved_with_zero_torque_and_no_gravity() {
    let no_gravity = |m: Model| {
        let links: [visforce_model::Link; 6] = m.dh_links().unwrap().try_into().unwrap();
        let tool = m.tool().copied();
        let base = Model::from_dh(links, nalgebra::Vector3::zeros()).unwrap();
        match tool {
            Some(t) => base.with_tool(t).unwrap(),
            None => base,
        }
    };
    for (seed, model) in [
        (1, no_gravity(puma560())),
        (2, no_gravity(with_stylus(puma560()))),
    ] {
        let drift = energy_drift(&model, &JointVector::zeros(), seed);
        assert!(drift < 1e-9, "relative energy drift {drift}");
    }
}

#[test]
fn energy_rate_equals_joint_power_with_gravity_and_torque() {
    let tau = JointVector::from_column_slice(&[3.0, -20.0, 4.0, 0.3, -0.2, 0.1, 0.0]);
    for (seed, model) in [(3, puma560()), (4, with_stylus(puma560()))] {
        let drift = energy_drift(&model, &tau, seed);
        assert!(drift < 1e-8, "relative work-energy mismatch {drift}");
    }
}

#[test]
fn free_fall_of_a_single_pendulum_link_keeps_energy_without_armature() {
    // A rigid PUMA with only link 2 massive swings as a compound pendulum; the rigid model has
    // nearly singular D (SPEC §8), so this also exercises ABA away from the armature's help.
    let mut links: [visforce_model::Link; 6] = rigid().dh_links().unwrap().try_into().unwrap();
    for (i, link) in links.iter_mut().enumerate() {
        if i != 1 {
            link.body = RigidBody::point_mass(if i == 0 { 0.0 } else { 1e-3 }, link.body.com);
        }
    }
    links[0].body = RigidBody::new(
        0.0,
        nalgebra::Vector3::zeros(),
        nalgebra::Vector3::new(0.0, 0.35, 0.0),
    );
    let model = Model::from_dh(links, visforce_model::GRAVITY)
        .unwrap()
        .with_armature(false);
    let drift = energy_drift(&model, &JointVector::zeros(), 5);
    assert!(drift < 1e-8, "relative energy drift {drift}");
}
