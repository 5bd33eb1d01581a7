//! Force sensing (SPEC §3): bias tare, tool-gravity removal, base-frame contact force, the
//! filtered normal `n̂`, its rate `ṅ`, the contact force magnitude `λ`, and the
//! point-contact moment check.

use nalgebra::{Matrix3, Vector3, Vector6};

use crate::filter::{LowPass3, SecondOrder3};

mod slide;

pub use slide::SLIDE_SINKING_LIMIT;
use slide::{
    friction_of_slide, friction_sample_weight, normal_from_force, sinking_force_rate, slide_of,
};

/// A tip sliding on the surface feels a force whose angle to its velocity has at least this
/// cosine: friction against the motion within a cone of `μ ≤ 1` (45°), `cos = −μ/√(1 + μ²)`.
/// Pressing into a 40° slope along the vertical gives −0.77: not sliding.
pub const SLIDE_FORCE_COS: f64 = -0.7;

/// Time constant of the low-passed `λ̇`, s: the F/T's noise differentiated at 1 kHz is tens
/// of N/s; 20 ms brings it to a few tenths.
pub const LAMBDA_RATE_TIME_S: f64 = 0.02;

/// Below this μ̂ the surface is taken as frictionless (the normal is the force's direction);
/// above twice it, as having friction. At 0.05 a μ = 0.06 surface read below it, and the
/// force's direction, 3.4° off the normal, put the path 0.6 mm off (envelope 200 → 213 of
/// 300 at 0.03; the frictionless draws unchanged). At 0.02 a frictionless foam softening
/// under the tip read as friction (its sinking misread while k̂ lagged): force max 41 %.
pub const FRICTION_FLOOR: f64 = 0.03;

/// A normal estimate farther than 80° from the side the tool approached from (the initial
/// guess, `−approach`), `cos 80°`: the surface the tool met faces it, and a reading that says
/// otherwise is the sensor or the tool's own load, not the surface. Accepted, one such
/// reading on a soft rough surface (0.49 N, the first above `normal_min_force`) turned the
/// normal to (−0.70, 0.08, −0.71), and the contact search that followed pressed along its
/// opposite, away from the surface, until it timed out.
pub const MIN_FACING_COS: f64 = 0.17;

/// Parameters of the force-sensing pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForceSensingParams {
    /// Tool mass, kg, and centre of mass in the flange frame, m (known to the controller).
    pub tool_mass: f64,
    pub tool_com: Vector3<f64>,
    /// Tool tip in the flange frame, m.
    pub tip: Vector3<f64>,
    /// Gravity in the base frame, m/s².
    pub gravity: Vector3<f64>,
    /// Low-pass time constant of the contact force, s (≈ 5 ms).
    pub force_time_constant: f64,
    /// Bandwidth of the normal filter, rad/s (20).
    pub normal_bandwidth: f64,
    /// Lead `n̂ + (lead)·ṅ` added to the normal; SPEC suggests `2/ω_c`, 0 disables.
    pub normal_lead: f64,
    /// A new normal is accepted only while `|f̂_c|` exceeds this, N (0.5).
    pub normal_min_force: f64,
    /// Above this tangential speed the tip slides, m/s: friction then acts against the slide,
    /// and the normal is the force's direction with the estimated friction taken out (0: the
    /// force's direction always, as SPEC §3 says for a frictionless surface).
    pub slide_min_speed: f64,
    /// Time constant of the averages μ̂ is taken from while sliding, s (1: a soft contact's
    /// ripple and the loop's own slow swings average out; at 0.3 μ̂ swung 0.29–0.76 on a
    /// μ = 0.5, 2000 N/m surface and the normal ±8° with it).
    pub friction_time_s: f64,
}

/// The processed contact force of one tick, base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactEstimate {
    /// Filtered contact force on the tool `f̂_c`, N.
    pub force: Vector3<f64>,
    /// Filtered unit normal `n̂` (outward, towards the robot).
    pub normal: Vector3<f64>,
    /// Its rate `ṅ`, 1/s (perpendicular to `n̂`).
    pub normal_rate: Vector3<f64>,
    /// `λ = n̂·f̂_c`, N.
    pub lambda: f64,
    /// `|m − t_tip × f|`: the moment not explained by a point contact at the tip, N·m.
    pub moment_residual: f64,
}

/// How the tool's centre of mass accelerates (base frame) while a reading is taken:
/// `a_c = a₀ + A f_c`, with `A = J_c D⁻¹ J_tipᵀ` (linear rows) how a contact force at the tip
/// adds to it and `a₀` the rest. Either `a₀` excludes the contact and `A` is given (the exact
/// solve), or `a₀` already holds an estimate of the contact's part and `A` is zero (what the
/// controller does: its predicted `q̈` holds the filtered contact force).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolMotion {
    /// `a₀`, m/s².
    pub acceleration: Vector3<f64>,
    /// `A`, m/s² per N.
    pub admittance: Matrix3<f64>,
    /// The tip's linear velocity, m/s (the sliding direction, for the normal under friction).
    pub tip_velocity: Vector3<f64>,
    /// The surface's stiffness estimate `k̂`, N/m, once there is one: how fast the tip sinks
    /// into the surface follows from how fast λ rises, `−n·v = λ̇/k̂`.
    pub stiffness: Option<f64>,
}

impl ToolMotion {
    /// A tool at rest (or one whose inertial load is neglected).
    pub fn at_rest() -> Self {
        Self {
            acceleration: Vector3::zeros(),
            admittance: Matrix3::zeros(),
            tip_velocity: Vector3::zeros(),
            stiffness: None,
        }
    }
}

