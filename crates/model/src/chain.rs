//! The general description of a serial arm: each joint a fixed placement in its parent link's
//! frame and a revolute axis, as URDF writes it. Standard DH (the PUMA 560) converts into it.

use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Vector3};

use crate::{Dh, Link, ModelError, RigidBody};

/// Position, effort and speed limits of one joint, as URDF's `<limit>`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest joint angle, rad (`−∞` for a continuous joint).
    pub lower: f64,
    /// Highest joint angle, rad (`+∞` for a continuous joint).
    pub upper: f64,
    /// Largest torque the actuator delivers, N·m.
    pub effort: f64,
    /// Largest joint speed, rad/s.
    pub velocity: f64,
}

impl JointLimits {
    /// A continuous (unlimited) joint with the given effort and speed limits.
    pub fn continuous(effort: f64, velocity: f64) -> Self {
        Self {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            effort,
            velocity,
        }
    }
}

/// One revolute joint and the link it moves.
///
/// The child link's frame in the parent link's frame is `placement · Rot(axis, q)`: URDF's
/// `<origin>` followed by the rotation about `<axis>` (the joint's axis passes through the child
/// frame's origin).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// The joint's name (URDF `<joint name>`, or `joint i` for DH).
    pub name: String,
    /// The name of the link the joint moves.
    pub link: String,
    /// Pose of the joint frame in the parent link's frame at `q = 0`.
    pub placement: IsometryMatrix3<f64>,
    /// Rotation axis in the joint frame (unit length).
    pub axis: Vector3<f64>,
    /// Position, effort and speed limits.
    pub limits: JointLimits,
    /// Motor inertia reflected to the link side, `Jm·G²`, kg·m² (URDF has none: 0 unless set).
    pub armature: f64,
    /// Inertial parameters of the moved link and everything rigidly fixed to it (other than
    /// the payload beyond the flange), in the child link's frame.
    pub body: RigidBody,
}

/// A serial chain from a root link to a flange link.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// The robot's name.
    pub name: String,
    /// The root (base) link's name; every pose is in its frame.
    pub root: String,
    /// The movable joints, root to flange.
    pub joints: Vec<Joint>,
    /// The flange link's name (the end of the chain: a sensor mount or a tool frame).
    pub flange: String,
    /// Pose of the flange frame in the last moved link's frame.
    pub last_from_flange: IsometryMatrix3<f64>,
    /// Mass rigidly fixed beyond the flange (URDF links past it, e.g. a hand), in the flange
    /// frame. [`crate::Model::from_chain`] adds it to the last link; a simulator that puts a
    /// force sensor at the flange takes it out as part of the tool.
    pub payload: RigidBody,
}

impl Chain {
    /// The chain of six standard-DH joints `ⁱ⁻¹Aᵢ = Rz(qᵢ) Tz(dᵢ) Tx(aᵢ) Rx(αᵢ)` (SPEC §8).
    ///
    /// Link `i`'s chain frame is DH frame `i−1` turned by `qᵢ` about `zᵢ₋₁`: joint `i`'s
    /// placement is the fixed part `Tz(dᵢ₋₁) Tx(aᵢ₋₁) Rx(αᵢ₋₁)` of the previous joint, its axis
    /// `z`, and each body (given in DH frame `i`) is moved into the chain frame. The flange is
    /// DH frame 6.
    pub fn from_dh(name: &str, links: &[Link]) -> Result<Chain, ModelError> {
        let mut joints = Vec::with_capacity(links.len());
        let mut placement = IsometryMatrix3::identity();
        for (i, link) in links.iter().enumerate() {
            for (field, value) in [
                ("dh.a", link.dh.a),
                ("dh.d", link.dh.d),
                ("dh.alpha", link.dh.alpha),
            ] {
                if !value.is_finite() {
                    return Err(ModelError::InvalidParameter {
                        body: DH_NAMES.get(i).copied().unwrap_or("link").to_string(),
                        field,
                        value,
                        requirement: "must be finite",
                    });
                }
            }
            let fixed = dh_fixed_part(&link.dh);
            joints.push(Joint {
                name: format!("joint {}", i + 1),
                link: format!("link {}", i + 1),
                placement,
                axis: Vector3::z(),
                limits: JointLimits {
                    lower: link.q_min,
                    upper: link.q_max,
                    effort: link.effort,
                    velocity: link.velocity,
                },
                armature: link.armature,
                body: link.body.transformed(&fixed),
            });
            placement = fixed;
        }
        Ok(Chain {
            name: name.to_string(),
            root: "base".to_string(),
            joints,
            flange: "flange".to_string(),
            last_from_flange: placement,
            payload: RigidBody::zero(),
        })
    }
}

/// Names of DH links in errors.
pub(crate) const DH_NAMES: [&str; 7] = [
    "link 1", "link 2", "link 3", "link 4", "link 5", "link 6", "link 7",
];

/// `Tz(d) Tx(a) Rx(α)`, the constant part of a standard DH transform (SPEC §8).
fn dh_fixed_part(dh: &Dh) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(
        Translation3::new(dh.a, 0.0, dh.d),
        Rotation3::from_axis_angle(&Vector3::x_axis(), dh.alpha),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dh_fixed_part_is_the_product_of_its_factors() {
        let dh = Dh {
            a: 0.3,
            d: -0.2,
            alpha: 0.7,
        };
        let product = IsometryMatrix3::translation(0.0, 0.0, dh.d)
            * IsometryMatrix3::translation(dh.a, 0.0, 0.0)
            * IsometryMatrix3::rotation(Vector3::x() * dh.alpha);
        let got = dh_fixed_part(&dh);
        assert!(
            (got.to_homogeneous() - product.to_homogeneous())
                .abs()
                .max()
                < 1e-15
        );
    }

    #[test]
    fn dh_chain_moves_bodies_into_the_chain_frames() {
        let link = Link {
            dh: Dh {
                a: 0.5,
                d: 0.1,
                alpha: 1.0,
            },
            body: RigidBody::point_mass(2.0, Vector3::new(0.1, 0.0, 0.0)),
            q_min: -1.0,
            q_max: 1.0,
            effort: 10.0,
            velocity: 1.0,
            armature: 0.0,
        };
        let chain = Chain::from_dh("test", &[link, link]).unwrap();
        assert_eq!(chain.joints.len(), 2);
        assert_eq!(chain.joints[0].placement, IsometryMatrix3::identity());
        // The body's centre, 0.1 m along DH x₁, is at (a + 0.1, 0, d) in the chain frame.
        let com = chain.joints[0].body.com;
        assert!((com - Vector3::new(0.6, 0.0, 0.1)).norm() < 1e-15, "{com}");
        assert_eq!(chain.joints[1].placement, dh_fixed_part(&link.dh));
        assert_eq!(chain.last_from_flange, dh_fixed_part(&link.dh));
    }
}
