//! The immutable robot description: a serial chain with its inertial parameters, limits,
//! armature and tool, and the fixed-capacity arrays the algorithms read.

use nalgebra::{IsometryMatrix3, Matrix3, SMatrix, SVector, Vector3};

use crate::chain::DH_NAMES;
use crate::{Chain, Joint, ModelError, RigidBody};

/// The most movable joints a model holds (a 7-DOF redundant arm).
pub const MAX_DOF: usize = 7;

/// Capacity of the joint arrays; kept for the crates that still count joints with it.
pub const NJ: usize = MAX_DOF;

/// A vector with one entry per joint (angles rad, rates rad/s, torques N·m). Entries past
/// [`Model::dof`] are zero in every result.
pub type JointVector = SVector<f64, MAX_DOF>;

/// A joint-space matrix such as `D(q)`. Past [`Model::dof`] it is the identity, so that it
/// factors and solves for any arm.
pub type JointMatrix = SMatrix<f64, MAX_DOF, MAX_DOF>;

/// A 6×n geometric Jacobian (linear rows first); columns past [`Model::dof`] are zero.
pub type TaskJacobian = SMatrix<f64, 6, MAX_DOF>;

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

/// One revolute joint in DH form and the link it moves (link `i` is rigid with DH frame `i`).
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
    /// Largest actuator torque, N·m.
    pub effort: f64,
    /// Largest joint speed, rad/s.
    pub velocity: f64,
    /// Motor inertia reflected to the link side, `Jm·G²`, kg·m².
    pub armature: f64,
}

/// A rigid tool fixed to the flange, with a tool-tip frame.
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

/// An immutable serial robot of up to [`MAX_DOF`] revolute joints: the chain as given plus the
/// quantities derived from it once.
///
/// The structure follows Pinocchio's split: a `Model` never changes while algorithms run; all
/// scratch and results live in a [`crate::Data`].
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    chain: Chain,
    dh: Option<Vec<Link>>,
    gravity: Vector3<f64>,
    armature_enabled: bool,
    tool: Option<Tool>,
    dof: usize,
    /// Rotation and origin of joint `i`'s frame in its parent link's frame.
    pub(crate) placement_rot: [Matrix3<f64>; MAX_DOF],
    pub(crate) placement_pos: [Vector3<f64>; MAX_DOF],
    /// Joint axis in the joint's (child link's) frame, unit length.
    pub(crate) axis: [Vector3<f64>; MAX_DOF],
    /// Which basis axis each joint turns about, if it is one (kinematics' fast path).
    pub(crate) axis_kind: [AxisKind; MAX_DOF],
    /// Link bodies as the algorithms see them: payload and tool merged into the last link.
    pub(crate) bodies: [RigidBody; MAX_DOF],
    /// Reflected motor inertias in use (zero when armature is disabled).
    pub(crate) armature: JointVector,
    lower: JointVector,
    upper: JointVector,
    effort: JointVector,
    velocity: JointVector,
    /// Flange frame in the last link's frame.
    pub(crate) last_from_flange: IsometryMatrix3<f64>,
    /// Tip frame in the flange frame (identity without a tool).
    pub(crate) flange_from_tip: IsometryMatrix3<f64>,
}

impl Model {
    /// Builds a model of six standard-DH links (SPEC §8) and the gravity vector in the base
    /// frame (m/s²). Armature is enabled; no tool is attached.
    pub fn from_dh(links: [Link; 6], gravity: Vector3<f64>) -> Result<Self, ModelError> {
        let mut model = Self::from_chain(Chain::from_dh("dh", &links)?, gravity)?;
        model.dh = Some(links.to_vec());
        Ok(model)
    }

