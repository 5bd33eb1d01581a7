//! The human-readable summary `visforce run` prints.

use visforce_sim::Summary;

/// A human-readable summary for stdout.
pub fn summary_text(s: &Summary) -> String {
    use std::fmt::Write as _;
    let f = |x: Option<f64>, digits: usize| x.map_or("—".to_owned(), |v| format!("{v:.digits$}"));
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{}: {} ({} s simulated in {:.2} s, {:.0}× real time)",
        s.scenario,
        if s.completed {
            "completed"
        } else {
            "NOT completed"
        },
        f(Some(s.duration_s), 1),
        s.wall_s,
        s.realtime_factor
    );
    let rows = [
        (
            "force RMS error",
            format!(
                "{} % of λ_d ({} N)",
                f(s.force_rms_pct, 2),
                f(s.force_rms_n, 4)
            ),
        ),
        (
            "force max error",
            format!(
                "{} % (ramp peak {} %)",
                f(s.force_max_pct, 2),
                f(s.ramp_peak_pct, 1)
            ),
        ),
        (
            "path error",
            format!(
                "RMS {} mm, max {} mm",
                f(s.path_rms_mm, 3),
                f(s.path_max_mm, 3)
            ),
        ),
        (
            "contact",
            format!(
                "{} losses, {:.2} s lost, penetration {} mm",
                s.contact_losses,
                s.lost_time_s,
                f(s.penetration_mm, 3)
            ),
        ),
        (
            "speed",
            format!(
                "{} mm/s over {} s of tracking",
                f(s.mean_speed_mm_s, 1),
                f(s.tracking_s, 1)
            ),
        ),
        (
            "gains",
            format!(
                "K_f {:.2}, K_dn {:.2} ({}), k̂ {} N/m",
                s.gains.in_use.kf,
                s.gains.in_use.kdn,
                if s.gains.scheduled {
                    "scheduled"
                } else {
                    "fixed"
                },
                f(s.gains.stiffness_estimate_n_per_m, 0)
            ),
        ),
        ("σ_min(J)", format!("{:.3} (minimum)", s.min_jacobian_sigma)),
        (
            "control tick",
            format!("{:.0} ns (mean)", s.control_tick_ns),
        ),
    ];
    for (k, v) in rows {
        let _ = writeln!(out, "  {k:<16} {v}");
    }
    for note in &s.plant_notes {
        let _ = writeln!(out, "  {:<16} {note}", "plant");
    }
    if let Some(reason) = &s.failure_reason {
        let _ = writeln!(out, "  {:<16} {reason}", "reason");
    }
    out
}
