//! The arm of a scenario (`[robot]`, issue 9): the model the plant integrates, with the F/T
//! sensor at `sensor_link` and the stylus of SPEC §1 held at `tip_link`; everything beyond the
//! sensor (a hand, the stylus) is the tool the sensor weighs.

use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Vector3};
use visforce_model::ik::Preference;
use visforce_model::urdf::Urdf;
use visforce_model::{BuiltinRobot, Chain, JointVector, Model, RigidBody, Tool, GRAVITY};

use crate::scenario::RobotConfig;
use crate::sensors::ToolInertia;
use crate::workcell::stylus;
use crate::SimError;

/// The arm of a scenario, ready for the simulator.
#[derive(Debug, Clone)]
pub struct Arm {
    /// The chain from the base to the sensor, with the tool attached: the plant's model.
    pub model: Model,
    /// Everything the sensor carries (hand and stylus), in the sensor frame.
    pub tool: ToolInertia,
    /// The configuration the start pose is solved from, if the arm has one.
    pub home: Option<JointVector>,
    /// Without a home, which IK solution the start pose search keeps.
    pub search: Preference,
}

/// Home configurations of the built-in URDF arms, deg: tool pointing down in front of the
/// base, elbow up, well inside the limits (the Panda's is its `ready` pose).
const UR5_HOME_DEG: [f64; 6] = [0.0, -90.0, 90.0, -90.0, -90.0, -90.0];
const PANDA_HOME_DEG: [f64; 7] = [0.0, -45.0, 0.0, -135.0, 0.0, 90.0, 0.0];

impl Arm {
    /// Builds the arm `robot` describes. Every error names the `[robot]` key it comes from.
    pub fn of(robot: &RobotConfig) -> Result<Arm, SimError> {
        let builtin = BuiltinRobot::from_name(&robot.model);
        let (chain, beyond) = match builtin {
            Some(BuiltinRobot::Puma560) => (puma_chain(robot)?, Beyond::none()),
            Some(b) => {
                let urdf = b
                    .urdf()
                    .ok_or_else(|| invalid("robot.model", &robot.model, "has no URDF"))?;
                urdf_chain(&urdf, robot, Some(b))?
            }
            None => {
                let text = std::fs::read_to_string(&robot.model).map_err(|e| {
                    invalid(
                        "robot.model",
                        &robot.model,
                        &format!(
                            "is neither a built-in arm (puma560, ur5, panda) nor a readable URDF file: {e}"
                        ),
                    )
                })?;
                let urdf = Urdf::parse(&text, &robot.model)?;
                urdf_chain(&urdf, robot, None)?
            }
        };
        let chain = placed(chain, robot);
        let dof = chain.joints.len();
        let mut model = Model::from_chain(chain, GRAVITY)
            .map_err(|e| invalid("robot.model", &robot.model, &e.to_string()))?;
        if !robot.armature.is_empty() {
            model = model
                .with_armature_values(&robot.armature)
                .map_err(|_| count_error("robot.armature", robot.armature.len(), dof))?;
        } else if let Some(value) = builtin.and_then(BuiltinRobot::armature) {
            model = model
                .with_armature_values(&vec![value; dof])
                .map_err(|e| invalid("robot.armature", "[]", &e.to_string()))?;
        }
        let tool = beyond.with_stylus();
        model = model
            .with_tool(Tool::new(
                RigidBody {
                    mass: tool.mass,
                    com: tool.com,
                    inertia_com: tool.inertia_com,
                },
                tool.tip,
            ))
            .map_err(|e| {
                invalid(
                    "robot.model",
                    &robot.model,
                    &format!("the tool beyond the sensor: {e}"),
                )
            })?;
        let home = home_of(robot, builtin, &model)?;
        // The PUMA keeps SPEC §5's search; a file's arm may have nearly unlimited joints.
        let search = match builtin {
            Some(BuiltinRobot::Puma560) => Preference::LimitMargin,
            _ => Preference::Conditioning,
        };
        Ok(Arm {
            model,
            tool,
            home,
            search,
        })
    }
}

/// What the sensor carries besides the stylus, and where the stylus is held, in the sensor
/// frame.
struct Beyond {
    payload: RigidBody,
    sensor_from_tip: IsometryMatrix3<f64>,
}

impl Beyond {
    fn none() -> Self {
        Self {
            payload: RigidBody::zero(),
            sensor_from_tip: IsometryMatrix3::identity(),
        }
    }

    /// The payload and the stylus (SPEC §1: along the tip link's +z) as one tool, in the
    /// sensor frame.
    fn with_stylus(&self) -> ToolInertia {
        let (stylus, _) = stylus();
        let body = RigidBody {
            mass: stylus.mass,
            com: stylus.com,
            inertia_com: stylus.inertia_com,
        }
        .transformed(&self.sensor_from_tip);
        let all = self.payload.combined(&body);
        ToolInertia {
            mass: all.mass,
            com: all.com,
            inertia_com: all.inertia_com,
            tip: (self.sensor_from_tip * nalgebra::Point3::from(stylus.tip)).coords,
        }
    }
}