    /// Builds a model from a general chain. Armature is enabled; no tool is attached.
    pub fn from_chain(chain: Chain, gravity: Vector3<f64>) -> Result<Self, ModelError> {
        let dof = chain.joints.len();
        if dof == 0 || dof > MAX_DOF {
            return Err(ModelError::DegreesOfFreedom {
                joints: dof,
                max: MAX_DOF,
            });
        }
        for (i, joint) in chain.joints.iter().enumerate() {
            validate_joint(i, joint)?;
        }
        chain.payload.validate("payload")?;
        validate_pose("flange", "placement", &chain.last_from_flange)?;
        if let Some(v) = gravity.iter().find(|v| !v.is_finite()) {
            return Err(ModelError::InvalidParameter {
                body: "model".into(),
                field: "gravity",
                value: *v,
                requirement: "must be finite",
            });
        }
        let mut model = Self {
            dh: None,
            gravity,
            armature_enabled: true,
            tool: None,
            dof,
            placement_rot: [Matrix3::identity(); MAX_DOF],
            placement_pos: [Vector3::zeros(); MAX_DOF],
            axis: [Vector3::z(); MAX_DOF],
            axis_kind: [AxisKind::Z(1.0); MAX_DOF],
            bodies: [RigidBody::zero(); MAX_DOF],
            armature: JointVector::zeros(),
            lower: JointVector::zeros(),
            upper: JointVector::zeros(),
            effort: JointVector::zeros(),
            velocity: JointVector::zeros(),
            last_from_flange: chain.last_from_flange,
            flange_from_tip: IsometryMatrix3::identity(),
            chain,
        };
        for (i, joint) in model.chain.joints.iter().enumerate() {
            model.placement_rot[i] = *joint.placement.rotation.matrix();
            model.placement_pos[i] = joint.placement.translation.vector;
            model.axis[i] = joint.axis.normalize();
            model.axis_kind[i] = AxisKind::of(&model.axis[i]);
            model.lower[i] = joint.limits.lower;
            model.upper[i] = joint.limits.upper;
            model.effort[i] = joint.limits.effort;
            model.velocity[i] = joint.limits.velocity;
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

    /// Replaces every joint's reflected motor inertia (kg·m², one value per joint).
    pub fn with_armature_values(mut self, values: &[f64]) -> Result<Self, ModelError> {
        if values.len() != self.dof {
            return Err(ModelError::InvalidParameter {
                body: "model".into(),
                field: "armature",
                value: values.len() as f64,
                requirement: "needs one value per movable joint",
            });
        }
        for (joint, &value) in self.chain.joints.iter_mut().zip(values) {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ModelError::InvalidParameter {
                    body: joint.name.clone(),
                    field: "armature",
                    value,
                    requirement: "must be finite and >= 0",
                });
            }
            joint.armature = value;
        }
        if let Some(dh) = self.dh.as_mut() {
            for (link, &value) in dh.iter_mut().zip(values) {
                link.armature = value;
            }
        }
        self.derive();
        Ok(self)
    }

    /// The same arm with every link's mass and inertia, the chain's payload included (not the
    /// tool's, nor the armature), scaled by `factor`, the centres of mass unchanged: a model
    /// that is off by a known amount, for robustness tests (a controller given masses ±10 %).
    pub fn with_link_masses_scaled(mut self, factor: f64) -> Result<Self, ModelError> {
        if !(factor.is_finite() && factor > 0.0) {
            return Err(ModelError::InvalidParameter {
                body: "model".into(),
                field: "mass scale",
                value: factor,
                requirement: "must be finite and > 0",
            });
        }
        let scale = |body: &mut RigidBody| {
            body.mass *= factor;
            body.inertia_com *= factor;
        };
        for joint in &mut self.chain.joints {
            scale(&mut joint.body);
        }
        scale(&mut self.chain.payload);
        if let Some(dh) = self.dh.as_mut() {
            for link in dh.iter_mut() {
                scale(&mut link.body);
            }
        }
        self.derive();
        Ok(self)
    }

