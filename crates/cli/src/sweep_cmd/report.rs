//! A sweep's `report.md` and plots, from its `cases.csv`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::fs;
use std::path::Path;

use anyhow::anyhow;
use visforce_sim::sweep::SweepSpec;
use visforce_sim::targets::{self, PathTarget};

use crate::plot::{write_scatter_plot, ScatterPlot};
use crate::Failure;

/// One finished case, as `cases.csv` holds it.
#[derive(Debug, Clone)]
pub struct Row {
    pub case: usize,
    pub seed: u64,
    pub pass: bool,
    pub misses: String,
    pub values: BTreeMap<String, String>,
}

impl Row {
    fn number(&self, column: &str) -> Option<f64> {
        self.values
            .get(column)
            .and_then(|v| v.trim_matches('"').parse::<f64>().ok())
    }
}

/// The rows of `path`, by case (a case written twice counts once).
pub fn read_rows(path: &Path) -> Result<Vec<Row>, Failure> {
    let env = |e: csv::Error| Failure::environment(anyhow!("reading {}: {e}", path.display()));
    let mut reader = csv::Reader::from_path(path).map_err(env)?;
    let header: Vec<String> = reader
        .headers()
        .map_err(env)?
        .iter()
        .map(str::to_string)
        .collect();
    let mut rows: BTreeMap<usize, Row> = BTreeMap::new();
    for record in reader.records() {
        let record = record.map_err(env)?;
        let values: BTreeMap<String, String> = header
            .iter()
            .cloned()
            .zip(record.iter().map(str::to_string))
            .collect();
        let field = |name: &str| values.get(name).cloned().unwrap_or_default();
        let (Ok(case), Ok(seed)) = (field("case").parse(), field("seed").parse()) else {
            return Err(Failure::environment(anyhow!(
                "{}: a row without a case number and seed",
                path.display()
            )));
        };
        rows.insert(
            case,
            Row {
                case,
                seed,
                pass: field("pass") == "true",
                misses: field("misses"),
                values,
            },
        );
    }
    Ok(rows.into_values().collect())
}

/// The metrics the report ranks and plots: column, label, SPEC §7 bound (the path's for the
/// base scenario's guidance).
fn metrics(path: PathTarget) -> [(&'static str, &'static str, Option<f64>); 5] {
    [
        (
            "force_rms_pct",
            "force RMS error (% of λ_d)",
            Some(targets::FORCE.rms_pct),
        ),
        (
            "force_max_pct",
            "force max error (% of λ_d)",
            Some(targets::FORCE.max_pct),
        ),
        ("path_rms_mm", "path RMS error (mm)", Some(path.rms_mm)),
        ("path_max_mm", "path max error (mm)", path.max_mm),
        ("contact_losses", "contact losses", Some(0.0)),
    ]
}

/// The command that re-runs `row` alone.
fn rerun(spec: &SweepSpec, keys: &[String], row: &Row) -> String {
    let mut cmd = format!("visforce run {} --seed {}", spec.base, row.seed);
    for key in keys {
        if let Some(v) = row.values.get(key) {
            let _ = write!(cmd, " --set '{key}={v}'");
        }
    }
    cmd
}

