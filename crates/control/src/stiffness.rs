//! Surface stiffness from making contact (SPEC §3): a running least-squares line
//! `λ ≈ k·d + c` of the measured contact force against the tip's travel into the surface since
//! the first touch, `d = −n̂·X` with `X` the tip's displacement from its measured positions and
//! `n̂` the normal when the fit is read, so a usable estimate exists within a few milliseconds of
//! touching even a stiff surface — early enough to set the force-loop gains before the contact
//! can bounce. The intercept absorbs the unknown onset and the damping
//! force at touch. The estimate is taken at the end of the first force ramp.
//!
//! While tracking the force is held, and a held force carries no information on the stiffness
//! (a surface that softens and one that recedes look the same); after a change of the contact
//! the controller probes it with a small force bump ([`crate::probe`]), and the same fit,
//! restarted for the bump, replaces the estimate when the bump ends. The bump's fit has a third
//! regressor, time, `λ ≈ k·d + c + m·τ`: the loop may still be settling, or the surface still
//! creeping, and a drift of the travel at constant force would otherwise read as a softer
//! surface (the bump is even about its middle, a drift odd, so the two separate).

use nalgebra::{Matrix3, Matrix4, Matrix4x6, Matrix6, Vector3, Vector6};

/// Samples needed before the running estimate is used.
const MIN_SAMPLES: f64 = 5.0;
/// Travel needed before the running estimate is used, m.
const MIN_SPAN: f64 = 2e-6;
/// The largest relative standard error of the running slope (before the first estimate is
/// taken) that the force loop's gains are placed from ([`StiffnessEstimator::estimate`]).
pub const RUNNING_SPREAD: f64 = 0.1;
/// The stiffness an imprecise running fit is taken for at the least, N/m: SPEC §7's
/// stiffest surface. Travel too small to fit against the encoders' steps is what a stiff
/// surface shows, and gains placed for a surface stiffer than the real one are slow on it,
/// never unstable.
pub const IMPRECISE_STIFFNESS: f64 = 1e5;
/// Bounds of a plausible estimate, N/m.
const RANGE: (f64, f64) = (1e2, 1e7);

/// Running least-squares fit `λ ≈ k·d + c` (with `m·τ` in a probe's).
///
/// The travel `d` is the tip's displacement since the fit began, `X`, along the normal
/// estimate of the moment the fit is read, `d = −n̂·X`: the sums are kept over `w = (X, τ, 1,
/// λ)` and projected when read. (A probe, made while the tip slides along the path, keeps of
/// each tick's step only its part along that tick's normal.) On a surface with friction the normal is known only once the
/// tip has slid (the force at rest leans anywhere in the friction cone, [`crate::force`]);
/// travel along the surface read through a normal 9° off would pass for depth (on a 30° slope
/// a Panda's approach read 10 kN/m as 4.3 kN/m), and the projection at the end takes it out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StiffnessEstimator {
    travel: Vector3<f64>,
    normal: Vector3<f64>,
    /// `Σ w wᵀ` with `w = (X, τ, 1, λ)`.
    sums: Matrix6<f64>,
    /// The estimate taken at the end of the first ramp or of the latest probe.
    taken: Option<f64>,
    collecting: bool,
    /// A probe's fit is under way (time a regressor), and the time since its start, s.
    probe: Option<f64>,
    /// The tip's measured position at the last tick of the first ramp's fit.
    last_position: Option<Vector3<f64>>,
    /// The least stiffness the surface has shown, N/m: raised by [`Self::stiffer`] (the
    /// force beat on the estimate below it); no fit taken after goes under it.
    floor: f64,
    /// The first ramp's first and latest force samples, N.
    first_lambda: Option<f64>,
    last_lambda: f64,
    /// The first ramp's secant stiffness, N/m, while no probe or beat has replaced the fit
    /// ([`Self::depth_stiffness`]).
    secant: Option<f64>,
}

impl StiffnessEstimator {
    /// An empty estimator, collecting.
    pub fn new() -> Self {
        Self {
            travel: Vector3::zeros(),
            normal: Vector3::z(),
            sums: Matrix6::zeros(),
            taken: None,
            collecting: true,
            probe: None,
            last_position: None,
            floor: RANGE.0,
            first_lambda: None,
            last_lambda: 0.0,
            secant: None,
        }
    }

