//! Typed errors name the offending joint, value and limits; invalid parameters are refused.

use nalgebra::{Matrix3, Vector3};
use visforce_model::{puma560, puma560_links, JointVector, Model, ModelError, RigidBody, Tool};

#[test]
fn joint_limit_error_names_joint_value_and_limits() {
    let model = puma560();
    let q = JointVector::from_column_slice(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]); // joint 3 max is 45°
    let err = model.check_joint_limits(&q).unwrap_err();
    match err {
        ModelError::JointOutOfLimit {
            joint,
            value,
            min,
            max,
        } => {
            assert_eq!(joint, 3);
            assert_eq!(value, 1.0);
            assert!((min - (-225f64).to_radians()).abs() < 1e-15);
            assert!((max - 45f64.to_radians()).abs() < 1e-15);
        }
        other => panic!("unexpected {other:?}"),
    }
    assert!(err.to_string().contains("joint 3"));
    assert!(model.check_joint_limits(&JointVector::zeros()).is_ok());
}

#[test]
fn non_finite_joint_value_is_rejected_with_its_index() {
    let q = JointVector::from_column_slice(&[0.0, 0.0, 0.0, 0.0, f64::NAN, 0.0, 0.0]);
    let err = puma560().check_joint_limits(&q).unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::NonFinite {
                signal: "q",
                index: 4,
                ..
            }
        ),
        "{err:?}"
    );
}

#[test]
fn negative_mass_is_rejected() {
    let mut links = puma560_links();
    links[2].body.mass = -1.0;
    let err = Model::from_dh(links, visforce_model::GRAVITY).unwrap_err();
    assert!(
        matches!(
            err,
            ModelError::InvalidParameter {
                ref body,
                field: "mass",
                ..
            } if body == "link 3"
        ),
        "{err:?}"
    );
}

#[test]
fn non_positive_semidefinite_inertia_is_rejected() {
    let mut links = puma560_links();
    links[1].body.inertia_com = Matrix3::from_diagonal(&Vector3::new(0.1, -0.2, 0.1));
    assert!(matches!(
        Model::from_dh(links, visforce_model::GRAVITY),
        Err(ModelError::InvalidParameter {
            field: "inertia",
            ..
        })
    ));
}

#[test]
fn inverted_limits_are_rejected() {
    let mut links = puma560_links();
    links[4].q_min = 1.0;
    links[4].q_max = -1.0;
    assert!(Model::from_dh(links, visforce_model::GRAVITY).is_err());
}

#[test]
fn tool_with_nan_tip_is_rejected() {
    let tool = Tool::new(
        RigidBody::point_mass(0.2, Vector3::zeros()),
        Vector3::new(0.0, f64::NAN, 0.1),
    );
    assert!(matches!(
        puma560().with_tool(tool),
        Err(ModelError::InvalidParameter {
            ref body,
            field: "tip",
            ..
        }) if body == "tool"
    ));
}