    /// Attaches a tool to the flange (replacing any previous one).
    pub fn with_tool(mut self, tool: Tool) -> Result<Self, ModelError> {
        tool.body.validate("tool")?;
        validate_pose("tool", "tip", &tool.flange_from_tip)?;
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
        let n = self.dof;
        for (i, joint) in self.chain.joints.iter().enumerate() {
            self.bodies[i] = joint.body;
            self.armature[i] = if self.armature_enabled {
                joint.armature
            } else {
                0.0
            };
        }
        let mut beyond = self.chain.payload;
        self.flange_from_tip = IsometryMatrix3::identity();
        if let Some(tool) = &self.tool {
            beyond = beyond.combined(&tool.body);
            self.flange_from_tip = tool.flange_from_tip;
        }
        self.bodies[n - 1] =
            self.bodies[n - 1].combined(&beyond.transformed(&self.last_from_flange));
    }

    /// Number of movable joints `n`.
    pub fn dof(&self) -> usize {
        self.dof
    }

    /// The chain as given (without tool; payload not merged).
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The movable joints, root to flange.
    pub fn joints(&self) -> &[Joint] {
        &self.chain.joints
    }

    /// The DH links, for a model built with [`Model::from_dh`].
    pub fn dh_links(&self) -> Option<&[Link]> {
        self.dh.as_deref()
    }

    /// Lower joint limits, rad (`−∞` for continuous joints; zero past `n`).
    pub fn lower_limits(&self) -> &JointVector {
        &self.lower
    }

    /// Upper joint limits, rad (`+∞` for continuous joints; zero past `n`).
    pub fn upper_limits(&self) -> &JointVector {
        &self.upper
    }

    /// Actuator torque limits, N·m (zero past `n`).
    pub fn effort_limits(&self) -> &JointVector {
        &self.effort
    }

    /// Joint speed limits, rad/s (zero past `n`).
    pub fn velocity_limits(&self) -> &JointVector {
        &self.velocity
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

    /// Pose of the flange frame in the last link's frame.
    pub fn last_from_flange(&self) -> &IsometryMatrix3<f64> {
        &self.last_from_flange
    }

    /// Pose of the tip frame in the flange frame (identity without a tool).
    pub fn flange_from_tip(&self) -> &IsometryMatrix3<f64> {
        &self.flange_from_tip
    }

    /// The body of link `i` (0-based) as the algorithms use it (the last includes payload and
    /// tool), in its chain frame.
    pub fn effective_body(&self, i: usize) -> &RigidBody {
        &self.bodies[i]
    }

    /// Total mass of the moving links, payload and tool, kg.
    pub fn moving_mass(&self) -> f64 {
        self.bodies[..self.dof].iter().map(|b| b.mass).sum()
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
        for i in 0..self.dof {
            if q[i] < self.lower[i] || q[i] > self.upper[i] {
                return Err(ModelError::JointOutOfLimit {
                    joint: i + 1,
                    value: q[i],
                    min: self.lower[i],
                    max: self.upper[i],
                });
            }
        }
        Ok(())
    }
}

fn validate_joint(i: usize, joint: &Joint) -> Result<(), ModelError> {
    let name = if joint.name.is_empty() {
        DH_NAMES.get(i).copied().unwrap_or("joint").to_string()
    } else {
        joint.name.clone()
    };
    joint.body.validate(&joint.link)?;
    let invalid = |field, value, requirement| ModelError::InvalidParameter {
        body: name.clone(),
        field,
        value,
        requirement,
    };
    validate_pose(&name, "placement", &joint.placement)?;
    let norm = joint.axis.norm();
    if !(norm.is_finite() && norm > 1e-9) {
        return Err(invalid("axis", norm, "must be a finite, non-zero vector"));
    }
    if !(joint.armature.is_finite() && joint.armature >= 0.0) {
        return Err(invalid(
            "armature",
            joint.armature,
            "must be finite and >= 0",
        ));
    }
    let limits = &joint.limits;
    if limits.lower.is_nan() || limits.upper.is_nan() || limits.lower >= limits.upper {
        return Err(invalid(
            "q_min",
            limits.lower,
            "limits must satisfy q_min < q_max",
        ));
    }
    if !(limits.effort.is_finite() && limits.effort > 0.0) {
        return Err(invalid(
            "effort",
            limits.effort,
            "must be finite and > 0 N·m",
        ));
    }
    if !(limits.velocity.is_finite() && limits.velocity > 0.0) {
        return Err(invalid(
            "velocity",
            limits.velocity,
            "must be finite and > 0 rad/s",
        ));
    }
    Ok(())
}

fn validate_pose(
    name: &str,
    field: &'static str,
    pose: &IsometryMatrix3<f64>,
) -> Result<(), ModelError> {
    let translation = pose.translation.vector.iter();
    let rotation = pose.rotation.matrix().iter();
    match translation.chain(rotation).find(|v| !v.is_finite()) {
        Some(v) => Err(ModelError::InvalidParameter {
            body: name.to_string(),
            field,
            value: *v,
            requirement: "must be finite",
        }),
        None => Ok(()),
    }
}

/// A joint axis `±e_x`, `±e_y`, `±e_z` (the sign), or any other unit vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum AxisKind {
    X(f64),
    Y(f64),
    Z(f64),
    General,
}

