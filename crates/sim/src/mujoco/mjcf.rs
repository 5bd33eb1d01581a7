//! MJCF for MuJoCo from visforce's own arm description (issue 10): the same chain the
//! built-in plant integrates — each joint's placement, axis and armature, each link's mass
//! and inertia with the payload and the tool merged into the last link — so that both plants
//! are built from one description. Pure text: compiled and tested without the `mujoco`
//! feature.

use std::fmt::Write;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use visforce_model::{Model, RigidBody};

/// How MuJoCo integrates the arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MjcfOptions {
    /// Time step, s.
    pub timestep: f64,
    /// MuJoCo's integrator: `"Euler"` (semi-implicit, as the built-in plant), `"RK4"`,
    /// `"implicitfast"`.
    pub integrator: &'static str,
    /// Let MuJoCo make each link's inertia a physical one (`balanceinertia`): MuJoCo refuses an
    /// inertia whose principal moments break the triangle inequality, as SPEC §8's PUMA link 3
    /// does (0.066 + 0.0125 < 0.086 kg·m²). Off, such an arm is refused.
    pub balance_inertia: bool,
    /// The stylus tip and the surface it may touch; `None`: free space (contact disabled).
    pub contact: Option<ContactSpec>,
}

/// The contact MuJoCo computes: a sphere of `tip_radius` centred on the stylus tip against a
/// plane moved `tip_radius` into the material, so that the sphere's penetration is the tip
/// point's (SPEC §1's point contact); frictionless (`condim = 1`); a soft constraint with
/// `solref = (−k_mj, −b_mj)` and a flat impedance `d` (`solimp = d d …`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactSpec {
    /// The tip point in the last link's frame, m.
    pub tip_in_last: Vector3<f64>,
    /// Radius of the tip sphere, m.
    pub tip_radius: f64,
    /// A point of the surface plane and its outward unit normal, base frame.
    pub plane_point: Vector3<f64>,
    pub plane_normal: Vector3<f64>,
    /// MuJoCo's stiffness and damping parameters `k_mj`, `b_mj` (not N/m and N·s/m: see
    /// `MujocoPlant`'s mapping).
    pub k_mj: f64,
    pub b_mj: f64,
    /// The constraint impedance `d`, flat over the penetration.
    pub impedance: f64,
}

impl Default for MjcfOptions {
    fn default() -> Self {
        Self {
            timestep: 5e-4,
            integrator: "Euler",
            balance_inertia: false,
            contact: None,
        }
    }
}

