//! The plant of `sim.engine`: the built-in rigid-body plant or MuJoCo (issue 10). Keys MuJoCo
//! cannot honour yet are refused before the run, naming the key and the engine.

use nalgebra::{IsometryMatrix3, Vector3, Vector6};
use visforce_model::{JointVector, Model};

use crate::contact::{ContactState, KelvinVoigt};
use crate::plant::{JointState, Plant, PointMotion, RigidBodyPlant};
use crate::scenario::{Engine, Scenario};
use crate::surface::SurfaceShape;
use crate::SimError;

/// The plant a scenario's `sim.engine` names.
// The built-in plant stays inline (it is the default, stepped 2000 times a simulated second);
// only a MuJoCo build has the small boxed variant the lint compares it with.
#[allow(clippy::large_enum_variant)]
pub enum EnginePlant {
    /// visforce's own.
    Builtin(RigidBodyPlant),
    /// MuJoCo's.
    #[cfg(feature = "mujoco")]
    Mujoco(Box<crate::mujoco::MujocoPlant>),
}

/// Why a build without the `mujoco` feature refuses `sim.engine = "mujoco"`.
const NO_MUJOCO: &str =
    "this build has no MuJoCo: build with `--features mujoco` after `scripts/setup-mujoco.sh` (README: MuJoCo)";

/// Whether this build and `scenario` can run on its engine: `sim.engine = "mujoco"` needs the
/// `mujoco` feature.
pub fn check_engine(scenario: &Scenario) -> Result<(), SimError> {
    if scenario.sim.engine == Engine::Builtin {
        return Ok(());
    }
    let refuse = |key: &'static str, value: String, reason: &'static str| {
        Err(SimError::Unsupported { key, value, reason })
    };
    if !cfg!(feature = "mujoco") {
        return refuse("sim.engine", "\"mujoco\"".into(), NO_MUJOCO);
    }
    Ok(())
}

/// The plant of `scenario`'s engine for the arm `model` at rest at `q` (after
/// [`check_engine`]).
pub fn engine_plant(
    scenario: &Scenario,
    model: Model,
    q: JointVector,
) -> Result<EnginePlant, SimError> {
    match scenario.sim.engine {
        Engine::Builtin => Ok(EnginePlant::Builtin(RigidBodyPlant::new(model, q))),
        #[cfg(feature = "mujoco")]
        Engine::Mujoco => {
            use crate::mujoco::{
                BumpGeom, MjcfOptions, MujocoPlant, CONTACT_IMPEDANCE, TIP_RADIUS_M,
            };
            let options = MjcfOptions {
                timestep: 1.0 / scenario.sim.plant_rate_hz,
                nearest_physical_inertia: true,
                ..MjcfOptions::default()
            };
            MujocoPlant::touching(
                model,
                q,
                &options,
                &crate::workcell::surface_of(scenario),
                BumpGeom::TangentPlane,
                &crate::workcell::contact_law_of(scenario),
                CONTACT_IMPEDANCE,
                TIP_RADIUS_M,
            )
            .map(|p| EnginePlant::Mujoco(Box::new(p)))
            .map_err(|reason| SimError::Engine { reason })
        }
        #[cfg(not(feature = "mujoco"))]
        Engine::Mujoco => Err(SimError::Unsupported {
            key: "sim.engine",
            value: "\"mujoco\"".into(),
            reason: NO_MUJOCO,
        }),
    }
}

macro_rules! each {
    ($self:ident, $p:ident => $body:expr) => {
        match $self {
            EnginePlant::Builtin($p) => $body,
            #[cfg(feature = "mujoco")]
            EnginePlant::Mujoco($p) => $body,
        }
    };
}

impl Plant for EnginePlant {
    fn state(&self) -> JointState {
        each!(self, p => p.state())
    }
    fn tip(&mut self) -> (IsometryMatrix3<f64>, Vector3<f64>) {
        each!(self, p => p.tip())
    }
    fn step(&mut self, tau: &JointVector, surface: &SurfaceShape, law: &KelvinVoigt, dt: f64) {
        each!(self, p => p.step(tau, surface, law, dt))
    }
    fn contact(&self) -> &ContactState {
        each!(self, p => p.contact())
    }
    fn contact_at(
        &self,
        surface: &SurfaceShape,
        law: &KelvinVoigt,
        tip: &Vector3<f64>,
        v: &Vector3<f64>,
    ) -> ContactState {
        each!(self, p => p.contact_at(surface, law, tip, v))
    }
    fn ft_wrench(&self) -> Option<Vector6<f64>> {
        each!(self, p => p.ft_wrench())
    }
    fn flange_point_motion(&mut self, offset: &Vector3<f64>) -> Option<PointMotion> {
        each!(self, p => p.flange_point_motion(offset))
    }
    fn notes(&self) -> Vec<String> {
        each!(self, p => p.notes())
    }
    fn divergence(&self) -> Option<String> {
        each!(self, p => p.divergence())
    }
    fn poison(&mut self) {
        each!(self, p => p.poison())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario(sets: &[&str]) -> Scenario {
        let mut s = Scenario::builtin("flat").unwrap();
        for set in sets {
            s.set(set).unwrap();
        }
        s
    }

    #[test]
    fn the_builtin_engine_takes_every_scenario() {
        assert!(check_engine(&scenario(&["surface.kind=bump", "surface.friction=0.3"])).is_ok());
    }

    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn a_build_without_mujoco_refuses_it_naming_the_key() {
        let e = check_engine(&scenario(&["sim.engine=mujoco"])).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("sim.engine = \"mujoco\": this build has no MuJoCo"),
            "{e}"
        );
        assert!(e.is_input_error());
    }

    #[cfg(feature = "mujoco")]
    #[test]
    fn mujoco_takes_every_surface_friction_and_fault_of_the_builtin_scenarios() {
        for set in [
            "surface.friction=0.2",
            "surface.kind=cylinder",
            "surface.kind=bump",
            "surface.drop_m=0.01",
            "faults.stiffness_factor=2",
        ] {
            assert!(
                check_engine(&scenario(&["sim.engine=mujoco", set])).is_ok(),
                "{set}"
            );
        }
    }
}