/// The force-sensing state: the tared bias and the filters.
#[derive(Debug, Clone, PartialEq)]
pub struct ForceSensing {
    params: ForceSensingParams,
    bias: Option<Vector6<f64>>,
    tare_sum: Vector6<f64>,
    tare_count: u32,
    force_filter: LowPass3,
    normal_filter: SecondOrder3,
    normal_accepted: bool,
    /// A lost contact holds the normal ([`ForceSensing::hold_normal`]).
    normal_held: bool,
    /// The tip has slid on the surface since the normal was last set afresh: sticking, it
    /// keeps the normal.
    slid: bool,
    /// The friction coefficient μ̂ (0 until the tip slides).
    friction: f64,
    /// The friction force on the tool the last reading showed while the tip slid (zero
    /// otherwise), N, base frame.
    friction_force: Vector3<f64>,
    /// How much the tip slid at the last reading (0: at rest or sticking, 1: sliding).
    slide_weight: f64,
    /// The last reading's contact force before the low-pass, N, base frame.
    raw_force: Vector3<f64>,
    /// The last reading's moment about the tip that a point force there does not explain,
    /// N·m, base frame (a contact off the tip: a ball tip's friction at its rim).
    raw_tip_moment: Vector3<f64>,
    /// The last reading's force magnitude `|f|`, and its rate, N/s, low-passed at
    /// [`LAMBDA_RATE_TIME_S`]: how fast the tip sinks, whatever the normal estimate
    /// ([`sinking_force_rate`]).
    last_magnitude: Option<f64>,
    magnitude_rate: f64,
    /// The slide's parts along and across the force, `⟨f̂·v⟩` and `⟨ĝ·v⟩`, m/s, averaged
    /// over `friction_time_s` while the tip slides: μ̂ is their ratio.
    slide_along_force: f64,
    slide_across_force: f64,
    last_raw_normal: Vector3<f64>,
    /// The side the tool approached from (the initial normal guess): no normal is taken that
    /// turns [`MIN_FACING_COS`] or more away from it.
    facing: Vector3<f64>,
}

impl ForceSensing {
    /// A pipeline with `initial_normal` as the normal guess before contact (e.g. `−approach`).
    pub fn new(params: ForceSensingParams, initial_normal: Vector3<f64>) -> Self {
        Self {
            params,
            bias: None,
            tare_sum: Vector6::zeros(),
            tare_count: 0,
            force_filter: LowPass3::new(params.force_time_constant),
            normal_filter: SecondOrder3::new(params.normal_bandwidth, initial_normal),
            normal_accepted: false,
            normal_held: false,
            slid: false,
            friction: 0.0,
            friction_force: Vector3::zeros(),
            slide_weight: 0.0,
            raw_force: Vector3::zeros(),
            raw_tip_moment: Vector3::zeros(),
            last_magnitude: None,
            magnitude_rate: 0.0,
            slide_along_force: 0.0,
            slide_across_force: 0.0,
            last_raw_normal: initial_normal,
            facing: initial_normal,
        }
    }

    /// Holds the normal as it now is until [`Self::release_normal`]: with the contact lost,
    /// SPEC §3 presses along the last normal, and what the sensor reads meanwhile (the tool's
    /// inertial force the model does not explain, the release's ringing) is not the surface.
    pub fn hold_normal(&mut self) {
        if !self.normal_held {
            let n = self
                .normal_filter
                .value()
                .try_normalize(1e-9)
                .unwrap_or(self.last_raw_normal);
            self.normal_filter.reset(n);
            self.last_raw_normal = n;
            self.normal_held = true;
        }
    }

    /// Lets readings turn the normal again (contact regained).
    pub fn release_normal(&mut self) {
        self.normal_held = false;
    }

    /// The tool's load on the sensor in the flange frame, its weight and its inertial force
    /// while its centre of mass accelerates at `a` (base frame): `(Rᵀ m (g − a); c × Rᵀ m (g − a))`.
    fn tool_load_in_flange(
        &self,
        base_rot_flange: &Matrix3<f64>,
        a: &Vector3<f64>,
    ) -> Vector6<f64> {
        let load =
            base_rot_flange.transpose() * ((self.params.gravity - a) * self.params.tool_mass);
        let moment = self.params.tool_com.cross(&load);
        Vector6::new(load.x, load.y, load.z, moment.x, moment.y, moment.z)
    }

    /// Accumulates one free-space sample for the tare `b̂ = reading − m (g − a_c)(q_tare)`
    /// (SPEC §3: the weight at the tare pose is removed so that it is not subtracted twice
    /// later; so is the inertial load of a tool that moves during the tare, as an arm whose
    /// model is off sags while its disturbance observer learns).
    pub fn add_tare_sample(
        &mut self,
        reading: &Vector6<f64>,
        base_rot_flange: &Matrix3<f64>,
        motion: &ToolMotion,
    ) {
        self.tare_sum += reading - self.tool_load_in_flange(base_rot_flange, &motion.acceleration);
        self.tare_count += 1;
    }

    /// Fixes the bias from the samples taken so far; returns it (None without samples).
    pub fn finish_tare(&mut self) -> Option<Vector6<f64>> {
        if self.tare_count == 0 {
            return None;
        }
        self.bias = Some(self.tare_sum / f64::from(self.tare_count));
        self.bias
    }