    /// Adds one tick of contact: the force magnitude λ, the tip velocity and the normal
    /// (ignored unless a fit is being collected).
    pub fn add(&mut self, lambda: f64, velocity: &Vector3<f64>, normal: &Vector3<f64>, dt: f64) {
        if !self.collecting {
            return;
        }
        self.travel(velocity, normal, dt);
        if self.probe.is_none() {
            self.first_lambda.get_or_insert(lambda);
            self.last_lambda = lambda;
        }
        let tau = self.probe.unwrap_or(0.0);
        let x = self.travel;
        let w = Vector6::new(x.x, x.y, x.z, tau, 1.0, lambda);
        self.sums += w * w.transpose();
    }

    /// One tick of the first ramp's press, the tip at `position` (measured): a sample, its
    /// travel the displacement since the last tick's position. Integrated, the estimated tip
    /// velocity drifted: on a 100 kN/m slope pressed to 13 N (132 µm) a Panda's read 2.4× the
    /// depth (k̂ 41 kN/m), and 23 of the 400 envelope cases ended with k̂ more than 20 % off;
    /// from the positions, 4 (the encoders' 6 µrad quantise the tip to a few µm, which the fit
    /// averages over hundreds of samples).
    pub fn press(&mut self, lambda: f64, position: &Vector3<f64>, normal: &Vector3<f64>) {
        let step = self.step_to(position);
        self.add(lambda, &step, normal, 1.0);
    }

    /// One tick of the slide that finds the normal, the tip at `position` (measured): its
    /// travel as [`Self::press`]'s, and no sample (the force is then the force loop's, not
    /// the surface's).
    pub fn slide(&mut self, position: &Vector3<f64>, normal: &Vector3<f64>) {
        let step = self.step_to(position);
        self.travel(&step, normal, 1.0);
    }

    /// The displacement from the last measured position to `position` (zero for the first).
    fn step_to(&mut self, position: &Vector3<f64>) -> Vector3<f64> {
        if !self.collecting {
            return Vector3::zeros();
        }
        let last = self.last_position.replace(*position);
        last.map_or(Vector3::zeros(), |p| position - p)
    }

    /// One tick of travel without a sample, and the normal of the tick.
    pub fn travel(&mut self, velocity: &Vector3<f64>, normal: &Vector3<f64>, dt: f64) {
        if !self.collecting {
            return;
        }
        self.normal = *normal;
        match &mut self.probe {
            // A probe's tip slides along the path: only the travel along the normal of each
            // tick counts (centimetres along a curve read through the last normal would
            // swamp a 60 µm bump).
            Some(tau) => {
                *tau += dt;
                self.travel += normal * normal.dot(velocity) * dt;
            }
            // The first ramp's tip stays put but for the slide that finds the normal: all
            // of its travel, read through the normal at the end.
            None => self.travel += velocity * dt,
        }
    }

    /// `Σ z zᵀ` with `z = (d, τ, 1, λ)`, `d = −n̂·X` along the latest normal.
    fn projected(&self) -> Matrix4<f64> {
        let n = self.normal;
        let mut p = Matrix4x6::zeros();
        p[(0, 0)] = -n.x;
        p[(0, 1)] = -n.y;
        p[(0, 2)] = -n.z;
        p[(1, 3)] = 1.0;
        p[(2, 4)] = 1.0;
        p[(3, 5)] = 1.0;
        p * self.sums * p.transpose()
    }

    fn fit(&self) -> Option<f64> {
        let z = self.projected();
        if self.probe.is_some() {
            return Self::probe_fit(&z);
        }
        let (n, sx, sy, sxx, sxy) = (z[(2, 2)], z[(0, 2)], z[(3, 2)], z[(0, 0)], z[(0, 3)]);
        if n < MIN_SAMPLES {
            return None;
        }
        let denom = n * sxx - sx * sx;
        // Spread of the travel: √(denom)/n is its standard deviation.
        if denom <= (MIN_SPAN * n).powi(2) {
            return None;
        }
        let slope = (n * sxy - sx * sy) / denom;
        (slope.is_finite() && slope > 0.0).then(|| slope.clamp(RANGE.0, RANGE.1))
    }

