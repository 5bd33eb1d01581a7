//! Encoder screening and the model residual (issue 7's fault catalogue): a joint reading that
//! jumps for a tick is replaced by the observer's prediction; a joint whose motion the model
//! cannot explain — its actuator saturated or blocked, or its encoder frozen — stops the task.
//!
//! The residual comes from the velocity observer. With the known torques and the measured
//! contact force in its prediction, an acceleration `a` the model does not explain leaves an
//! innovation `e = a/ω²` in the α–β correction (see [`crate::velocity`]), so the unexplained
//! joint torque is `τ_r = D(q) ω² e`, low-passed. On a healthy arm it is the encoder
//! quantisation seen through `D ω²` (≈ 0.03 N·m filtered at 6e-6 rad); a torque the actuator
//! did not deliver shows in full. A residual on a joint whose reading has not changed by a
//! single count is a frozen encoder (the joint moved; its reading did not); elsewhere it is
//! named an actuator that did not deliver (saturated or blocked).
//!
//! A frozen reading is also caught without waiting for the closed loop to react: from each
//! change of a joint's reading, the joint's displacement is dead-reckoned from its estimated
//! rate then and the model's accelerations since (`Δq = ∫(q̇₀ + ∫q̈_model)`); a reading that
//! has not moved while the model says the joint has moved `stuck_counts` counts (plus the
//! reckoning's own error, `2 ω · count` per second frozen, and the travel a small torque error
//! `δτ` causes, `½ (δτ/D_jj) t²`) is stuck.

use visforce_model::{JointMatrix, JointVector, MAX_DOF as NJ};

/// Thresholds of the monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMonitorParams {
    /// A reading this far from the prediction is a glitch, rad (1 mrad: 0.6 mm at the tip in
    /// one tick, 0.6 m/s — no joint of this arm moves so in 1 ms under these limits).
    pub glitch_rad: f64,
    /// Ticks in a row a joint's reading may be replaced before it is taken as it is.
    pub glitch_max_ticks: u32,
    /// Low-pass time constant of the residual torque, s.
    pub residual_time_constant: f64,
    /// Residual torque beyond which a joint's actuator did not deliver, N·m per joint.
    pub actuator_limit: JointVector,
    /// Residual torque on a joint whose reading is frozen beyond which its encoder is stuck, N·m.
    pub stuck_limit: f64,
    /// The encoder's count, rad (the controller's own encoder).
    pub count_rad: f64,
    /// Dead-reckoned displacement, in counts, of a joint whose reading has not changed,
    /// beyond which its encoder is stuck.
    pub stuck_counts: f64,
    /// A torque error the model may make on any joint even when exact to the arm (its
    /// contact force is measured, a second plant's contact carries a little mass), N·m: the
    /// dead reckoning of a frozen reading allows `½ (δτ/D_jj) t²`, the travel that error on
    /// the joint itself causes through its own inertia (other joints' errors coupled through
    /// D⁻¹ are not counted).
    pub reckoning_torque_error_nm: f64,
    /// How long a residual must persist, s.
    pub persist_s: f64,
    /// The residual is not judged for this long after the first reading (observer warm-up), s.
    pub warmup_s: f64,
    /// How far the model may be off, as a fraction of each joint's commanded torque: the
    /// actuator and stuck limits widen by `model_uncertainty·|τ|`, and the dead reckoning of
    /// frozen readings is off (0: the model is exact).
    pub model_uncertainty: f64,
}

impl Default for JointMonitorParams {
    fn default() -> Self {
        Self {
            glitch_rad: 1e-3,
            glitch_max_ticks: 3,
            residual_time_constant: 0.01,
            // Three times the largest residual of a healthy run with the PUMA's own 1e-4 rad
            // encoders (1.3 N·m on joints 1–2, 0.33 on 3, 0.05 on the wrist).
            actuator_limit: JointVector::from_column_slice(&[4.0, 4.0, 2.0, 0.5, 0.5, 0.5, 0.5]),
            stuck_limit: 0.5,
            count_rad: 6e-6,
            stuck_counts: 25.0,
            // MuJoCo's Panda, sitting still in contact within one count of joint 5 for 0.135
            // s, dead-reckoned 25 counts from a model bias of ≈ 1 mN·m; ten times that is
            // allowed.
            reckoning_torque_error_nm: 0.01,
            persist_s: 0.02,
            warmup_s: 0.02,
            model_uncertainty: 0.0,
        }
    }
}

