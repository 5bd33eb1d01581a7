//! Re-measuring the surface stiffness after the contact has changed (SPEC §3 fits it while
//! making contact; this keeps it true while tracking).
//!
//! At constant force a surface that softens and one that recedes look the same: the tip
//! travels and the force comes back to λ_d; only a change of force against travel tells the
//! stiffness. So the controller watches the force error: when it has left a band
//! ([`ProbeParams::change_fraction`]) for long enough to be a change of the contact rather than
//! noise, and the loop has settled again, a short smooth force bump
//! `λ_ref = λ_d (1 + a·½(1 − cos 2πτ/T))` gives the stiffness fit the excitation it needs. The
//! bump costs `a·λ_d` of force error for `T`, once per change.

/// When and how the stiffness is probed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeParams {
    /// A change of the contact: `|λ_d − λ| > change_fraction·λ_d` for `change_s`.
    pub change_fraction: f64,
    pub change_s: f64,
    /// Settled again: `|λ_d − λ| < settle_fraction·λ_d` for `settle_s`.
    pub settle_fraction: f64,
    pub settle_s: f64,
    /// While the stiffness is in doubt (any change of the contact, until the bump has measured
    /// it) the force-loop gains are placed for `doubt_factor × k̂` (the softest the change may
    /// have made it: the loop stays stable on any stiffer one).
    pub doubt_factor: f64,
    /// Bump height as a fraction of λ_d, and its duration, s (0 amplitude: never probe).
    pub amplitude: f64,
    pub duration_s: f64,
    /// The fit goes on this long after the bump, s: the loop follows it with a lag.
    pub tail_s: f64,
}

impl Default for ProbeParams {
    fn default() -> Self {
        Self {
            change_fraction: 0.1,
            change_s: 0.03,
            settle_fraction: 0.03,
            settle_s: 0.1,
            doubt_factor: 0.2,
            amplitude: 0.03,
            duration_s: 0.3,
            tail_s: 0.3,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// Nothing has changed; `since` is when the error left the change band, if it has.
    Watching { since: Option<f64> },
    /// The contact changed; `since` is when the error entered the settle band, if it has.
    Settling { since: Option<f64> },
    /// The bump, started at `start`.
    Probing { start: f64 },
}

/// What the caller does with the stiffness fit on this tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeEvent {
    None,
    /// A bump starts: restart the fit.
    Start,
    /// The bump is over: take the fit.
    Finish,
}

/// The change detector and the bump's schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessProbe {
    params: ProbeParams,
    phase: Phase,
    probes: u32,
}

impl StiffnessProbe {
    pub fn new(params: ProbeParams) -> Self {
        Self {
            params,
            phase: Phase::Watching { since: None },
            probes: 0,
        }
    }

    /// Back to watching (a new contact, a pause): a bump under way is abandoned.
    pub fn reset(&mut self) {
        self.phase = Phase::Watching { since: None };
    }

    /// Bumps started so far.
    pub fn probes(&self) -> u32 {
        self.probes
    }

    /// Whether the contact may have changed since the stiffness was last measured (the force
    /// left its band for a change, and the probe has not measured it yet): the stiffness is
    /// in doubt. Which way it went the force does not tell: a 50 kN/m cylinder softening 5×
    /// over 0.5 s held the force within 7 % while it did, and the loop, placed for the stiff
    /// contact, then overshot by 21 % — a rise that read as a stiffer surface, so the gains
    /// stayed placed for it and the force took 0.58 s to settle (0.13 s with the doubt).
    pub fn contact_changed(&self) -> bool {
        !matches!(self.phase, Phase::Watching { .. })
    }

    /// Whether a bump is under way.
    pub fn probing(&self) -> bool {
        matches!(self.phase, Phase::Probing { .. })
    }

    /// Advances with the force error as a fraction of λ_d, `(λ_d − λ)/λ_d`, at time `t`.
    pub fn update(&mut self, t: f64, error_fraction: f64) -> ProbeEvent {
        let p = &self.params;
        if p.amplitude <= 0.0 {
            return ProbeEvent::None;
        }
        let e = error_fraction.abs();
        match self.phase {
            Phase::Watching { since } => {
                let since = (e > p.change_fraction).then(|| since.unwrap_or(t));
                self.phase = match since {
                    Some(s) if t - s >= p.change_s => Phase::Settling { since: None },
                    _ => Phase::Watching { since },
                };
                ProbeEvent::None
            }
            Phase::Settling { since } => {
                let since = (e < p.settle_fraction).then(|| since.unwrap_or(t));
                match since {
                    Some(s) if t - s >= p.settle_s => {
                        self.phase = Phase::Probing { start: t };
                        self.probes += 1;
                        ProbeEvent::Start
                    }
                    _ => {
                        self.phase = Phase::Settling { since };
                        ProbeEvent::None
                    }
                }
            }
            Phase::Probing { start, .. } if t - start >= p.duration_s + p.tail_s => {
                self.phase = Phase::Watching { since: None };
                ProbeEvent::Finish
            }
            Phase::Probing { .. } => ProbeEvent::None,
        }
    }

