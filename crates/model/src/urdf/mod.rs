//! URDF import: the serial chain from a URDF's root link to a named flange link.
//!
//! Fixed joints are folded into their parent (parallel-axis theorem); joints off the chain
//! (a gripper's fingers) are held at 0 with their mass counted; links past the flange become
//! the chain's payload. A link without `<inertial>` is massless. Every error names the file,
//! the line and the element.

mod parse;

use std::collections::HashMap;
use std::fmt;

use nalgebra::IsometryMatrix3;

use crate::{Chain, Joint, JointLimits, RigidBody};
pub use parse::Position;
use parse::{Description, JointElement, JointKind};

/// A URDF that cannot be used, with where and why.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UrdfError {
    /// The file (or built-in robot) the text came from.
    pub source: String,
    /// Line of the offending element, from 1.
    pub line: u32,
    /// Column of the offending element, from 1.
    pub column: u32,
    /// The element's tag, e.g. `joint`.
    pub element: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for UrdfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: <{}>: {}",
            self.source, self.line, self.column, self.element, self.message
        )
    }
}

impl std::error::Error for UrdfError {}

/// A parsed URDF robot: its links and joints, ready to cut chains from.
#[derive(Debug, Clone, PartialEq)]
pub struct Urdf {
    source: String,
    description: Description,
    link_index: HashMap<String, usize>,
    /// For each link, the joint whose child it is (`None` for the root).
    parent_joint: Vec<Option<usize>>,
    root: usize,
}

/// How a link's mass is carried in a chain.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Carrier {
    /// Fixed to the root (does not move).
    Root,
    /// Rigid with the link moved by the chain's joint `k`.
    Link(usize),
    /// Beyond the flange.
    Payload,
}

impl Urdf {
    /// Parses URDF `text`; `source` names it in errors (a path or a built-in's name).
    pub fn parse(text: &str, source: &str) -> Result<Urdf, UrdfError> {
        let description = parse::parse(text, source)?;
        let error = |at: parse::Position, element: &str, message: String| UrdfError {
            source: source.to_string(),
            line: at.line,
            column: at.column,
            element: element.to_string(),
            message,
        };
        let mut link_index = HashMap::new();
        for (i, link) in description.links.iter().enumerate() {
            if let Some(&first) = link_index.get(&link.name) {
                let first: &parse::LinkElement = &description.links[first];
                return Err(error(
                    link.at,
                    "link",
                    format!(
                        "link `{}` is defined twice (first at line {})",
                        link.name, first.at.line
                    ),
                ));
            }
            link_index.insert(link.name.clone(), i);
        }
        let mut parent_joint = vec![None; description.links.len()];
        for (j, joint) in description.joints.iter().enumerate() {
            for (role, name) in [("parent", &joint.parent), ("child", &joint.child)] {
                if !link_index.contains_key(name) {
                    return Err(error(
                        joint.at,
                        "joint",
                        format!("joint `{}`: its {role} `{name}` is not a link", joint.name),
                    ));
                }
            }
            let child = link_index[&joint.child];
            if let Some(other) = parent_joint[child] {
                let other: &JointElement = &description.joints[other];
                return Err(error(
                    joint.at,
                    "joint",
                    format!(
                        "link `{}` is the child of joint `{}` (line {}) and of joint `{}`: a loop, which a serial chain cannot have",
                        joint.child, other.name, other.at.line, joint.name
                    ),
                ));
            }
            parent_joint[child] = Some(j);
        }
        let roots: Vec<usize> = (0..description.links.len())
            .filter(|&i| parent_joint[i].is_none())
            .collect();
        let root = match roots.as_slice() {
            [root] => *root,
            [] => {
                return Err(error(
                    description.at,
                    "robot",
                    "no root link: every link is some joint's child, so the joints form a loop"
                        .into(),
                ))
            }
            [first, second, ..] => {
                return Err(error(
                    description.links[*second].at,
                    "link",
                    format!(
                        "links `{}` and `{}` both have no parent joint: the robot is not one tree",
                        description.links[*first].name, description.links[*second].name
                    ),
                ))
            }
        };
        let urdf = Urdf {
            source: source.to_string(),
            description,
            link_index,
            parent_joint,
            root,
        };
        // Every link must reach the root (a cycle not through the root would not).
        for i in 0..urdf.description.links.len() {
            urdf.path_to_root(i)?;
        }
        Ok(urdf)
    }