/// The arm of `model` (with its tool) as an MJCF document: one body per movable joint, nested
/// root to flange, named `link1…linkN` with hinge joints `joint1…jointN`; no geoms and no
/// contact unless `options.contact` adds the stylus tip and a plane, no joint limits or damping (the built-in
/// plant has none), gravity the model's.
pub fn arm_mjcf(model: &Model, options: &MjcfOptions) -> String {
    let g = model.gravity();
    let mut xml = String::new();
    let _ = writeln!(xml, "<mujoco model=\"visforce\">");
    let _ = writeln!(
        xml,
        "  <compiler angle=\"radian\" autolimits=\"true\" balanceinertia=\"{}\"/>",
        options.balance_inertia
    );
    let _ = writeln!(
        xml,
        "  <option timestep=\"{}\" integrator=\"{}\" gravity=\"{} {} {}\">",
        options.timestep, options.integrator, g.x, g.y, g.z
    );
    if options.contact.is_none() {
        let _ = writeln!(xml, "    <flag contact=\"disable\"/>");
    }
    let _ = writeln!(xml, "  </option>");
    let _ = writeln!(xml, "  <worldbody>");
    let contact_attributes = options.contact.map(|c| {
        format!(
            "condim=\"1\" solref=\"{} {}\" solimp=\"{d} {d} 0.001 0.5 2\" margin=\"0\"",
            -c.k_mj,
            -c.b_mj,
            d = c.impedance
        )
    });
    if let (Some(c), Some(attributes)) = (options.contact, &contact_attributes) {
        let p = c.plane_point - c.plane_normal * c.tip_radius;
        let n = c.plane_normal;
        let _ = writeln!(
            xml,
            "    <geom name=\"surface\" type=\"plane\" size=\"2 2 0.1\" pos=\"{} {} {}\" zaxis=\"{} {} {}\" {attributes}/>",
            p.x, p.y, p.z, n.x, n.y, n.z
        );
    }
    let joints = model.joints();
    for (i, joint) in joints.iter().enumerate() {
        let indent = "  ".repeat(i + 2);
        let p = joint.placement.translation.vector;
        let q = UnitQuaternion::from_rotation_matrix(&joint.placement.rotation);
        let a = joint.axis.normalize();
        let body = if i == 0 {
            first_link_body(model.effective_body(0), &a)
        } else {
            *model.effective_body(i)
        };
        let _ = writeln!(
            xml,
            "{indent}<body name=\"link{}\" pos=\"{} {} {}\" quat=\"{} {} {} {}\">",
            i + 1,
            p.x,
            p.y,
            p.z,
            q.w,
            q.i,
            q.j,
            q.k
        );
        let _ = writeln!(
            xml,
            "{indent}  <joint name=\"joint{}\" type=\"hinge\" axis=\"{} {} {}\" armature=\"{}\"/>",
            i + 1,
            a.x,
            a.y,
            a.z,
            model.armature()[i]
        );
        let _ = writeln!(
            xml,
            "{indent}  <inertial pos=\"{} {} {}\" mass=\"{}\" fullinertia=\"{}\"/>",
            body.com.x,
            body.com.y,
            body.com.z,
            body.mass,
            full_inertia(&body.inertia_com)
        );
    }
    if let (Some(c), Some(attributes)) = (options.contact, &contact_attributes) {
        let t = c.tip_in_last;
        let _ = writeln!(
            xml,
            "{}<geom name=\"tip\" type=\"sphere\" size=\"{}\" pos=\"{} {} {}\" mass=\"0\" {attributes}/>",
            "  ".repeat(joints.len() + 2),
            c.tip_radius,
            t.x,
            t.y,
            t.z
        );
    }
    for i in (0..joints.len()).rev() {
        let _ = writeln!(xml, "{}</body>", "  ".repeat(i + 2));
    }
    let _ = writeln!(xml, "  </worldbody>");
    let _ = writeln!(xml, "</mujoco>");
    xml
}

/// The first link as MuJoCo takes it. It only ever turns about its joint's axis, so only its
/// inertia about that axis (and its mass moment off it) acts; but MuJoCo refuses a moving body
/// whose mass is zero or whose inertia is not a physical one (positive, with the triangle
/// inequality), as the PUMA's link 1 of SPEC §8 is (no mass; inertia about one axis only).
/// Adding a 1 kg point mass on the axis and `1 kg·m² (I − a aᵀ)` changes neither.
fn first_link_body(body: &RigidBody, axis: &Vector3<f64>) -> RigidBody {
    let on_axis = RigidBody::point_mass(1.0, Vector3::zeros());
    let mut made = body.combined(&on_axis);
    made.inertia_com += Matrix3::identity() - axis * axis.transpose();
    made
}