/// A fault the monitor found (joints numbered from 1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JointFault {
    /// The joint's reading has not changed while the model says the joint moved.
    EncoderStuck {
        joint: usize,
        residual_nm: f64,
        frozen_s: f64,
    },
    /// The joint did not move as its commanded torque should have made it.
    ActuatorFault { joint: usize, residual_nm: f64 },
}

impl std::fmt::Display for JointFault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            JointFault::EncoderStuck {
                joint,
                residual_nm,
                frozen_s,
            } => write!(
                f,
                "encoder stuck: joint {joint} reading unchanged for {frozen_s:.3} s while the model sees it driven ({residual_nm:.2} N·m unexplained)"
            ),
            JointFault::ActuatorFault { joint, residual_nm } => write!(
                f,
                "actuator saturated or blocked: joint {joint} moves as if {residual_nm:.2} N·m of its torque were missing"
            ),
        }
    }
}

/// The monitor's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointMonitor {
    params: JointMonitorParams,
    start: Option<f64>,
    last_raw: Option<JointVector>,
    changed_at: [f64; NJ],
    replaced_ticks: [u32; NJ],
    glitches: u32,
    residual: JointVector,
    actuator_since: [Option<f64>; NJ],
    stuck_since: [Option<f64>; NJ],
    /// Since each joint's last reading change: its dead-reckoned rate and displacement.
    reckoned_rate: JointVector,
    reckoned_travel: JointVector,

    /// A reading changed this tick (the dead reckoning restarts in `update`).
    changed: [bool; NJ],
}

impl JointMonitor {
    /// A monitor that has seen no reading.
    pub fn new(params: JointMonitorParams) -> Self {
        Self {
            params,
            start: None,
            last_raw: None,
            changed_at: [0.0; NJ],
            replaced_ticks: [0; NJ],
            glitches: 0,
            residual: JointVector::zeros(),
            actuator_since: [None; NJ],
            stuck_since: [None; NJ],
            reckoned_rate: JointVector::zeros(),
            reckoned_travel: JointVector::zeros(),
            changed: [true; NJ],
        }
    }

    /// Readings replaced as glitches so far (a glitch of several ticks counts once).
    pub fn glitches(&self) -> u32 {
        self.glitches
    }

    /// Whether the warm-up after the first reading is over (the residual is meaningful).
    pub fn warmed_up(&self, t: f64) -> bool {
        self.start
            .is_some_and(|start| t - start >= self.params.warmup_s)
    }

    /// The low-passed unexplained joint torque, N·m.
    pub fn residual(&self) -> &JointVector {
        &self.residual
    }

    /// The reading to use at `t`: a joint that jumped more than `glitch_rad` from `predicted`
    /// takes the prediction, for at most `glitch_max_ticks` ticks in a row.
    pub fn screen(
        &mut self,
        t: f64,
        raw: &JointVector,
        predicted: Option<&JointVector>,
    ) -> JointVector {
        self.start.get_or_insert(t);
        match self.last_raw {
            None => self.changed_at = [t; NJ],
            Some(last) => {
                for j in 0..NJ {
                    self.changed[j] = raw[j] != last[j];
                    if self.changed[j] {
                        self.changed_at[j] = t;
                        self.reckoned_travel[j] = 0.0;
                    }
                }
            }
        }
        self.last_raw = Some(*raw);
        let Some(predicted) = predicted else {
            return *raw;
        };
        let mut used = *raw;
        for j in 0..NJ {
            let jumped = (raw[j] - predicted[j]).abs() > self.params.glitch_rad;
            if jumped && self.replaced_ticks[j] < self.params.glitch_max_ticks {
                if self.replaced_ticks[j] == 0 {
                    self.glitches += 1;
                }
                self.replaced_ticks[j] += 1;
                used[j] = predicted[j];
            } else {
                self.replaced_ticks[j] = 0;
            }
        }
        used
    }

    /// Advances the dead reckoning by the model's joint accelerations `qdd` over `dt`, with
    /// `qd` the estimated rates this tick (the rate a joint's reckoning starts from when its
    /// reading has just changed; below the estimate's noise, `2 ω count`, it starts at rest).
    pub fn reckon(&mut self, qd: &JointVector, qdd: &JointVector, omega: f64, dt: f64) {
        let noise = 2.0 * omega * self.params.count_rad;
        for j in 0..NJ {
            if self.changed[j] {
                self.reckoned_rate[j] = if qd[j].abs() > noise { qd[j] } else { 0.0 };
                self.reckoned_travel[j] = 0.0;
                self.changed[j] = false;
            }
            self.reckoned_rate[j] += qdd[j] * dt;
            self.reckoned_travel[j] += self.reckoned_rate[j] * dt;
        }
    }