impl Model {
    /// Joint `j`'s axis in the base frame, `⁰Rⱼ âⱼ`, with `rot` = `⁰Rⱼ`: for a basis axis the
    /// column of `rot` (what the product gives, to the bit, for finite `rot`).
    pub(crate) fn world_axis(&self, j: usize, rot: &Matrix3<f64>) -> Vector3<f64> {
        match self.axis_kind[j] {
            AxisKind::X(sign) => rot.column(0) * sign,
            AxisKind::Y(sign) => rot.column(1) * sign,
            AxisKind::Z(sign) => rot.column(2) * sign,
            AxisKind::General => rot * self.axis[j],
        }
    }
}

impl AxisKind {
    /// The kind of the unit axis `a`: a basis axis only when it is one exactly.
    pub(crate) fn of(a: &Vector3<f64>) -> Self {
        match (a.x, a.y, a.z) {
            (x, 0.0, 0.0) if x.abs() == 1.0 => AxisKind::X(x),
            (0.0, y, 0.0) if y.abs() == 1.0 => AxisKind::Y(y),
            (0.0, 0.0, z) if z.abs() == 1.0 => AxisKind::Z(z),
            _ => AxisKind::General,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::{crba, gravity_torque, panda, puma560, Data, JointVector, RigidBody, Tool};
    use nalgebra::Vector3;

    #[test]
    fn scaled_link_masses_scale_gravity_and_inertia_but_not_the_tool() {
        let q = JointVector::from_column_slice(&[0.3, -0.5, 0.4, -1.9, 0.2, 1.5, 0.6]);
        for model in [puma560().with_armature(false), panda().with_armature(false)] {
            let scaled = model.clone().with_link_masses_scaled(1.1).unwrap();
            let (mut a, mut b) = (Data::new(&model), Data::new(&scaled));
            let g = *gravity_torque(&model, &mut a, &q);
            let g_scaled = *gravity_torque(&scaled, &mut b, &q);
            assert!((g_scaled - g * 1.1).norm() < 1e-12 * (1.0 + g.norm()));
            let d = *crba(&model, &mut a, &q);
            let d_scaled = *crba(&scaled, &mut b, &q);
            let n = model.dof();
            let block = |m: &crate::JointMatrix| m.view((0, 0), (n, n)).into_owned();
            assert!((block(&d_scaled) - block(&d) * 1.1).norm() < 1e-12);
            assert!((scaled.moving_mass() - 1.1 * model.moving_mass()).abs() < 1e-12);
            // A tool attached afterwards keeps its own mass.
            let tool = Tool::new(RigidBody::point_mass(0.5, Vector3::zeros()), Vector3::z());
            let with_tool = scaled.with_tool(tool).unwrap();
            assert!((with_tool.moving_mass() - 1.1 * model.moving_mass() - 0.5).abs() < 1e-12);
        }
        assert!(puma560().with_link_masses_scaled(0.0).is_err());
        assert!(puma560().with_link_masses_scaled(f64::NAN).is_err());
    }
}
