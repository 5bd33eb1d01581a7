//! MJCF for MuJoCo from visforce's own arm description (issue 10): the same chain the
//! built-in plant integrates — each joint's placement, axis and armature, each link's mass
//! and inertia with the payload merged into the last link — and the tool as a body welded to
//! the flange, carrying the F/T sensor's site and the stylus tip, so that both plants are
//! built from one description. Pure text: compiled and tested without the `mujoco` feature.

use std::fmt::Write;

use nalgebra::UnitQuaternion;
use visforce_model::Model;

use super::bodies::{inertial, mujoco_bodies};
use super::hfield::{HeightField, HFIELD_RESOLUTION_M};
use crate::surface::{Cylinder, Plane, SurfaceShape};

/// How MuJoCo integrates the arm.
#[derive(Debug, Clone, PartialEq)]
pub struct MjcfOptions {
    /// Time step, s.
    pub timestep: f64,
    /// MuJoCo's integrator: `"Euler"` (semi-implicit, as the built-in plant), `"RK4"`,
    /// `"implicitfast"`.
    pub integrator: &'static str,
    /// Give MuJoCo the nearest physical inertia of a link whose principal moments break the
    /// triangle inequality, as SPEC §8's PUMA link 3 does (0.066 + 0.0125 < 0.086 kg·m²),
    /// which MuJoCo refuses ([`physical_inertia`]). Off, such an arm is refused.
    pub nearest_physical_inertia: bool,
    /// The stylus tip and the surface it may touch; `None`: free space (contact disabled).
    pub contact: Option<ContactSpec>,
}

/// The contact MuJoCo computes: a sphere of `tip_radius` centred on the stylus tip against
/// the surface moved `tip_radius` into the material along its normal (a plane shifted, a
/// cylinder's radius shrunk, a height field sampling the inner offset surface), so that the
/// sphere's penetration is the tip point's (SPEC §1's point contact); frictionless
/// (`condim = 1`); a soft constraint with `solref = (−k_mj, −b_mj)` and a flat impedance `d`
/// (`solimp = d d …`). The surface is a geom of a mocap body `surface_mount` at the origin, so that
/// a run can move it (`surface.drop_m`).
#[derive(Debug, Clone, PartialEq)]
pub struct ContactSpec {
    /// Radius of the tip sphere, m.
    pub tip_radius: f64,
    /// The surface's geom.
    pub surface: SurfaceGeom,
    /// MuJoCo's stiffness and damping parameters `k_mj`, `b_mj` (not N/m and N·s/m: see
    /// `MujocoPlant`'s mapping).
    pub k_mj: f64,
    pub b_mj: f64,
    /// The constraint impedance `d`, flat over the penetration.
    pub impedance: f64,
    /// The friction coefficient μ (0: frictionless, `condim = 1`). With friction the contact
    /// is an explicit pair of condim 3 on an elliptic cone, made hard by MuJoCo's no-slip
    /// solver ([`FRICTION_OPTION`], `solreffriction = (0, −d/Δt)`); measured on a slider free
    /// in both tangents: the friction is μ f_n within 0.01 % at 0.5–40 mm/s for μ 0.2 and 0.6,
    /// f_n 1–20 N, k 1e3–1e5 N/m, it holds still under 0.9 μ f_n, and the penetration and the
    /// normal force are those of the frictionless contact (MuJoCo's soft friction, without
    /// no-slip, was viscous below μ f_n / B and lifted the sliding tip).
    pub friction: f64,
}

/// The solver options a contact with friction needs (see [`ContactSpec::friction`]): the
/// elliptic cone, an impedance ratio of 0.01 that keeps the main solver's own soft friction
/// from saturating (which lifts the tip), and 10 no-slip iterations.
pub const FRICTION_OPTION: &str =
    "cone=\"elliptic\" impratio=\"0.01\" noslip_iterations=\"10\" noslip_tolerance=\"1e-6\"";

