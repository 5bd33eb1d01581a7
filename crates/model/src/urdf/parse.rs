//! A position-aware reading of URDF's kinematic and inertial elements (`<link>`, `<joint>`,
//! `<inertial>`, `<origin>`, `<axis>`, `<limit>`); `<visual>`, `<collision>`, meshes,
//! transmissions and simulator extensions are skipped.

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};
use roxmltree::{Document, Node};

use super::UrdfError;
use crate::RigidBody;

/// Where an element starts in the source text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Position {
    /// Line, from 1.
    pub line: u32,
    /// Column, from 1.
    pub column: u32,
}

/// One `<link>`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct LinkElement {
    pub name: String,
    pub at: Position,
    /// The link's `<inertial>` in the link frame; `None` for a massless link.
    pub inertial: Option<RigidBody>,
}

/// URDF's joint types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
}

/// One `<limit>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct LimitElement {
    pub lower: f64,
    pub upper: f64,
    pub effort: Option<f64>,
    pub velocity: Option<f64>,
    pub at: Position,
}

/// One `<joint>`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct JointElement {
    pub name: String,
    pub kind: JointKind,
    pub kind_name: String,
    pub at: Position,
    pub parent: String,
    pub child: String,
    pub origin: IsometryMatrix3<f64>,
    pub axis: Vector3<f64>,
    pub axis_at: Position,
    pub limit: Option<LimitElement>,
    pub mimic: bool,
}

/// The parsed description: links and joints in document order.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Description {
    pub name: String,
    pub at: Position,
    pub links: Vec<LinkElement>,
    pub joints: Vec<JointElement>,
}

/// Reads `text` (named `source` in errors).
pub(super) fn parse(text: &str, source: &str) -> Result<Description, UrdfError> {
    let doc = Document::parse(text).map_err(|e| {
        let pos = e.pos();
        UrdfError {
            source: source.to_string(),
            line: pos.row,
            column: pos.col,
            element: "xml".into(),
            message: e.to_string(),
        }
    })?;
    let reader = Reader { doc: &doc, source };
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(reader.error(
            root,
            format!(
                "the root element is <{}>, a URDF file has <robot>",
                root.tag_name().name()
            ),
        ));
    }
    let mut description = Description {
        name: root.attribute("name").unwrap_or("robot").to_string(),
        at: reader.position(root),
        links: Vec::new(),
        joints: Vec::new(),
    };
    for node in root.children().filter(Node::is_element) {
        match node.tag_name().name() {
            "link" => description.links.push(reader.link(node)?),
            "joint" => description.joints.push(reader.joint(node)?),
            _ => {}
        }
    }
    Ok(description)
}

struct Reader<'a, 'input> {
    doc: &'a Document<'input>,
    source: &'a str,
}

impl Reader<'_, '_> {
    fn position(&self, node: Node) -> Position {
        let pos = self.doc.text_pos_at(node.range().start);
        Position {
            line: pos.row,
            column: pos.col,
        }
    }

    fn error(&self, node: Node, message: String) -> UrdfError {
        let at = self.position(node);
        UrdfError {
            source: self.source.to_string(),
            line: at.line,
            column: at.column,
            element: node.tag_name().name().to_string(),
            message,
        }
    }

    fn required<'n>(&self, node: Node<'n, '_>, name: &str) -> Result<&'n str, UrdfError> {
        node.attribute(name)
            .ok_or_else(|| self.error(node, format!("attribute `{name}` is missing")))
    }

    fn child<'n, 'i>(&self, node: Node<'n, 'i>, tag: &str) -> Option<Node<'n, 'i>> {
        node.children()
            .find(|c| c.is_element() && c.tag_name().name() == tag)
    }

