//! MuJoCo as the arm's plant (issue 10, `mujoco` feature): the arm of [`super::arm_mjcf`],
//! joint torques applied as `qfrc_applied`, one `mj_step` per plant step.
//!
//! So far free space only: the surface and MuJoCo's contact come next (the plant reports no
//! contact), and `sim.engine` does not select it yet.

use std::sync::Arc;

use mujoco_rs::prelude::*;
use nalgebra::{IsometryMatrix3, Vector3};
use visforce_model::{tip_jacobian, Data, JointVector, Model};

use super::mjcf::{arm_mjcf, MjcfOptions};
use crate::contact::{ContactState, KelvinVoigt};
use crate::plant::{JointState, Plant, DIVERGED_JOINT_RATE};
use crate::surface::SurfaceShape;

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

    /// One `mj_step` with `tau` as the applied joint forces (free space: `surface` and `law`
    /// are not used yet).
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
    }

    fn contact(&self) -> &ContactState {
        &self.contact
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