    /// The robot's name.
    pub fn name(&self) -> &str {
        &self.description.name
    }

    /// The root link's name.
    pub fn root_link(&self) -> &str {
        &self.description.links[self.root].name
    }

    /// Every link's name, in document order.
    pub fn link_names(&self) -> impl Iterator<Item = &str> {
        self.description.links.iter().map(|l| l.name.as_str())
    }

    /// Links that are no joint's parent (candidates for a tip).
    pub fn leaf_links(&self) -> Vec<&str> {
        let parents: std::collections::HashSet<&str> = self
            .description
            .joints
            .iter()
            .map(|j| j.parent.as_str())
            .collect();
        self.link_names().filter(|l| !parents.contains(l)).collect()
    }

    fn error(&self, at: parse::Position, element: &str, message: String) -> UrdfError {
        UrdfError {
            source: self.source.clone(),
            line: at.line,
            column: at.column,
            element: element.to_string(),
            message,
        }
    }

    fn find_link(&self, name: &str) -> Result<usize, UrdfError> {
        self.link_index.get(name).copied().ok_or_else(|| {
            let names: Vec<&str> = self.link_names().collect();
            self.error(
                self.description.at,
                "robot",
                format!(
                    "there is no link named `{name}` (links: {})",
                    names.join(", ")
                ),
            )
        })
    }

    /// Joints from the root down to `link`, root first.
    fn path_to_root(&self, link: usize) -> Result<Vec<usize>, UrdfError> {
        let mut joints = Vec::new();
        let mut current = link;
        while let Some(j) = self.parent_joint[current] {
            joints.push(j);
            if joints.len() > self.description.joints.len() {
                let joint = &self.description.joints[j];
                return Err(self.error(
                    joint.at,
                    "joint",
                    format!("joint `{}` is part of a loop", joint.name),
                ));
            }
            current = self.link_index[&self.description.joints[j].parent];
        }
        joints.reverse();
        Ok(joints)
    }

    /// The chain from the root to `flange`: its revolute and continuous joints, each link's
    /// mass (with every link rigidly fixed to it) in its frame, and the mass past the flange as
    /// the payload.
    pub fn chain(&self, flange: &str) -> Result<Chain, UrdfError> {
        let flange_index = self.find_link(flange)?;
        let path = self.path_to_root(flange_index)?;
        let mut chain_joint = HashMap::new();
        let mut joints = Vec::new();
        for &j in &path {
            let element = &self.description.joints[j];
            match element.kind {
                JointKind::Fixed => {}
                JointKind::Revolute | JointKind::Continuous => {
                    if element.mimic {
                        return Err(self.error(
                            element.at,
                            "joint",
                            format!(
                                "joint `{}` on the chain to `{flange}` mimics another joint, which is not supported",
                                element.name
                            ),
                        ));
                    }
                    chain_joint.insert(j, joints.len());
                    joints.push(self.chain_joint(element)?);
                }
                _ => {
                    return Err(self.error(
                        element.at,
                        "joint",
                        format!(
                            "joint `{}` on the chain to `{flange}` is {}: only revolute, continuous and fixed joints are supported there",
                            element.name, element.kind_name
                        ),
                    ))
                }
            }
        }
        if joints.is_empty() {
            return Err(self.error(
                self.description.links[flange_index].at,
                "link",
                format!(
                    "no revolute or continuous joint between the root `{}` and `{flange}`",
                    self.root_link()
                ),
            ));
        }
        // Each link's carrier and its pose in the carrier's frame, root outwards.
        let n_links = self.description.links.len();
        let mut carrier = vec![None; n_links];
        carrier[self.root] = Some((Carrier::Root, IsometryMatrix3::identity()));
        let mut order = vec![self.root];
        let mut cursor = 0;
        while cursor < order.len() {
            let parent = order[cursor];
            cursor += 1;
            for (j, joint) in self.description.joints.iter().enumerate() {
                if self.link_index[&joint.parent] != parent {
                    continue;
                }
                let child = self.link_index[&joint.child];
                let (parent_carrier, parent_pose) =
                    carrier[parent].expect("parents are placed before their children");
                carrier[child] = Some(if let Some(&k) = chain_joint.get(&j) {
                    (Carrier::Link(k), IsometryMatrix3::identity())
                } else if parent == flange_index {
                    (Carrier::Payload, joint.origin)
                } else {
                    // A fixed joint, or a movable joint off the chain held at 0.
                    (parent_carrier, parent_pose * joint.origin)
                });
                order.push(child);
            }
        }
        let (flange_carrier, last_from_flange) =
            carrier[flange_index].expect("the flange is reachable from the root");
        debug_assert_eq!(flange_carrier, Carrier::Link(joints.len() - 1));
        let mut payload = RigidBody::zero();
        for (i, link) in self.description.links.iter().enumerate() {
            let (Some(body), Some((held_by, pose))) = (link.inertial, carrier[i]) else {
                continue;
            };
            let placed = body.transformed(&pose);
            match held_by {
                Carrier::Root => {}
                Carrier::Link(k) => joints[k].body = joints[k].body.combined(&placed),
                Carrier::Payload => payload = payload.combined(&placed),
            }
        }
        Ok(Chain {
            name: self.description.name.clone(),
            root: self.root_link().to_string(),
            joints,
            flange: flange.to_string(),
            last_from_flange,
            payload,
        })
    }

