//! MuJoCo as the arm's plant (issue 10, `mujoco` feature): the arm of [`super::arm_mjcf`],
//! joint torques applied as `qfrc_applied`, one `mj_step` per plant step; the contact, the
//! F/T sensor's wrench and the joint state are MuJoCo's.

use mujoco_rs::prelude::*;
use nalgebra::{IsometryMatrix3, UnitQuaternion, Vector3, Vector6};
use visforce_model::{tip_jacobian, Data, JointVector, Model};

use super::bodies::{mujoco_bodies, physical_inertia};
use super::mjcf::{arm_mjcf, BumpGeom, ContactSpec, MjcfOptions, SurfaceGeom};
use crate::contact::{ContactState, KelvinVoigt};
use crate::plant::{JointState, Plant, DIVERGED_JOINT_RATE};
use crate::surface::{Surface, SurfaceShape};

/// The contact impedance `d` visforce uses: MuJoCo's regulariser then adds an apparent normal
/// mass of only ≈ 0.07 kg on the UR5 (0.82 kg at d = 0.1), measured by `mujoco_agreement`.
pub const CONTACT_IMPEDANCE: f64 = 0.01;

/// Radius of the stylus tip's sphere, m.
pub const TIP_RADIUS_M: f64 = 1e-3;

/// Every link past the first a physical inertia, unless MuJoCo is to get the nearest physical
/// ones: MuJoCo's own message is cut short, so this one says which link and why.
fn check_inertia(model: &Model, options: &MjcfOptions) -> Result<(), String> {
    if options.nearest_physical_inertia {
        return Ok(());
    }
    for i in 1..model.dof() {
        if physical_inertia(model.effective_body(i)).is_some() {
            let e = model.effective_body(i).inertia_com.symmetric_eigenvalues();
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

/// The surface MuJoCo's geom stands for, and where the run has moved it.
struct Touched {
    /// SPEC's surface as the geom was built.
    built: SurfaceShape,
    /// The mapping from SPEC's `k`, `b` to MuJoCo's `k_mj`, `b_mj`.
    scale: f64,
    /// The law the contact now follows.
    law: KelvinVoigt,
    /// The tip radius, when the geom is a plane kept tangent under the tip.
    tangent: Option<f64>,
    /// The friction coefficient μ of the contact.
    friction: f64,
}

/// The MuJoCo plant: the simulation, and visforce's model of the same arm for the tip.
pub struct MujocoPlant {
    data: MjData<Box<MjModel>>,
    timestep: f64,
    model: Model,
    kinematics: Data,
    qdd: JointVector,
    contact: ContactState,
    touched: Option<Touched>,
    /// MuJoCo's id of the tip sphere (`-1` without contact).
    tip_geom: i32,
    notes: Vec<String>,
}

impl MujocoPlant {
    /// The arm of `model` at rest at `q`, integrated by MuJoCo as `options` say. The plant's
    /// step must be called with `dt` equal to `options.timestep`.
    pub fn new(model: Model, q: JointVector, options: &MjcfOptions) -> Result<Self, String> {
        check_inertia(&model, options)?;
        let xml = arm_mjcf(&model, options);
        let mj =
            MjModel::from_xml_string(&xml).map_err(|e| format!("MuJoCo refused the arm: {e}"))?;
        let mut data = MjData::new(Box::new(mj));
        let n = model.dof();
        data.qpos_mut()[..n].copy_from_slice(&q.as_slice()[..n]);
        data.forward();
        let (_, notes) = mujoco_bodies(&model, options.nearest_physical_inertia);
        let tip_geom = data
            .model()
            .name_to_id(MjtObjBase::mjOBJ_GEOM, "tip")
            .map_or(-1, |id| id as i32);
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
            touched: None,
            tip_geom,
            notes,
        })
    }

    /// As [`Self::new`], the stylus tip (a sphere of `tip_radius`) against `surface` (a bump as
    /// `bump` says), with
    /// SPEC §1's Kelvin–Voigt `law` mapped onto MuJoCo's soft contact at the flat impedance
    /// `d`.
    ///
    /// The mapping: at rest under a load, MuJoCo's constraint force is `a_ref / R` with the
    /// regulariser `R = (1 − d)/d · Â` and `Â` the body's mean translational inverse inertia at
    /// `qpos0` (`body_invweight0`), so a penetration `δ` holds `k_mj δ / ((1 − d) Â)`
    /// (measured: exact on a slider, 1e5/2e5/1e6 N/m at d = 0.9/0.95/0.99 for k_mj = 5000,
    /// m = 2 kg). So `k_mj = k (1 − d) Â`, and likewise `b_mj = b (1 − d) Â` (the UR5's contact
    /// force regresses on δ, δ̇, δ̈ as exactly SPEC's k and b). `R` also adds an apparent normal
    /// mass `1/R`: 0.068 kg on the UR5 at [`CONTACT_IMPEDANCE`].
    #[allow(clippy::too_many_arguments)]
    pub fn touching(
        model: Model,
        q: JointVector,
        options: &MjcfOptions,
        surface: &SurfaceShape,
        bump: BumpGeom,
        law: &KelvinVoigt,
        impedance: f64,
        tip_radius: f64,
    ) -> Result<Self, String> {
        // The scale needs MuJoCo's Â of the body the tip is on, the tool (welded to the last
        // link: body `dof + 1` after the world and the links).
        let free = Self::new(model.clone(), q, options)?;
        let a_hat = free.data.model().body_invweight0()[model.dof() + 1][0];
        let scale = (1.0 - impedance) * a_hat;
        let with_contact = MjcfOptions {
            contact: Some(ContactSpec {
                tip_radius,
                surface: SurfaceGeom::of(surface, tip_radius, bump),
                k_mj: law.stiffness * scale,
                b_mj: law.damping * scale,
                impedance,
                friction: law.friction,
            }),
            ..options.clone()
        };
        let mut plant = Self::new(model, q, &with_contact)?;
        plant.touched = Some(Touched {
            built: *surface,
            scale,
            law: *law,
            tangent: matches!(
                (surface, bump),
                (SurfaceShape::Bump(_), BumpGeom::TangentPlane)
            )
            .then_some(tip_radius),
            friction: law.friction,
        });
        plant.follow(surface, law);
        plant.data.forward();
        Ok(plant)
    }

    /// How many contacts MuJoCo found in the last step (a sphere on a height field may touch
    /// several prisms at once).
    pub fn contact_count(&self) -> usize {
        self.data.contact().len()
    }

    /// Moves the surface geom to where the run has moved `surface` (a rigid translation of the
    /// one it was built with: `surface.drop_m`) and its contact to `law`'s stiffness and
    /// damping (`faults.stiffness_*`), through MuJoCo's contact override.
    fn follow(&mut self, surface: &SurfaceShape, law: &KelvinVoigt) {
        let Some(touched) = &mut self.touched else {
            return;
        };
        if let Some(r) = touched.tangent {
            let q = Self::vector(self.data.qpos());
            visforce_model::forward_kinematics(&self.model, &mut self.kinematics, &q);
            let (point, normal) =
                tangent_at(surface, &self.kinematics.base_from_tip.translation.vector);
            let p = point - normal * r;
            let turn = UnitQuaternion::rotation_between(&Vector3::z(), &normal)
                .unwrap_or_else(UnitQuaternion::identity);
            self.data.mocap_pos_mut()[0] = [p.x, p.y, p.z];
            self.data.mocap_quat_mut()[0] = [turn.w, turn.i, turn.j, turn.k];
        } else if *surface != touched.built {
            let d = translation(&touched.built, surface);
            self.data.mocap_pos_mut()[0] = [d.x, d.y, d.z];
        }
        if law.stiffness != touched.law.stiffness || law.damping != touched.law.damping {
            touched.law = *law;
            let (k, b) = (law.stiffness * touched.scale, law.damping * touched.scale);
            let solimp = self.data.model().geom_solimp()[0];
            let opt = self.data.model_opt_mut();
            opt.enableflags |= MjtEnableBit::mjENBL_OVERRIDE as i32;
            opt.o_solref = [-k, -b];
            opt.o_solimp = solimp;
            opt.o_margin = 0.0;
            // The override replaces the pair's friction too: keep it.
            let mu = touched.friction;
            opt.o_friction = [mu, mu, 0.005, 0.0001, 0.0001];
        }
    }

    /// The contact of the last step, from MuJoCo's: the deepest contact's normal (turned to
    /// point from the surface to the tip: MuJoCo's points from its first geom to its second),
    /// its penetration, and the sum of every contact's normal force on the tip (a sphere on a
    /// height field touches several prisms at once).
    fn read_contact(&mut self) {
        let mut deepest: Option<(f64, Vector3<f64>)> = None;
        let mut force = Vector3::zeros();
        for (i, c) in self.data.contact().iter().enumerate() {
            let sign = if c.geom[0] == self.tip_geom {
                -1.0
            } else {
                1.0
            };
            let normal = Vector3::new(c.frame[0], c.frame[1], c.frame[2]) * sign;
            let f = self.data.contact_force(i);
            // The friction's part along the contact frame's two tangents (zero at condim 1).
            let t1 = Vector3::new(c.frame[3], c.frame[4], c.frame[5]) * sign;
            let t2 = Vector3::new(c.frame[6], c.frame[7], c.frame[8]) * sign;
            force += normal * f[0] + t1 * f[1] + t2 * f[2];
            if deepest.is_none_or(|(dist, _)| c.dist < dist) {
                deepest = Some((c.dist, normal));
            }
        }
        self.contact = match deepest {
            Some((dist, normal)) => ContactState {
                force,
                normal_force: force.dot(&normal),
                penetration: -dist,
                normal,
            },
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

/// The plane SPEC §1's law sees at `tip`: through the tip's projection along the surface
/// normal there, with that normal; the tip's distance to it is the surface's signed distance,
/// so a sphere on it, moved in by its radius, penetrates as SPEC's point contact does.
fn tangent_at(surface: &SurfaceShape, tip: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    (surface.project(tip), surface.normal(tip))
}

/// How far `now` is moved from `built` (both the same surface up to a translation).
fn translation(built: &SurfaceShape, now: &SurfaceShape) -> Vector3<f64> {
    match (built, now) {
        (SurfaceShape::Plane(a), SurfaceShape::Plane(b)) => b.point - a.point,
        (SurfaceShape::Cylinder(a), SurfaceShape::Cylinder(b)) => b.axis_point - a.axis_point,
        (SurfaceShape::Bump(a), SurfaceShape::Bump(b)) => Vector3::new(
            b.center_xy[0] - a.center_xy[0],
            b.center_xy[1] - a.center_xy[1],
            b.base - a.base,
        ),
        _ => Vector3::zeros(),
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

    /// One `mj_step` with `tau` as the applied joint forces, the surface geom where `surface`
    /// is and its contact following `law`.
    fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64) {
        debug_assert!(
            (dt - self.timestep).abs() < 1e-12,
            "dt {dt} vs timestep {}",
            self.timestep
        );
        self.follow(surface, law);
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

    /// MuJoCo's `force` and `torque` sensors at the flange (of the last step's start state),
    /// negated: MuJoCo reports the force the flange exerts on the tool, SPEC §1 the tool's on
    /// the sensor.
    fn ft_wrench(&self) -> Option<Vector6<f64>> {
        let s = self.data.sensordata();
        Some(-Vector6::from_column_slice(&s[..6]))
    }

    /// What MuJoCo's arm differs in from the model (a non-physical inertia made physical).
    fn notes(&self) -> Vec<String> {
        self.notes.clone()
    }

    /// As the built-in plant's, and first whether MuJoCo has found a bad position, velocity or
    /// acceleration: it then resets its state to `qpos0` (finite, and wrong) with only a
    /// warning, which must not pass for a sane state.
    fn divergence(&self) -> Option<String> {
        let warnings = self.data.warning();
        for (kind, what) in [
            (MjtWarning::mjWARN_BADQPOS, "position"),
            (MjtWarning::mjWARN_BADQVEL, "velocity"),
            (MjtWarning::mjWARN_BADQACC, "acceleration"),
        ] {
            let w = &warnings[kind as usize];
            if w.number > 0 {
                return Some(format!(
                    "MuJoCo found a bad {what} (NaN or beyond 1e10) at joint {} and reset its state",
                    w.lastinfo + 1
                ));
            }
        }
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
