//! MuJoCo as the arm's plant (issue 10, `mujoco` feature): the arm of [`super::arm_mjcf`],
//! joint torques applied as `qfrc_applied`, one `mj_step` per plant step.
//!
//! Contact so far with a plane only ([`MujocoPlant::on_plane`]), and `sim.engine` does not
//! select it yet.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{IsometryMatrix3, Vector3};
use visforce_model::{tip_jacobian, Data, JointVector, Model};

use super::mjcf::{arm_mjcf, ContactSpec, MjcfOptions};
use crate::contact::{ContactState, KelvinVoigt};
use crate::plant::{JointState, Plant, DIVERGED_JOINT_RATE};
use crate::surface::SurfaceShape;

/// The contact impedance `d` visforce uses: MuJoCo's regulariser then adds an apparent normal
/// mass of only ≈ 0.07 kg on the UR5 (0.82 kg at d = 0.1), measured by `mujoco_agreement`.
pub const CONTACT_IMPEDANCE: f64 = 0.01;

/// Radius of the stylus tip's sphere, m.
pub const TIP_RADIUS_M: f64 = 1e-3;

/// Every link past the first a physical inertia, unless MuJoCo is to balance them: MuJoCo's
/// own message is cut short, so this one says which link and why.
fn check_inertia(model: &Model, options: &MjcfOptions) -> Result<(), String> {
    if options.balance_inertia {
        return Ok(());
    }
    for i in 1..model.dof() {
        let e = model.effective_body(i).inertia_com.symmetric_eigenvalues();
        if e.sum() < 2.0 * e.max() - 1e-12 {
            return Err(format!(
                "link {}'s principal inertias ({:.4}, {:.4}, {:.4}) kg·m² break the triangle inequality (no mass distribution has them), which MuJoCo refuses",
                i + 1,
                e[0],
                e[1],
                e[2]
            ));
        }
    }
    Ok(())
}

/// The MuJoCo plant: the simulation, and visforce's model of the same arm for the tip.
pub struct MujocoPlant {
    data: MjData<Arc<MjModel>>,
    timestep: f64,
    model: Model,
    kinematics: Data,
    qdd: JointVector,
    contact: ContactState,
}

impl MujocoPlant {
    /// The arm of `model` at rest at `q`, integrated by MuJoCo as `options` say. The plant's
    /// step must be called with `dt` equal to `options.timestep`.
    pub fn new(model: Model, q: JointVector, options: &MjcfOptions) -> Result<Self, String> {
        check_inertia(&model, options)?;
        let xml = arm_mjcf(&model, options);
        let mj =
            MjModel::from_xml_string(&xml).map_err(|e| format!("MuJoCo refused the arm: {e}"))?;
        let mut data = MjData::new(Arc::new(mj));
        let n = model.dof();
        data.qpos_mut()[..n].copy_from_slice(&q.as_slice()[..n]);
        data.forward();
        Ok(Self {
            data,
            timestep: options.timestep,
            kinematics: Data::new(&model),
            model,
            qdd: JointVector::zeros(),
            contact: ContactState {
                force: Vector3::zeros(),
                normal_force: 0.0,
                penetration: -1.0,
                normal: Vector3::z(),
            },
        })
    }

