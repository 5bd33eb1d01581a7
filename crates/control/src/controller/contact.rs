//! The contact sensing stage (SPEC §3 Force sensing): the tare in free space, then the contact
//! force, the normal and λ from each fresh F/T sample; riding through on the last estimate while
//! the sensor is silent; and the bias observer that follows a drifting sensor.

use nalgebra::{Matrix3, Vector3, Vector6};
use visforce_model::{JointVector, TaskJacobian};

use super::terms::Terms;
use crate::filter::LowPass3;
use crate::force::{ContactEstimate, ForceSensing, ForceSensingParams, ToolMotion};

/// The largest tare correction the bias observer takes from one tick's residual, N: a drift is
/// slow and small; larger residuals are transients or faults, which the joint monitor judges.
const BIAS_ERROR_CLAMP_N: f64 = 0.5;

/// A tool axis whose unit force moves the joints less than this (`|J_vᵀ R z|²`, (N·m/N)²)
/// tells the bias observer nothing.
const BIAS_MIN_LEVER: f64 = 1e-6;

/// No contact: zero force along `normal`.
pub(super) fn no_contact(normal: Vector3<f64>) -> ContactEstimate {
    ContactEstimate {
        force: Vector3::zeros(),
        normal,
        normal_rate: Vector3::zeros(),
        lambda: 0.0,
        moment_residual: 0.0,
    }
}

/// How the tool's centre of mass accelerates, from the joint accelerations `qdd`:
/// `a_c = a_tip + α × r + ω × (ω × r)` with `(a_tip; α) = J q̈ + J̇q̇` and `r` from the tip to the
/// centre of mass (SPEC §3: the inertial term `m·a`, "where cheap").
///
/// The admittance is left at zero: with the contact force already in `q̈` (the observer's
/// prediction), the estimate converges to the exact solve `(I − m A)⁻¹(…)` of
/// [`ForceSensing::update`] over a few ticks, without its amplification of the sensor's
/// tick-to-tick noise (which on the Panda, whose 0.76 kg hand hangs beyond the sensor, raised
/// false encoder alarms).
#[inline]
pub(super) fn tool_motion(
    params: &ForceSensingParams,
    terms: &Terms,
    qdd: &JointVector,
) -> ToolMotion {
    let r = terms.base_rot_flange * (params.tool_com - params.tip);
    let a = terms.arm.jacobian * qdd + terms.arm.jdot_qd;
    let (a_tip, alpha) = (a.fixed_rows::<3>(0), a.fixed_rows::<3>(3));
    let omega = terms.twist.fixed_rows::<3>(3);
    ToolMotion {
        acceleration: a_tip + alpha.cross(&r) + omega.cross(&omega.cross(&r)),
        admittance: Matrix3::zeros(),
        tip_velocity: terms.tip.velocity,
        stiffness: None,
    }
}

/// The bias observer's step (SPEC §3, issue 7): an error `ε` in the tared Fz puts `−g ε` into
/// the model residual `τ_r`, `g = J_vᵀ R z` the joint torques of a unit force along the tool
/// axis, so `ε̂ = −g·τ_r / |g|²`, followed with time constant `1/rate`. `None` where the axis
/// moves no joint.
#[inline]
pub(super) fn bias_step(
    jacobian: &TaskJacobian,
    base_rot_flange: &Matrix3<f64>,
    residual: &JointVector,
    rate: f64,
    dt: f64,
) -> Option<f64> {
    let axis = base_rot_flange.column(2).into_owned();
    let g = jacobian.fixed_rows::<3>(0).transpose() * axis;
    let g2 = g.norm_squared();
    if g2 < BIAS_MIN_LEVER {
        return None;
    }
    let error = (-g.dot(residual) / g2).clamp(-BIAS_ERROR_CLAMP_N, BIAS_ERROR_CLAMP_N);
    Some(error * (rate * dt).min(1.0))
}

/// Time constant of the tip's velocity from its measured positions, s: the encoders'
/// quantisation differentiated at 1 kHz is millimetres a second; 20 ms brings it to tenths.
const SLIDE_VELOCITY_TIME_S: f64 = 0.02;

