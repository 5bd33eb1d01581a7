//! The immutable robot description: DH chain, inertial parameters, limits, armature and tool.

use nalgebra::{IsometryMatrix3, Vector3, Vector6};

use crate::{ModelError, RigidBody};

/// Number of joints of the arm.
pub const NJ: usize = 6;

/// A vector with one entry per joint (angles rad, rates rad/s, torques N·m).
pub type JointVector = Vector6<f64>;

/// Standard (distal) Denavit–Hartenberg parameters of one joint/link pair:
/// `ⁱ⁻¹Aᵢ = Rz(qᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ)` (SPEC §8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dh {
    /// Link length `a`, m.
    pub a: f64,
    /// Link offset `d`, m.
    pub d: f64,
    /// Link twist `α`, rad.
    pub alpha: f64,
}

/// One revolute joint and the link it moves (link `i` is rigid with DH frame `i`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// Kinematic parameters of the joint.
    pub dh: Dh,
    /// Inertial parameters of the link, expressed in DH frame `i`.
    pub body: RigidBody,
    /// Lower joint limit, rad.
    pub q_min: f64,
    /// Upper joint limit, rad.
    pub q_max: f64,
    /// Motor inertia reflected to the link side, `Jm·G²`, kg·m².
    pub armature: f64,
}

/// A rigid tool fixed to the flange (DH frame 6), with a tool-tip frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tool {
    /// Inertial parameters of the tool (and payload), in the flange frame.
    pub body: RigidBody,
    /// Pose of the tool-tip frame in the flange frame.
    pub flange_from_tip: IsometryMatrix3<f64>,
}

impl Tool {
    /// A tool with its tip at `tip` in the flange frame and the flange's orientation.
    pub fn new(body: RigidBody, tip: Vector3<f64>) -> Self {
        Self {
            body,
            flange_from_tip: IsometryMatrix3::translation(tip.x, tip.y, tip.z),
        }
    }
}

/// An immutable 6-DOF serial robot: parameters plus the quantities derived from them once.
///
/// The structure follows Pinocchio's split: a `Model` never changes while algorithms run; all
/// scratch and results live in a [`crate::Data`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    links: [Link; NJ],
    gravity: Vector3<f64>,
    armature_enabled: bool,
    tool: Option<Tool>,
    /// Joint axis `z_{i−1}` in frame `i`: `(0, sin αᵢ, cos αᵢ)`.
    pub(crate) axis_in_link: [Vector3<f64>; NJ],
    /// Vector from `o_{i−1}` to `oᵢ` in frame `i`: `(aᵢ, dᵢ sin αᵢ, dᵢ cos αᵢ)`.
    pub(crate) origin_step_in_link: [Vector3<f64>; NJ],
    pub(crate) sin_alpha: [f64; NJ],
    pub(crate) cos_alpha: [f64; NJ],
    /// Link bodies as the algorithms see them: the tool is merged into link 6.
    pub(crate) bodies: [RigidBody; NJ],
    /// Reflected motor inertias in use (zero when armature is disabled).
    pub(crate) armature: JointVector,
    /// Tip frame in the flange frame (identity without a tool).
    pub(crate) flange_from_tip: IsometryMatrix3<f64>,
}

impl Model {
    /// Builds a model from its links and the gravity vector in the base frame (m/s²).
    /// Armature is enabled; no tool is attached.
    pub fn new(links: [Link; NJ], gravity: Vector3<f64>) -> Result<Self, ModelError> {
        const NAMES: [&str; NJ] = ["link 1", "link 2", "link 3", "link 4", "link 5", "link 6"];
        for (link, name) in links.iter().zip(NAMES) {
            link.body.validate(name)?;
            let invalid = |field, value, requirement| ModelError::InvalidParameter {
                body: name,
                field,
                value,
                requirement,
            };
            for (field, value) in [
                ("dh.a", link.dh.a),
                ("dh.d", link.dh.d),
                ("dh.alpha", link.dh.alpha),
            ] {
                if !value.is_finite() {
                    return Err(invalid(field, value, "must be finite"));
                }
            }
            if !(link.armature.is_finite() && link.armature >= 0.0) {
                return Err(invalid(
                    "armature",
                    link.armature,
                    "must be finite and >= 0",
                ));
            }
            if !(link.q_min.is_finite() && link.q_max.is_finite() && link.q_min < link.q_max) {
                return Err(invalid(
                    "q_min",
                    link.q_min,
                    "limits must be finite with q_min < q_max",
                ));
            }
        }
        if let Some(v) = gravity.iter().find(|v| !v.is_finite()) {
            return Err(ModelError::InvalidParameter {
                body: "model",
                field: "gravity",
                value: *v,
                requirement: "must be finite",
            });
        }
        let mut model = Self {
            links,
            gravity,
            armature_enabled: true,
            tool: None,
            axis_in_link: [Vector3::zeros(); NJ],
            origin_step_in_link: [Vector3::zeros(); NJ],
            sin_alpha: [0.0; NJ],
            cos_alpha: [0.0; NJ],
            bodies: [RigidBody::zero(); NJ],
            armature: JointVector::zeros(),
            flange_from_tip: IsometryMatrix3::identity(),
        };
        for (i, link) in links.iter().enumerate() {
            let (s, c) = link.dh.alpha.sin_cos();
            model.sin_alpha[i] = s;
            model.cos_alpha[i] = c;
            model.axis_in_link[i] = Vector3::new(0.0, s, c);
            model.origin_step_in_link[i] = Vector3::new(link.dh.a, link.dh.d * s, link.dh.d * c);
        }
        model.derive();
        Ok(model)
    }

