//! The metrics of SPEC §6 accumulated tick by tick: [`Metrics::tick`] sees what each control
//! tick reports and the simulator's truth at it, [`Metrics::contact`] every plant step's
//! contact, and [`Metrics::finish`] turns them, with what is known only at the end, into the
//! [`Summary`]. A new metric is a field here, its update and its line of the summary.

use visforce_control::{Gains, TaskState};
use visforce_model::{JointVector, MAX_DOF};

use super::summary::{GainReport, Summary};
use super::Stat;
use crate::camera_rig::FramesRejected;
use crate::scenario::{ControllerConfig, Guidance, Scenario};

/// The controller's tick, s (SPEC §1: 1 kHz): the unit of the time metrics.
const TICK_S: f64 = 1e-3;

/// What one control tick shows the metrics: the controller's report and the simulator's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickSample {
    /// The tick's time, s.
    pub t: f64,
    /// The task state the controller reported.
    pub state: TaskState,
    /// The true normal contact force λ, N.
    pub lambda_true: f64,
    /// The tip's distance from the true path, m, while tracking (`None` otherwise).
    pub path_error_m: Option<f64>,
    /// The true penetration into the surface, m (0 out of contact).
    pub penetration_m: f64,
    /// The controller's σ_min(J), whether it used damped least squares, its largest moment
    /// not explained by a tip contact (N·m), its joint model residual (N·m) and the gains in
    /// use (`K_f`, `K_dn`, `K_pf` scheduled or fixed).
    pub sigma_min: f64,
    pub damped: bool,
    pub moment_residual: f64,
    pub joint_residual: JointVector,
    pub gains: Gains,
    /// Time the controller's step took, ns.
    pub control_ns: f64,
    /// Whether an injected actuator limit cut the commanded torque.
    pub actuator_saturated: bool,
    /// With a stuck encoder injected: how far the true joint is from its frozen reading, rad.
    pub encoder_stuck_error_rad: Option<f64>,
}

/// What is known only at the end of a run: how it ended, and the controller's, the camera's
/// and the fault clock's final counts.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEnd {
    /// The time reached, s, and the wall time taken, s.
    pub duration_s: f64,
    pub wall_s: f64,
    pub interrupted: bool,
    /// The plant diverged: why (the run failed).
    pub diverged: Option<String>,
    /// The controller's final state, and why it failed if it did.
    pub final_state: TaskState,
    pub controller_failure: Option<String>,
    /// The controller's final counts and stiffness estimate (N/m).
    pub stiffness_probes: u32,
    pub ft_spikes_rejected: u32,
    pub encoder_glitches: u32,
    pub stiffness_estimate: Option<f64>,
    /// Vision guidance: the camera estimate's angle error (deg) and reprojection RMS (px),
    /// the recalibrations, and the frames dropped and refused.
    pub camera_angle_error_deg: Option<f64>,
    pub reprojection_rms_px: Option<f64>,
    pub recalibrations: u32,
    pub frames_dropped: u32,
    pub frames_rejected: FramesRejected,
    /// The origin of the fault times, once reached, s.
    pub faults_origin_s: Option<f64>,
    /// The length of the true path, m.
    pub path_length_m: f64,
}

/// The running metrics of one run.
#[derive(Debug, Clone)]
pub struct Metrics {
    scenario: String,
    seed: u64,
    guidance: Guidance,
    lambda_d: f64,
    max_duration_s: f64,
    controller: ControllerConfig,
    /// One encoder count, rad (the stuck-encoder threshold is 50 of them).
    encoder_count: f64,
    ticks: u64,
    control_ns: f64,
    force: Stat,
    path: Stat,
    penetration: Stat,
    first_contact: Option<f64>,
    in_contact: bool,
    losses: u32,
    lost_time: f64,
    hold_time: f64,
    track_time: f64,
    sigma_min: f64,
    damped_ticks: u64,
    moment_residual: f64,
    max_residual: [f64; MAX_DOF],
    dof: usize,
    peak_force: f64,
    ramp_peak: Option<f64>,
    ramp_end: Option<f64>,
    ramp_seen: bool,
    gains_at_ramp_end: Option<Gains>,
    done_since: Option<f64>,
    failed_since: Option<f64>,
    stuck_moved: Option<f64>,
    saturated_at: Option<f64>,
}