    /// The bump's `(λ_ref/λ_d − 1, its rate, its second derivative)` at `t` (zero outside a
    /// bump): `a·½(1 − cos 2πτ/T)`.
    pub fn offset(&self, t: f64) -> (f64, f64, f64) {
        let Phase::Probing { start, .. } = self.phase else {
            return (0.0, 0.0, 0.0);
        };
        let (a, period) = (self.params.amplitude, self.params.duration_s);
        let w = std::f64::consts::TAU / period;
        let tau = (t - start).clamp(0.0, period);
        (
            0.5 * a * (1.0 - (w * tau).cos()),
            0.5 * a * w * (w * tau).sin(),
            0.5 * a * w * w * (w * tau).cos(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 1e-3;

    /// Runs `probe` from `t` for `duration` s at a constant error; returns the events and
    /// the time reached.
    fn hold(probe: &mut StiffnessProbe, t: f64, duration: f64, e: f64) -> (Vec<ProbeEvent>, f64) {
        let mut events = Vec::new();
        let mut t = t;
        let end = t + duration;
        while t < end - 1e-12 {
            t += DT;
            match probe.update(t, e) {
                ProbeEvent::None => {}
                ev => events.push(ev),
            }
        }
        (events, t)
    }

    #[test]
    fn noise_and_short_excursions_never_probe() {
        let mut probe = StiffnessProbe::new(ProbeParams::default());
        let (ev, t) = hold(&mut probe, 0.0, 1.0, 0.05);
        assert!(ev.is_empty());
        // 20 ms outside the band, then back: not a change.
        let (ev, t) = hold(&mut probe, t, 0.02, 0.3);
        assert!(ev.is_empty());
        let (ev, _) = hold(&mut probe, t, 1.0, 0.0);
        assert!(ev.is_empty());
        assert_eq!(probe.probes(), 0);
    }

    #[test]
    fn a_change_then_a_settle_starts_one_bump_that_finishes_after_its_duration() {
        let p = ProbeParams::default();
        let mut probe = StiffnessProbe::new(p);
        assert!(!probe.contact_changed());
        let (ev, t) = hold(&mut probe, 0.0, 0.05, 0.4);
        assert!(ev.is_empty(), "no bump while the force is off");
        // The force fell: the stiffness is in doubt until the bump has measured it.
        assert!(probe.contact_changed());
        // Still outside the settle band: waiting.
        let (ev, t) = hold(&mut probe, t, 0.5, 0.05);
        assert!(ev.is_empty());
        let (ev, t) = hold(&mut probe, t, p.settle_s + 2.0 * DT, 0.0);
        assert_eq!(ev, vec![ProbeEvent::Start]);
        assert!(probe.probing());
        let (ev, t) = hold(&mut probe, t, p.duration_s + p.tail_s, 0.0);
        assert_eq!(ev, vec![ProbeEvent::Finish]);
        assert!(!probe.probing() && !probe.contact_changed());
        // Once per change.
        let (ev, _) = hold(&mut probe, t, 1.0, 0.0);
        assert!(ev.is_empty());
        assert_eq!(probe.probes(), 1);
    }

    #[test]
    fn a_force_that_rose_puts_the_stiffness_in_doubt_as_one_that_fell() {
        let mut probe = StiffnessProbe::new(ProbeParams::default());
        let (_, t) = hold(&mut probe, 0.0, 0.05, -0.4);
        assert!(probe.contact_changed() && !probe.probing());
        let (ev, _) = hold(&mut probe, t, 0.2, 0.0);
        assert_eq!(ev, vec![ProbeEvent::Start]);
        // Stiffer or softer, the contact changed until the bump has measured it.
        assert!(probe.probing() && probe.contact_changed());
    }

    #[test]
    fn the_bump_is_smooth_with_consistent_derivatives_and_zero_outside() {
        let p = ProbeParams::default();
        let mut probe = StiffnessProbe::new(p);
        assert_eq!(probe.offset(0.0), (0.0, 0.0, 0.0));
        let (_, mut t0) = hold(&mut probe, 0.0, 0.05, 0.4);
        while probe.update(t0 + DT, 0.0) != ProbeEvent::Start {
            t0 += DT;
            assert!(t0 < 1.0, "no bump");
        }
        t0 += DT;
        // Starts and peaks where it should.
        assert!(probe.offset(t0).0.abs() < 1e-12);
        let peak = probe.offset(t0 + 0.5 * p.duration_s).0;
        assert!((peak - p.amplitude).abs() < 1e-12);
        // Central differences of the offset match its rate and acceleration.
        let h = 1e-5;
        for frac in [0.1, 0.3, 0.6, 0.9] {
            let t = t0 + frac * p.duration_s;
            let (x0, v, a) = probe.offset(t);
            let (xp, vp, _) = probe.offset(t + h);
            let (xm, vm, _) = probe.offset(t - h);
            assert!(((xp - xm) / (2.0 * h) - v).abs() < 1e-6, "rate at {frac}");
            assert!(((vp - vm) / (2.0 * h) - a).abs() < 1e-4, "accel at {frac}");
            assert!(x0 >= 0.0 && x0 <= p.amplitude);
        }
    }

    #[test]
    fn a_reset_abandons_the_bump_and_zero_amplitude_never_probes() {
        let p = ProbeParams::default();
        let mut probe = StiffnessProbe::new(p);
        let (_, t) = hold(&mut probe, 0.0, 0.05, 0.4);
        let (_, t) = hold(&mut probe, t, p.settle_s + 2.0 * DT, 0.0);
        assert!(probe.probing());
        probe.reset();
        assert!(!probe.probing());
        assert_eq!(probe.offset(t), (0.0, 0.0, 0.0));
        let mut off = StiffnessProbe::new(ProbeParams {
            amplitude: 0.0,
            ..p
        });
        let (ev, t) = hold(&mut off, 0.0, 0.05, 0.4);
        let (ev2, _) = hold(&mut off, t, 1.0, 0.0);
        assert!(ev.is_empty() && ev2.is_empty());
    }
}