    /// Enables or disables the reflected motor inertia `Jm·G²` on the diagonal of `D`.
    pub fn with_armature(mut self, enabled: bool) -> Self {
        self.armature_enabled = enabled;
        self.derive();
        self
    }

    /// Attaches a tool to the flange (replacing any previous one).
    pub fn with_tool(mut self, tool: Tool) -> Result<Self, ModelError> {
        tool.body.validate("tool")?;
        if let Some(v) = tool
            .flange_from_tip
            .translation
            .vector
            .iter()
            .find(|v| !v.is_finite())
        {
            return Err(ModelError::InvalidParameter {
                body: "tool",
                field: "tip",
                value: *v,
                requirement: "must be finite",
            });
        }
        self.tool = Some(tool);
        self.derive();
        Ok(self)
    }

    /// Removes the tool: the tip frame becomes the flange frame.
    pub fn without_tool(mut self) -> Self {
        self.tool = None;
        self.derive();
        self
    }

    fn derive(&mut self) {
        for i in 0..NJ {
            self.bodies[i] = self.links[i].body;
            self.armature[i] = if self.armature_enabled {
                self.links[i].armature
            } else {
                0.0
            };
        }
        match &self.tool {
            Some(tool) => {
                self.bodies[NJ - 1] = self.links[NJ - 1].body.combined(&tool.body);
                self.flange_from_tip = tool.flange_from_tip;
            }
            None => self.flange_from_tip = IsometryMatrix3::identity(),
        }
    }

    /// The links as given (link 6 without the tool).
    pub fn links(&self) -> &[Link; NJ] {
        &self.links
    }

    /// Gravity in the base frame, m/s².
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }

    /// Whether the reflected motor inertia is included.
    pub fn armature_enabled(&self) -> bool {
        self.armature_enabled
    }

    /// The reflected motor inertias in use (zeros when disabled), kg·m².
    pub fn armature(&self) -> &JointVector {
        &self.armature
    }

    /// The attached tool, if any.
    pub fn tool(&self) -> Option<&Tool> {
        self.tool.as_ref()
    }

    /// Pose of the tip frame in the flange frame (identity without a tool).
    pub fn flange_from_tip(&self) -> &IsometryMatrix3<f64> {
        &self.flange_from_tip
    }

    /// The body of link `i` (0-based) as the algorithms use it (link 6 includes the tool).
    pub fn effective_body(&self, i: usize) -> &RigidBody {
        &self.bodies[i]
    }

    /// Rejects non-finite joint values, naming the signal and the index.
    pub fn check_finite(signal: &'static str, v: &JointVector) -> Result<(), ModelError> {
        match v.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(ModelError::NonFinite {
                signal,
                index,
                value: v[index],
            }),
            None => Ok(()),
        }
    }

    /// Checks that `q` is finite and within every joint's limits.
    pub fn check_joint_limits(&self, q: &JointVector) -> Result<(), ModelError> {
        Self::check_finite("q", q)?;
        for (i, link) in self.links.iter().enumerate() {
            if q[i] < link.q_min || q[i] > link.q_max {
                return Err(ModelError::JointOutOfLimit {
                    joint: i + 1,
                    value: q[i],
                    min: link.q_min,
                    max: link.q_max,
                });
            }
        }
        Ok(())
    }
}