impl Metrics {
    /// The same metrics for an arm of `dof` joints (6 unless set): the residual has one value
    /// per joint.
    pub fn with_dof(mut self, dof: usize) -> Self {
        self.dof = dof.min(MAX_DOF);
        self
    }

    /// Empty metrics for a run of `scenario`.
    pub fn new(scenario: &Scenario) -> Self {
        Self {
            scenario: scenario.name.clone(),
            seed: scenario.seed,
            guidance: scenario.task.guidance,
            lambda_d: scenario.task.force_n,
            max_duration_s: scenario.sim.max_duration_s,
            controller: scenario.controller.clone(),
            encoder_count: scenario.encoder.resolution_rad.max(1e-9),
            ticks: 0,
            control_ns: 0.0,
            force: Stat::default(),
            path: Stat::default(),
            penetration: Stat::default(),
            first_contact: None,
            in_contact: false,
            losses: 0,
            lost_time: 0.0,
            hold_time: 0.0,
            track_time: 0.0,
            sigma_min: f64::INFINITY,
            damped_ticks: 0,
            moment_residual: 0.0,
            max_residual: [0.0; MAX_DOF],
            dof: 6,
            peak_force: 0.0,
            ramp_peak: None,
            ramp_end: None,
            ramp_seen: false,
            gains_at_ramp_end: None,
            done_since: None,
            failed_since: None,
            stuck_moved: None,
            saturated_at: None,
        }
    }

    /// When the task first reported `Done`, s.
    pub fn done_since(&self) -> Option<f64> {
        self.done_since
    }

    /// When the task first reported `Failed`, s.
    pub fn failed_since(&self) -> Option<f64> {
        self.failed_since
    }

    /// Takes one control tick.
    pub fn tick(&mut self, s: &TickSample) {
        let (t, state, lambda_true) = (s.t, s.state, s.lambda_true);
        self.ticks += 1;
        self.control_ns += s.control_ns;
        if let (Some(error), None) = (s.encoder_stuck_error_rad, self.stuck_moved) {
            if error >= 50.0 * self.encoder_count {
                self.stuck_moved = Some(t);
            }
        }
        if s.actuator_saturated {
            self.saturated_at.get_or_insert(t);
        }
        self.sigma_min = self.sigma_min.min(s.sigma_min);
        if t >= 0.1 && state != TaskState::Failed {
            for (m, r) in self.max_residual.iter_mut().zip(s.joint_residual.iter()) {
                *m = m.max(r.abs());
            }
        }
        if s.damped {
            self.damped_ticks += 1;
        }
        if !matches!(state, TaskState::Tare | TaskState::Approach) {
            self.moment_residual = self.moment_residual.max(s.moment_residual);
        }
        self.peak_force = self.peak_force.max(lambda_true);
        self.ramp(s);
        // The force metric (SPEC §6): true λ − λ_d from the end of the first ramp to `Done`.
        let force_window =
            self.ramp_end.is_some() && self.done_since.is_none() && state != TaskState::Failed;
        if force_window {
            self.force.add(lambda_true - self.lambda_d);
        }
        // The path metric and the penetration (SPEC §6): over the tracking phase.
        if state == TaskState::Track {
            if let Some(d) = s.path_error_m {
                self.path.add(d);
            }
            self.penetration.add(s.penetration_m);
            self.track_time += TICK_S;
        }
        if state == TaskState::Lost {
            self.lost_time += TICK_S;
        }
        if state == TaskState::Hold {
            self.hold_time += TICK_S;
        }
        match state {
            TaskState::Done => {
                self.done_since.get_or_insert(t);
            }
            TaskState::Failed => {
                self.failed_since.get_or_insert(t);
            }
            _ => {}
        }
    }