    fn number(&self, node: Node, name: &str, text: &str) -> Result<f64, UrdfError> {
        match text.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(self.error(
                node,
                format!("attribute `{name}` = \"{text}\" is not a finite number"),
            )),
        }
    }

    fn optional_number(&self, node: Node, name: &str) -> Result<Option<f64>, UrdfError> {
        node.attribute(name)
            .map(|text| self.number(node, name, text))
            .transpose()
    }

    fn vector(
        &self,
        node: Node,
        name: &str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, UrdfError> {
        let Some(text) = node.attribute(name) else {
            return Ok(default);
        };
        let values: Vec<&str> = text.split_whitespace().collect();
        if values.len() != 3 {
            return Err(self.error(
                node,
                format!("attribute `{name}` = \"{text}\" needs three numbers"),
            ));
        }
        let mut v = Vector3::zeros();
        for (slot, value) in v.iter_mut().zip(values) {
            *slot = self.number(node, name, value)?;
        }
        Ok(v)
    }

    /// `<origin xyz rpy>`: `Rot = Rz(yaw) Ry(pitch) Rx(roll)`; identity when absent.
    fn origin(&self, parent: Node) -> Result<IsometryMatrix3<f64>, UrdfError> {
        let Some(node) = self.child(parent, "origin") else {
            return Ok(IsometryMatrix3::identity());
        };
        let xyz = self.vector(node, "xyz", Vector3::zeros())?;
        let rpy = self.vector(node, "rpy", Vector3::zeros())?;
        Ok(IsometryMatrix3::from_parts(
            Translation3::from(xyz),
            Rotation3::from_euler_angles(rpy.x, rpy.y, rpy.z),
        ))
    }

    fn link(&self, node: Node) -> Result<LinkElement, UrdfError> {
        let name = self.required(node, "name")?.to_string();
        let inertial = match self.child(node, "inertial") {
            Some(inertial) => Some(self.inertial(inertial)?),
            None => None,
        };
        Ok(LinkElement {
            name,
            at: self.position(node),
            inertial,
        })
    }

    /// `<inertial>`: mass, centre of mass at `<origin xyz>`, and the inertia tensor about it in
    /// axes rotated by `<origin rpy>`, brought to the link's axes (`R I Rᵀ`).
    fn inertial(&self, node: Node) -> Result<RigidBody, UrdfError> {
        let origin = self.origin(node)?;
        let mass_node = self
            .child(node, "mass")
            .ok_or_else(|| self.error(node, "<mass> is missing".into()))?;
        let mass = self.number(mass_node, "value", self.required(mass_node, "value")?)?;
        if mass < 0.0 {
            return Err(self.error(mass_node, format!("mass {mass} kg is negative")));
        }
        let inertia = match self.child(node, "inertia") {
            Some(i) => {
                let get = |name| -> Result<f64, UrdfError> {
                    self.number(i, name, self.required(i, name)?)
                };
                let (ixx, ixy, ixz) = (get("ixx")?, get("ixy")?, get("ixz")?);
                let (iyy, iyz, izz) = (get("iyy")?, get("iyz")?, get("izz")?);
                Matrix3::new(ixx, ixy, ixz, ixy, iyy, iyz, ixz, iyz, izz)
            }
            None => return Err(self.error(node, "<inertia> is missing".into())),
        };
        let body = RigidBody {
            mass,
            com: Vector3::zeros(),
            inertia_com: inertia,
        };
        body.validate("inertial")
            .map_err(|e| self.error(node, e.to_string()))?;
        Ok(body.transformed(&origin))
    }

    fn joint(&self, node: Node) -> Result<JointElement, UrdfError> {
        let name = self.required(node, "name")?.to_string();
        let kind_name = self.required(node, "type")?.to_string();
        let kind = match kind_name.as_str() {
            "revolute" => JointKind::Revolute,
            "continuous" => JointKind::Continuous,
            "prismatic" => JointKind::Prismatic,
            "fixed" => JointKind::Fixed,
            "floating" => JointKind::Floating,
            "planar" => JointKind::Planar,
            other => {
                return Err(self.error(
                    node,
                    format!("joint `{name}` has an unknown type \"{other}\""),
                ))
            }
        };
        let link_of = |tag: &str| -> Result<String, UrdfError> {
            let element = self
                .child(node, tag)
                .ok_or_else(|| self.error(node, format!("joint `{name}` has no <{tag}>")))?;
            Ok(self.required(element, "link")?.to_string())
        };
        let (parent, child) = (link_of("parent")?, link_of("child")?);
        let axis_node = self.child(node, "axis");
        let axis = match axis_node {
            Some(a) => self.vector(a, "xyz", Vector3::x())?,
            None => Vector3::x(),
        };
        let limit = match self.child(node, "limit") {
            Some(l) => Some(LimitElement {
                lower: self.optional_number(l, "lower")?.unwrap_or(0.0),
                upper: self.optional_number(l, "upper")?.unwrap_or(0.0),
                effort: self.optional_number(l, "effort")?,
                velocity: self.optional_number(l, "velocity")?,
                at: self.position(l),
            }),
            None => None,
        };
        Ok(JointElement {
            name,
            kind,
            kind_name,
            at: self.position(node),
            parent,
            child,
            origin: self.origin(node)?,
            axis,
            axis_at: axis_node.map_or(self.position(node), |a| self.position(a)),
            limit,
            mimic: self.child(node, "mimic").is_some(),
        })
    }
}