    /// The samples in the fit under way.
    fn samples(&self) -> f64 {
        self.sums[(4, 4)]
    }

    /// The first ramp's fit's relative standard error `se(k̂)/k̂`, from its residual
    /// (`se² = RSS/((n − 2) S_dd)`, the samples taken as independent); none without a fit.
    fn spread(&self) -> Option<f64> {
        let z = self.projected();
        let n = z[(2, 2)];
        if self.probe.is_some() || n < MIN_SAMPLES {
            return None;
        }
        let (sx, sy) = (z[(0, 2)], z[(3, 2)]);
        let cxx = z[(0, 0)] - sx * sx / n;
        let cxy = z[(0, 3)] - sx * sy / n;
        let cyy = z[(3, 3)] - sy * sy / n;
        if cxx <= 0.0 {
            return None;
        }
        let slope = cxy / cxx;
        let rss = (cyy - slope * cxy).max(0.0);
        let spread = (rss / ((n - 2.0) * cxx)).sqrt() / slope.abs();
        spread.is_finite().then_some(spread)
    }

    /// `k` of the least-squares `λ ≈ k·d + m·τ + c` from `Σ z zᵀ`, `z = (d, τ, 1, λ)`.
    fn probe_fit(sums: &Matrix4<f64>) -> Option<f64> {
        let n = sums[(2, 2)];
        if n < MIN_SAMPLES {
            return None;
        }
        let a: Matrix3<f64> = sums.fixed_view::<3, 3>(0, 0).into_owned();
        let b = sums.fixed_view::<3, 1>(0, 3).into_owned();
        // The travel's spread left once time and the mean explain what they can: the Schur
        // complement of the (τ, 1) block, per sample.
        let tt = a.fixed_view::<2, 2>(1, 1).into_owned();
        let dt = a.fixed_view::<1, 2>(0, 1).into_owned();
        let residual = a[(0, 0)] - (dt * tt.try_inverse()? * dt.transpose())[(0, 0)];
        if residual <= MIN_SPAN * MIN_SPAN * n {
            return None;
        }
        let slope = a.lu().solve(&b)?[0];
        (slope.is_finite() && slope > 0.0).then(|| slope.clamp(RANGE.0, RANGE.1))
    }

    /// Takes the fit (end of the first ramp, end of a probe). Without an informative fit the
    /// previous estimate stays; before any estimate exists the fit goes on collecting.
    pub fn finish(&mut self) {
        self.last_position = None;
        match self.fit() {
            Some(k) => {
                self.secant = match self.probe {
                    None => self.secant_of(k),
                    Some(_) => None,
                };
                self.taken = Some(k.max(self.floor));
                self.collecting = false;
            }
            None if self.taken.is_none() => {}
            None => self.collecting = false,
        }
        if !self.collecting {
            self.probe = None;
        }
    }

    /// The first ramp's secant stiffness for the fit's slope `k`: the last force over the
    /// depth, `λ_end / (d_end + λ_first/k)` (SPEC §3, δ̂ = λ̂/k̂ held at the pressed force):
    /// the travel since the first sample along the normal, and the depth at that sample
    /// from the slope. `None` unless within a factor 2 of `k`.
    fn secant_of(&self, k: f64) -> Option<f64> {
        let first = self.first_lambda?;
        let depth = -self.normal.dot(&self.travel) + first / k;
        let secant = self.last_lambda / depth;
        (depth > 0.0 && secant.is_finite() && (0.5 * k..=2.0 * k).contains(&secant))
            .then_some(secant)
    }

    /// The stiffness that gives the tip's depth below the undeformed surface at the force
    /// held, `δ̂ = λ̂ / k` (SPEC §3): the first ramp's secant while it stands, else the
    /// estimate. A surface whose force is not linear in the depth (foam stiffening, a soft
    /// contact's regularisation) is held at the secant's depth: on MuJoCo's 1 kN/m the slope
    /// over the ramp read 1022 N/m where 19.0 N held the tip 19.16 mm deep (992 N/m), and a
    /// Panda's tip on a 36° slope passed 0.3 mm beside the path for it.
    pub fn depth_stiffness(&self) -> Option<f64> {
        self.secant.or_else(|| self.estimate())
    }