    /// Forgets the normal measured so far: the filter restarts at `guess`, and the next force
    /// above the contact threshold sets it (as before the first contact).
    pub fn forget_normal(&mut self, guess: Vector3<f64>) {
        self.normal_accepted = false;
        self.slid = false;
        self.last_raw_normal = guess;
        self.normal_filter.reset(guess);
    }

    /// The tared bias, once known.
    pub fn bias(&self) -> Option<&Vector6<f64>> {
        self.bias.as_ref()
    }

    /// Moves the tared force bias by `delta` (flange frame, N): the bias observer's correction
    /// of a drifting sensor. A no-op before the tare.
    pub fn adjust_force_bias(&mut self, delta: &Vector3<f64>) {
        if let Some(bias) = &mut self.bias {
            for i in 0..3 {
                bias[i] += delta[i];
            }
        }
    }

    /// The normal a contact force `force` (of size `magnitude`) gives with the tip moving at
    /// `v` (`k̂` the surface's stiffness estimate, if any), and μ̂ followed while it slides.
    ///
    /// Coulomb friction acts against the slide, `f = λ (n − μ t̂)`, tilting the force from the
    /// normal by `φ = atan μ` within the plane of the force and the slide, whatever the tip's
    /// sinking (a velocity `−ḋ n + V t̂` is in it too). Across the force, in that plane, the
    /// slide has a part `ĝ`; the normal is `f̂` turned by `φ` towards it. A tip that stays on
    /// the surface moves within its tangent plane on average, `⟨n·v⟩ = 0`, and
    /// `n·v = cos φ (f̂·v) + sin φ (ĝ·v)`: `μ̂ = tan φ = −⟨f̂·v⟩/⟨ĝ·v⟩`, the averages over
    /// `friction_time_s`, the sinking a rising force gives taken out (`v + n̂ λ̇/k̂`, λ̇ from the
    /// force's magnitude, [`sinking_force_rate`]; [`friction_sample_weight`]). Only μ̂ is slow; the normal turns with the force at once (a
    /// cylinder's normal along the slide). Taking the normal across the velocity itself, its
    /// sinking read out of phase on a soft surface tilted it by 5° on average and set up a
    /// 3 Hz ripple of λ (±0.8 N at μ = 0.5, 2000 N/m, 19 N): 226 of the 300 envelope cases
    /// passed, 249 this way. Without friction μ̂ stays near 0 and the normal is the force's
    /// direction (SPEC §3), which a velocity estimate's own errors cannot tilt.
    ///
    /// Once the tip has slid on a surface with friction, a tip that sticks (slower than
    /// `slide_min_speed`) or presses into the surface keeps the normal it had: static friction
    /// then takes any direction within the cone, which the force cannot tell from the
    /// normal's, and a press into a soft surface along a force tilted by friction slides the
    /// tip, whose friction tilts the force further (26° off at μ = 0.5, 2000 N/m). The slide's
    /// weight grows from `slide_min_speed` to twice that (a slow tip's velocity is mostly the
    /// observer's noise); a force against the motion by more than a friction cone
    /// ([`SLIDE_FORCE_COS`]) is pressing into the surface (the approach, even down a 40°
    /// slope), not sliding.
    fn normal_of(
        &mut self,
        force: &Vector3<f64>,
        magnitude: f64,
        v: &Vector3<f64>,
        k: Option<f64>,
        dt: f64,
    ) -> Vector3<f64> {
        let along = force / magnitude;
        self.friction_force = Vector3::zeros();
        self.slide_weight = 0.0;
        let min_speed = self.params.slide_min_speed;
        if min_speed <= 0.0 {
            return along;
        }
        let n = self
            .normal_filter
            .value()
            .try_normalize(1e-9)
            .unwrap_or(self.last_raw_normal);
        // How much friction there is: from none (below FRICTION_FLOOR) to some.
        let with_friction = if self.friction > 0.0 {
            self.friction_in_use() / self.friction
        } else {
            0.0
        };
        let at_rest = if self.slid {
            n * with_friction + along * (1.0 - with_friction)
        } else {
            along
        };
        let lambda = n.dot(force);
        let speed = v.norm();
        if speed <= min_speed || lambda <= 0.0 {
            return at_rest.try_normalize(1e-9).unwrap_or(along);
        }
        if !(SLIDE_FORCE_COS..=-SLIDE_FORCE_COS).contains(&(v.dot(&along) / speed)) {
            return at_rest.try_normalize(1e-9).unwrap_or(along);
        }
        // The plane of the force and the slide holds the normal whatever the tip's sinking:
        // `ĝ`, the slide's part across the force, is in it.
        let Some(g) = (v - along * along.dot(v)).try_normalize(1e-9) else {
            return at_rest.try_normalize(1e-9).unwrap_or(along);
        };
        let x = (speed / min_speed - 1.0).min(1.0);
        if x >= 1.0 {
            self.slid = true;
        }
        let w = x * x * (3.0 - 2.0 * x);
        self.slide_weight = w;
        let lambda_rate = sinking_force_rate(self.magnitude_rate, self.friction_in_use());
        let slide = slide_of(v, &n, lambda_rate, k);
        let rate =
            (friction_sample_weight(w, v, &slide) * dt / self.params.friction_time_s).min(1.0);
        self.slide_along_force += (along.dot(&slide) - self.slide_along_force) * rate;
        self.slide_across_force += (g.dot(&slide) - self.slide_across_force) * rate;
        if let Some(mu) = friction_of_slide(self.slide_along_force, self.slide_across_force) {
            self.friction = mu;
        }
        let sliding = normal_from_force(&along, &g, self.friction_in_use());
        let lambda = sliding.dot(force);
        self.friction_force = (force - sliding * lambda) * w;
        (at_rest * (1.0 - w) + sliding * w)
            .try_normalize(1e-9)
            .unwrap_or(along)
    }