    /// The first ramp's peak force (over the ramp and the 0.5 s after it), its end and the
    /// gains then.
    fn ramp(&mut self, s: &TickSample) {
        let (t, state, lambda_true) = (s.t, s.state, s.lambda_true);
        if state == TaskState::Ramp && self.ramp_end.is_none() {
            self.ramp_peak = Some(self.ramp_peak.unwrap_or(0.0).max(lambda_true));
        }
        // The first ramp ends when the controller leaves it for anything but a loss
        // (tracking, or the on-surface camera pass, which the force metric includes).
        if self.ramp_end.is_none()
            && self.ramp_seen
            && !matches!(state, TaskState::Ramp | TaskState::Lost)
        {
            self.ramp_end = Some(t);
            self.gains_at_ramp_end = Some(s.gains);
        }
        self.ramp_seen |= state == TaskState::Ramp;
        if let Some(end) = self.ramp_end {
            if t - end <= 0.5 {
                self.ramp_peak = Some(self.ramp_peak.unwrap_or(0.0).max(lambda_true));
            }
        }
    }

    /// Takes one plant step's contact during the control tick of time `t`: whether the tip
    /// touches the surface (true `f_n > 0`). A loss is any end of contact after the first
    /// (SPEC §6: true `f_n = 0` after first contact).
    pub fn contact(&mut self, t: f64, touching: bool) {
        if touching && self.first_contact.is_none() {
            self.first_contact = Some(t);
        }
        if self.first_contact.is_some() && self.in_contact && !touching {
            self.losses += 1;
        }
        self.in_contact = touching;
    }