/// SPEC's surface as MuJoCo's geom: a plane, a cylinder or a height field, base frame.
#[derive(Debug, Clone, PartialEq)]
pub enum SurfaceGeom {
    Plane(Plane),
    Cylinder(Cylinder),
    /// A bump's inner offset surface (already moved in by the tip radius).
    HeightField(HeightField),
    /// A plane the plant keeps tangent to the surface under the tip, moved in by the tip
    /// radius (its mocap body posed every step; the geom itself at the body's origin).
    TangentPlane,
}

/// How MuJoCo stands for a bump.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BumpGeom {
    /// A plane tangent to the bump at the point under the tip, posed every step (what
    /// `sim.engine = "mujoco"` uses).
    TangentPlane,
    /// MuJoCo's height field, sampled every [`HFIELD_RESOLUTION_M`] over the square of
    /// half-size `half` m around the bump's centre (measured and not used: README, MuJoCo).
    HeightField { half: f64 },
}

impl SurfaceGeom {
    /// The geom of `surface`, a bump as `bump` says.
    pub fn of(surface: &SurfaceShape, tip_radius: f64, bump: BumpGeom) -> Self {
        match (surface, bump) {
            (SurfaceShape::Plane(p), _) => SurfaceGeom::Plane(*p),
            (SurfaceShape::Cylinder(c), _) => SurfaceGeom::Cylinder(*c),
            (SurfaceShape::Bump(_), BumpGeom::TangentPlane) => SurfaceGeom::TangentPlane,
            (SurfaceShape::Bump(b), BumpGeom::HeightField { half }) => SurfaceGeom::HeightField(
                HeightField::of_bump(b, tip_radius, half, HFIELD_RESOLUTION_M),
            ),
        }
    }
}

/// Half the length of the cylinder geom standing for SPEC's infinite cylinder, m.
pub const CYLINDER_HALF_LENGTH_M: f64 = 2.0;

impl Default for MjcfOptions {
    fn default() -> Self {
        Self {
            timestep: 5e-4,
            integrator: "Euler",
            nearest_physical_inertia: false,
            contact: None,
        }
    }
}