    /// The contact was lost before the first estimate was taken: the fit starts afresh at
    /// the next touch (the travel so far, a slide's read through a normal friction still
    /// tilted, would pass for depth). An estimate already taken stays.
    pub fn forget(&mut self) {
        if self.taken.is_none() {
            *self = Self {
                floor: self.floor,
                ..Self::new()
            };
        }
    }

    /// Starts a new fit (a probe); the estimate in use stays until [`Self::finish`].
    pub fn restart(&mut self) {
        self.travel = Vector3::zeros();
        self.last_position = None;
        self.sums = Matrix6::zeros();
        self.probe = Some(0.0);
        self.collecting = true;
    }

    /// Drops a fit under way (a probe cut short); the estimate in use stays.
    pub fn abandon(&mut self) {
        self.last_position = None;
        if self.taken.is_some() {
            self.collecting = false;
            self.probe = None;
        }
    }

    /// The estimate: the running fit until the first one is taken (while its relative
    /// standard error is within [`RUNNING_SPREAD`]), then the one taken last. On a stiff
    /// surface pressed lightly the first ramp's travel is a few encoder steps (6.5 µm at
    /// 0.65 N on 100 kN/m), and its running slope read 300–4000 N/m on 50 kN/m: gains placed
    /// for that surface beat on the real one at 20 Hz through the slide.
    pub fn estimate(&self) -> Option<f64> {
        self.taken.or_else(|| match self.fit() {
            Some(k) => match self.spread() {
                Some(s) if s <= RUNNING_SPREAD => Some(k),
                _ => Some(k.max(IMPRECISE_STIFFNESS)),
            },
            // Pressed, but no slope to read (travel within the steps, or read backwards
            // through a normal the slide still turns): as imprecise.
            None => (self.samples() >= MIN_SAMPLES).then_some(IMPRECISE_STIFFNESS),
        })
    }

    /// The estimate taken, raised `factor` times (within the plausible range), and the floor
    /// of every estimate taken after: the force loop beats on a surface stiffer than the
    /// estimate ([`crate::chatter`]), and a probe's fit made while it beat (2.7 and 1.0 kN/m
    /// on a 1e5 N/m surface, each after one raised it to 43 kN/m) must not take it back.
    /// Nothing before an estimate is taken.
    pub fn stiffer(&mut self, factor: f64) {
        if let Some(k) = self.taken.as_mut() {
            if factor.is_finite() && factor > 0.0 {
                *k = (*k * factor).clamp(RANGE.0, RANGE.1);
                self.floor = self.floor.max(*k);
                self.secant = None;
            }
        }
    }

    /// Whether an estimate has been taken.
    pub fn is_final(&self) -> bool {
        self.taken.is_some()
    }
}

impl Default for StiffnessEstimator {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_the_slope_with_an_unknown_onset_and_a_damping_offset() {
        let n = Vector3::new(0.17, -0.3, 0.94).normalize();
        let mut est = StiffnessEstimator::new();
        let dt = 1e-3;
        let speed = 2e-3;
        let (k, b) = (5e3, 30.0);
        for step in 0..400 {
            let depth = 1e-5 + speed * dt * step as f64;
            let noise = if step % 2 == 0 { 0.01 } else { -0.01 };
            est.add(k * depth + b * speed + noise, &(-n * speed), &n, dt);
        }
        let running = est.estimate().unwrap();
        assert!((running - k).abs() < 0.02 * k, "{running}");
        est.finish();
        assert!(est.is_final());
        est.add(1e3, &(-n * 1.0), &n, dt);
        assert_eq!(est.estimate(), Some(running));
    }