/// Writes `out/report.md` and `out/plots/*`.
pub fn write(
    out: &Path,
    spec: &SweepSpec,
    spec_path: &Path,
    rows: &[Row],
    refused: &[(usize, String)],
) -> Result<(), Failure> {
    let keys = spec.keys();
    let guidance = visforce_sim::Scenario::load(&spec.base)
        .map_or(visforce_sim::scenario::Guidance::Vision, |s| {
            s.task.guidance
        });
    let metrics = metrics(PathTarget::for_guidance(guidance));
    let total = spec.case_count();
    let passed = rows.iter().filter(|r| r.pass).count();
    let mut md = String::new();
    let _ = writeln!(md, "# visforce sweep — {}\n", spec_path.display());
    let swept: Vec<String> = spec
        .grid
        .iter()
        .map(|(k, v)| format!("`{k}` ({} values)", v.len()))
        .chain(spec.random.iter().map(|(k, d)| format!("`{k}` ({d:?})")))
        .collect();
    let _ = writeln!(
        md,
        "Base `{}`, seed {} (case i runs with seed {} + i), {} cases: {}{}.\n",
        spec.base,
        spec.seed,
        spec.seed,
        total,
        swept.join(" × "),
        if spec.random.is_empty() {
            String::new()
        } else {
            format!(
                ", the random keys drawn {} times per grid point",
                spec.samples
            )
        }
    );
    if !refused.is_empty() {
        let _ = writeln!(
            md,
            "**{} cases were refused before running** (a combination of values, or a draw, the base scenario does not take; they are not in `cases.csv`):\n",
            refused.len()
        );
        for (case, why) in refused.iter().take(20) {
            let _ = writeln!(md, "- case {case}: {why}");
        }
        md.push('\n');
    }
    if rows.len() + refused.len() < total {
        let _ = writeln!(
            md,
            "**Unfinished**: {} of {total} cases ran; the same command continues.\n",
            rows.len() + refused.len()
        );
    }
    let pct = if rows.is_empty() {
        0.0
    } else {
        100.0 * passed as f64 / rows.len() as f64
    };
    let _ = writeln!(
        md,
        "**{passed} of {} cases pass SPEC §7 ({pct:.1} %)**: completed, no contact loss, force RMS ≤ max({} % of λ_d, {} N) and max ≤ max({} %, {} N), the path and camera bounds of the case's guidance.\n",
        rows.len(),
        targets::FORCE.rms_pct,
        targets::FORCE.rms_floor_n,
        targets::FORCE.max_pct,
        targets::FORCE.max_floor_n
    );
    let _ = writeln!(
        md,
        "## Worst cases\n\n| metric | case | value | re-run it alone |\n|---|---|---|---|"
    );
    for (column, label, _) in metrics {
        let worst = rows
            .iter()
            .filter_map(|r| r.number(column).map(|v| (v, r)))
            .max_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((v, r)) = worst {
            let _ = writeln!(
                md,
                "| {label} | {} | {v:.3} | `{}` |",
                r.case,
                rerun(spec, &keys, r)
            );
        }
    }
    let failing: Vec<&Row> = rows.iter().filter(|r| !r.pass).collect();
    if !failing.is_empty() {
        let _ = writeln!(
            md,
            "\n## Failing cases ({} in all; the first 20)\n",
            failing.len()
        );
        let _ = writeln!(md, "| case | values | what failed |\n|---|---|---|");
        for r in failing.iter().take(20) {
            let values: Vec<String> = keys
                .iter()
                .filter_map(|k| r.values.get(k).map(|v| format!("{k} = {v}")))
                .collect();
            let why = if r.misses.is_empty() {
                format!(
                    "completed {}, contact losses {}",
                    r.values.get("completed").map_or("?", String::as_str),
                    r.values.get("contact_losses").map_or("?", String::as_str)
                )
            } else {
                r.misses.clone()
            };
            let _ = writeln!(md, "| {} | {} | {why} |", r.case, values.join(", "));
        }
    }
    let plots = out.join("plots");
    let env = Failure::environment;
    fs::create_dir_all(&plots).map_err(|e| env(anyhow!("creating {}: {e}", plots.display())))?;
    let _ = writeln!(md, "\n## Plots\n");
    for key in &keys {
        let xs: Vec<Option<f64>> = rows.iter().map(|r| r.number(key)).collect();
        if xs.iter().all(Option::is_none) {
            continue;
        }
        for (column, label, bound) in metrics {
            let points: Vec<(f64, f64, bool)> = rows
                .iter()
                .zip(&xs)
                .filter_map(|(r, x)| Some((x.as_ref().copied()?, r.number(column)?, r.pass)))
                .collect();
            let name = format!("{column}-vs-{}", key.replace(['.', '/', ' '], "_"));
            write_scatter_plot(
                &plots.join(&name),
                &ScatterPlot {
                    title: &format!("{label} against {key}"),
                    x_label: key,
                    y_label: label,
                    points: &points,
                    bound,
                },
            )
            .map_err(env)?;
            let _ = writeln!(md, "![{label} against {key}](plots/{name}.png)");
        }
    }
    pass_maps(&mut md, &plots, &keys, rows)?;
    let path = out.join("report.md");
    fs::write(&path, md).map_err(|e| env(anyhow!("writing {}: {e}", path.display())))
}

/// The pairs of keys whose pass / miss map the report draws when both are swept: where the
/// envelope's hard corners are (SPEC §7's envelope row asks for these two).
const PASS_MAPS: [(&str, &str); 2] = [
    ("surface.tilt_deg", "surface.stiffness_n_per_m"),
    ("surface.friction", "task.force_n"),
];

/// `plots/pass-KEY1-vs-KEY2.{png,svg}`: each case at its two values, passed or missed, for
/// the pairs of [`PASS_MAPS`] the sweep varies.
fn pass_maps(md: &mut String, plots: &Path, keys: &[String], rows: &[Row]) -> Result<(), Failure> {
    let swept = |k: &str| keys.iter().any(|key| key == k);
    let pairs: Vec<_> = PASS_MAPS
        .iter()
        .filter(|(x, y)| swept(x) && swept(y))
        .collect();
    if pairs.is_empty() {
        return Ok(());
    }
    let _ = writeln!(md, "\n## Pass and miss over two keys\n");
    for (x, y) in pairs {
        let points: Vec<(f64, f64, bool)> = rows
            .iter()
            .filter_map(|r| Some((r.number(x)?, r.number(y)?, r.pass)))
            .collect();
        let name = format!("pass-{}-vs-{}", y.replace('.', "_"), x.replace('.', "_"));
        let title = format!("pass and miss over {x} and {y}");
        write_scatter_plot(
            &plots.join(&name),
            &ScatterPlot {
                title: &title,
                x_label: x,
                y_label: y,
                points: &points,
                bound: None,
            },
        )
        .map_err(Failure::environment)?;
        let _ = writeln!(md, "![{title}](plots/{name}.png)");
    }
    Ok(())
}