/// The joint torques that cancel `share` of a friction force `force` on the tip (base frame):
/// `τ = −share·J_vᵀ f` (an addition to SPEC (S.1)), whose power against the joints' motion is
/// minus that share of the friction's, `τ·q̇ = −share·f·v`.
pub(super) fn friction_torque(
    jacobian: &TaskJacobian,
    force: &Vector3<f64>,
    share: f64,
) -> JointVector {
    -(jacobian.fixed_rows::<3>(0).transpose() * (force * share))
}

/// A moment about the tip below this is noise to the observers' prediction, N·m (five times
/// a good F/T's torque noise, 0.002 N·m).
pub(super) const TIP_MOMENT_NOISE_NM: f64 = 0.01;

/// The surface holds a tip that does not slide when the contact force leans off the normal
/// by at least this fraction of λ (a static friction of μ ≥ 0.02), [`held_by_surface`].
pub(super) const HOLD_FRACTION: f64 = 0.02;

/// Whether the surface holds the tool still: the tip does not slide (`sliding` 0) while the
/// contact force leans off the normal by at least `hold_fraction` of λ (static friction the
/// wrench shows).
pub(super) fn held_by_surface(contact: &ContactEstimate, sliding: f64, hold_fraction: f64) -> bool {
    let lambda = contact.lambda;
    let tangential = (contact.force - contact.normal * lambda).norm();
    sliding <= 0.0 && lambda > 0.0 && tangential >= hold_fraction * lambda
}

/// Where the observers' prediction takes the normal force low-passed: from this stiffness
/// estimate (none) to three times it (all), N/m, and from this setpoint (all) to twice it
/// (none), N ([`quiet_normal_share`]).
const QUIET_FROM_STIFFNESS_N_PER_M: f64 = 1e4;
const QUIET_BELOW_FORCE_N: f64 = 5.0;

/// How much of the normal force the joint observers take low-passed rather than raw, 0 to 1,
/// on a surface of stiffness estimate `k` pressed with `setpoint` N: the F/T's noise in the
/// prediction is noise in the joints' velocity estimate, which `K_dn` turns into normal
/// motion and a stiff surface into force, 0.041 N RMS of true force from the sensor's 0.05 N
/// on a PUMA at 1e5 N/m and 3.8 N (the target there is 0.038; low-passed, 0.030 in all).
/// The low-pass's 5 ms lag is what the raw reading is there to avoid, and it grows with the
/// force: low-passed on every contact, a Panda pressing 16–19 N kept its path 0.26–0.34 mm
/// off where raw gave 0.24 (envelope 366 → 363 of 400 passed; 375 with this share, 378 with
/// the fixes after it). A
/// smoothstep in each, multiplied.
pub(super) fn quiet_normal_share(k: f64, setpoint: f64) -> f64 {
    let smooth = |x: f64| {
        let x = x.clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    };
    let stiff = smooth((k - QUIET_FROM_STIFFNESS_N_PER_M) / (2.0 * QUIET_FROM_STIFFNESS_N_PER_M));
    let light = smooth((2.0 * QUIET_BELOW_FORCE_N - setpoint) / QUIET_BELOW_FORCE_N);
    stiff * light
}

/// The contact sensing stage's state.
#[derive(Debug, Clone)]
pub(super) struct ContactSensing {
    sensing: ForceSensing,
    /// The tip's velocity from its measured positions (the encoders and the kinematics alone,
    /// not the model's dynamics, which an arm trusted only to a fraction has wrong), low-passed:
    /// the slide's direction for the normal under friction.
    slide_velocity: LowPass3,
    last_tip: Option<Vector3<f64>>,
    /// The last estimate came from a fresh sample (not ridden through a silent F/T).
    fresh: bool,
    /// The last estimate from a fresh F/T sample and the tip position then.
    last: Option<(ContactEstimate, Vector3<f64>)>,
    /// The bias observer's total correction of the tared Fz so far, N.
    bias_correction: f64,
}