    #[test]
    fn a_probe_replaces_the_estimate_and_an_abandoned_or_flat_one_keeps_it() {
        let n = Vector3::z();
        let dt = 1e-3;
        let mut est = StiffnessEstimator::new();
        for step in 0..400 {
            let depth = 2e-3 * dt * step as f64;
            est.add(5e3 * depth, &(-n * 2e-3), &n, dt);
        }
        est.finish();
        let first = est.estimate().unwrap();
        assert!((first - 5e3).abs() < 1.0);
        // Steady tracking adds nothing.
        est.add(3.0, &(-n * 1e-3), &n, dt);
        assert_eq!(est.estimate(), Some(first));
        // A bump on the softened surface (k = 1e3): out 60 µm and back, the damping force
        // (b = 30) odd in time. The old estimate holds until the bump ends.
        est.restart();
        let period = 0.3;
        let mut t = 0.0;
        while t < period {
            let w = std::f64::consts::TAU / period;
            // The loop still settling: the tip creeps in at 0.2 mm/s at constant force.
            let bump = 30e-6 * (1.0 - (w * t).cos());
            let bump_speed = 30e-6 * w * (w * t).sin();
            let force = 3.0 + 1e3 * bump + 30.0 * bump_speed;
            est.add(force, &(-n * (bump_speed + 2e-4)), &n, dt);
            assert_eq!(est.estimate(), Some(first));
            t += dt;
        }
        est.finish();
        let probed = est.estimate().unwrap();
        assert!((probed - 1e3).abs() < 30.0, "{probed}");
        // An abandoned probe and an uninformative one keep the estimate.
        est.restart();
        est.add(9.0, &(-n * 1.0), &n, dt);
        est.abandon();
        est.add(9.0, &(-n * 1.0), &n, dt);
        assert_eq!(est.estimate(), Some(probed));
        est.restart();
        for _ in 0..100 {
            est.add(3.0, &Vector3::zeros(), &n, dt);
        }
        est.finish();
        assert_eq!(est.estimate(), Some(probed));
    }

    #[test]
    fn travel_along_the_surface_read_through_a_wrong_normal_is_taken_out_once_it_is_right() {
        // 10 kN/m under z; the tip sinks 0.1 mm while it slides 2 mm along −x, the normal first
        // read 9° off (friction), then right.
        let (k, dt) = (1e4, 1e-3);
        let wrong = Vector3::new(9f64.to_radians().sin(), 0.0, 9f64.to_radians().cos());
        let mut est = StiffnessEstimator::new();
        let v = Vector3::new(-2e-3, 0.0, -1e-4);
        let mut depth = 0.0;
        for _ in 0..1000 {
            depth += 1e-4 * dt;
            est.add(k * depth, &v, &wrong, dt);
        }
        let misread = est.estimate().unwrap();
        assert!((misread - k).abs() > 0.5 * k, "{misread}");
        // The slide shows the normal; travel without samples, then one tick with it.
        for _ in 0..100 {
            est.travel(&Vector3::new(2e-3, 0.0, 0.0), &wrong, dt);
        }
        est.add(k * depth, &Vector3::zeros(), &Vector3::z(), dt);
        let right = est.estimate().unwrap();
        assert!((right - k).abs() < 1e-6 * k, "{right}");
    }

    #[test]
    fn the_first_ramp_reads_its_travel_from_the_positions_the_slide_without_samples() {
        // 50 kN/m under a normal tilted 24° (a cylinder's flank): pressed to 2 N, a slide of
        // 5 mm out and back along the tangent (its force the force loop's: 1 N, no sample
        // taken), then pressed on to 4 N.
        let k = 5e4;
        let n = Vector3::new(-24f64.to_radians().sin(), 0.0, 24f64.to_radians().cos());
        let tangent = Vector3::new(n.z, 0.0, -n.x);
        let mut est = StiffnessEstimator::new();
        let at = Vector3::new(0.48, 0.0, 0.2);
        let press = |est: &mut StiffnessEstimator, from: f64, to: f64| {
            let steps = 200;
            for i in 0..=steps {
                let lambda = from + (to - from) * f64::from(i) / f64::from(steps);
                est.press(lambda, &(at - n * (lambda / k)), &n);
            }
        };
        press(&mut est, 0.25, 2.0);
        let steps = 1667;
        for i in 0..2 * steps {
            let s = 5e-3 * f64::from(i.min(2 * steps - i)) / f64::from(steps);
            est.slide(&(at - n * (2.0 / k) + tangent * s), &n);
        }
        press(&mut est, 2.0, 4.0);
        let k_hat = est.estimate().unwrap();
        assert!((k_hat / k - 1.0).abs() < 1e-6, "{k_hat}");
        // Taken, the fit stops; a probe's restart forgets the last position, so the travel
        // along the path since is not read as depth.
        est.finish();
        assert_eq!(est.estimate(), Some(k_hat));
        est.restart();
        let far = at + tangent * 0.1;
        assert_eq!(est.step_to(&far), Vector3::zeros());
    }