    /// Pose of link `to` in link `from`'s frame, where `to` descends from `from` through fixed
    /// joints only (or joints held at 0 off the chain): e.g. a tool frame past a sensor flange.
    pub fn fixed_pose(&self, from: &str, to: &str) -> Result<IsometryMatrix3<f64>, UrdfError> {
        let (from_index, to_index) = (self.find_link(from)?, self.find_link(to)?);
        let beyond = self
            .path_to_root(to_index)?
            .iter()
            .any(|&j| self.link_index[&self.description.joints[j].parent] == from_index);
        if from_index != to_index && !beyond {
            return Err(self.error(
                self.description.links[to_index].at,
                "link",
                format!("link `{to}` is not beyond link `{from}`"),
            ));
        }
        let mut pose = IsometryMatrix3::identity();
        let mut current = to_index;
        while current != from_index {
            let Some(j) = self.parent_joint[current] else {
                return Err(self.error(
                    self.description.links[to_index].at,
                    "link",
                    format!("link `{to}` is not beyond link `{from}`"),
                ));
            };
            let joint = &self.description.joints[j];
            if joint.kind != JointKind::Fixed {
                return Err(self.error(
                    joint.at,
                    "joint",
                    format!(
                        "joint `{}` between `{from}` and `{to}` is {}, not fixed",
                        joint.name, joint.kind_name
                    ),
                ));
            }
            pose = joint.origin * pose;
            current = self.link_index[&joint.parent];
        }
        Ok(pose)
    }

    fn chain_joint(&self, element: &JointElement) -> Result<Joint, UrdfError> {
        let norm = element.axis.norm();
        if norm < 1e-9 {
            return Err(self.error(
                element.axis_at,
                "axis",
                format!("joint `{}` has a zero axis", element.name),
            ));
        }
        let limit_error = |message: String| {
            let at = element.limit.map_or(element.at, |l| l.at);
            self.error(at, "limit", format!("joint `{}`: {message}", element.name))
        };
        let Some(limit) = element.limit else {
            return Err(self.error(
                element.at,
                "joint",
                format!(
                    "joint `{}` has no <limit>: visforce needs its effort and velocity (and, for a revolute joint, lower and upper) limits",
                    element.name
                ),
            ));
        };
        let effort = limit.effort.unwrap_or(0.0);
        let velocity = limit.velocity.unwrap_or(0.0);
        if effort <= 0.0 {
            return Err(limit_error(format!(
                "effort = {effort} N·m: a positive torque limit is required"
            )));
        }
        if velocity <= 0.0 {
            return Err(limit_error(format!(
                "velocity = {velocity} rad/s: a positive speed limit is required"
            )));
        }
        let limits = if element.kind == JointKind::Continuous {
            JointLimits::continuous(effort, velocity)
        } else {
            if limit.lower >= limit.upper {
                return Err(limit_error(format!(
                    "lower = {} rad, upper = {} rad: a revolute joint needs lower < upper (URDF reads a missing bound as 0)",
                    limit.lower, limit.upper
                )));
            }
            JointLimits {
                lower: limit.lower,
                upper: limit.upper,
                effort,
                velocity,
            }
        };
        Ok(Joint {
            name: element.name.clone(),
            link: element.child.clone(),
            placement: element.origin,
            axis: element.axis / norm,
            limits,
            armature: 0.0,
            body: RigidBody::zero(),
        })
    }
}

#[cfg(test)]
mod tests;
