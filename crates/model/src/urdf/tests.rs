use std::f64::consts::FRAC_PI_2;

use nalgebra::Vector3;

use super::*;
use crate::{crba, gravity_torque, Data, JointVector, Model};

/// Two links of length 1 m swinging about y, each a 1 kg point mass at its far end, and a
/// fixed tool frame 0.1 m past the second.
const PLANAR: &str = r#"<?xml version="1.0"?>
<robot name="planar">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0 0 1"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="lower">
    <inertial><origin xyz="0 0 1"/><mass value="1"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="100" velocity="2"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="lower"/><origin xyz="0 0 1"/><axis xyz="0 2 0"/>
    <limit effort="50" velocity="3"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="lower"/><child link="tool"/><origin xyz="0 0 1.1" rpy="0 1.5707963267948966 0"/>
  </joint>
</robot>
"#;

fn planar_model() -> Model {
    let urdf = Urdf::parse(PLANAR, "planar.urdf").unwrap();
    Model::from_chain(urdf.chain("tool").unwrap(), crate::GRAVITY)
        .unwrap()
        .with_armature(false)
}

#[test]
fn planar_arm_matches_its_closed_form_dynamics() {
    // Joint angles about +y tilt the links from +z towards +x; with point masses m at the link
    // ends, p(q) = −g m (2 sin q1 + sin(q1+q2), sin(q1+q2)) · l (gravity −z, l = 1) and
    // D = m [[3 + 2c2, 1 + c2], [1 + c2, 1]].
    let model = planar_model();
    assert_eq!(model.dof(), 2);
    let mut data = Data::new(&model);
    let (q1, q2) = (0.4, -1.1);
    let q = JointVector::from_iterator([q1, q2].into_iter().chain(std::iter::repeat(0.0)));
    let g = gravity_torque(&model, &mut data, &q);
    let expected = [
        -9.81 * (2.0 * q1.sin() + (q1 + q2).sin()),
        -9.81 * (q1 + q2).sin(),
    ];
    assert!((g[0] - expected[0]).abs() < 1e-12, "{g}");
    assert!((g[1] - expected[1]).abs() < 1e-12, "{g}");
    let d = crba(&model, &mut data, &q);
    let c2 = q2.cos();
    let expected_d = [[3.0 + 2.0 * c2, 1.0 + c2], [1.0 + c2, 1.0]];
    for (r, row) in expected_d.iter().enumerate() {
        for (c, value) in row.iter().enumerate() {
            assert!((d[(r, c)] - value).abs() < 1e-12, "{d}");
        }
    }
    // Past n the joint-space inertia is the identity.
    assert_eq!(d[(3, 3)], 1.0);
    assert_eq!(d[(2, 0)], 0.0);
}