    #[test]
    fn a_taken_estimate_is_raised_within_the_range_and_none_is_made_up() {
        let mut est = StiffnessEstimator::new();
        est.stiffer(4.0);
        assert_eq!(est.estimate(), None);
        let n = Vector3::z();
        for step in 0..400 {
            let depth = 2e-3 * 1e-3 * f64::from(step);
            est.add(3e3 * depth, &(-n * 2e-3), &n, 1e-3);
        }
        est.finish();
        let k = est.estimate().unwrap();
        est.stiffer(4.0);
        assert!((est.estimate().unwrap() / k - 4.0).abs() < 1e-12);
        for _ in 0..20 {
            est.stiffer(4.0);
        }
        assert_eq!(est.estimate(), Some(RANGE.1));
        est.stiffer(f64::NAN);
        assert_eq!(est.estimate(), Some(RANGE.1));
        // The raised estimate is the floor of a probe's fit taken after.
        let mut probed = StiffnessEstimator::new();
        for step in 0..400 {
            let depth = 2e-3 * 1e-3 * f64::from(step);
            probed.add(3e3 * depth, &(-n * 2e-3), &n, 1e-3);
        }
        probed.finish();
        probed.stiffer(4.0);
        let floor = probed.estimate().unwrap();
        probed.restart();
        for step in 0..400 {
            let depth = 2e-3 * 1e-3 * f64::from(step);
            probed.add(1e3 * depth, &(-n * 2e-3), &n, 1e-3);
        }
        probed.finish();
        assert_eq!(probed.estimate(), Some(floor));
    }

    #[test]
    fn the_depth_at_the_pressed_force_is_the_secants_and_a_probe_or_a_beat_drops_it() {
        // A foam that stiffens with depth, λ = c δ^1.3 (19 N at 19 mm), met at δ = 0.1 mm and
        // pressed to 19 mm along −n on a smoothstep in 4 s.
        let n = Vector3::new(0.0, -0.5, 0.75).normalize();
        let (touch, end) = (0.1e-3, 19e-3);
        let force = |d: f64| 19.0 * (d / end).powf(1.3);
        let press = |est: &mut StiffnessEstimator| {
            let start = Vector3::new(0.5, 0.0, 0.2);
            for step in 0..=4000 {
                let s = f64::from(step) / 4000.0;
                let depth = touch + (end - touch) * s * s * (3.0 - 2.0 * s);
                est.press(force(depth), &(start - n * (depth - touch)), &n);
            }
        };
        let mut est = StiffnessEstimator::new();
        press(&mut est);
        // Before the fit is taken, the depth is the running slope's.
        assert_eq!(est.depth_stiffness(), est.estimate());
        est.finish();
        let (slope, secant) = (est.estimate().unwrap(), est.depth_stiffness().unwrap());
        // The slope (1022 N/m) misses the depth at 19 N by 0.4 mm; the secant (1004 N/m) by
        // what the slope misjudges of the depth at the touch (0.08 mm).
        let lambda = force(end);
        assert!((lambda / slope - end).abs() > 0.3e-3, "{slope}");
        assert!((lambda / secant - end).abs() < 0.1e-3, "{secant}");
        // A beat on the estimate and a probe's fit each replace it: the depth follows them.
        let mut beaten = est;
        beaten.stiffer(2.0);
        assert_eq!(beaten.depth_stiffness(), beaten.estimate());
        est.restart();
        for step in 0..400 {
            let phase = f64::from(step) * std::f64::consts::PI / 400.0;
            let bump = 60e-6 * phase.sin();
            let rate = 60e-6 * std::f64::consts::PI / 0.4 * phase.cos();
            est.add(lambda + 1500.0 * bump, &(-n * rate), &n, 1e-3);
        }
        est.finish();
        assert!((est.estimate().unwrap() / 1500.0 - 1.0).abs() < 0.05);
        assert_eq!(est.depth_stiffness(), est.estimate());
    }