    /// As [`Self::new`], the stylus tip (a sphere of `tip_radius`) against the plane through
    /// `point` with outward unit `normal`, with SPEC §1's Kelvin–Voigt `law` mapped onto
    /// MuJoCo's soft contact at the flat impedance `d`.
    ///
    /// The mapping: at rest under a load, MuJoCo's constraint force is `a_ref / R` with the
    /// regulariser `R = (1 − d)/d · Â` and `Â` the body's mean translational inverse inertia at
    /// `qpos0` (`body_invweight0`), so a penetration `δ` holds `k_mj δ / ((1 − d) Â)`
    /// (measured: exact on a slider, 1e5/2e5/1e6 N/m at d = 0.9/0.95/0.99 for k_mj = 5000,
    /// m = 2 kg). So `k_mj = k (1 − d) Â`, and likewise `b_mj = b (1 − d) Â` (the UR5's contact
    /// force regresses on δ, δ̇, δ̈ as exactly SPEC's k and b). `R` also adds an apparent normal
    /// mass `1/R`: 0.068 kg on the UR5 at [`CONTACT_IMPEDANCE`].
    #[allow(clippy::too_many_arguments)]
    pub fn on_plane(
        model: Model,
        q: JointVector,
        options: &MjcfOptions,
        point: Vector3<f64>,
        normal: Vector3<f64>,
        law: &KelvinVoigt,
        impedance: f64,
        tip_radius: f64,
    ) -> Result<Self, String> {
        check_inertia(&model, options)?;
        let arm = MjModel::from_xml_string(&arm_mjcf(&model, options))
            .map_err(|e| format!("MuJoCo refused the arm: {e}"))?;
        let a_hat = arm.body_invweight0()[model.dof()][0];
        let scale = (1.0 - impedance) * a_hat;
        let tip_in_last = (model.last_from_flange() * model.flange_from_tip())
            .translation
            .vector;
        let with_contact = MjcfOptions {
            contact: Some(ContactSpec {
                tip_in_last,
                tip_radius,
                plane_point: point,
                plane_normal: normal.normalize(),
                k_mj: law.stiffness * scale,
                b_mj: law.damping * scale,
                impedance,
            }),
            ..*options
        };
        Self::new(model, q, &with_contact)
    }

    /// The contact of the last step, from MuJoCo's: the deepest contact's normal force
    /// (`mj_contactForce`), its normal (from the surface to the tip) and penetration.
    fn read_contact(&mut self) {
        let deepest = self
            .data
            .contact()
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.dist.total_cmp(&b.1.dist));
        self.contact = match deepest {
            Some((i, c)) => {
                let normal = Vector3::new(c.frame[0], c.frame[1], c.frame[2]);
                let f = self.data.contact_force(i)[0];
                ContactState {
                    force: normal * f,
                    normal_force: f,
                    penetration: -c.dist,
                    normal,
                }
            }
            None => ContactState {
                force: Vector3::zeros(),
                normal_force: 0.0,
                penetration: -1.0,
                normal: self.contact.normal,
            },
        };
    }

    fn vector(values: &[f64]) -> JointVector {
        let mut v = JointVector::zeros();
        v.as_mut_slice()[..values.len()].copy_from_slice(values);
        v
    }
}

impl Plant for MujocoPlant {
    fn state(&self) -> JointState {
        JointState {
            q: Self::vector(self.data.qpos()),
            qd: Self::vector(self.data.qvel()),
            qdd: self.qdd,
        }
    }

    fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
        let JointState { q, qd, .. } = self.state();
        let j = *tip_jacobian(&self.model, &mut self.kinematics, &q);
        (self.kinematics.base_from_tip, j.fixed_rows::<3>(0) * qd)
    }

    /// One `mj_step` with `tau` as the applied joint forces (the surface is the one the plant
    /// was built with: `surface` and `law` are not read).
    fn step(&mut self, tau: &JointVector, _surface: &SurfaceShape, _law: &KelvinVoigt, dt: f64) {
        debug_assert!(
            (dt - self.timestep).abs() < 1e-12,
            "dt {dt} vs timestep {}",
            self.timestep
        );
        let n = self.model.dof();
        self.data.qfrc_applied_mut()[..n].copy_from_slice(&tau.as_slice()[..n]);
        self.data.step();
        self.qdd = Self::vector(self.data.qacc());
        self.read_contact();
    }

    fn contact(&self) -> &ContactState {
        &self.contact
    }

    /// MuJoCo's own contact (of the last step's start state), whatever SPEC's law would say.
    fn contact_at(
        &self,
        _surface: &SurfaceShape,
        _law: &KelvinVoigt,
        _tip: &Vector3<f64>,
        _v: &Vector3<f64>,
    ) -> ContactState {
        self.contact
    }

    fn divergence(&self) -> Option<String> {
        let JointState { q, qd, .. } = self.state();
        for (name, values) in [("q", &q), ("qd", &qd)] {
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return Some(format!("joint {} {name} is {}", i + 1, values[i]));
            }
        }
        qd.iter()
            .position(|v| v.abs() > DIVERGED_JOINT_RATE)
            .map(|i| {
                format!(
                    "joint {} rate {:.4e} rad/s exceeds {DIVERGED_JOINT_RATE} rad/s",
                    i + 1,
                    qd[i]
                )
            })
    }

    fn poison(&mut self) {
        self.data.qvel_mut()[0] = f64::NAN;
    }
}