impl ContactSensing {
    /// Before the tare, the normal guessed against the approach.
    pub fn new(params: ForceSensingParams, initial_normal: Vector3<f64>) -> Self {
        Self {
            sensing: ForceSensing::new(params, initial_normal),
            slide_velocity: LowPass3::new(SLIDE_VELOCITY_TIME_S),
            last_tip: None,
            fresh: false,
            last: None,
            bias_correction: 0.0,
        }
    }

    /// One tare sample (free space, at rest): the reading, the flange's rotation, the tool's
    /// motion.
    pub fn tare(&mut self, wrench: &Vector6<f64>, base_rot_flange: &Matrix3<f64>, m: &ToolMotion) {
        self.sensing.add_tare_sample(wrench, base_rot_flange, m);
    }

    /// The tare ends: the bias is taken.
    pub fn finish_tare(&mut self) {
        self.sensing.finish_tare();
    }

    /// Whether the tare has been taken.
    pub fn tared(&self) -> bool {
        self.sensing.bias().is_some()
    }

    /// The contact from a fresh sample taken with the tip at `tip`.
    pub fn update(
        &mut self,
        wrench: &Vector6<f64>,
        base_rot_flange: &Matrix3<f64>,
        motion: &ToolMotion,
        tip: &Vector3<f64>,
        dt: f64,
    ) -> ContactEstimate {
        let moved = self
            .last_tip
            .replace(*tip)
            .map_or(Vector3::zeros(), |p| (tip - p) / dt);
        let slide = self.slide_velocity.update(&moved, dt);
        let motion = ToolMotion {
            tip_velocity: slide,
            ..*motion
        };
        let c = self.sensing.update(wrench, base_rot_flange, &motion, dt);
        self.last = Some((c, *tip));
        self.fresh = true;
        c
    }

    /// The contact while the F/T is silent: the last estimate, its λ moved by the stiffness
    /// estimate times the tip's travel into the surface since, `λ ≈ λ₀ + k̂ (−n̂·Δp)`, and its
    /// tangential force `friction` (what the friction stage holds cancelled: a stuck tip's
    /// static friction is the reaction to that push, and goes as it is released) or, without
    /// one, the last reading's; before any estimate, no contact along `free_normal`.
    pub fn ride_through(
        &mut self,
        tip: &Vector3<f64>,
        stiffness: Option<f64>,
        free_normal: Vector3<f64>,
        friction: Option<Vector3<f64>>,
    ) -> ContactEstimate {
        // The next fresh sample's tip is compared with none: the gap is not one tick.
        self.last_tip = None;
        self.fresh = false;
        let Some((mut c, at)) = self.last else {
            return no_contact(free_normal);
        };
        if let (Some(k), true) = (stiffness, c.lambda > 0.0) {
            let lambda = (c.lambda - k * c.normal.dot(&(tip - at))).max(0.0);
            // Dropped, the friction's torque was unexplained to the joint observers, which
            // called a Panda's joint 5 encoder stuck 8 ms into a 50 ms F/T dropout on a μ 0.3
            // surface.
            let last = c.force - c.normal * c.normal.dot(&c.force);
            let tangential = match (lambda > 0.0, friction) {
                (false, _) => Vector3::zeros(),
                (true, Some(f)) => f - c.normal * c.normal.dot(&f),
                (true, None) => last,
            };
            c.force = c.normal * lambda + tangential;
            c.lambda = lambda;
        }
        c.normal_rate = Vector3::zeros();
        c
    }

    /// The contact force the observers predict with: this tick's fresh reading unfiltered
    /// (the low-pass's 5 ms lag is a torque the model would not explain when friction snaps
    /// the force around), or the ridden-through estimate's.
    pub fn predicted_force(&self, contact: &ContactEstimate) -> Vector3<f64> {
        if self.fresh {
            self.sensing.raw_force()
        } else {
            contact.force
        }
    }