    /// Whether the tip has slid on the surface since the normal was last set afresh (the
    /// normal is then the one across the slide, kept while the tip sticks).
    pub fn slid(&self) -> bool {
        self.slid
    }

    /// The last reading's contact force before the low-pass, N, base frame.
    pub fn raw_force(&self) -> Vector3<f64> {
        self.raw_force
    }

    /// The last reading's moment about the tip not explained by a point force there, N·m,
    /// base frame (its size is the estimate's `moment_residual`).
    pub fn raw_tip_moment(&self) -> Vector3<f64> {
        self.raw_tip_moment
    }

    /// How much the tip slid along the surface at the last reading: 0 at rest or sticking
    /// (or out of contact), 1 sliding, in between as the slide's weight grows.
    pub fn sliding(&self) -> f64 {
        self.slide_weight
    }

    /// The friction coefficient μ̂ estimated while the tip slid (0 before).
    pub fn friction(&self) -> f64 {
        self.friction
    }

    /// μ̂ as the controller acts on it: 0 below [`FRICTION_FLOOR`], μ̂ above twice it, blended
    /// between (a frictionless surface's estimate stays near 0 and is not acted on).
    pub fn friction_in_use(&self) -> f64 {
        let f = ((self.friction - FRICTION_FLOOR) / FRICTION_FLOOR).clamp(0.0, 1.0);
        self.friction * f * f * (3.0 - 2.0 * f)
    }

    /// The friction force on the tool, `−μ̂ λ ŝ`, base frame, N, while the last reading showed
    /// the tip sliding on a surface with friction (weighted in as the slide is, zero at rest,
    /// without friction, or when the reading showed no contact).
    pub fn friction_force(&self) -> Vector3<f64> {
        self.friction_force
    }

    /// Processes one reading: `f̂_c = R(reading − b̂) − m (g_B − a_c)` (SPEC §3 with the tool's
    /// inertial term, which a heavy hand on a fast arm makes larger than the sensor's noise),
    /// filtered; the normal and its rate; `λ = n̂·f̂_c`; the moment residual.
    ///
    /// The tool's acceleration depends on the contact force itself, `a_c = a₀ + A f_c`
    /// ([`ToolMotion`]), so the force is solved for: `f̂_c = (I − m A)⁻¹ (R(reading − b̂) −
    /// m (g_B − a₀))`.
    pub fn update(
        &mut self,
        reading: &Vector6<f64>,
        base_rot_flange: &Matrix3<f64>,
        motion: &ToolMotion,
        dt: f64,
    ) -> ContactEstimate {
        let bias = self.bias.unwrap_or_else(Vector6::zeros);
        let corrected = reading - bias;
        let p = self.params;
        // Newton on the tool: m a_c = m g + f_c − f_sensor, the sensor reading what the tool
        // pushes on it.
        let sensor_force = base_rot_flange * Vector3::new(corrected[0], corrected[1], corrected[2]);
        let free = sensor_force - (p.gravity - motion.acceleration) * p.tool_mass;
        // (1 − m A) f = free; without an admittance (the controller's default) that is `free`,
        // which the solve would give to the bit.
        let raw_force = if motion.admittance == Matrix3::zeros() {
            free
        } else {
            let coupling = Matrix3::identity() - motion.admittance * p.tool_mass;
            coupling.lu().solve(&free).unwrap_or(free)
        };
        let a_c = motion.acceleration + motion.admittance * raw_force;
        let load_base = (p.gravity - a_c) * p.tool_mass;
        // Moment about the flange origin, base frame: m = c × m (g − a_c) + t_tip × f_c.
        let sensor_moment =
            base_rot_flange * Vector3::new(corrected[3], corrected[4], corrected[5]);
        let com_base = base_rot_flange * p.tool_com;
        let tip_base = base_rot_flange * p.tip;
        let explained = com_base.cross(&load_base) + tip_base.cross(&raw_force);
        self.raw_tip_moment = sensor_moment - explained;
        let moment_residual = self.raw_tip_moment.norm();

        self.raw_force = raw_force;
        let force = self.force_filter.update(&raw_force, dt);
        let magnitude = force.norm();
        self.friction_force = Vector3::zeros();
        self.slide_weight = 0.0;
        if magnitude > self.params.normal_min_force && !self.normal_held {
            let raw = self.normal_of(
                &force,
                magnitude,
                &motion.tip_velocity,
                motion.stiffness,
                dt,
            );
            if raw.dot(&self.facing) >= MIN_FACING_COS {
                if !self.normal_accepted {
                    self.normal_accepted = true;
                    self.normal_filter.reset(raw);
                }
                self.last_raw_normal = raw;
            }
        }
        self.normal_filter.update(&self.last_raw_normal, dt);
        let filtered = self.normal_filter.value();
        let rate = self.normal_filter.rate();
        let led = filtered + rate * p.normal_lead;
        let normal = led.try_normalize(1e-9).unwrap_or(self.last_raw_normal);
        let normal_rate = rate - normal * normal.dot(&rate);
        let lambda = normal.dot(&force);
        if let Some(last) = self.last_magnitude.replace(magnitude) {
            let a = (dt / (LAMBDA_RATE_TIME_S + dt)).min(1.0);
            self.magnitude_rate += ((magnitude - last) / dt - self.magnitude_rate) * a;
        }
        ContactEstimate {
            force,
            normal,
            normal_rate,
            lambda,
            moment_residual,
        }
    }
}

