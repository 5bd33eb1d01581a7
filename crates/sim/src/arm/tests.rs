use super::*;
use crate::workcell::tool_down;
use visforce_model::{forward_kinematics, Data};

fn robot(model: &str) -> RobotConfig {
    RobotConfig {
        model: model.to_owned(),
        ..RobotConfig::default()
    }
}

#[test]
fn the_puma_is_the_paper_arm_with_the_stylus() {
    let arm = Arm::of(&RobotConfig::default()).unwrap();
    let (stylus, _) = stylus();
    assert_eq!(arm.model.dof(), 6);
    assert_eq!(arm.tool, stylus);
    assert!(arm.home.is_none());
    let reference = visforce_model::puma560()
        .with_tool(crate::workcell::stylus().1)
        .unwrap();
    let q = JointVector::from_column_slice(&[0.1, -0.4, 0.3, 0.2, -0.5, 0.6, 0.0]);
    let (mut a, mut b) = (Data::new(&arm.model), Data::new(&reference));
    let (ta, tb) = (
        *forward_kinematics(&arm.model, &mut a, &q),
        *forward_kinematics(&reference, &mut b, &q),
    );
    assert!((ta.to_homogeneous() - tb.to_homogeneous()).norm() < 1e-15);
}

#[test]
fn the_pandas_sensor_carries_the_hand_and_the_stylus_between_the_fingers() {
    let arm = Arm::of(&robot("panda")).unwrap();
    assert_eq!(arm.model.dof(), 7);
    // Hand 0.73 kg + two fingers 0.015 kg each (example-robot-data) + stylus 0.2 kg.
    assert!((arm.tool.mass - 0.96).abs() < 1e-9, "{}", arm.tool.mass);
    // panda_hand_tcp is 0.1034 m beyond panda_link8; the stylus tip 0.15 m beyond that.
    assert!((arm.tool.tip - Vector3::new(0.0, 0.0, 0.2534)).norm() < 1e-12);
    // The whole arm (the moving links, hand and stylus) is counted once.
    let bare = BuiltinRobot::Panda.model();
    assert!((arm.model.moving_mass() - (bare.moving_mass() + 0.2)).abs() < 1e-9);
}

#[test]
fn naming_the_built_in_tip_keeps_the_built_in_sensor() {
    let mut r = robot("panda");
    r.tip_link = "panda_hand_tcp".into();
    assert_eq!(
        Arm::of(&r).unwrap().tool,
        Arm::of(&robot("panda")).unwrap().tool
    );
    // A misspelt sensor link is blamed on its key.
    r.sensor_link = "panda_link9".into();
    let message = Arm::of(&r).unwrap_err().to_string();
    assert!(
        message.starts_with("robot.sensor_link = panda_link9: "),
        "{message}"
    );
}

#[test]
fn the_built_in_homes_point_the_tool_down_inside_the_limits() {
    for name in ["ur5", "panda"] {
        let arm = Arm::of(&robot(name)).unwrap();
        let q = arm.home.unwrap();
        arm.model.check_joint_limits(&q).unwrap();
        let mut data = Data::new(&arm.model);
        let pose = *forward_kinematics(&arm.model, &mut data, &q);
        let error = (pose.rotation.matrix() - tool_down()).norm();
        assert!(error < 1e-9, "{name}: {error}");
    }
}

#[test]
fn the_base_pose_moves_the_whole_arm() {
    let mut moved = robot("ur5");
    moved.base_xyz_m = [0.1, -0.2, 0.05];
    moved.base_rpy_deg = [0.0, 0.0, 90.0];
    let (a, b) = (Arm::of(&robot("ur5")).unwrap(), Arm::of(&moved).unwrap());
    let q = a.home.unwrap();
    let ta = *forward_kinematics(&a.model, &mut Data::new(&a.model), &q);
    let tb = *forward_kinematics(&b.model, &mut Data::new(&b.model), &q);
    let base = nalgebra::Isometry3::new(
        Vector3::new(0.1, -0.2, 0.05),
        Vector3::z() * std::f64::consts::FRAC_PI_2,
    );
    let expected = base.to_homogeneous() * ta.to_homogeneous();
    assert!((tb.to_homogeneous() - expected).norm() < 1e-12);
}

#[test]
fn armature_and_home_are_per_joint_and_their_errors_name_the_key() {
    let mut r = robot("ur5");
    r.armature = vec![0.2; 6];
    let arm = Arm::of(&r).unwrap();
    assert!(arm.model.armature().iter().take(6).all(|&a| a == 0.2));
    r.armature = vec![0.2; 7];
    let message = Arm::of(&r).unwrap_err().to_string();
    assert_eq!(
        message,
        "robot.armature = 7 values: needs one value per movable joint: 6"
    );
    let mut r = robot("panda");
    r.home_deg = vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let message = Arm::of(&r).unwrap_err().to_string();
    assert!(message.starts_with("robot.home_deg = "), "{message}");
    assert!(message.contains("joint 4"), "{message}");
}

#[test]
fn bad_robot_keys_are_refused_with_the_key_and_the_reason() {
    let mut r = robot("puma560");
    r.tip_link = "tool0".into();
    let message = Arm::of(&r).unwrap_err().to_string();
    assert!(
        message.starts_with("robot.tip_link = tool0: the PUMA 560"),
        "{message}"
    );
    let message = Arm::of(&robot("no/such/arm.urdf")).unwrap_err().to_string();
    assert!(
        message.starts_with("robot.model = no/such/arm.urdf: is neither a built-in arm"),
        "{message}"
    );
    let mut r = robot("panda");
    r.tip_link = "panda_link3".into();
    r.sensor_link = "panda_link8".into();
    let message = Arm::of(&r).unwrap_err().to_string();
    assert!(
        message.starts_with("robot.tip_link = panda_link3: panda:"),
        "{message}"
    );
    assert!(
        message.contains("is not beyond link `panda_link8`"),
        "{message}"
    );
}

#[test]
fn a_urdf_file_is_read_and_its_single_leaf_is_the_tip() {
    let dir = std::env::temp_dir().join(format!("visforce-arm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("ur5.urdf");
    std::fs::write(&path, visforce_model::UR5_URDF).unwrap();
    let file = robot(path.to_str().unwrap());
    let message = Arm::of(&file).unwrap_err().to_string();
    // The UR5 file ends in several leaves (`tool0`, `base`): the tip must be named.
    assert!(message.contains("several leaf links"), "{message}");
    let mut file = file;
    file.tip_link = "tool0".into();
    let arm = Arm::of(&file).unwrap();
    let builtin = Arm::of(&robot("ur5")).unwrap();
    // A file gets no armature and no home unless given.
    assert!(arm.model.armature().iter().all(|&a| a == 0.0));
    assert!(arm.home.is_none());
    assert_eq!(arm.tool, builtin.tool);
    std::fs::remove_dir_all(&dir).unwrap();
}
