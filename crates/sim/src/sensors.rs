//! Encoders and the wrist F/T sensor (SPEC §1), with their imperfections.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::JointVector;

use crate::noise::Gaussian;

/// Joint encoders: angles quantised to `resolution` rad per count (0: ideal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Encoders {
    pub resolution: f64,
}

impl Encoders {
    /// The reading of the true angles `q`.
    pub fn read(&self, q: &JointVector) -> JointVector {
        if self.resolution > 0.0 {
            q.map(|x| (x / self.resolution).round() * self.resolution)
        } else {
            *q
        }
    }
}

/// F/T sensor imperfections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FtSensorSpec {
    /// Constant bias per axis (force N, torque N·m); signs are drawn per axis from the seed.
    pub bias_force: f64,
    pub bias_torque: f64,
    /// White-noise standard deviations.
    pub noise_force: f64,
    pub noise_torque: f64,
    /// Quantisation step of the force channels, N (torque channels: 1/20 of it, N·m).
    pub resolution_force: f64,
    /// Saturation of the force and torque channels.
    pub saturation_force: f64,
    pub saturation_torque: f64,
}

/// The tool as the sensor carries it (flange frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolInertia {
    pub mass: f64,
    pub com: Vector3<f64>,
    pub inertia_com: Matrix3<f64>,
    pub tip: Vector3<f64>,
}

/// Motion of the flange needed for the tool's inertial wrench (base frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlangeMotion {
    pub rotation: Matrix3<f64>,
    /// Classical acceleration of the tool's centre of mass, m/s².
    pub com_acceleration: Vector3<f64>,
    pub angular_velocity: Vector3<f64>,
    pub angular_acceleration: Vector3<f64>,
}

/// A wrist F/T sensor with a fixed, seeded bias and a noise stream.
#[derive(Debug, Clone)]
pub struct FtSensor {
    spec: FtSensorSpec,
    bias: Vector6<f64>,
    noise: Gaussian,
}

impl FtSensor {
    /// A sensor whose bias signs and noise come from `seed`.
    pub fn new(spec: FtSensorSpec, seed: u64) -> Self {
        let mut noise = Gaussian::new(seed, 11);
        let mut bias = Vector6::zeros();
        for i in 0..6 {
            let sign = if noise.uniform(0.0, 1.0) < 0.5 {
                -1.0
            } else {
                1.0
            };
            bias[i] = sign
                * if i < 3 {
                    spec.bias_force
                } else {
                    spec.bias_torque
                };
        }
        Self { spec, bias, noise }
    }

    /// The bias in use (for tests and reports; the controller does not see it).
    pub fn bias(&self) -> &Vector6<f64> {
        &self.bias
    }

    /// The true wrench the tool exerts on the sensor, flange frame, about the flange origin:
    /// force `Rᵀ(m g + f_c − m a)`, moment `c × Rᵀ(m g − m a) − (I α + ω × I ω) + t_tip × Rᵀf_c`
    /// (SPEC §1).
    pub fn true_wrench(
        tool: &ToolInertia,
        motion: &FlangeMotion,
        gravity: &Vector3<f64>,
        contact_force: &Vector3<f64>,
    ) -> Vector6<f64> {
        let rt = motion.rotation.transpose();
        let inertial = gravity * tool.mass - motion.com_acceleration * tool.mass;
        let f_body = rt * inertial;
        let contact = rt * contact_force;
        let force = f_body + contact;
        let w = rt * motion.angular_velocity;
        let alpha = rt * motion.angular_acceleration;
        let rotational = tool.inertia_com * alpha + w.cross(&(tool.inertia_com * w));
        let moment = tool.com.cross(&f_body) - rotational + tool.tip.cross(&contact);
        Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
    }

    /// A reading: true wrench + bias + noise, quantised and saturated.
    pub fn read(&mut self, true_wrench: &Vector6<f64>) -> Vector6<f64> {
        self.read_offset(true_wrench, &Vector6::zeros())
    }

    /// As [`Self::read`] with `offset` added to the true wrench inside the sensor (an injected
    /// drift or spike: quantised and saturated like the rest).
    pub fn read_offset(
        &mut self,
        true_wrench: &Vector6<f64>,
        offset: &Vector6<f64>,
    ) -> Vector6<f64> {
        let s = self.spec;
        let mut out = Vector6::zeros();
        for i in 0..6 {
            let (sigma, step, sat) = if i < 3 {
                (s.noise_force, s.resolution_force, s.saturation_force)
            } else {
                (
                    s.noise_torque,
                    s.resolution_force / 20.0,
                    s.saturation_torque,
                )
            };
            let mut v = true_wrench[i] + offset[i] + self.bias[i] + sigma * self.noise.sample();
            if step > 0.0 {
                v = (v / step).round() * step;
            }
            out[i] = v.clamp(-sat, sat);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tool() -> ToolInertia {
        ToolInertia {
            mass: 0.2,
            com: Vector3::new(0.0, 0.0, 0.07),
            inertia_com: Matrix3::from_diagonal(&Vector3::new(4e-4, 4e-4, 1e-5)),
            tip: Vector3::new(0.0, 0.0, 0.15),
        }
    }

    #[test]
    fn at_rest_in_free_space_the_sensor_reads_the_tool_weight() {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let motion = FlangeMotion {
            rotation: down,
            com_acceleration: Vector3::zeros(),
            angular_velocity: Vector3::zeros(),
            angular_acceleration: Vector3::zeros(),
        };
        let g = visforce_model::GRAVITY;
        let w = FtSensor::true_wrench(&tool(), &motion, &g, &Vector3::zeros());
        // Tool pointing down: the weight is along +z of the flange, no moment (COM on the axis).
        assert!((w[2] + 0.2 * g.z).abs() < 1e-12 && w.fixed_rows::<3>(3).norm() < 1e-12);
        // Free fall reads zero.
        let falling = FlangeMotion {
            com_acceleration: g,
            ..motion
        };
        assert!(FtSensor::true_wrench(&tool(), &falling, &g, &Vector3::zeros()).norm() < 1e-12);
    }

    #[test]
    fn readings_saturate_and_quantise() {
        let spec = FtSensorSpec {
            bias_force: 0.0,
            bias_torque: 0.0,
            noise_force: 0.0,
            noise_torque: 0.0,
            resolution_force: 1.0 / 160.0,
            saturation_force: 100.0,
            saturation_torque: 10.0,
        };
        let mut s = FtSensor::new(spec, 1);
        let r = s.read(&Vector6::new(150.0, 0.01, -3.0, 20.0, 0.0, 0.0));
        assert_eq!(r[0], 100.0);
        assert_eq!(r[3], 10.0);
        assert!((r[1] - 0.0125).abs() < 1e-12 || (r[1] - 0.00625).abs() < 1e-12);
        assert_eq!(r[2], -3.0);
    }

    #[test]
    fn encoders_round_to_the_nearest_count() {
        let e = Encoders { resolution: 1e-4 };
        let q = e.read(&JointVector::from_column_slice(&[
            0.00014, -0.00016, 0.0, 1.0, 0.0, 0.0, 0.0,
        ]));
        assert!((q[0] - 1e-4).abs() < 1e-15 && (q[1] + 2e-4).abs() < 1e-15);
    }
}
