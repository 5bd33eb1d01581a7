//! `visforce model export`: the arm as `model eval` evaluates it — each joint's placement, axis,
//! armature and the body it moves (the payload merged into the last), the tip's placement in
//! the last link and gravity — as one JSON object, so that another library (Pinocchio, in
//! `bench/peers/`) can be given the same arm number for number.

use serde::Serialize;
use visforce_model::{Model, RigidBody};

/// A rigid transform: rotation (row-major) and translation, m.
#[derive(Debug, Serialize)]
struct Placement {
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
}

/// Inertial parameters in the link's frame: mass, kg; centre of mass, m; inertia about the
/// centre of mass (row-major), kg·m².
#[derive(Debug, Serialize)]
struct Body {
    mass: f64,
    com: [f64; 3],
    inertia: [[f64; 3]; 3],
}

#[derive(Debug, Serialize)]
struct JointOut {
    name: String,
    placement: Placement,
    axis: [f64; 3],
    armature: f64,
    body: Body,
}

#[derive(Debug, Serialize)]
struct Export {
    gravity: [f64; 3],
    joints: Vec<JointOut>,
    /// The tip frame in the last link's frame.
    tip: Placement,
}

fn placement(p: &nalgebra::IsometryMatrix3<f64>) -> Placement {
    let r = p.rotation.matrix();
    Placement {
        rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[(i, j)])),
        translation: p.translation.vector.into(),
    }
}

fn body(b: &RigidBody) -> Body {
    Body {
        mass: b.mass,
        com: b.com.into(),
        inertia: [0, 1, 2].map(|i| [0, 1, 2].map(|j| b.inertia_com[(i, j)])),
    }
}

/// `model` as JSON (one line).
pub fn export_json(model: &Model) -> serde_json::Result<String> {
    let joints = model
        .joints()
        .iter()
        .enumerate()
        .map(|(i, joint)| JointOut {
            name: joint.name.clone(),
            placement: placement(&joint.placement),
            axis: joint.axis.into(),
            armature: model.armature()[i],
            body: body(model.effective_body(i)),
        })
        .collect();
    serde_json::to_string(&Export {
        gravity: (*model.gravity()).into(),
        joints,
        tip: placement(&(model.last_from_flange() * model.flange_from_tip())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_model::ur5;

    #[test]
    fn the_export_holds_every_joint_and_the_effective_bodies() {
        let model = ur5().with_armature(true);
        let v: serde_json::Value = serde_json::from_str(&export_json(&model).unwrap()).unwrap();
        let joints = v["joints"].as_array().unwrap();
        assert_eq!(joints.len(), 6);
        for (i, j) in joints.iter().enumerate() {
            assert_eq!(j["armature"].as_f64().unwrap(), model.armature()[i]);
            assert_eq!(
                j["body"]["mass"].as_f64().unwrap(),
                model.effective_body(i).mass
            );
            let axis: Vec<f64> = serde_json::from_value(j["axis"].clone()).unwrap();
            assert_eq!(axis.as_slice(), model.joints()[i].axis.as_slice());
        }
        assert_eq!(v["gravity"][2].as_f64().unwrap(), -9.81);
        let tip: Vec<f64> = serde_json::from_value(v["tip"]["translation"].clone()).unwrap();
        assert!((tip[1] - 0.0823).abs() < 1e-12, "{tip:?}");
    }
}