/// The PUMA 560 of SPEC §8 (no links to choose).
fn puma_chain(robot: &RobotConfig) -> Result<Chain, SimError> {
    for (key, value) in [
        ("robot.tip_link", &robot.tip_link),
        ("robot.sensor_link", &robot.sensor_link),
    ] {
        if !(value.is_empty() || value == "flange") {
            return Err(invalid(
                key,
                value,
                "the PUMA 560 is built from DH parameters: its only link for the sensor and the stylus is `flange`",
            ));
        }
    }
    Ok(visforce_model::puma560().chain().clone())
}

/// The chain from a URDF's root to the sensor, and what lies beyond it.
fn urdf_chain(
    urdf: &Urdf,
    robot: &RobotConfig,
    builtin: Option<BuiltinRobot>,
) -> Result<(Chain, Beyond), SimError> {
    let tip = if !robot.tip_link.is_empty() {
        robot.tip_link.clone()
    } else if let Some(b) = builtin {
        b.tip_link().to_owned()
    } else {
        match urdf.leaf_links().as_slice() {
            [only] => (*only).to_owned(),
            leaves => {
                return Err(invalid(
                    "robot.tip_link",
                    "",
                    &format!(
                        "{} has several leaf links ({}): name the one that holds the stylus",
                        robot.model,
                        leaves.join(", ")
                    ),
                ))
            }
        }
    };
    let sensor = if !robot.sensor_link.is_empty() {
        robot.sensor_link.clone()
    } else if let Some(b) = builtin {
        b.sensor_link().to_owned()
    } else {
        tip.clone()
    };
    let mut chain = urdf
        .chain(&sensor)
        .map_err(|e| invalid("robot.sensor_link", &sensor, &e.to_string()))?;
    let sensor_from_tip = urdf
        .fixed_pose(&sensor, &tip)
        .map_err(|e| invalid("robot.tip_link", &tip, &e.to_string()))?;
    let axis = sensor_from_tip.rotation * Vector3::z();
    if (axis - Vector3::z()).norm() > 1e-9 {
        return Err(invalid(
            "robot.tip_link",
            &tip,
            &format!(
                "its z axis is not the sensor's (`{sensor}`): the stylus must point along the sensor's +z"
            ),
        ));
    }
    let payload = std::mem::replace(&mut chain.payload, RigidBody::zero());
    Ok((
        chain,
        Beyond {
            payload,
            sensor_from_tip,
        },
    ))
}

/// The chain with its root placed at `robot.base_xyz_m`, `robot.base_rpy_deg` in B: the base
/// pose is folded into the first joint's placement.
fn placed(mut chain: Chain, robot: &RobotConfig) -> Chain {
    let [x, y, z] = robot.base_xyz_m;
    let [roll, pitch, yaw] = robot.base_rpy_deg.map(f64::to_radians);
    let base = IsometryMatrix3::from_parts(
        Translation3::new(x, y, z),
        Rotation3::from_euler_angles(roll, pitch, yaw),
    );
    if base != IsometryMatrix3::identity() {
        if let Some(first) = chain.joints.first_mut() {
            first.placement = base * first.placement;
        }
    }
    chain
}

/// The home configuration: `robot.home_deg`, or the built-in's.
fn home_of(
    robot: &RobotConfig,
    builtin: Option<BuiltinRobot>,
    model: &Model,
) -> Result<Option<JointVector>, SimError> {
    let degrees: &[f64] = if !robot.home_deg.is_empty() {
        &robot.home_deg
    } else {
        match builtin {
            Some(BuiltinRobot::Ur5) => &UR5_HOME_DEG,
            Some(BuiltinRobot::Panda) => &PANDA_HOME_DEG,
            _ => return Ok(None),
        }
    };
    if degrees.len() != model.dof() {
        return Err(count_error("robot.home_deg", degrees.len(), model.dof()));
    }
    let mut q = JointVector::zeros();
    for (i, d) in degrees.iter().enumerate() {
        q[i] = d.to_radians();
    }
    if let Err(e) = model.check_joint_limits(&q) {
        return Err(invalid(
            "robot.home_deg",
            &format!("{degrees:?}"),
            &e.to_string(),
        ));
    }
    Ok(Some(q))
}

fn invalid(key: &'static str, value: &str, reason: &str) -> SimError {
    SimError::Robot {
        key,
        value: value.to_owned(),
        reason: reason.to_owned(),
    }
}

fn count_error(key: &'static str, given: usize, dof: usize) -> SimError {
    SimError::Robot {
        key,
        value: format!("{given} value{}", if given == 1 { "" } else { "s" }),
        reason: format!("needs one value per movable joint: {dof}"),
    }
}

#[cfg(test)]
mod tests;
