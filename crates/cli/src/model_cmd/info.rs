//! `visforce model info`: the chain of an arm as a table (the PUMA's DH table, or a general
//! chain's placements, axes and limits).

use visforce_model::Model;

use super::Arm;

/// The human-readable description of an arm printed by `model info`.
pub(super) fn info_table(arm: &Arm) -> String {
    match arm.model.dh_links() {
        Some(_) => dh_table(&arm.model),
        None => chain_table(arm),
    }
}

/// A limit in degrees, or `none` for a continuous joint.
fn degrees(value: f64) -> String {
    if value.is_finite() {
        format!("{:.1}", value.to_degrees())
    } else {
        "none".into()
    }
}

/// A general chain: each joint's placement in its parent (URDF `<origin>`), axis and limits.
fn chain_table(arm: &Arm) -> String {
    use std::fmt::Write as _;
    let model = &arm.model;
    let chain = model.chain();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{} from {}: {} revolute joints, root `{}` to tip `{}`",
        chain.name,
        arm.source,
        model.dof(),
        chain.root,
        chain.flange
    );
    let _ = writeln!(
        s,
        "link i's frame in its parent's = placement · Rot(axis, q_i); gravity [0, 0, -9.81] m/s^2 in the root frame"
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>2} {:<22} {:<26} {:<22} {:<15} {:>8} {:>8} {:>7} {:>6} {:>7} {:>7}",
        "j",
        "joint",
        "placement xyz [m]",
        "placement rpy [rad]",
        "axis",
        "qmin°",
        "qmax°",
        "effort",
        "vel",
        "m [kg]",
        "armat."
    );
    for (i, joint) in model.joints().iter().enumerate() {
        let p = joint.placement.translation.vector;
        let (roll, pitch, yaw) = joint.placement.rotation.euler_angles();
        let a = joint.axis;
        let _ = writeln!(
            s,
            "{:>2} {:<22} {:<26} {:<22} {:<15} {:>8} {:>8} {:>7.1} {:>6.2} {:>7.3} {:>7.3}",
            i + 1,
            joint.name,
            format!("{:.4} {:.4} {:.4}", p.x, p.y, p.z),
            format!("{roll:.4} {pitch:.4} {yaw:.4}"),
            format!("{:.3} {:.3} {:.3}", a.x, a.y, a.z),
            degrees(joint.limits.lower),
            degrees(joint.limits.upper),
            joint.limits.effort,
            joint.limits.velocity,
            joint.body.mass,
            joint.armature
        );
    }
    let flange = chain.last_from_flange.translation.vector;
    let _ = writeln!(
        s,
        "\ntip `{}` at [{:.4}, {:.4}, {:.4}] m in the last link's frame; {:.3} kg past it (payload, in the last link); moving mass {:.4} kg",
        chain.flange,
        flange.x,
        flange.y,
        flange.z,
        chain.payload.mass,
        model.moving_mass()
    );
    let _ = writeln!(
        s,
        "armature: URDF has none; `model eval --armature` uses {} (MuJoCo Menagerie's value)",
        match arm.builtin.and_then(|b| b.armature()) {
            Some(value) => format!("{value} kg·m^2 per joint"),
            None => "nothing for a URDF file".into(),
        }
    );
    s
}

/// The PUMA 560's standard DH table (SPEC §8).
fn dh_table(model: &Model) -> String {
    use std::fmt::Write as _;
    let links = model.dh_links().unwrap_or_default();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "PUMA 560 (SPEC §8), standard DH  A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)"
    );
    let g = model.gravity();
    let _ = writeln!(
        s,
        "gravity [{:.2}, {:.2}, {:.2}] m/s^2; armature {}",
        g.x,
        g.y,
        g.z,
        if model.armature_enabled() {
            "on (default)"
        } else {
            "off"
        }
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>2} {:>8} {:>8} {:>8} {:>8} {:>8} {:>6}   {:>25}   {:>26} {:>8}",
        "j",
        "a [m]",
        "d [m]",
        "alpha°",
        "qmin°",
        "qmax°",
        "m [kg]",
        "COM r [m] (frame j)",
        "Ixx, Iyy, Izz [kg m^2]",
        "JmG^2"
    );
    for (i, link) in links.iter().enumerate() {
        let r = link.body.com;
        let inertia = link.body.inertia_com;
        let _ = writeln!(
            s,
            "{:>2} {:>8.4} {:>8.5} {:>8.1} {:>8.1} {:>8.1} {:>6.2}   {:>7.4}, {:>7.4}, {:>7.4}   {:>8.5}, {:>7.5}, {:>7.5} {:>8.5}",
            i + 1,
            link.dh.a,
            link.dh.d,
            link.dh.alpha.to_degrees(),
            link.q_min.to_degrees(),
            link.q_max.to_degrees(),
            link.body.mass,
            r.x,
            r.y,
            r.z,
            inertia[(0, 0)],
            inertia[(1, 1)],
            inertia[(2, 2)],
            link.armature
        );
    }
    let total: f64 = links.iter().map(|l| l.body.mass).sum();
    let _ = writeln!(
        s,
        "\ntotal link mass {total:.2} kg; products of inertia zero; no tool attached"
    );
    s
}
