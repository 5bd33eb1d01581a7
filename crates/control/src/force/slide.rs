//! The slide's geometry under Coulomb friction (SPEC §1's contact with friction): the sinking
//! taken out of a sliding tip's velocity, μ̂ from the slide's parts along and across the force,
//! and the normal as the force turned back by the friction angle — pure functions that
//! [`super::ForceSensing`] applies each reading.

use nalgebra::Vector3;

/// The sinking, as a fraction of the slide's speed, from which a sample does not enter μ̂
/// ([`friction_sample_weight`]).
pub const SLIDE_SINKING_LIMIT: f64 = 0.5;

/// A tip's slide at velocity `v` with normal estimate `n`, `λ̇` N/s and stiffness estimate
/// `k`: its sinking `λ̇/k̂` taken out, `v + n λ̇/k̂`.
pub(super) fn slide_of(
    v: &Vector3<f64>,
    n: &Vector3<f64>,
    lambda_rate: f64,
    k: Option<f64>,
) -> Vector3<f64> {
    match k.filter(|k| *k > 0.0) {
        Some(k) => v + n * (lambda_rate / k),
        None => *v,
    }
}

/// The rate of the true normal force of a sliding contact, N/s, from the rate of the force's
/// magnitude: `λ = |f|/√(1 + μ²)` under Coulomb friction, so `λ̇ = |ḟ|/√(1 + μ̂²)`. Taken as the
/// rate of `n̂·f`, a normal estimate tilted by friction hid the sinking it caused: the force
/// loop held `n̂·f` at λ_d while the true force swung 15.8–19.2 N (UR5, 1000 N/m, μ = 0.57,
/// 16.8 N), the unexplained sinking fed μ̂ (0.85), and μ̂ tilted the normal further (±10°).
pub(super) fn sinking_force_rate(magnitude_rate: f64, mu: f64) -> f64 {
    magnitude_rate / (1.0 + mu * mu).sqrt()
}

/// μ̂ from the slide's parts along and across the force, averaged: `−⟨f̂·v⟩/⟨ĝ·v⟩` (the
/// friction model's `tan φ`, [`super::ForceSensing::normal_of`]), within [0, 1]; none before the
/// tip has moved across the force.
pub(super) fn friction_of_slide(along: f64, across: f64) -> Option<f64> {
    (across > 0.0).then(|| (-along / across).clamp(0.0, 1.0))
}

/// The normal of a sliding contact: the force's direction `f̂` turned by `atan μ` towards
/// `ĝ` (the slide's part across the force), `(f̂ + μ ĝ)/√(1 + μ²)`: Coulomb friction
/// `f = λ (n − μ t̂)` (SPEC §1's contact with friction) turned back.
pub(super) fn normal_from_force(along: &Vector3<f64>, g: &Vector3<f64>, mu: f64) -> Vector3<f64> {
    (along + g * mu) / (1.0 + mu * mu).sqrt()
}

/// A sample's weight in μ̂'s averages: the slide's weight `w`, less as the sinking taken out
/// of it (`slide − v`) nears half its speed, none beyond. A tip that mostly sinks shows the
/// tangent plane only through `λ̇/k̂`, whose lead on a damped contact and whose `k̂` still being
/// fitted in the ramp bias it: weighted in full, 7 envelope cases of 300 failed in the ramp on
/// the Panda (245 passed against 249 with this weight).
pub(super) fn friction_sample_weight(w: f64, v: &Vector3<f64>, slide: &Vector3<f64>) -> f64 {
    let speed = v.norm();
    if speed <= 0.0 {
        return 0.0;
    }
    let sinking = (slide - v).norm() / (SLIDE_SINKING_LIMIT * speed);
    w * (1.0 - sinking * sinking).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_is_the_force_turned_back_by_the_friction_angle() {
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let t = n.cross(&Vector3::x()).normalize();
        for mu in [0.0, 0.2, 0.6] {
            let f = (n - t * mu) * 7.0;
            let along = f.normalize();
            // The slide's part across the force, whatever the sinking.
            let v = t * 0.02 - n * 0.004;
            let g = (v - along * along.dot(&v)).normalize();
            let got = normal_from_force(&along, &g, mu);
            assert!((got.norm() - 1.0).abs() < 1e-12);
            assert!(got.angle(&n) < 1e-12, "μ {mu}: {}", got.angle(&n));
            // μ from the slide's parts along and across the force, for a tangent slide.
            let v = t * 0.02;
            let g = (v - along * along.dot(&v)).normalize();
            let mu_got = friction_of_slide(along.dot(&v), g.dot(&v)).unwrap();
            assert!((mu_got - mu).abs() < 1e-12, "{mu_got} against {mu}");
        }
        assert_eq!(friction_of_slide(-0.001, 0.0), None);
        assert_eq!(friction_of_slide(0.001, 0.01), Some(0.0));
        assert_eq!(friction_of_slide(-0.1, 0.01), Some(1.0));
    }

    #[test]
    fn a_sample_that_mostly_sinks_does_not_enter_the_friction_estimate() {
        let v = Vector3::new(0.01, 0.0, -0.002);
        let n = Vector3::z();
        // No sinking read: the slide's weight.
        assert_eq!(friction_sample_weight(0.7, &v, &v), 0.7);
        let half = v.norm() * SLIDE_SINKING_LIMIT;
        let slide = slide_of(&v, &n, half * 2000.0, Some(2000.0));
        assert!((slide - v - n * half).norm() < 1e-15);
        assert!(friction_sample_weight(1.0, &v, &slide).abs() < 1e-12);
        let slide = slide_of(&v, &n, 0.5 * half * 2000.0, Some(2000.0));
        assert!((friction_sample_weight(1.0, &v, &slide) - 0.75).abs() < 1e-12);
        assert_eq!(friction_sample_weight(1.0, &Vector3::zeros(), &slide), 0.0);
        // Without a stiffness estimate nothing is taken out.
        assert_eq!(slide_of(&v, &n, 10.0, None), v);
    }
}