#[cfg(test)]
mod bias_tests {
    use super::*;

    #[test]
    fn an_adjusted_bias_moves_the_contact_force_by_the_adjustment() {
        let params = ForceSensingParams {
            force_time_constant: 0.0,
            ..crate::controller::fixtures::plain_params().sensing
        };
        let mut sensing = ForceSensing::new(params, Vector3::z());
        let rotation = Matrix3::identity();
        let reading = Vector6::new(0.0, 0.0, -1.962, 0.0, 0.0, 0.0);
        // Before the tare there is no bias to adjust.
        sensing.adjust_force_bias(&Vector3::repeat(1.0));
        assert_eq!(sensing.bias(), None);
        sensing.add_tare_sample(&reading, &rotation, &ToolMotion::at_rest());
        sensing.finish_tare();
        let before = sensing
            .update(&reading, &rotation, &ToolMotion::at_rest(), 1e-3)
            .force;
        sensing.adjust_force_bias(&Vector3::new(0.0, 0.0, 0.3));
        let after = sensing
            .update(&reading, &rotation, &ToolMotion::at_rest(), 1e-3)
            .force;
        assert!(((before - after).z - 0.3).abs() < 1e-12, "{before} {after}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The controller's force sensing of the stylus, unfiltered (each reading taken whole).
    fn params() -> ForceSensingParams {
        ForceSensingParams {
            force_time_constant: 0.0,
            ..crate::controller::fixtures::plain_params().sensing
        }
    }

    /// The sensor reading of SPEC §1 for a tool at rest: `Rᵀ(m g + f_c)` and its moment.
    fn reading(rot: &Matrix3<f64>, contact: &Vector3<f64>, bias: &Vector6<f64>) -> Vector6<f64> {
        let p = params();
        let weight = p.gravity * p.tool_mass;
        let f = rot.transpose() * (weight + contact);
        let m = p.tool_com.cross(&(rot.transpose() * weight))
            + p.tip.cross(&(rot.transpose() * contact));
        Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z) + bias
    }

    /// A pipeline tared at rest with the tool at `rot`, no bias.
    /// The estimate after `ticks` readings of a constant contact force `f`, the tool at rest
    /// with the flange at `rot`.
    fn feed(
        fs: &mut ForceSensing,
        rot: &Matrix3<f64>,
        f: Vector3<f64>,
        ticks: usize,
    ) -> ContactEstimate {
        let mut est = None;
        for _ in 0..ticks {
            est = Some(fs.update(
                &reading(rot, &f, &Vector6::zeros()),
                rot,
                &ToolMotion::at_rest(),
                0.001,
            ));
        }
        est.expect("at least one tick")
    }

    fn tared_at(rot: &Matrix3<f64>) -> ForceSensing {
        let mut fs = ForceSensing::new(params(), Vector3::z());
        fs.add_tare_sample(
            &reading(rot, &Vector3::zeros(), &Vector6::zeros()),
            rot,
            &ToolMotion::at_rest(),
        );
        fs.finish_tare();
        fs
    }

    #[test]
    fn tare_then_contact_recovers_the_contact_force_without_removing_weight_twice() {
        let tool_down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let bias = Vector6::new(0.5, -0.5, 0.5, 0.02, -0.02, 0.02);
        let mut fs = ForceSensing::new(params(), Vector3::z());
        fs.add_tare_sample(
            &reading(&tool_down, &Vector3::zeros(), &bias),
            &tool_down,
            &ToolMotion::at_rest(),
        );
        let b = fs.finish_tare().unwrap();
        assert!((b - bias).norm() < 1e-12, "{b}");
        // Tilted tool, contact along a tilted normal.
        let tilted = nalgebra::Rotation3::from_euler_angles(0.2, -0.1, 0.3).matrix() * tool_down;
        let n = Vector3::new(0.3, -0.2, 1.0).normalize();
        let contact = n * 2.942;
        let est = fs.update(
            &reading(&tilted, &contact, &bias),
            &tilted,
            &ToolMotion::at_rest(),
            0.001,
        );
        assert!((est.force - contact).norm() < 1e-12);
        assert!((est.lambda - 2.942).abs() < 1e-9);
        assert!((est.normal - n).norm() < 1e-9);
        assert!(est.moment_residual < 1e-12, "{}", est.moment_residual);
    }

    #[test]
    fn the_tools_inertial_load_is_not_taken_for_contact() {
        let rot = nalgebra::Rotation3::from_euler_angles(0.3, 0.2, -0.4).into_inner();
        let tared = || tared_at(&rot);
        // The tool's centre of mass accelerates at a = a₀ + A f_c: the sensor carries
        // m (g − a) + f_c, with its moment about the flange.
        let motion = ToolMotion {
            acceleration: Vector3::new(1.5, -2.0, 3.0),
            admittance: Matrix3::new(0.4, 0.1, 0.0, 0.1, 0.3, -0.05, 0.0, -0.05, 0.5),
            ..ToolMotion::at_rest()
        };
        let p = params();
        let contact = Vector3::new(0.2, 0.1, 4.0);
        let a = motion.acceleration + motion.admittance * contact;
        let load = (p.gravity - a) * p.tool_mass;
        let f = rot.transpose() * (load + contact);
        let m =
            p.tool_com.cross(&(rot.transpose() * load)) + p.tip.cross(&(rot.transpose() * contact));
        let r = Vector6::new(f.x, f.y, f.z, m.x, m.y, m.z);
        let est = tared().update(&r, &rot, &motion, 0.001);
        assert!((est.force - contact).norm() < 1e-12, "{}", est.force);
        assert!(est.moment_residual < 1e-12, "{}", est.moment_residual);
        // Left out, the inertial load m a (0.2 kg × 4.3 m/s²) would be read as contact.
        let wrong = tared().update(&r, &rot, &ToolMotion::at_rest(), 0.001);
        assert!(((wrong.force - contact).norm() - 0.2 * a.norm()).abs() < 1e-9);
    }

    #[test]
    fn a_forgotten_normal_is_set_afresh_by_the_next_contact() {
        let rot = Matrix3::identity();
        let mut fs = tared_at(&rot);
        // Within 80° of the approach's side (a steeper one is never taken).
        let sideways = Vector3::new(0.8, 0.0, 0.6);
        let press = |fs: &mut ForceSensing, f: &Vector3<f64>| {
            fs.update(
                &reading(&rot, f, &Vector6::zeros()),
                &rot,
                &ToolMotion::at_rest(),
                1e-3,
            )
        };
        press(&mut fs, &sideways);
        let n = Vector3::new(0.0, 0.6, 0.8);
        // Without forgetting, the filter turns from the old normal towards the new one.
        let mut kept = fs.clone();
        assert!((press(&mut kept, &(n * 3.0)).normal - n).norm() > 0.5);
        fs.forget_normal(Vector3::z());
        assert_eq!(press(&mut fs, &Vector3::zeros()).normal, Vector3::z());
        assert!((press(&mut fs, &(n * 3.0)).normal - n).norm() < 1e-9);
    }

    #[test]
    fn a_contact_away_from_the_tip_shows_in_the_moment_residual() {
        let rot = Matrix3::identity();
        let mut fs = tared_at(&rot);
        let mut r = reading(&rot, &Vector3::new(0.0, 0.0, 3.0), &Vector6::zeros());
        r[3] += 0.1; // the force acts 33 mm off the tip
        let est = fs.update(&r, &rot, &ToolMotion::at_rest(), 0.001);
        assert!((est.moment_residual - 0.1).abs() < 1e-12);
        // The moment itself, about the tip in the base frame: the observers predict with it.
        assert!((fs.raw_tip_moment() - Vector3::new(0.1, 0.0, 0.0)).norm() < 1e-12);
    }

    #[test]
    fn small_forces_hold_the_last_normal() {
        let rot = Matrix3::identity();
        let mut fs = tared_at(&rot);
        let n = Vector3::new(0.0, 0.6, 0.8);
        for _ in 0..500 {
            fs.update(
                &reading(&rot, &(n * 2.0), &Vector6::zeros()),
                &rot,
                &ToolMotion::at_rest(),
                0.001,
            );
        }
        let est = fs.update(
            &reading(&rot, &(Vector3::x() * 0.2), &Vector6::zeros()),
            &rot,
            &ToolMotion::at_rest(),
            0.001,
        );
        assert!((est.normal - n).norm() < 1e-3, "{}", est.normal);
    }

    #[test]
    fn a_normal_facing_away_from_the_approach_is_never_taken() {
        // Approached from above (the guess +z): a reading pulling the tool down and sideways
        // is not a surface's push, and the normal stays the last one taken.
        let rot = Matrix3::identity();
        let mut fs = tared_at(&rot);
        let n = Vector3::new(0.0, 0.5, 0.866);
        feed(&mut fs, &rot, n * 2.0, 500);
        let away = Vector3::new(-0.70, 0.08, -0.71).normalize();
        let c = feed(&mut fs, &rot, away * 2.0, 300);
        assert!((c.normal - n).norm() < 1e-3, "{}", c.normal);
        // Nor one 85° off; a slope of 79° is followed.
        let tilt = |deg: f64| {
            let a = deg.to_radians();
            Vector3::new(a.sin(), 0.0, a.cos())
        };
        let c = feed(&mut fs, &rot, tilt(85.0) * 2.0, 300);
        assert!((c.normal - n).norm() < 1e-3, "{}", c.normal);
        let c = feed(&mut fs, &rot, tilt(79.0) * 2.0, 500);
        assert!((c.normal - tilt(79.0)).norm() < 1e-3, "{}", c.normal);
    }

    #[test]
    fn a_held_normal_ignores_every_force_until_released() {
        let rot = Matrix3::identity();
        let mut fs = tared_at(&rot);
        let n = Vector3::new(0.0, 0.6, 0.8);
        feed(&mut fs, &rot, n * 2.0, 500);
        // Held, not even a large sideways force turns it.
        fs.hold_normal();
        let sideways = feed(&mut fs, &rot, Vector3::x() * 3.0, 300);
        assert!((sideways.normal - n).norm() < 1e-3, "{}", sideways.normal);
        // Released, a push along a new normal is followed.
        fs.release_normal();
        let m = Vector3::new(0.3, 0.0, 1.0).normalize();
        let turned = feed(&mut fs, &rot, m * 3.0, 500);
        assert!((turned.normal - m).norm() < 1e-3, "{}", turned.normal);
    }

    /// The normal after `ticks` readings of a contact force `λ n − μ λ ŝ` (friction against
    /// the slide `ŝ`, tangent) with the tip sliding along `ŝ` at `speed`, from a tared sensor
    /// with the tool pointing down.
    fn sliding_normal(
        n: &Vector3<f64>,
        s: &Vector3<f64>,
        mu: f64,
        lambda: f64,
        speed: f64,
    ) -> Vector3<f64> {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let mut fs = tared_at(&down);
        let contact = n * lambda - s * (mu * lambda);
        let motion = ToolMotion {
            tip_velocity: s * speed,
            ..ToolMotion::at_rest()
        };
        let mut c = fs.update(
            &reading(&down, &contact, &Vector6::zeros()),
            &down,
            &motion,
            1e-3,
        );
        // μ̂ settles within ten of its time constants.
        for _ in 0..3000 {
            c = fs.update(
                &reading(&down, &contact, &Vector6::zeros()),
                &down,
                &motion,
                1e-3,
            );
        }
        c.normal
    }

    #[test]
    fn under_friction_the_normal_is_across_the_slide_not_along_the_force() {
        let n = Vector3::new(0.0, -0.34, 0.94).normalize();
        let s = n.cross(&Vector3::x()).normalize();
        for mu in [0.0, 0.1, 0.2, 0.6] {
            let got = sliding_normal(&n, &s, mu, 3.0, 0.02);
            assert!(
                got.angle(&n).to_degrees() < 0.01,
                "μ {mu}: {:.3}°",
                got.angle(&n).to_degrees()
            );
        }
        // At rest the friction's direction is unknown: the force's direction is the normal.
        let held = sliding_normal(&n, &s, 0.3, 3.0, 0.0);
        let force = (n * 3.0 - s * 0.9).normalize();
        assert!(held.angle(&force) < 1e-6);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(21),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Over the operating envelope (SPEC §7: μ ≤ 0.6, tilt ≤ 40° about any horizontal axis,
        /// λ_d 1–20 N, sliding at 10–40 mm/s in any tangent direction) the normal is within
        /// 0.05° of the surface's, but where μ is so small that it is taken for none (below
        /// twice [`FRICTION_FLOOR`]: within `atan μ`, at most 3.4° at 0.06).
        #[test]
        fn the_normal_under_friction_holds_over_the_envelope(
            tilt_deg in 0.0f64..40.0,
            azimuth in 0.0f64..std::f64::consts::TAU,
            heading in 0.0f64..std::f64::consts::TAU,
            mu in 0.0f64..0.6,
            lambda in 1.0f64..20.0,
            speed in 0.01f64..0.04,
        ) {
            let axis = Vector3::new(azimuth.cos(), azimuth.sin(), 0.0);
            let n = nalgebra::Rotation3::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                tilt_deg.to_radians(),
            ) * Vector3::z();
            let a = n.cross(&Vector3::x()).normalize();
            let b = n.cross(&a);
            let s = a * heading.cos() + b * heading.sin();
            let got = sliding_normal(&n, &s, mu, lambda, speed);
            let bound = if mu < 2.0 * FRICTION_FLOOR { mu.atan().to_degrees() } else { 0.0 };
            let error = got.angle(&n).to_degrees();
            proptest::prop_assert!(error < bound + 0.05, "{error:.4}° (μ {mu:.3})");
        }
    }

    #[test]
    fn friction_is_estimated_while_sliding_and_a_sinking_tip_does_not_tilt_the_normal() {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let n = Vector3::new(0.2, 0.0, 1.0).normalize();
        let s = n.cross(&Vector3::y()).normalize();
        let (k, mu, sink) = (5e3, 0.3, 2e-3);
        let mut fs = tared_at(&down);
        assert_eq!(fs.friction(), 0.0);
        let mut normal = Vector3::z();
        for i in 0..3000 {
            // The force loop lets the tip sink at 2 mm/s: λ rises at k × 2 mm/s.
            let lambda = 2.0 + k * sink * (i as f64 * 1e-3);
            let contact = n * lambda - s * (mu * lambda);
            let motion = ToolMotion {
                tip_velocity: s * 0.01 - n * sink,
                stiffness: Some(k),
                ..ToolMotion::at_rest()
            };
            let r = reading(&down, &contact, &Vector6::zeros());
            normal = fs.update(&r, &down, &motion, 1e-3).normal;
        }
        assert!((fs.friction() - mu).abs() < 0.01, "μ̂ {}", fs.friction());
        // The friction force it reports is the one on the tool: μ̂ λ against the slide.
        let lambda = 2.0 + k * sink * 2.999;
        let expected = -s * (mu * lambda);
        assert!((fs.friction_force() - expected).norm() < 0.02 * mu * lambda);
        // Unfiltered in these tests: λ's rate is exact but for the first ticks' filter.
        assert!(
            normal.angle(&n).to_degrees() < 0.1,
            "{:.3}°",
            normal.angle(&n).to_degrees()
        );
    }

    /// The normal's largest error over the last second of 4 s sliding at 15 mm/s on a soft
    /// surface (2000 N/m, μ = 0.3) while λ ripples at 4 Hz and the velocity's sinking part is
    /// read a quarter period late (what `λ̇/k̂` gives a Kelvin–Voigt contact).
    fn rippled_normal_error_deg() -> f64 {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let n = Vector3::new(0.1, 0.0, 1.0).normalize();
        let s = n.cross(&Vector3::y()).normalize();
        let (k, mu, w) = (2000.0, 0.3, std::f64::consts::TAU * 4.0);
        let mut fs = tared_at(&down);
        let mut worst: f64 = 0.0;
        for i in 0..4000 {
            let t = i as f64 * 1e-3;
            let lambda = 10.0 + 0.5 * (w * t).sin();
            let contact = n * lambda - s * (mu * lambda);
            // The tip sinks as λ rises: −n λ̇/k; the sensing reads it through λ̇ late.
            let sinking = 0.5 * w * (w * t).cos() / k;
            let motion = ToolMotion {
                tip_velocity: s * 0.015 - n * sinking,
                stiffness: Some(k),
                ..ToolMotion::at_rest()
            };
            let r = reading(&down, &contact, &Vector6::zeros());
            let c = fs.update(&r, &down, &motion, 1e-3);
            if t > 3.0 {
                worst = worst.max(c.normal.angle(&n).to_degrees());
            }
        }
        worst
    }

    #[test]
    fn on_a_soft_surface_a_sinking_read_out_of_phase_does_not_tilt_the_normal() {
        // The sinking swings the velocity ±2.4° out of the tangent plane: only μ̂'s averages
        // see it, and the normal is the force turned back by the friction angle (0.39° here;
        // 1.4° taking the normal across the velocity with a third of its tilt trusted).
        let worst = rippled_normal_error_deg();
        assert!(worst < 0.5, "{worst:.3}°");
    }

    /// The true normal force's largest error, as a fraction of λ_d, from 1 s on of 6 s sliding
    /// at 15 mm/s round a square's corners on a soft rough surface (1000 N/m, μ = 0.57, λ_d =
    /// 17 N) while an ideal force loop (10 rad/s) holds the estimate `λ = n̂·f` at λ_d, the tip
    /// sinking as the true force changes (`−n λ̇/k`) and its velocity seen through 20 ms.
    fn held_force_error_on_a_soft_rough_surface() -> f64 {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let n = Vector3::new(0.1, 0.0, 1.0).normalize();
        let a = n.cross(&Vector3::y()).normalize();
        let b = n.cross(&a);
        let (k, mu, lambda_d, dt) = (1000.0, 0.57, 17.0, 1e-3);
        let mut fs = ForceSensing::new(
            crate::controller::fixtures::plain_params().sensing,
            Vector3::z(),
        );
        for _ in 0..10 {
            let r = reading(&down, &Vector3::zeros(), &Vector6::zeros());
            fs.add_tare_sample(&r, &down, &ToolMotion::at_rest());
        }
        fs.finish_tare();
        let (mut lambda, mut estimate, mut worst) = (lambda_d, lambda_d, 0.0f64);
        let mut v_seen = Vector3::zeros();
        for i in 0..6000 {
            let t = i as f64 * dt;
            // Corners: the slide turns a quarter round every 1.5 s.
            let heading = std::f64::consts::FRAC_PI_2 * (t / 1.5).floor();
            let s = a * heading.cos() + b * heading.sin();
            let rate = 10.0 * (lambda_d - estimate);
            lambda += rate * dt;
            let contact = n * lambda - s * (mu * lambda);
            let v = s * 0.015 - n * (rate / k);
            v_seen += (v - v_seen) * (dt / 0.02);
            let motion = ToolMotion {
                tip_velocity: v_seen,
                stiffness: Some(k),
                ..ToolMotion::at_rest()
            };
            let r = reading(&down, &contact, &Vector6::zeros());
            estimate = fs.update(&r, &down, &motion, dt).lambda;
            if i >= 1000 {
                worst = worst.max((lambda - lambda_d).abs() / lambda_d);
            }
        }
        worst
    }

    #[test]
    fn a_force_loop_on_a_soft_rough_surface_holds_the_true_force() {
        // The sinking is read from the force's magnitude (0.77 % here); read from `n̂·f`, μ̂
        // settling moved the estimate, the loop moved the true force against it, and the
        // sinking that gave, unseen, fed back into μ̂: 0.90 at 1 s, the true force 12 % high.
        let worst = held_force_error_on_a_soft_rough_surface();
        assert!(worst < 0.01, "{:.2} % of λ_d", 100.0 * worst);
    }

    #[test]
    fn after_a_slide_a_press_along_the_tilted_force_keeps_the_normal() {
        let down = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        let n = Vector3::new(0.2, 0.0, 1.0).normalize();
        let s = n.cross(&Vector3::y()).normalize();
        let (mu, lambda) = (0.5, 10.0);
        let step = |fs: &mut ForceSensing, contact: &Vector3<f64>, v: Vector3<f64>| {
            let motion = ToolMotion {
                tip_velocity: v,
                stiffness: Some(2000.0),
                ..ToolMotion::at_rest()
            };
            let r = reading(&down, contact, &Vector6::zeros());
            fs.update(&r, &down, &motion, 1e-3).normal
        };
        // Pressing into a soft surface along a force that friction tilts (the tip moving
        // along it, 5 mm/s).
        let tilted = (n - s * mu) * lambda;
        let press = -tilted.normalize() * 0.005;
        let mut fs = tared_at(&down);
        let mut normal = Vector3::zeros();
        for _ in 0..2000 {
            normal = step(&mut fs, &(n * lambda - s * (mu * lambda)), s * 0.015);
        }
        assert!(normal.angle(&n).to_degrees() < 0.05, "{normal}");
        for _ in 0..500 {
            normal = step(&mut fs, &tilted, press);
        }
        assert!(
            normal.angle(&n).to_degrees() < 0.05,
            "after the slide: {:.3}°",
            normal.angle(&n).to_degrees()
        );
        // Before any slide the force's direction is all there is.
        let mut fresh = tared_at(&down);
        for _ in 0..500 {
            normal = step(&mut fresh, &tilted, press);
        }
        assert!(normal.angle(&tilted.normalize()) < 1e-6);
    }
}