/// The arm of `model` (with its tool) as an MJCF document: one body per movable joint, nested
/// root to flange, named `link1…linkN` with hinge joints `joint1…jointN`; the tool a body
/// `tool` welded at the flange with the F/T sensor's site `ft` at the flange origin and
/// MuJoCo's `force` and `torque` sensors on it; no geoms and no contact unless
/// `options.contact` adds the stylus tip and the surface; no joint limits or damping (the
/// built-in plant has none); gravity the model's.
pub fn arm_mjcf(model: &Model, options: &MjcfOptions) -> String {
    let g = model.gravity();
    let mut xml = String::new();
    let _ = writeln!(xml, "<mujoco model=\"visforce\">");
    let _ = writeln!(xml, "  <compiler angle=\"radian\" autolimits=\"true\"/>");
    let friction = options.contact.as_ref().map_or(0.0, |c| c.friction);
    let _ = writeln!(
        xml,
        "  <option timestep=\"{}\" integrator=\"{}\" gravity=\"{} {} {}\"{}>",
        options.timestep,
        options.integrator,
        g.x,
        g.y,
        g.z,
        if friction > 0.0 {
            format!(" {FRICTION_OPTION}")
        } else {
            String::new()
        }
    );
    if options.contact.is_none() {
        let _ = writeln!(xml, "    <flag contact=\"disable\"/>");
    }
    let _ = writeln!(xml, "  </option>");
    if let Some(ContactSpec {
        surface: SurfaceGeom::HeightField(field),
        ..
    }) = &options.contact
    {
        let _ = writeln!(xml, "  <asset>\n    {}\n  </asset>", field.asset("surface"));
    }
    let _ = writeln!(xml, "  <worldbody>");
    let soft = |c: &ContactSpec| {
        format!(
            "solref=\"{} {}\" solimp=\"{d} {d} 0.001 0.5 2\" margin=\"0\"",
            -c.k_mj,
            -c.b_mj,
            d = c.impedance
        )
    };
    // With friction the geoms collide only through the explicit pair below.
    let contact_attributes = options.contact.as_ref().map(|c| {
        if c.friction > 0.0 {
            format!("contype=\"0\" conaffinity=\"0\" condim=\"3\" {}", soft(c))
        } else {
            format!("condim=\"1\" {}", soft(c))
        }
    });
    if let (Some(c), Some(attributes)) = (&options.contact, &contact_attributes) {
        let _ = writeln!(xml, "    <body name=\"surface_mount\" mocap=\"true\">");
        let _ = writeln!(xml, "      {} {attributes}/>", surface_geom(c));
        let _ = writeln!(xml, "    </body>");
    }
    let joints = model.joints();
    let (bodies, _) = mujoco_bodies(model, options.nearest_physical_inertia);
    for (i, (joint, body)) in joints.iter().zip(&bodies).enumerate() {
        let indent = "  ".repeat(i + 2);
        let a = joint.axis.normalize();
        let _ = writeln!(
            xml,
            "{indent}<body name=\"link{}\" {}>",
            i + 1,
            pose(&joint.placement)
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
        let _ = writeln!(xml, "{indent}  {}", inertial(body));
    }
    let indent = "  ".repeat(joints.len() + 2);
    let _ = writeln!(
        xml,
        "{indent}<body name=\"tool\" {}>",
        pose(model.last_from_flange())
    );
    if let Some(tool) = model.tool() {
        let _ = writeln!(xml, "{indent}  {}", inertial(&tool.body));
    }
    let _ = writeln!(xml, "{indent}  <site name=\"ft\"/>");
    if let (Some(c), Some(attributes)) = (&options.contact, &contact_attributes) {
        let t = model.flange_from_tip().translation.vector;
        let _ = writeln!(
            xml,
            "{indent}  <geom name=\"tip\" type=\"sphere\" size=\"{}\" pos=\"{} {} {}\" mass=\"0\" {attributes}/>",
            c.tip_radius, t.x, t.y, t.z
        );
    }
    let _ = writeln!(xml, "{indent}</body>");
    for i in (0..joints.len()).rev() {
        let _ = writeln!(xml, "{}</body>", "  ".repeat(i + 2));
    }
    let _ = writeln!(xml, "  </worldbody>");
    if let Some(c) = options.contact.as_ref().filter(|c| c.friction > 0.0) {
        let mu = c.friction;
        let _ = writeln!(
            xml,
            "  <contact>\n    <pair geom1=\"surface\" geom2=\"tip\" condim=\"3\" friction=\"{mu} {mu} 0.005 0.0001 0.0001\" {} solreffriction=\"0 {}\"/>\n  </contact>",
            soft(c),
            -c.impedance / options.timestep
        );
    }
    let _ = writeln!(
        xml,
        "  <sensor>\n    <force name=\"ft_force\" site=\"ft\"/>\n    <torque name=\"ft_torque\" site=\"ft\"/>\n  </sensor>"
    );
    let _ = writeln!(xml, "</mujoco>");
    xml
}

/// The surface's geom (its opening tag, attributes but the contact's), moved `tip_radius`
/// into the material.
fn surface_geom(c: &ContactSpec) -> String {
    let r = c.tip_radius;
    match &c.surface {
        SurfaceGeom::HeightField(field) => {
            let p = field.geom_pos();
            format!(
                "<geom name=\"surface\" type=\"hfield\" hfield=\"surface\" pos=\"{} {} {}\"",
                p.x, p.y, p.z
            )
        }
        SurfaceGeom::Plane(plane) => {
            let n = plane.normal.normalize();
            let p = plane.point - n * r;
            format!(
                "<geom name=\"surface\" type=\"plane\" size=\"2 2 0.1\" pos=\"{} {} {}\" zaxis=\"{} {} {}\"",
                p.x, p.y, p.z, n.x, n.y, n.z
            )
        }
        SurfaceGeom::TangentPlane => {
            "<geom name=\"surface\" type=\"plane\" size=\"2 2 0.1\"".to_string()
        }
        SurfaceGeom::Cylinder(cylinder) => {
            let p = cylinder.axis_point;
            format!(
                "<geom name=\"surface\" type=\"cylinder\" size=\"{} {CYLINDER_HALF_LENGTH_M}\" pos=\"{} {} {}\" zaxis=\"0 1 0\"",
                cylinder.radius - r,
                p.x,
                p.y,
                p.z
            )
        }
    }
}

/// `pos` and `quat` of a body placed at `pose` in its parent.
fn pose(pose: &nalgebra::IsometryMatrix3<f64>) -> String {
    let p = pose.translation.vector;
    let q = UnitQuaternion::from_rotation_matrix(&pose.rotation);
    format!(
        "pos=\"{} {} {}\" quat=\"{} {} {} {}\"",
        p.x, p.y, p.z, q.w, q.i, q.j, q.k
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::surface::Bump;
    use nalgebra::Vector3;
    use visforce_model::RigidBody;
    use visforce_model::{panda, puma560, Tool};

    fn with_stylus(model: Model) -> Model {
        let body = RigidBody::new(
            0.2,
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::new(1e-4, 1e-4, 2e-5),
        );
        model
            .with_tool(Tool::new(body, Vector3::new(0.0, 0.0, 0.15)))
            .unwrap()
    }

    fn parse(xml: &str) -> roxmltree::Document<'_> {
        roxmltree::Document::parse(xml).expect("well-formed")
    }

    fn named<'a>(doc: &'a roxmltree::Document<'a>, name: &str) -> roxmltree::Node<'a, 'a> {
        doc.descendants()
            .find(|n| n.attribute("name") == Some(name))
            .unwrap_or_else(|| panic!("no element named {name}"))
    }

    fn numbers(text: &str) -> Vec<f64> {
        text.split(' ').map(|v| v.parse().unwrap()).collect()
    }

    #[test]
    fn every_joint_becomes_a_nested_body_and_the_tool_a_welded_one_with_the_sensor() {
        for model in [with_stylus(puma560()), with_stylus(panda())] {
            let options = MjcfOptions {
                nearest_physical_inertia: true,
                ..MjcfOptions::default()
            };
            let xml = arm_mjcf(&model, &options);
            let (bodies, _) = mujoco_bodies(&model, options.nearest_physical_inertia);
            // Every body's inertia is a physical one, as MuJoCo requires.
            for (i, b) in bodies.iter().enumerate() {
                let e = b.inertia_com.symmetric_eigenvalues();
                assert!(b.mass > 0.0 && e.min() > 0.0, "link {}: {e}", i + 1);
                assert!(e.sum() - 2.0 * e.max() >= -1e-12, "link {}: {e}", i + 1);
            }
            let doc = parse(&xml);
            let nodes: Vec<_> = doc
                .descendants()
                .filter(|n| n.has_tag_name("body"))
                .collect();
            assert_eq!(nodes.len(), model.dof() + 1);
            // Nested: each body's parent is the previous one; the tool is last.
            for pair in nodes.windows(2) {
                assert_eq!(pair[1].parent_element(), Some(pair[0]));
            }
            let n = model.dof();
            let mass = |node: roxmltree::Node| -> f64 {
                let inertial = node
                    .children()
                    .find(|c| c.has_tag_name("inertial"))
                    .unwrap();
                inertial.attribute("mass").unwrap().parse().unwrap()
            };
            // The links and the tool together weigh what the model's links do.
            let total: f64 = nodes[1..].iter().map(|&b| mass(b)).sum();
            let expected: f64 = (1..n).map(|i| model.effective_body(i).mass).sum();
            assert!((total - expected).abs() < 1e-12, "{total} vs {expected}");
            assert_eq!(mass(nodes[n]), 0.2);
            assert_eq!(nodes[n].attribute("name"), Some("tool"));
            let joint = nodes[n - 1]
                .children()
                .find(|c| c.has_tag_name("joint"))
                .unwrap();
            let armature: f64 = joint.attribute("armature").unwrap().parse().unwrap();
            assert_eq!(armature, model.armature()[n - 1]);
            // The F/T sensor's site is the tool body's origin: the flange.
            let site = named(&doc, "ft");
            assert_eq!(site.parent_element(), Some(nodes[n]));
            assert_eq!(named(&doc, "ft_force").attribute("site"), Some("ft"));
            assert_eq!(named(&doc, "ft_torque").attribute("site"), Some("ft"));
        }
    }

    fn with_contact(model: &Model, surface: SurfaceGeom) -> String {
        let spec = ContactSpec {
            tip_radius: 1e-3,
            surface,
            k_mj: 123.0,
            b_mj: 4.5,
            impedance: 0.1,
            friction: 0.0,
        };
        arm_mjcf(
            model,
            &MjcfOptions {
                contact: Some(spec),
                ..MjcfOptions::default()
            },
        )
    }

    #[test]
    fn contact_adds_the_tip_sphere_and_the_plane_moved_into_the_material() {
        let model = with_stylus(puma560());
        let free = arm_mjcf(&model, &MjcfOptions::default());
        assert!(free.contains("<flag contact=\"disable\"/>"));
        let plane = Plane {
            point: Vector3::new(0.6, 0.0, 0.2),
            normal: Vector3::z(),
        };
        let xml = with_contact(&model, SurfaceGeom::Plane(plane));
        assert!(!xml.contains("contact=\"disable\""));
        let doc = parse(&xml);
        let geom = named(&doc, "surface");
        assert_eq!(geom.attribute("type"), Some("plane"));
        assert_eq!(geom.attribute("pos"), Some("0.6 0 0.199"));
        assert_eq!(geom.attribute("solref"), Some("-123 -4.5"));
        assert_eq!(geom.attribute("condim"), Some("1"));
        // The surface is a mocap body's, so that a run can move it.
        let holder = geom.parent_element().unwrap();
        assert_eq!(holder.attribute("mocap"), Some("true"));
        let tip = named(&doc, "tip");
        // On the tool, at the tip, massless (the tool's <inertial> holds its mass).
        assert_eq!(
            tip.parent_element().unwrap().attribute("name"),
            Some("tool")
        );
        assert_eq!(tip.attribute("pos"), Some("0 0 0.15"));
        assert_eq!(tip.attribute("mass"), Some("0"));
    }

    #[test]
    fn friction_is_an_explicit_pair_on_an_elliptic_cone_with_no_slip() {
        let model = with_stylus(puma560());
        let plane = Plane {
            point: Vector3::new(0.6, 0.0, 0.2),
            normal: Vector3::z(),
        };
        let spec = ContactSpec {
            tip_radius: 1e-3,
            surface: SurfaceGeom::Plane(plane),
            k_mj: 123.0,
            b_mj: 4.5,
            impedance: 0.01,
            friction: 0.3,
        };
        let options = MjcfOptions {
            contact: Some(spec),
            ..MjcfOptions::default()
        };
        let doc_text = arm_mjcf(&model, &options);
        let doc = parse(&doc_text);
        let option = doc
            .descendants()
            .find(|n| n.has_tag_name("option"))
            .unwrap();
        assert_eq!(option.attribute("cone"), Some("elliptic"));
        assert_eq!(option.attribute("impratio"), Some("0.01"));
        assert_eq!(option.attribute("noslip_iterations"), Some("10"));
        // The geoms collide only through the pair.
        for name in ["surface", "tip"] {
            let geom = named(&doc, name);
            assert_eq!(geom.attribute("contype"), Some("0"), "{name}");
            assert_eq!(geom.attribute("conaffinity"), Some("0"), "{name}");
        }
        let pair = doc.descendants().find(|n| n.has_tag_name("pair")).unwrap();
        assert_eq!(pair.attribute("geom1"), Some("surface"));
        assert_eq!(pair.attribute("geom2"), Some("tip"));
        assert_eq!(pair.attribute("condim"), Some("3"));
        assert_eq!(
            pair.attribute("friction"),
            Some("0.3 0.3 0.005 0.0001 0.0001")
        );
        assert_eq!(pair.attribute("solref"), Some("-123 -4.5"));
        // −d/Δt: the slip cancelled in one step.
        assert_eq!(pair.attribute("solreffriction"), Some("0 -20"));
    }

    #[test]
    fn a_cylinder_is_a_cylinder_geom_along_y_shrunk_by_the_tip_radius() {
        let cylinder = Cylinder {
            axis_point: Vector3::new(0.6, 0.0, 0.05),
            radius: 0.15,
        };
        let xml = with_contact(&with_stylus(puma560()), SurfaceGeom::Cylinder(cylinder));
        let doc = parse(&xml);
        let geom = named(&doc, "surface");
        assert_eq!(geom.attribute("type"), Some("cylinder"));
        assert_eq!(
            numbers(geom.attribute("size").unwrap()),
            [0.149, CYLINDER_HALF_LENGTH_M]
        );
        assert_eq!(geom.attribute("zaxis"), Some("0 1 0"));
        assert_eq!(geom.attribute("pos"), Some("0.6 0 0.05"));
    }

    #[test]
    fn a_bump_is_a_height_field_asset_and_geom() {
        let bump = SurfaceShape::Bump(Bump {
            center_xy: [0.6, 0.0],
            base: 0.2,
            height: 0.02,
            width: 0.05,
        });
        assert_eq!(
            SurfaceGeom::of(&bump, 1e-3, BumpGeom::TangentPlane),
            SurfaceGeom::TangentPlane
        );
        let surface = SurfaceGeom::of(&bump, 1e-3, BumpGeom::HeightField { half: 0.05 });
        let SurfaceGeom::HeightField(field) = &surface else {
            panic!("{surface:?}")
        };
        assert_eq!(field.n, 51);
        let xml = with_contact(&with_stylus(puma560()), surface.clone());
        let doc = parse(&xml);
        let asset = named(&doc, "surface");
        assert_eq!(asset.tag_name().name(), "hfield");
        assert_eq!(
            numbers(asset.attribute("elevation").unwrap()).len(),
            51 * 51
        );
        let geom = doc
            .descendants()
            .find(|n| n.has_tag_name("geom") && n.attribute("name") == Some("surface"))
            .unwrap();
        assert_eq!(geom.attribute("hfield"), Some("surface"));
        let pos = numbers(geom.attribute("pos").unwrap());
        // Centred on the bump, at the height of its lowest sample (a corner, 1σ out in x and y).
        assert_eq!(pos[..2], [0.6, 0.0]);
        assert_eq!(pos[2], field.heights[0]);
        assert!(field.heights.iter().all(|&z| z >= pos[2]));
    }

    #[test]
    fn numbers_are_written_to_round_trip() {
        let model = puma560();
        let xml = arm_mjcf(&model, &MjcfOptions::default());
        let doc = parse(&xml);
        let body = doc
            .descendants()
            .filter(|n| n.has_tag_name("body"))
            .nth(1)
            .unwrap();
        let inertial = body
            .children()
            .find(|n| n.has_tag_name("inertial"))
            .unwrap();
        let com = numbers(inertial.attribute("pos").unwrap());
        assert_eq!(com.as_slice(), model.effective_body(1).com.as_slice());
    }
}
