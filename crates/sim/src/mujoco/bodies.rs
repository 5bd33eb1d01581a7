//! The links' bodies as MuJoCo gets them (issue 10): MuJoCo refuses a moving body without mass
//! or with an inertia no mass distribution has, which SPEC §8's PUMA has (link 1 massless,
//! link 3's principal moments breaking the triangle inequality).

use nalgebra::{Matrix3, Vector3};
use visforce_model::{Model, RigidBody};

/// A body's inertia made physical with the least change (Frobenius): its principal moments
/// `e₁ ≤ e₂ ≤ e₃` projected onto `e₁ + e₂ ≥ e₃` (each moved by a third of the deficit), the
/// axes kept. `None` when it already is physical.
pub fn physical_inertia(body: &RigidBody) -> Option<RigidBody> {
    let eigen = body.inertia_com.symmetric_eigen();
    let e = eigen.eigenvalues;
    let (big, _) = e.argmax();
    let deficit = 2.0 * e[big] - e.sum();
    if deficit <= 0.0 {
        return None;
    }
    let step = deficit / 3.0;
    let moved = Vector3::from_fn(|i, _| if i == big { e[i] - step } else { e[i] + step });
    let v = eigen.eigenvectors;
    Some(RigidBody {
        inertia_com: v * Matrix3::from_diagonal(&moved) * v.transpose(),
        ..*body
    })
}

/// The links' bodies as MuJoCo gets them (the tool not merged, the first link made a body
/// MuJoCo takes, with `nearest_physical_inertia` each link's inertia made physical), with a
/// sentence for each link whose inertia was made physical.
pub fn mujoco_bodies(
    model: &Model,
    nearest_physical_inertia: bool,
) -> (Vec<RigidBody>, Vec<String>) {
    let bare = model.clone().without_tool();
    let mut changes = Vec::new();
    let bodies = (0..model.dof())
        .map(|i| {
            let body = if i == 0 {
                first_link_body(bare.effective_body(0), &model.joints()[0].axis.normalize())
            } else {
                *bare.effective_body(i)
            };
            match physical_inertia(&body).filter(|_| nearest_physical_inertia) {
                Some(made) => {
                    let (from, to) = (principal(&body), principal(&made));
                    changes.push(format!(
                        "link {}'s principal inertias ({:.4}, {:.4}, {:.4}) kg·m² break the triangle inequality; MuJoCo gets the nearest physical ones ({:.4}, {:.4}, {:.4})",
                        i + 1, from[0], from[1], from[2], to[0], to[1], to[2]
                    ));
                    made
                }
                None => body,
            }
        })
        .collect();
    (bodies, changes)
}

/// Principal moments, ascending.
fn principal(body: &RigidBody) -> [f64; 3] {
    let mut e: [f64; 3] = body.inertia_com.symmetric_eigenvalues().into();
    e.sort_by(f64::total_cmp);
    e
}

/// A body's `<inertial>` element.
pub(super) fn inertial(body: &RigidBody) -> String {
    format!(
        "<inertial pos=\"{} {} {}\" mass=\"{}\" fullinertia=\"{}\"/>",
        body.com.x,
        body.com.y,
        body.com.z,
        body.mass,
        full_inertia(&body.inertia_com)
    )
}

/// The first link as MuJoCo takes it. It only ever turns about its joint's axis, so only its
/// inertia about that axis (and its mass moment off it) acts; but MuJoCo refuses a moving body
/// whose mass is zero or whose inertia is not a physical one (positive, with the triangle
/// inequality), as the PUMA's link 1 of SPEC §8 is (no mass; inertia about one axis only).
/// Adding a 1 kg point mass on the axis and `1 kg·m² (I − a aᵀ)` changes neither.
fn first_link_body(body: &RigidBody, axis: &Vector3<f64>) -> RigidBody {
    let on_axis = RigidBody::point_mass(1.0, Vector3::zeros());
    let mut made = body.combined(&on_axis);
    made.inertia_com += Matrix3::identity() - axis * axis.transpose();
    made
}

/// MJCF's `fullinertia`: `Ixx Iyy Izz Ixy Ixz Iyz` about the centre of mass.
fn full_inertia(i: &Matrix3<f64>) -> String {
    format!(
        "{} {} {} {} {} {}",
        i[(0, 0)],
        i[(1, 1)],
        i[(2, 2)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 2)]
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use visforce_model::puma560;

    #[test]
    fn the_nearest_physical_inertia_meets_the_triangle_inequality_with_the_least_change() {
        // SPEC §8's PUMA link 3: (0.066, 0.0125, 0.086) kg·m², each moved by 0.0025.
        let body = RigidBody::new(17.4, Vector3::zeros(), Vector3::new(0.066, 0.0125, 0.086));
        let made = physical_inertia(&body).expect("not physical");
        let e = made.inertia_com.symmetric_eigenvalues();
        let mut e: Vec<f64> = e.iter().copied().collect();
        e.sort_by(f64::total_cmp);
        for (got, want) in e.iter().zip([0.015, 0.0685, 0.0835]) {
            assert!((got - want).abs() < 1e-12, "{e:?}");
        }
        // The axes are kept: still diagonal.
        assert!(made.inertia_com[(0, 1)].abs() < 1e-12);
        assert_eq!(made.mass, body.mass);
        // Made physical, it stays as it is.
        let fixed_again = physical_inertia(&made);
        assert!(
            fixed_again.is_none()
                || (fixed_again.unwrap().inertia_com - made.inertia_com).norm() < 1e-12
        );
        // A physical one is left alone.
        let fine = RigidBody::new(1.0, Vector3::zeros(), Vector3::new(0.01, 0.02, 0.025));
        assert!(physical_inertia(&fine).is_none());
        // The PUMA's link 3 is the only change, and says so.
        let (_, changes) = mujoco_bodies(&puma560(), true);
        assert_eq!(changes.len(), 1, "{changes:?}");
        assert!(
            changes[0].starts_with("link 3's principal inertias (0.0125, 0.0660, 0.0860)"),
            "{}",
            changes[0]
        );
        assert!(
            changes[0].ends_with("(0.0150, 0.0685, 0.0835)"),
            "{}",
            changes[0]
        );
        let (_, none) = mujoco_bodies(&puma560(), false);
        assert!(none.is_empty());
    }
}
