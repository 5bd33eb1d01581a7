//! The built-in robots: the PUMA 560 of SPEC §8 and two URDF arms from `example-robot-data`
//! 6.0.0 (`robots/README.md` says where the files come from and under which licences).

use crate::urdf::{Urdf, UrdfError};
use crate::{puma560, Model, GRAVITY};

/// `ur_description/urdf/ur5_robot.urdf` of `example-robot-data` 6.0.0 (BSD).
pub const UR5_URDF: &str = include_str!("../robots/ur5/ur5_robot.urdf");

/// `panda_description/urdf/panda.urdf` of `example-robot-data` 6.0.0 (Apache-2.0).
pub const PANDA_URDF: &str = include_str!("../robots/panda/panda.urdf");

/// Reflected motor inertia of every joint of the built-in URDF arms, kg·m²: URDF has none, and
/// this is MuJoCo Menagerie's value (`armature="0.1"` on every joint of
/// `universal_robots_ur5e/ur5e.xml` and `franka_emika_panda/panda.xml`).
pub const MENAGERIE_ARMATURE: f64 = 0.1;

/// A robot visforce carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinRobot {
    /// The PUMA 560 of the paper (SPEC §8), standard DH.
    Puma560,
    /// Universal Robots UR5, 6 joints.
    Ur5,
    /// Franka Emika Panda, 7 joints (redundant).
    Panda,
}

impl BuiltinRobot {
    /// Every built-in, in the order `visforce` lists them.
    pub const ALL: [BuiltinRobot; 3] = [Self::Puma560, Self::Ur5, Self::Panda];

    /// The name used on the command line and in scenario files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Puma560 => "puma560",
            Self::Ur5 => "ur5",
            Self::Panda => "panda",
        }
    }

    /// The built-in called `name`, if any.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == name)
    }

    /// The URDF text (`None` for the DH-built PUMA 560).
    pub fn urdf_text(self) -> Option<&'static str> {
        match self {
            Self::Puma560 => None,
            Self::Ur5 => Some(UR5_URDF),
            Self::Panda => Some(PANDA_URDF),
        }
    }

    /// The parsed URDF (`None` for the PUMA 560).
    pub fn urdf(self) -> Option<Urdf> {
        let text = self.urdf_text()?;
        Some(Urdf::parse(text, self.name()).expect("the built-in URDF files parse"))
    }

    /// Where the stylus is held: the tip link.
    pub fn tip_link(self) -> &'static str {
        match self {
            Self::Puma560 => "flange",
            Self::Ur5 => "tool0",
            Self::Panda => "panda_hand_tcp",
        }
    }

    /// Where the wrist F/T sensor sits.
    pub fn sensor_link(self) -> &'static str {
        match self {
            Self::Puma560 => "flange",
            Self::Ur5 => "tool0",
            Self::Panda => "panda_link8",
        }
    }

    /// The armature each joint gets, kg·m² (the PUMA's are per joint, SPEC §8).
    pub fn armature(self) -> Option<f64> {
        match self {
            Self::Puma560 => None,
            Self::Ur5 | Self::Panda => Some(MENAGERIE_ARMATURE),
        }
    }

    /// The model of the chain from the root to `flange` (the tip link by default), armature
    /// on with the built-in values, no tool. Links past `flange` count as its payload.
    pub fn model_to(self, flange: Option<&str>) -> Result<Model, UrdfError> {
        let Some(urdf) = self.urdf() else {
            return match flange {
                None | Some("flange") => Ok(puma560()),
                Some(other) => Err(UrdfError {
                    source: "puma560".into(),
                    line: 0,
                    column: 0,
                    element: "robot".into(),
                    message: format!(
                        "the PUMA 560 is built from DH parameters and has one tip, `flange` (asked: `{other}`)"
                    ),
                }),
            };
        };
        let chain = urdf.chain(flange.unwrap_or(self.tip_link()))?;
        let dof = chain.joints.len();
        let model = Model::from_chain(chain, GRAVITY).expect("the built-in chains are valid");
        let armature = vec![self.armature().unwrap_or(0.0); dof];
        Ok(model
            .with_armature_values(&armature)
            .expect("the built-in armature is valid"))
    }

    /// The model to the tip link, armature on, no tool.
    pub fn model(self) -> Model {
        self.model_to(None).expect("the built-in tip links exist")
    }
}

/// The UR5 to `tool0`, armature 0.1 kg·m² per joint.
pub fn ur5() -> Model {
    BuiltinRobot::Ur5.model()
}

/// The Panda to `panda_hand_tcp` (fingers held at 0), armature 0.1 kg·m² per joint.
pub fn panda() -> Model {
    BuiltinRobot::Panda.model()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_have_their_joint_counts_and_masses() {
        let ur5 = ur5();
        assert_eq!(ur5.dof(), 6);
        // example-robot-data's UR5: 16.9939 kg moves (the 4 kg base does not).
        assert!(
            (ur5.moving_mass() - 16.9939).abs() < 1e-9,
            "{}",
            ur5.moving_mass()
        );
        let panda = panda();
        assert_eq!(panda.dof(), 7);
        assert!(
            (panda.moving_mass() - 16.822132).abs() < 1e-9,
            "{}",
            panda.moving_mass()
        );
        assert_eq!(panda.joints()[3].limits.upper, -0.0698);
        assert_eq!(panda.armature()[6], MENAGERIE_ARMATURE);
    }

    #[test]
    fn the_panda_flange_carries_the_hand_as_payload() {
        let to_flange = BuiltinRobot::Panda
            .model_to(Some(BuiltinRobot::Panda.sensor_link()))
            .unwrap();
        let payload = to_flange.chain().payload;
        // The hand (0.73 kg) and two fingers (0.015 kg each) of this URDF.
        assert!((payload.mass - 0.76).abs() < 1e-9, "{}", payload.mass);
        assert!((to_flange.moving_mass() - panda().moving_mass()).abs() < 1e-12);
    }

    #[test]
    fn names_round_trip() {
        for robot in BuiltinRobot::ALL {
            assert_eq!(BuiltinRobot::from_name(robot.name()), Some(robot));
        }
        assert_eq!(BuiltinRobot::from_name("kuka"), None);
        assert_eq!(puma560(), BuiltinRobot::Puma560.model());
    }
}