    /// The contact force the joint observers predict with: [`Self::predicted_force`], but
    /// its part along the normal low-passed as the force loop's is where the contact is
    /// stiff and the force light ([`quiet_normal_share`]), `f_raw + w n̂ (n̂·(f̂ − f_raw))`.
    pub fn observer_force(
        &self,
        contact: &ContactEstimate,
        stiffness: Option<f64>,
        setpoint: f64,
    ) -> Vector3<f64> {
        let raw = self.predicted_force(contact);
        let w = stiffness.map_or(0.0, |k| quiet_normal_share(k, setpoint));
        let n = contact.normal;
        raw + n * (w * n.dot(&(contact.force - raw)))
    }

    /// The moment about the tip the observers predict with besides the force: this tick's
    /// fresh reading's, unexplained by a point force at the tip (MuJoCo's ball tip meets the
    /// surface at its rim, and the friction there turns the wrist: 0.05 N·m that, left out,
    /// dead-reckoned a stuck soft contact's wrist joint as moving, a false "encoder stuck");
    /// none while ridden through.
    /// Only what exceeds [`TIP_MOMENT_NOISE_NM`] counts (a soft dead band): the rest is the
    /// sensor's noise and the tool model's inertial error, which with coarse encoders pushed
    /// a PUMA's force max on `curved` from within 20 % to 21.5 %.
    pub fn predicted_moment(&self) -> Vector3<f64> {
        if !self.fresh {
            return Vector3::zeros();
        }
        let m = self.sensing.raw_tip_moment();
        let size = m.norm();
        if size <= TIP_MOMENT_NOISE_NM {
            return Vector3::zeros();
        }
        m * (1.0 - TIP_MOMENT_NOISE_NM / size)
    }

    /// Whether this tick's contact came from a fresh F/T sample (not ridden through).
    pub fn fresh(&self) -> bool {
        self.fresh
    }

    /// How much the tip slid at the last fresh reading (0 sticking, 1 sliding).
    pub fn sliding(&self) -> f64 {
        self.sensing.sliding()
    }

    /// Whether the tip has slid since the normal was last taken afresh.
    pub fn slid(&self) -> bool {
        self.sensing.slid()
    }

    /// Moves the tared Fz by `step`, N (the bias observer).
    pub fn correct_bias(&mut self, step: f64) {
        self.sensing
            .adjust_force_bias(&Vector3::new(0.0, 0.0, step));
        self.bias_correction += step;
    }

    /// The bias observer's total correction so far, N.
    pub fn bias_correction(&self) -> f64 {
        self.bias_correction
    }

    /// The normal is taken afresh at the next touch (guessed as `guess` until then).
    pub fn forget_normal(&mut self, guess: Vector3<f64>) {
        self.sensing.forget_normal(guess);
    }