/// MJCF's `fullinertia`: `Ixx Iyy Izz Ixy Ixz Iyz` about the centre of mass.
fn full_inertia(i: &Matrix3<f64>) -> String {
    format!(
        "{} {} {} {} {} {}",
        i[(0, 0)],
        i[(1, 1)],
        i[(2, 2)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 2)]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_model::{panda, puma560};

    #[test]
    fn every_joint_becomes_a_nested_body_with_its_axis_armature_and_inertia() {
        for model in [puma560(), panda()] {
            let xml = arm_mjcf(&model, &MjcfOptions::default());
            // Every body's inertia is a physical one, as MuJoCo requires.
            for i in 0..model.dof() {
                let b = if i == 0 {
                    first_link_body(model.effective_body(0), &model.joints()[0].axis)
                } else {
                    *model.effective_body(i)
                };
                let e = b.inertia_com.symmetric_eigenvalues();
                assert!(b.mass > 0.0 && e.min() > 0.0, "link {}: {e}", i + 1);
                // SPEC §8's PUMA link 3 breaks the triangle inequality (MuJoCo refuses it
                // unless `balance_inertia`); every other link keeps it.
                let physical = e.sum() - 2.0 * e.max() >= -1e-12;
                assert_eq!(
                    physical,
                    !(model.dof() == 6 && i == 2),
                    "link {}: {e}",
                    i + 1
                );
            }
            let doc = roxmltree::Document::parse(&xml).expect("well-formed");
            let bodies: Vec<_> = doc
                .descendants()
                .filter(|n| n.has_tag_name("body"))
                .collect();
            assert_eq!(bodies.len(), model.dof());
            // Nested: each body's parent is the previous one.
            for pair in bodies.windows(2) {
                assert_eq!(pair[1].parent_element(), Some(pair[0]));
            }
            let last = bodies[model.dof() - 1];
            let inertial = last
                .children()
                .find(|n| n.has_tag_name("inertial"))
                .unwrap();
            let mass: f64 = inertial.attribute("mass").unwrap().parse().unwrap();
            assert_eq!(mass, model.effective_body(model.dof() - 1).mass);
            let joint = last.children().find(|n| n.has_tag_name("joint")).unwrap();
            let armature: f64 = joint.attribute("armature").unwrap().parse().unwrap();
            assert_eq!(armature, model.armature()[model.dof() - 1]);
        }
    }

    #[test]
    fn contact_adds_the_tip_sphere_and_the_plane_moved_into_the_material() {
        let model = puma560();
        let free = arm_mjcf(&model, &MjcfOptions::default());
        assert!(free.contains("<flag contact=\"disable\"/>"));
        let spec = ContactSpec {
            tip_in_last: Vector3::new(0.0, 0.0, 0.15),
            tip_radius: 1e-3,
            plane_point: Vector3::new(0.6, 0.0, 0.2),
            plane_normal: Vector3::z(),
            k_mj: 123.0,
            b_mj: 4.5,
            impedance: 0.1,
        };
        let xml = arm_mjcf(
            &model,
            &MjcfOptions {
                contact: Some(spec),
                ..MjcfOptions::default()
            },
        );
        assert!(!xml.contains("contact=\"disable\""));
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let geom = |name: &str| {
            doc.descendants()
                .find(|n| n.attribute("name") == Some(name))
                .unwrap()
        };
        let plane = geom("surface");
        assert_eq!(plane.attribute("pos"), Some("0.6 0 0.199"));
        assert_eq!(plane.attribute("solref"), Some("-123 -4.5"));
        assert_eq!(plane.attribute("condim"), Some("1"));
        let tip = geom("tip");
        // On the last link, at the tip, massless (the link's <inertial> holds the tool).
        assert_eq!(
            tip.parent_element().unwrap().attribute("name"),
            Some("link6")
        );
        assert_eq!(tip.attribute("pos"), Some("0 0 0.15"));
        assert_eq!(tip.attribute("mass"), Some("0"));
    }

    #[test]
    fn numbers_are_written_to_round_trip() {
        let model = puma560();
        let xml = arm_mjcf(&model, &MjcfOptions::default());
        let doc = roxmltree::Document::parse(&xml).unwrap();
        let body = doc
            .descendants()
            .filter(|n| n.has_tag_name("body"))
            .nth(1)
            .unwrap();
        let inertial = body
            .children()
            .find(|n| n.has_tag_name("inertial"))
            .unwrap();
        let com: Vec<f64> = inertial
            .attribute("pos")
            .unwrap()
            .split(' ')
            .map(|v| v.parse().unwrap())
            .collect();
        assert_eq!(com.as_slice(), model.effective_body(1).com.as_slice());
    }
}