    /// The arm is held still by what the measured wrench shows (the tool sticking to the
    /// surface): every joint's dead reckoning starts again from rest, so that a joint stopped
    /// by static friction is not taken for a frozen encoder (the residual still judges it).
    pub fn hold_reckoning(&mut self) {
        self.reckoned_rate = JointVector::zeros();
        self.reckoned_travel = JointVector::zeros();
    }

    /// Updates the residual from the observer's `innovation` (reading minus prediction, of the
    /// screened reading) with the joint-space inertia `mass` and the observer bandwidth
    /// `omega`; returns a fault once one has persisted. `τ_r = D ω² e`, low-passed; `torque`
    /// is the torque last commanded and `accounted` the model error already predicted with
    /// (a disturbance observer's, for [`JointMonitorParams::model_uncertainty`]): a fault is
    /// judged on `τ_r + accounted`, so that the observer cannot learn it away.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        t: f64,
        dt: f64,
        innovation: &JointVector,
        mass: &JointMatrix,
        omega: f64,
        torque: &JointVector,
        accounted: &JointVector,
    ) -> Option<JointFault> {
        let unexplained = mass * (innovation * (omega * omega));
        let a = dt / (self.params.residual_time_constant + dt);
        self.residual += (unexplained - self.residual) * a;
        let start = self.start.unwrap_or(t);
        if t - start < self.params.warmup_s {
            return None;
        }
        let persist = self.params.persist_s;
        let mut fault = None;
        for j in 0..NJ {
            let r = self.residual[j] + accounted[j];
            let frozen_s = t - self.changed_at[j];
            let model_torque = self.params.model_uncertainty * torque[j].abs();
            let stuck = frozen_s >= persist && r.abs() > self.params.stuck_limit + model_torque;
            self.stuck_since[j] = if stuck {
                Some(self.stuck_since[j].unwrap_or(t))
            } else {
                None
            };
            let over = r.abs() > self.params.actuator_limit[j] + model_torque;
            self.actuator_since[j] = if over {
                Some(self.actuator_since[j].unwrap_or(t))
            } else {
                None
            };
            if fault.is_some() {
                continue;
            }
            // The reckoning's own error grows with the uncertainty of the rate it started from
            // (the estimate's noise and lag, ≈ 2 ω count): that much travel is allowed too.
            let reckoned = self.reckoned_travel[j].abs();
            let count = self.params.count_rad.max(1e-9);
            // A model trusted only to `model_uncertainty` cannot dead-reckon (its error in one
            // joint's torque moves every joint through D⁻¹): a frozen reading is then caught by
            // its residual alone.
            // A small torque error the model makes (δτ) moves a light joint's reckoning too:
            // quadratically in the time frozen.
            let drift = 0.5 * self.params.reckoning_torque_error_nm / mass[(j, j)].max(1e-9)
                * frozen_s
                * frozen_s;
            let allowed = if self.params.model_uncertainty > 0.0 {
                f64::INFINITY
            } else {
                count * (self.params.stuck_counts + 2.0 * omega * frozen_s) + drift
            };
            let residual_on_frozen = self.stuck_since[j].is_some_and(|since| t - since >= persist);
            if reckoned > allowed || residual_on_frozen {
                fault = Some(JointFault::EncoderStuck {
                    joint: j + 1,
                    residual_nm: r,
                    frozen_s,
                });
            } else if self.actuator_since[j].is_some_and(|since| t - since >= persist) {
                fault = Some(JointFault::ActuatorFault {
                    joint: j + 1,
                    residual_nm: r,
                });
            }
        }
        fault
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn monitor() -> JointMonitor {
        JointMonitor::new(JointMonitorParams::default())
    }

    #[test]
    fn a_one_tick_jump_is_replaced_by_the_prediction_and_counted_once() {
        let mut m = monitor();
        let pred = JointVector::repeat(0.5);
        let mut raw = pred;
        assert_eq!(m.screen(0.0, &raw, Some(&pred)), raw);
        raw[2] += 0.05;
        let used = m.screen(0.001, &raw, Some(&pred));
        assert_eq!(used[2], pred[2]);
        assert_eq!(used[1], raw[1]);
        assert_eq!(m.glitches(), 1);
        assert_eq!(m.screen(0.002, &pred, Some(&pred)), pred);
        assert_eq!(m.glitches(), 1);
    }

    #[test]
    fn a_lasting_jump_is_taken_after_the_allowed_ticks() {
        let mut m = monitor();
        let pred = JointVector::zeros();
        let mut raw = pred;
        raw[0] = 0.1;
        for k in 0..3 {
            assert_eq!(m.screen(k as f64 * 1e-3, &raw, Some(&pred))[0], 0.0);
        }
        assert_eq!(m.screen(0.003, &raw, Some(&pred))[0], 0.1);
        assert_eq!(m.glitches(), 1);
    }

    #[test]
    fn small_innovations_pass_and_leave_no_fault() {
        let mut m = monitor();
        let mass = JointMatrix::identity() * 3.0;
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            let raw = JointVector::repeat(1e-3 * t);
            m.screen(t, &raw, Some(&raw));
            // Quantisation-sized innovations, alternating.
            let e = JointVector::repeat(if k % 2 == 0 { 3e-6 } else { -3e-6 });
            assert_eq!(
                m.update(
                    t,
                    1e-3,
                    &e,
                    &mass,
                    100.0,
                    &JointVector::zeros(),
                    &JointVector::zeros()
                ),
                None
            );
        }
        assert!(m.residual().amax() < 0.1);
    }

    #[test]
    fn a_torque_not_delivered_is_an_actuator_fault_after_it_persists() {
        let mut m = monitor();
        let mass = JointMatrix::identity() * 2.0;
        let mut found = None;
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            // Every joint moving, so that no reading looks frozen.
            m.screen(t, &JointVector::repeat(t), None);
            // 10 N·m missing on joint 4 (limit 2): e = τ/(D ω²).
            let mut e = JointVector::zeros();
            e[3] = -10.0 / (2.0 * 1e4);
            if let Some(f) = m.update(
                t,
                1e-3,
                &e,
                &mass,
                100.0,
                &JointVector::zeros(),
                &JointVector::zeros(),
            ) {
                found = Some((t, f));
                break;
            }
        }
        let (t, fault) = found.expect("no fault");
        assert!(
            matches!(fault, JointFault::ActuatorFault { joint: 4, .. }),
            "{fault}"
        );
        // After the warm-up and the persistence, within the filter's rise: inside 0.1 s.
        let p = JointMonitorParams::default();
        assert!(
            t >= p.warmup_s + p.persist_s - 1e-9 && t < 0.1,
            "found at {t}"
        );
        assert!(fault.to_string().contains("actuator saturated"));
    }

    #[test]
    fn a_residual_on_a_frozen_reading_is_a_stuck_encoder() {
        let mut m = monitor();
        let mass = JointMatrix::identity() * 2.0;
        let mut found = None;
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            let mut raw = JointVector::repeat(t);
            raw[1] = 0.3; // frozen
            m.screen(t, &raw, None);
            let mut e = JointVector::zeros();
            if t > 0.2 {
                e[1] = 1.0 / (2.0 * 1e4); // 1 N·m unexplained
            }
            if let Some(f) = m.update(
                t,
                1e-3,
                &e,
                &mass,
                100.0,
                &JointVector::zeros(),
                &JointVector::zeros(),
            ) {
                found = Some((t, f));
                break;
            }
        }
        let (t, fault) = found.expect("no fault");
        assert!(
            matches!(fault, JointFault::EncoderStuck { joint: 2, .. }),
            "{fault}"
        );
        assert!(t < 0.3, "found at {t}");
    }

    #[test]
    fn a_reading_that_stops_while_the_joint_moves_on_is_stuck_by_dead_reckoning() {
        let mut m = monitor();
        let mass = JointMatrix::identity();
        let (omega, dt, rate) = (100.0, 1e-3, 0.02);
        let count = JointMonitorParams::default().count_rad;
        let mut found = None;
        for k in 0..1000 {
            let t = k as f64 * dt;
            let true_q = rate * t;
            // Joint 5's encoder freezes at 0.5 s; the others read the truth.
            let frozen = if t < 0.5 { true_q } else { rate * 0.5 };
            let mut raw = JointVector::repeat((true_q / count).round() * count);
            raw[4] = (frozen / count).round() * count;
            m.screen(t, &raw, None);
            m.reckon(&JointVector::repeat(rate), &JointVector::zeros(), omega, dt);
            if let Some(f) = m.update(
                t,
                dt,
                &JointVector::zeros(),
                &mass,
                omega,
                &JointVector::zeros(),
                &JointVector::zeros(),
            ) {
                found = Some((t, f));
                break;
            }
        }
        let (t, fault) = found.expect("not detected");
        assert!(
            matches!(fault, JointFault::EncoderStuck { joint: 5, .. }),
            "{fault}"
        );
        // 25 counts at 0.02 rad/s: 7.5 ms after the freeze.
        assert!((0.505..0.52).contains(&t), "at {t}");
    }

    #[test]
    fn a_joint_the_surface_holds_still_is_not_reckoned_stuck() {
        // The same stop as above, but the tool is seen held by static friction from then on:
        // the reckoning starts again from rest every tick, and nothing is declared.
        let mut m = monitor();
        let mass = JointMatrix::identity();
        let (omega, dt, rate) = (100.0, 1e-3, 0.02);
        let count = JointMonitorParams::default().count_rad;
        for k in 0..1000 {
            let t = k as f64 * dt;
            let moving = t < 0.5;
            let q = if moving { rate * t } else { rate * 0.5 };
            m.screen(t, &JointVector::repeat((q / count).round() * count), None);
            if moving {
                m.reckon(&JointVector::repeat(rate), &JointVector::zeros(), omega, dt);
            } else {
                m.hold_reckoning();
            }
            let fault = m.update(
                t,
                dt,
                &JointVector::zeros(),
                &mass,
                omega,
                &JointVector::zeros(),
                &JointVector::zeros(),
            );
            assert_eq!(fault, None, "at {t}");
        }
    }

    /// Joint 5 of mass `d` sits still (its reading never changes) while the model predicts
    /// `accel` rad/s² for it: the time a stuck encoder is declared, if within 1 s.
    fn still_joint_declared_stuck_at(d: f64, accel: f64) -> Option<f64> {
        let mut m = monitor();
        let mut mass = JointMatrix::identity();
        mass[(4, 4)] = d;
        let mut accels = JointVector::zeros();
        accels[4] = accel;
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            m.screen(t, &JointVector::zeros(), None);
            m.reckon(&JointVector::zeros(), &accels, 100.0, 1e-3);
            let fault = m.update(
                t,
                1e-3,
                &JointVector::zeros(),
                &mass,
                100.0,
                &JointVector::zeros(),
                &JointVector::zeros(),
            );
            if fault.is_some() {
                return Some(t);
            }
        }
        None
    }

    #[test]
    fn a_small_model_error_on_a_light_still_joint_is_not_a_stuck_encoder() {
        // 1 mN·m of model error on a 0.05 kg·m² joint: 0.02 rad/s², which alone would have
        // dead-reckoned 25 counts (plus the rate noise) in ≈ 0.15 s.
        assert_eq!(still_joint_declared_stuck_at(0.05, 0.001 / 0.05), None);
        // A joint the model sees driven, 20 times that (0.4 rad/s²: 20 mN·m), is caught.
        let t = still_joint_declared_stuck_at(0.05, 0.4).expect("not detected");
        assert!(t < 0.2, "at {t}");
    }

    #[test]
    fn a_joint_at_rest_or_turning_back_is_not_stuck() {
        let mut m = monitor();
        let mass = JointMatrix::identity();
        let count = JointMonitorParams::default().count_rad;
        for k in 0..3000 {
            let t = k as f64 * 1e-3;
            // Joint 1 swings slowly through its turning points; the rest are still.
            let q = 2e-4 * (2.0 * t).sin();
            let qd = 4e-4 * (2.0 * t).cos();
            let qdd = -8e-4 * (2.0 * t).sin();
            let mut raw = JointVector::zeros();
            raw[0] = (q / count).round() * count;
            m.screen(t, &raw, None);
            let mut rates = JointVector::zeros();
            rates[0] = qd;
            let mut accels = JointVector::zeros();
            accels[0] = qdd;
            m.reckon(&rates, &accels, 100.0, 1e-3);
            assert_eq!(
                m.update(
                    t,
                    1e-3,
                    &JointVector::zeros(),
                    &mass,
                    100.0,
                    &JointVector::zeros(),
                    &JointVector::zeros()
                ),
                None,
                "t = {t}"
            );
        }
    }

    /// Runs a monitor for 0.4 s with `missing` N·m unexplained on joint 4 (D = 2, every joint
    /// moving) while `torque` is commanded; the fault found, if any.
    fn run_with_torque(
        params: JointMonitorParams,
        missing: f64,
        torque: f64,
    ) -> Option<JointFault> {
        let mut m = JointMonitor::new(params);
        let mass = JointMatrix::identity() * 2.0;
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            m.screen(t, &JointVector::repeat(t), None);
            let mut e = JointVector::zeros();
            e[3] = -missing / (2.0 * 1e4);
            if let Some(f) = m.update(
                t,
                1e-3,
                &e,
                &mass,
                100.0,
                &JointVector::repeat(torque),
                &JointVector::zeros(),
            ) {
                return Some(f);
            }
        }
        None
    }

    #[test]
    fn a_model_trusted_to_a_fraction_widens_the_actuator_limit_by_that_fraction_of_the_torque() {
        let exact = JointMonitorParams::default();
        let trusted = JointMonitorParams {
            model_uncertainty: 0.15,
            ..exact
        };
        // Joint 4's limit is 0.5 N·m; 3 N·m unexplained under 30 N·m commanded.
        assert!(matches!(
            run_with_torque(exact, 3.0, 30.0),
            Some(JointFault::ActuatorFault { joint: 4, .. })
        ));
        // 0.5 + 0.15 × 30 = 5 N·m: a 3 N·m model error passes, a 6 N·m fault does not.
        assert_eq!(run_with_torque(trusted, 3.0, 30.0), None);
        assert!(matches!(
            run_with_torque(trusted, 6.0, 30.0),
            Some(JointFault::ActuatorFault { joint: 4, .. })
        ));
    }

    #[test]
    fn a_fault_the_disturbance_observer_has_learnt_is_still_a_fault() {
        let params = JointMonitorParams {
            model_uncertainty: 0.1,
            ..JointMonitorParams::default()
        };
        let mut m = JointMonitor::new(params);
        let mass = JointMatrix::identity();
        let torque = JointVector::repeat(10.0);
        let mut learnt = JointVector::zeros();
        // Joint 4: 0.5 N·m limit + 0.1 × 10 N·m; the observer predicts with 1.2 (fine), then 3.
        for (k, value) in [(0, 1.2), (200, 3.0)] {
            learnt[3] = value;
            let mut found = None;
            for i in 0..200 {
                let t = (k + i) as f64 * 1e-3;
                m.screen(t, &JointVector::repeat(t), None);
                let zero = JointVector::zeros();
                found = found.or(m.update(t, 1e-3, &zero, &mass, 100.0, &torque, &learnt));
            }
            assert_eq!(
                found.is_some(),
                value > 1.5,
                "{value} N·m learnt: {found:?}"
            );
        }
    }

    #[test]
    fn a_model_trusted_to_a_fraction_does_not_dead_reckon() {
        let params = JointMonitorParams {
            model_uncertainty: 0.1,
            ..JointMonitorParams::default()
        };
        let mut m = JointMonitor::new(params);
        let mass = JointMatrix::identity();
        for k in 0..1000 {
            let t = k as f64 * 1e-3;
            // Joint 5's reading is frozen while the model says it moves at 0.02 rad/s.
            let mut raw = JointVector::repeat(t);
            raw[4] = 0.0;
            m.screen(t, &raw, None);
            m.reckon(
                &JointVector::repeat(0.02),
                &JointVector::zeros(),
                100.0,
                1e-3,
            );
            let zero = JointVector::zeros();
            assert_eq!(
                m.update(t, 1e-3, &zero, &mass, 100.0, &zero, &JointVector::zeros()),
                None,
                "t = {t}"
            );
        }
    }

    #[test]
    fn nothing_is_judged_during_the_warm_up() {
        let mut m = monitor();
        let mass = JointMatrix::identity();
        let e = JointVector::repeat(1.0);
        let warmup_ticks = (JointMonitorParams::default().warmup_s / 1e-3).round() as usize;
        for k in 0..warmup_ticks {
            let t = k as f64 * 1e-3;
            m.screen(t, &JointVector::repeat(t), None);
            assert_eq!(
                m.update(
                    t,
                    1e-3,
                    &e,
                    &mass,
                    100.0,
                    &JointVector::zeros(),
                    &JointVector::zeros()
                ),
                None
            );
        }
    }
}