    /// The summary of the run (SPEC §6).
    pub fn finish(&self, end: RunEnd) -> Summary {
        let lambda_d = self.lambda_d;
        let pct = |x: Option<f64>| x.map(|v| 100.0 * v / lambda_d);
        let final_state = end.final_state;
        let c = &self.controller;
        let failure_reason = end.diverged.clone().or(end.controller_failure).or_else(|| {
            (final_state != TaskState::Done && !end.interrupted).then(|| {
                format!(
                    "sim.max_duration_s = {} reached in state {}",
                    self.max_duration_s,
                    final_state.as_str()
                )
            })
        });
        let t = end.duration_s;
        Summary {
            scenario: self.scenario.clone(),
            seed: self.seed,
            guidance: self.guidance,
            completed: final_state == TaskState::Done && end.diverged.is_none(),
            final_state: if end.diverged.is_some() {
                TaskState::Failed
            } else {
                final_state
            },
            lambda_d_n: lambda_d,
            force_rms_n: self.force.rms(),
            force_rms_pct: pct(self.force.rms()),
            force_max_pct: pct(self.force.max()),
            ramp_peak_pct: pct(self.ramp_peak),
            path_rms_mm: self.path.rms().map(|v| v * 1e3),
            path_max_mm: self.path.max().map(|v| v * 1e3),
            contact_losses: self.losses,
            lost_time_s: self.lost_time,
            first_contact_s: self.first_contact,
            camera_angle_error_deg: end.camera_angle_error_deg,
            reprojection_rms_px: end.reprojection_rms_px,
            recalibrations: end.recalibrations,
            recalibration_s: self.hold_time,
            frames_dropped: end.frames_dropped,
            stiffness_probes: end.stiffness_probes,
            frames_rejected: end.frames_rejected,
            penetration_mm: self.penetration.mean().map(|v| v * 1e3),
            min_jacobian_sigma: self.sigma_min,
            damped_least_squares_s: self.damped_ticks as f64 * TICK_S,
            max_moment_residual_nm: self.moment_residual,
            ft_spikes_rejected: end.ft_spikes_rejected,
            encoder_glitches: end.encoder_glitches,
            max_joint_residual_nm: self.max_residual[..self.dof].to_vec(),
            plant_notes: Vec::new(),
            peak_force_n: self.peak_force,
            faults_origin_s: end.faults_origin_s,
            failed_at_s: self.failed_since,
            encoder_stuck_moved_s: self.stuck_moved,
            actuator_saturated_s: self.saturated_at,
            // Mean speed (SPEC §6): the true path's length over the time spent tracking.
            mean_speed_mm_s: (final_state == TaskState::Done && self.track_time > 0.0)
                .then(|| end.path_length_m / self.track_time * 1e3),
            tracking_s: (self.track_time > 0.0).then_some(self.track_time),
            control_tick_ns: self.control_ns / self.ticks as f64,
            duration_s: t,
            wall_s: end.wall_s,
            realtime_factor: t / end.wall_s.max(1e-9),
            interrupted: end.interrupted,
            failure_reason,
            gains: GainReport {
                in_use: self.gains_at_ramp_end.unwrap_or(c.gains),
                scheduled: c.gain_schedule,
                stiffness_estimate_n_per_m: end.stiffness_estimate,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LAMBDA_D: f64 = 2.0;

    fn scenario() -> Scenario {
        let mut scenario = Scenario::default();
        scenario.task.force_n = LAMBDA_D;
        scenario.encoder.resolution_rad = 1e-5;
        scenario
    }

    /// A quiet tick: no contact, no residuals, the force gains 1, 2, 3.
    fn sample(t: f64, state: TaskState, lambda_true: f64) -> TickSample {
        TickSample {
            t,
            state,
            lambda_true,
            path_error_m: None,
            penetration_m: 0.0,
            sigma_min: 1.0,
            damped: false,
            moment_residual: 0.0,
            joint_residual: JointVector::zeros(),
            gains: Gains {
                kf: 1.0,
                kdn: 2.0,
                kpf: 3.0,
                ..Gains::default()
            },
            control_ns: 0.0,
            actuator_saturated: false,
            encoder_stuck_error_rad: None,
        }
    }

    fn end(final_state: TaskState) -> RunEnd {
        RunEnd {
            duration_s: 2.0,
            wall_s: 0.5,
            interrupted: false,
            diverged: None,
            final_state,
            controller_failure: None,
            stiffness_probes: 0,
            ft_spikes_rejected: 0,
            encoder_glitches: 0,
            stiffness_estimate: None,
            camera_angle_error_deg: None,
            reprojection_rms_px: None,
            recalibrations: 0,
            frames_dropped: 0,
            frames_rejected: FramesRejected::default(),
            faults_origin_s: None,
            path_length_m: 0.3,
        }
    }

    /// Ticks of `states` from `t0`, 1 ms apart, each with the true force of `lambda(t)`.
    fn feed(m: &mut Metrics, t0: f64, states: &[TaskState], lambda: impl Fn(f64) -> f64) {
        for (k, &state) in states.iter().enumerate() {
            let t = t0 + k as f64 * TICK_S;
            m.tick(&sample(t, state, lambda(t)));
        }
    }

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-9)
    }

    #[test]
    fn the_force_error_counts_from_the_end_of_the_first_ramp_to_done() {
        use TaskState::*;
        let mut m = Metrics::new(&scenario());
        // Approach and ramp far off λ_d: not counted; a loss during the ramp does not end it.
        feed(&mut m, 0.0, &[Approach, Ramp, Ramp, Lost, Ramp], |_| 0.5);
        // Tracking 1.0 and 3.0 alternately: |λ − λ_d| = 1 every tick; Done stops the window.
        for k in 0..4 {
            let lambda = if k % 2 == 0 { 1.0 } else { 3.0 };
            m.tick(&sample(0.005 + k as f64 * TICK_S, Track, lambda));
        }
        // The first tick in `Done` closes the window: counted; the next is not.
        m.tick(&sample(0.009, Done, 3.0));
        m.tick(&sample(0.010, Done, 10.0));
        let s = m.finish(end(Done));
        assert!(close(s.force_rms_n, 1.0), "{:?}", s.force_rms_n);
        assert!(close(s.force_rms_pct, 50.0));
        assert!(close(s.force_max_pct, 50.0));
        assert_eq!(s.peak_force_n, 10.0);
    }

    #[test]
    fn no_force_error_is_counted_after_a_failure_or_without_a_ramp() {
        use TaskState::*;
        let mut m = Metrics::new(&scenario());
        feed(&mut m, 0.0, &[Approach, Ramp, Track, Failed, Failed], |t| {
            if t < 0.0025 {
                2.0
            } else {
                9.0
            }
        });
        let s = m.finish(end(Failed));
        assert!(close(s.force_max_pct, 0.0), "{:?}", s.force_max_pct);
        assert_eq!(s.failed_at_s, Some(0.003));
        let mut never = Metrics::new(&scenario());
        feed(&mut never, 0.0, &[Approach, Approach], |_| 1.0);
        assert_eq!(never.finish(end(Approach)).force_rms_n, None);
    }

    #[test]
    fn the_ramp_peak_covers_the_ramp_and_the_half_second_after_it() {
        use TaskState::*;
        let mut m = Metrics::new(&scenario());
        m.tick(&sample(0.0, Ramp, 2.2));
        m.tick(&sample(0.001, Track, 2.4));
        m.tick(&sample(0.501, Track, 2.6));
        m.tick(&sample(0.502, Track, 5.0));
        let s = m.finish(end(Track));
        assert!(close(s.ramp_peak_pct, 130.0), "{:?}", s.ramp_peak_pct);
        assert_eq!(s.peak_force_n, 5.0);
    }

    #[test]
    fn path_and_penetration_count_while_tracking_only() {
        use TaskState::*;
        let mut m = Metrics::new(&scenario());
        for (t, state, d) in [
            (0.0, Ramp, 9e-3),
            (0.001, Track, 3e-4),
            (0.002, Track, -4e-4),
            (0.003, Hold, 9e-3),
        ] {
            m.tick(&TickSample {
                path_error_m: (state == Track).then_some(d),
                penetration_m: if state == Track { 6e-4 } else { 5e-3 },
                ..sample(t, state, 2.0)
            });
        }
        let s = m.finish(end(Done));
        assert!(
            close(s.path_rms_mm, (0.125f64).sqrt()),
            "{:?}",
            s.path_rms_mm
        );
        assert!(close(s.path_max_mm, 0.4));
        assert!(close(s.penetration_mm, 0.6));
        assert!(close(s.tracking_s, 0.002));
        assert!(close(s.recalibration_s.into(), 0.001));
        // 0.3 m in 2 ms of tracking, reported once done.
        assert!(close(s.mean_speed_mm_s, 150_000.0));
        let again = m.finish(end(Track));
        assert_eq!(again.mean_speed_mm_s, None);
    }

    #[test]
    fn contact_losses_count_ends_of_contact_after_the_first_touch() {
        let mut m = Metrics::new(&scenario());
        for (t, touching) in [
            (0.0, false),
            (0.001, false),
            (0.002, true),
            (0.002, true),
            (0.003, false),
            (0.004, true),
            (0.005, false),
            (0.006, false),
        ] {
            m.contact(t, touching);
        }
        feed(&mut m, 0.0, &[TaskState::Lost, TaskState::Lost], |_| 0.0);
        let s = m.finish(end(TaskState::Lost));
        assert_eq!(s.first_contact_s, Some(0.002));
        assert_eq!(s.contact_losses, 2);
        assert!(close(s.lost_time_s.into(), 0.002));
    }

    #[test]
    fn controller_health_metrics_keep_their_extremes() {
        use TaskState::*;
        let mut m = Metrics::new(&scenario());
        for (t, state, sigma, damped, moment, residual) in [
            (0.0, Tare, 0.5, false, 9.0, 9.0),
            (0.05, Approach, 0.4, true, 9.0, 9.0),
            (0.1, Track, 0.3, true, 0.2, -0.7),
            (0.2, Track, 0.6, false, 0.1, 0.5),
            (0.3, Failed, 0.6, false, 0.3, 8.0),
        ] {
            m.tick(&TickSample {
                sigma_min: sigma,
                damped,
                moment_residual: moment,
                joint_residual: JointVector::repeat(residual),
                control_ns: 100.0 * (t * 10.0 + 1.0),
                ..sample(t, state, 0.0)
            });
        }
        let s = m.finish(end(Failed));
        assert_eq!(s.min_jacobian_sigma, 0.3);
        assert!(close(s.damped_least_squares_s.into(), 0.002));
        assert_eq!(s.max_moment_residual_nm, 0.3);
        assert_eq!(s.max_joint_residual_nm, vec![0.7; 6]);
        // (100 + 150 + 200 + 300 + 400) / 5.
        assert!(
            (s.control_tick_ns - 230.0).abs() < 1e-9,
            "{}",
            s.control_tick_ns
        );
    }

    #[test]
    fn fault_times_are_the_first_tick_that_shows_them() {
        let mut m = Metrics::new(&scenario());
        // 50 counts of 1e-5 rad: 5e-4.
        for (t, error, saturated) in [(0.0, 1e-4, false), (0.001, 5e-4, true), (0.002, 9e-4, true)]
        {
            m.tick(&TickSample {
                encoder_stuck_error_rad: Some(error),
                actuator_saturated: saturated,
                ..sample(t, TaskState::Track, 0.0)
            });
        }
        let s = m.finish(end(TaskState::Track));
        assert_eq!(s.encoder_stuck_moved_s, Some(0.001));
        assert_eq!(s.actuator_saturated_s, Some(0.001));
    }

    #[test]
    fn the_gains_are_those_at_the_end_of_the_ramp_else_the_configured_ones() {
        use TaskState::*;
        let scenario = scenario();
        let mut m = Metrics::new(&scenario);
        let s = m.finish(end(Approach));
        assert_eq!(s.gains.in_use, scenario.controller.gains);
        feed(&mut m, 0.0, &[Ramp, Track], |_| 2.0);
        m.tick(&TickSample {
            gains: Gains {
                kf: 7.0,
                kdn: 8.0,
                kpf: 9.0,
                ..Gains::default()
            },
            ..sample(0.002, Track, 2.0)
        });
        let s = m.finish(end(Track));
        let g = s.gains.in_use;
        assert_eq!((g.kf, g.kdn, g.kpf), (1.0, 2.0, 3.0));
    }

    #[test]
    fn the_failure_reason_is_the_divergence_then_the_controller_then_the_time_limit() {
        let mut scenario = scenario();
        scenario.sim.max_duration_s = 60.0;
        let m = Metrics::new(&scenario);
        let diverged = m.finish(RunEnd {
            diverged: Some("simulator diverged".into()),
            controller_failure: Some("tip speed".into()),
            ..end(TaskState::Done)
        });
        assert!(!diverged.completed);
        assert_eq!(diverged.final_state, TaskState::Failed);
        assert_eq!(
            diverged.failure_reason.as_deref(),
            Some("simulator diverged")
        );
        let failed = m.finish(RunEnd {
            controller_failure: Some("tip speed".into()),
            ..end(TaskState::Failed)
        });
        assert_eq!(failed.failure_reason.as_deref(), Some("tip speed"));
        let timed_out = m.finish(end(TaskState::Track));
        assert_eq!(
            timed_out.failure_reason.as_deref(),
            Some("sim.max_duration_s = 60 reached in state track")
        );
        let interrupted = m.finish(RunEnd {
            interrupted: true,
            ..end(TaskState::Track)
        });
        assert_eq!(interrupted.failure_reason, None);
        let done = m.finish(end(TaskState::Done));
        assert!(done.completed && done.failure_reason.is_none());
        assert_eq!(done.realtime_factor, 4.0);
    }
}