    #[test]
    fn a_contact_lost_before_the_estimate_starts_the_fit_afresh_and_one_after_keeps_it() {
        let n = Vector3::z();
        let at = Vector3::new(0.5, 0.0, 0.1);
        let mut est = StiffnessEstimator::new();
        // 20 kN/m pressed 50 µm, 3 mm of slide, and 20 µm more, read through a normal 5°
        // off: the running fit reads the slide as depth.
        let tilted = Vector3::new(5f64.to_radians().sin(), 0.0, 5f64.to_radians().cos());
        for i in 0..=100 {
            let d = 0.5e-6 * f64::from(i);
            est.press(2e4 * d, &(at - n * d), &tilted);
        }
        let slid = at + Vector3::x() * 3e-3;
        est.slide(&(slid - n * 50e-6), &tilted);
        for i in 0..=40 {
            let d = 50e-6 + 0.5e-6 * f64::from(i);
            est.press(2e4 * d, &(slid - n * d), &tilted);
        }
        let before = est.estimate();
        assert!(
            before.is_none_or(|k| (k / 2e4 - 1.0).abs() > 0.2),
            "{before:?}"
        );
        est.forget();
        assert_eq!(est.estimate(), None);
        // The next touch, 1 mm away, pressed 50 µm along the same normal: its own slope.
        let again = at + Vector3::x() * 1e-3;
        for i in 0..=100 {
            let d = 0.5e-6 * f64::from(i);
            est.press(0.3 + 2e4 * d, &(again - n * d), &tilted);
        }
        let k = est.estimate().unwrap();
        assert!((k / 2e4 - 1.0).abs() < 0.01, "{k}");
        est.finish();
        est.forget();
        assert_eq!(est.estimate(), Some(k));
    }

    #[test]
    fn a_running_fit_within_the_encoders_steps_is_taken_for_a_stiff_surface() {
        let n = Vector3::z();
        let at = Vector3::new(0.5, 0.0, 0.1);
        // 50 kN/m pressed from 0.2 to 0.65 N: 9 µm of travel, the tip shaking by 10 µm and
        // read in 3 µm steps. Its slope reads 6 kN/m.
        let press = |k: f64| {
            let mut est = StiffnessEstimator::new();
            for i in 0..=500 {
                let lambda = 0.2 + 0.45 * f64::from(i) / 500.0;
                let shaking = 10e-6 * (0.9 * f64::from(i)).sin();
                let d = (((lambda - 0.2) / k + shaking) / 3e-6).round() * 3e-6;
                est.press(lambda, &(at - n * d), &n);
            }
            est
        };
        let mut stiff = press(5e4);
        let spread = stiff.spread().unwrap();
        assert!(spread > RUNNING_SPREAD, "{spread}");
        assert!(stiff.fit().unwrap() < 1e4);
        assert_eq!(stiff.estimate(), Some(IMPRECISE_STIFFNESS));
        // 1 kN/m pressed the same: 450 µm, the shaking a few per cent of it — its own slope.
        let soft = press(1e3);
        assert!(soft.spread().unwrap() <= RUNNING_SPREAD);
        let k = soft.estimate().unwrap();
        assert!((k / 1e3 - 1.0).abs() < 0.02, "{k}");
        // Pressed with no travel at all: no slope to read, taken for the stiffest as well;
        // before any press, nothing.
        let mut still = StiffnessEstimator::new();
        assert_eq!(still.estimate(), None);
        for i in 0..10 {
            still.press(0.2 + 0.01 * f64::from(i), &at, &n);
        }
        assert_eq!(still.fit(), None);
        assert_eq!(still.estimate(), Some(IMPRECISE_STIFFNESS));
        // Taken, an estimate is the fit's whatever its spread.
        stiff.finish();
        assert!(stiff.estimate().unwrap() < IMPRECISE_STIFFNESS);
    }

    #[test]
    fn no_fit_from_too_few_samples_or_no_travel() {
        let mut est = StiffnessEstimator::new();
        for _ in 0..3 {
            est.add(1.0, &Vector3::new(0.0, 0.0, -1e-3), &Vector3::z(), 1e-3);
        }
        assert_eq!(est.estimate(), None);
        // No travel: no fit, and none is taken; the gains meanwhile are the stiffest's.
        let mut still = StiffnessEstimator::new();
        for _ in 0..100 {
            still.add(1.0, &Vector3::zeros(), &Vector3::z(), 1e-3);
        }
        assert_eq!(still.fit(), None);
        still.finish();
        assert!(!still.is_final());
        assert_eq!(still.estimate(), Some(IMPRECISE_STIFFNESS));
    }
}