#[test]
fn chain_reads_axes_limits_and_the_flange_placement() {
    let model = planar_model();
    let joints = model.joints();
    assert_eq!(joints[0].name, "shoulder");
    assert_eq!(joints[1].axis, Vector3::y(), "the axis is normalised");
    assert_eq!(
        joints[1].limits.lower,
        f64::NEG_INFINITY,
        "continuous is unlimited"
    );
    assert_eq!(joints[1].limits.effort, 50.0);
    let flange = model.last_from_flange();
    assert!((flange.translation.vector - Vector3::new(0.0, 0.0, 1.1)).norm() < 1e-15);
    let x_of_flange = flange.rotation.matrix().column(0).into_owned();
    assert!((x_of_flange - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-15);
}

#[test]
fn fixed_joints_fold_masses_by_the_parallel_axis_theorem() {
    // `lower` split in two by a fixed joint: the chain must equal the one-link version.
    let split = PLANAR.replace(
        r#"<link name="tool"/>"#,
        r#"<link name="tool"><inertial><origin xyz="0.1 0 0" rpy="0 0 0.5"/><mass value="0.5"/>
           <inertia ixx="0.01" ixy="0.002" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>"#,
    );
    let urdf = Urdf::parse(&split, "split.urdf").unwrap();
    let chain = urdf.chain("lower").unwrap();
    let folded = urdf.chain("tool").unwrap();
    // To `lower`, the tool is payload past the flange; to `tool`, it is part of the last link.
    assert_eq!(chain.payload.mass, 0.5);
    assert_eq!(folded.payload.mass, 0.0);
    let a = Model::from_chain(chain, crate::GRAVITY).unwrap();
    let b = Model::from_chain(folded, crate::GRAVITY).unwrap();
    let (body_a, body_b) = (a.effective_body(1), b.effective_body(1));
    assert!((body_a.mass - 1.5).abs() < 1e-15);
    assert!((body_a.com - body_b.com).norm() < 1e-15);
    assert!((body_a.inertia_com - body_b.inertia_com).abs().max() < 1e-15);
}

#[test]
fn movable_joints_off_the_chain_are_held_at_zero_with_their_mass() {
    let with_finger = PLANAR.replace(
        "</robot>",
        r#"<link name="finger"><inertial><origin xyz="0 0 0"/><mass value="0.25"/>
             <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
           <joint name="finger_joint" type="prismatic"><parent link="upper"/><child link="finger"/>
             <origin xyz="0.2 0 0.5"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="10" velocity="0.2"/></joint>
           </robot>"#,
    );
    let urdf = Urdf::parse(&with_finger, "finger.urdf").unwrap();
    let chain = urdf.chain("tool").unwrap();
    let upper = &chain.joints[0].body;
    assert_eq!(upper.mass, 1.25);
    let expected_com = (Vector3::new(0.0, 0.0, 1.0) + Vector3::new(0.2, 0.0, 0.5) * 0.25) / 1.25;
    assert!((upper.com - expected_com).norm() < 1e-15, "{}", upper.com);
}

#[test]
fn fixed_pose_composes_fixed_joints_and_refuses_movable_ones() {
    let urdf = Urdf::parse(PLANAR, "planar.urdf").unwrap();
    let pose = urdf.fixed_pose("lower", "tool").unwrap();
    assert!((pose.translation.vector.z - 1.1).abs() < 1e-15);
    let err = urdf.fixed_pose("upper", "tool").unwrap_err();
    assert!(err.message.contains("`elbow`"), "{err}");
    assert_eq!(err.line, 17);
}

fn error_of(text: &str, tip: &str) -> UrdfError {
    match Urdf::parse(text, "bad.urdf") {
        Err(e) => e,
        Ok(urdf) => urdf.chain(tip).unwrap_err(),
    }
}

#[test]
fn a_prismatic_joint_in_the_chain_is_named_with_its_line() {
    let text = PLANAR.replace(
        r#"name="elbow" type="continuous""#,
        r#"name="elbow" type="prismatic""#,
    );
    let err = error_of(&text, "tool");
    assert_eq!((err.line, err.element.as_str()), (17, "joint"));
    assert!(
        err.message.contains("`elbow`") && err.message.contains("prismatic"),
        "{err}"
    );
    assert!(err.to_string().starts_with("bad.urdf:17:"), "{err}");
}

#[test]
fn a_tip_that_is_not_a_link_lists_the_links() {
    let err = error_of(PLANAR, "hand");
    assert!(
        err.message.contains("`hand`") && err.message.contains("base, upper"),
        "{err}"
    );
}

#[test]
fn a_link_with_two_parents_is_a_loop() {
    let text = PLANAR.replace(
        "</robot>",
        r#"<joint name="closing" type="fixed"><parent link="base"/><child link="lower"/></joint></robot>"#,
    );
    let err = error_of(&text, "tool");
    assert!(
        err.message.contains("loop") && err.message.contains("`closing`"),
        "{err}"
    );
}

#[test]
fn missing_or_zero_limits_are_refused() {
    let no_limit = PLANAR.replace(
        r#"<limit lower="-3" upper="3" effort="100" velocity="2"/>"#,
        "",
    );
    let err = error_of(&no_limit, "tool");
    assert!(err.message.contains("no <limit>"), "{err}");
    let zero = PLANAR.replace(
        r#"<limit lower="-3" upper="3" effort="100" velocity="2"/>"#,
        r#"<limit effort="100" velocity="2"/>"#,
    );
    let err = error_of(&zero, "tool");
    assert_eq!(err.element, "limit");
    assert!(err.message.contains("lower < upper"), "{err}");
    let no_effort = PLANAR.replace(r#"effort="50" "#, "");
    let err = error_of(&no_effort, "tool");
    assert!(err.message.contains("effort = 0"), "{err}");
}

#[test]
fn malformed_values_name_the_attribute() {
    let text = PLANAR.replace(r#"<axis xyz="0 2 0"/>"#, r#"<axis xyz="0 two 0"/>"#);
    let err = error_of(&text, "tool");
    assert_eq!(err.element, "axis");
    assert!(err.message.contains("`xyz`"), "{err}");
    let text = PLANAR.replace(r#"<axis xyz="0 2 0"/>"#, r#"<axis xyz="0 0 0"/>"#);
    assert!(error_of(&text, "tool").message.contains("zero axis"));
    let err = error_of("<robot><link name='a'>", "a");
    assert_eq!(err.element, "xml");
    let text = PLANAR.replace(r#"type="fixed""#, r#"type="welded""#);
    assert!(error_of(&text, "tool").message.contains("unknown type"));
}

#[test]
fn a_chain_without_movable_joints_is_refused() {
    let err = error_of(PLANAR, "base");
    assert!(
        err.message.contains("no revolute or continuous joint"),
        "{err}"
    );
}

#[test]
fn a_mimic_joint_on_the_chain_is_refused() {
    let text = PLANAR.replace(
        r#"<limit effort="50" velocity="3"/>"#,
        r#"<limit effort="50" velocity="3"/><mimic joint="shoulder"/>"#,
    );
    assert!(error_of(&text, "tool").message.contains("mimics"));
}

#[test]
fn leaf_links_are_the_tip_candidates() {
    let urdf = Urdf::parse(PLANAR, "planar.urdf").unwrap();
    assert_eq!(urdf.leaf_links(), vec!["tool"]);
    assert_eq!(urdf.root_link(), "base");
    let _ = FRAC_PI_2;
}