    /// The normal is held as it is (contact lost), or follows the readings again.
    pub fn hold_normal(&mut self, hold: bool) {
        if hold {
            self.sensing.hold_normal();
        } else {
            self.sensing.release_normal();
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Vector6;
    use visforce_model::{puma560, JointVector};

    use super::super::terms::ModelTerms;
    use super::*;

    /// The controller's force sensing of the stylus.
    fn params() -> ForceSensingParams {
        super::super::fixtures::plain_params().sensing
    }

    fn pressing(lambda: f64, at: Vector3<f64>) -> ContactSensing {
        let mut s = ContactSensing::new(params(), Vector3::z());
        s.last = Some((
            ContactEstimate {
                force: Vector3::z() * lambda,
                normal: Vector3::z(),
                normal_rate: Vector3::x(),
                lambda,
                moment_residual: 0.0,
            },
            at,
        ));
        s
    }

    #[test]
    fn riding_through_moves_lambda_by_the_stiffness_times_the_travel_into_the_surface() {
        let at = Vector3::new(0.6, 0.0, 0.1);
        let mut s = pressing(3.0, at);
        // 0.1 mm further in on a 1e4 N/m surface: 1 N more.
        let c = s.ride_through(&(at - Vector3::z() * 1e-4), Some(1e4), -Vector3::z(), None);
        assert!((c.lambda - 4.0).abs() < 1e-9, "{}", c.lambda);
        assert!((c.force - Vector3::z() * c.lambda).norm() < 1e-12);
        assert_eq!(c.normal_rate, Vector3::zeros());
        // Out of the surface λ does not go below zero; without a stiffness it stays.
        let c = s.ride_through(&(at + Vector3::z() * 1e-2), Some(1e4), -Vector3::z(), None);
        assert_eq!(c.lambda, 0.0);
        assert_eq!(s.ride_through(&at, None, -Vector3::z(), None).lambda, 3.0);
    }

    #[test]
    fn riding_through_keeps_the_friction_the_last_reading_showed_while_pressing() {
        let at = Vector3::new(0.6, 0.0, 0.1);
        let mut s = pressing(3.0, at);
        // The last reading: 3 N along the normal and 0.9 N of friction along −x.
        if let Some((c, _)) = s.last.as_mut() {
            c.force = Vector3::new(-0.9, 0.0, 3.0);
        }
        let c = s.ride_through(&(at - Vector3::z() * 1e-4), Some(1e4), -Vector3::z(), None);
        assert!(
            (c.force - Vector3::new(-0.9, 0.0, 4.0)).norm() < 1e-9,
            "{}",
            c.force
        );
        // The friction stage's cancelled force, where there is one: released to 0.3 N.
        let held = Some(Vector3::new(-0.3, 0.0, 0.0));
        let c = s.ride_through(&(at - Vector3::z() * 1e-4), Some(1e4), -Vector3::z(), held);
        assert!(
            (c.force - Vector3::new(-0.3, 0.0, 4.0)).norm() < 1e-9,
            "{}",
            c.force
        );
        // Off the surface, no friction either.
        let c = s.ride_through(&(at + Vector3::z() * 1e-2), Some(1e4), -Vector3::z(), held);
        assert_eq!(c.force, Vector3::zeros());
    }

    #[test]
    fn riding_through_before_any_estimate_is_no_contact() {
        let mut s = ContactSensing::new(params(), Vector3::z());
        let c = s.ride_through(&Vector3::zeros(), Some(1e4), Vector3::x(), None);
        assert_eq!(c, no_contact(Vector3::x()));
    }

    #[test]
    fn the_tool_at_rest_does_not_accelerate_and_a_spinning_one_turns_its_mass_inwards() {
        let model = puma560();
        let mut stage = ModelTerms::new(&model);
        let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
        let zero = JointVector::zeros();
        let terms = stage.at(&model, &q, &zero).unwrap();
        let m = tool_motion(&params(), &terms, &zero);
        assert!(m.acceleration.norm() < 1e-12);
        assert_eq!(m.admittance, Matrix3::zeros());
        // Joint 6 alone spinning at ω: the centripetal acceleration ω² r_⊥ towards its axis.
        let mut qd = zero;
        qd[5] = 2.0;
        let terms = stage.at(&model, &q, &qd).unwrap();
        let m = tool_motion(&params(), &terms, &zero);
        let omega = terms.twist.fixed_rows::<3>(3).into_owned();
        let r = terms.base_rot_flange * (params().tool_com - params().tip);
        let expected = terms.arm.jdot_qd.fixed_rows::<3>(0)
            + omega.cross(&omega.cross(&r))
            + terms.arm.jdot_qd.fixed_rows::<3>(3).cross(&r);
        assert!((m.acceleration - expected).norm() < 1e-12);
    }

    #[test]
    fn the_bias_observer_steps_towards_the_drift_the_residual_shows_and_is_clamped() {
        let model = puma560();
        let mut stage = ModelTerms::new(&model);
        let q = JointVector::from_column_slice(&[0.0, 0.8, -2.6, 0.0, -1.34, 0.0, 0.0]);
        let terms = stage.at(&model, &q, &JointVector::zeros()).unwrap();
        let axis = terms.base_rot_flange.column(2).into_owned();
        let g = terms.arm.jacobian.fixed_rows::<3>(0).transpose() * axis;
        // A tare 0.2 N off along the tool axis: τ_r = −g ε.
        let residual = -g * 0.2;
        let step = bias_step(
            &terms.arm.jacobian,
            &terms.base_rot_flange,
            &residual,
            0.5,
            1e-3,
        );
        assert!((step.unwrap() - 0.2 * 0.5e-3).abs() < 1e-12, "{step:?}");
        // A residual worth 10 N is a transient: at most 0.5 N of it is taken.
        let step = bias_step(
            &terms.arm.jacobian,
            &terms.base_rot_flange,
            &(-g * 10.0),
            1e3,
            1.0,
        );
        assert_eq!(step, Some(BIAS_ERROR_CLAMP_N));
        // An axis that moves no joint says nothing.
        let none = bias_step(
            &TaskJacobian::zeros(),
            &Matrix3::identity(),
            &residual,
            0.5,
            1e-3,
        );
        assert_eq!(none, None);
    }

    #[test]
    fn a_correction_is_added_up() {
        let mut s = ContactSensing::new(params(), Vector3::z());
        s.tare(
            &Vector6::zeros(),
            &Matrix3::identity(),
            &ToolMotion::at_rest(),
        );
        s.finish_tare();
        assert!(s.tared());
        s.correct_bias(0.1);
        s.correct_bias(-0.03);
        assert!((s.bias_correction() - 0.07).abs() < 1e-15);
    }

    #[test]
    fn the_slide_velocity_is_the_tips_measured_motion_and_forgets_a_gap() {
        let mut s = ContactSensing::new(params(), Vector3::z());
        let wrench = Vector6::zeros();
        let r = Matrix3::identity();
        let v = Vector3::new(0.01, -0.005, 0.0);
        for k in 0..200 {
            let tip = Vector3::new(0.6, 0.0, 0.1) + v * (k as f64 * 1e-3);
            s.update(&wrench, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        }
        // Ten time constants: the filter has settled on the tip's velocity.
        assert!((s.slide_velocity.value() - v).norm() < 1e-6);
        // After a silent F/T the next sample's tip is not compared with the last one's.
        let _ = s.ride_through(&Vector3::zeros(), None, Vector3::z(), None);
        let before = s.slide_velocity.value();
        let far = Vector3::new(0.7, 0.1, 0.1);
        s.update(&wrench, &r, &ToolMotion::at_rest(), &far, 1e-3);
        assert!(s.slide_velocity.value().norm() < before.norm());
    }

    #[test]
    fn the_friction_torque_takes_the_frictions_power_out() {
        let m = puma560();
        let mut terms = ModelTerms::new(&m);
        let q = JointVector::from_column_slice(&[0.1, 0.7, -2.4, 0.3, -1.2, 0.4, 0.0]);
        let qd = JointVector::from_column_slice(&[0.2, -0.1, 0.3, 0.5, -0.4, 0.2, 0.0]);
        let t = terms.at(&m, &q, &qd).expect("terms");
        let v = t.tip.velocity;
        let f = Vector3::new(-0.4, 0.3, 0.1);
        for share in [0.0, 0.5, 1.0] {
            let tau = friction_torque(&t.arm.jacobian, &f, share);
            assert!((tau.dot(&qd) + share * f.dot(&v)).abs() < 1e-12);
        }
        assert_eq!(
            friction_torque(&t.arm.jacobian, &Vector3::zeros(), 1.0),
            JointVector::zeros()
        );
    }

    #[test]
    fn the_surface_holds_a_tip_that_does_not_slide_under_a_leaning_force() {
        let n = Vector3::z();
        let contact = |tangential: f64| ContactEstimate {
            force: Vector3::new(tangential, 0.0, 3.0),
            normal: n,
            normal_rate: Vector3::zeros(),
            lambda: 3.0,
            moment_residual: 0.0,
        };
        assert!(held_by_surface(&contact(0.3), 0.0, 0.02));
        // Sliding, or a force along the normal, or no contact: not held.
        assert!(!held_by_surface(&contact(0.3), 0.5, 0.02));
        assert!(!held_by_surface(&contact(0.01), 0.0, 0.02));
        assert!(!held_by_surface(&no_contact(n), 0.0, 0.02));
    }

    #[test]
    fn the_observers_take_a_stiff_light_contacts_normal_force_low_passed() {
        assert_eq!(quiet_normal_share(1e3, 1.0), 0.0);
        assert_eq!(quiet_normal_share(1e5, 1.0), 1.0);
        assert_eq!(quiet_normal_share(1e5, 12.0), 0.0);
        assert!((quiet_normal_share(2e4, 7.5) - 0.25).abs() < 1e-12);
        let mut s = ContactSensing::new(params(), Vector3::z());
        let r = Matrix3::identity();
        let tip = Vector3::new(0.6, 0.0, 0.1);
        let weight = Vector6::new(0.0, 0.0, -0.2 * 9.81, 0.0, 0.0, 0.0);
        s.update(&weight, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        // A step along the normal and across it: on a stiff surface pressed lightly only the
        // part across it is taken raw.
        let pushed = weight + Vector6::new(-1.0, 0.0, -3.0, 0.0, 0.0, 0.0);
        let c = s.update(&pushed, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        let raw = s.predicted_force(&c);
        let quiet = s.observer_force(&c, Some(1e5), 2.0);
        let n = c.normal;
        assert!((n.dot(&quiet) - n.dot(&c.force)).abs() < 1e-12);
        assert!((n.dot(&raw) - n.dot(&c.force)).abs() > 0.5);
        assert!(((quiet - n * n.dot(&quiet)) - (raw - n * n.dot(&raw))).norm() < 1e-12);
        // Soft, heavy, or with no estimate: the raw reading.
        assert_eq!(s.observer_force(&c, Some(2e3), 2.0), raw);
        assert_eq!(s.observer_force(&c, Some(1e5), 15.0), raw);
        assert_eq!(s.observer_force(&c, None, 2.0), raw);
    }

    #[test]
    fn the_observers_predict_with_the_fresh_reading_unfiltered_or_the_ridden_estimate() {
        let mut s = ContactSensing::new(params(), Vector3::z());
        let r = Matrix3::identity();
        let tip = Vector3::new(0.6, 0.0, 0.1);
        // The first reading initialises the low-pass; a step in the second is only partly in
        // the filtered force but whole in the prediction's.
        let weight = Vector6::new(0.0, 0.0, -0.2 * 9.81, 0.0, 0.0, 0.0);
        s.update(&weight, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        let pushed = weight + Vector6::new(0.0, 0.0, -3.0, 0.0, 0.0, 0.0);
        let c = s.update(&pushed, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        let predicted = s.predicted_force(&c);
        assert!((predicted - s.sensing.raw_force()).norm() == 0.0);
        assert!(
            (predicted - c.force).norm() > 1.0,
            "{predicted} {}",
            c.force
        );
        assert_eq!(s.predicted_moment(), Vector3::zeros());
        // A reading whose moment a point force at the tip does not explain: predicted with it.
        let twisted = pushed + Vector6::new(0.0, 0.0, 0.0, 0.05, 0.0, 0.0);
        s.update(&twisted, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        let beyond = 0.05 - TIP_MOMENT_NOISE_NM;
        assert!((s.predicted_moment() - Vector3::new(beyond, 0.0, 0.0)).norm() < 1e-12);
        // Within the noise: none.
        let noise = pushed + Vector6::new(0.0, 0.0, 0.0, 0.5 * TIP_MOMENT_NOISE_NM, 0.0, 0.0);
        s.update(&noise, &r, &ToolMotion::at_rest(), &tip, 1e-3);
        assert_eq!(s.predicted_moment(), Vector3::zeros());
        let ridden = s.ride_through(&tip, None, Vector3::z(), None);
        assert_eq!(s.predicted_force(&ridden), ridden.force);
        assert_eq!(s.predicted_moment(), Vector3::zeros());
    }
}
