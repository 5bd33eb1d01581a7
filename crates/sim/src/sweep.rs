//! Sweeps (issue 11, `visforce sweep`): a base scenario and, per key, a list of values, a range
//! with a count, or a seeded random distribution. Lists and ranges combine as a grid; the random
//! keys are drawn `samples` times at every grid point. Case `i` runs with seed `seed + i`, and
//! its draws depend only on `seed` and `i`, so a case can be re-run alone, in any order.
//!
//! ```toml
//! base = "flat"     # a built-in scenario or a scenario file
//! seed = 1
//! samples = 4       # draws of the [random] keys per grid point
//!
//! [grid]
//! "surface.stiffness_n_per_m" = [2000.0, 5000.0, 20000.0]
//! "surface.tilt_deg" = { from = 0.0, to = 20.0, count = 3 }
//!
//! [random]
//! "camera.tilt_deg" = { uniform = [0.0, 8.0] }
//! "surface.friction" = { normal = [0.1, 0.02] }
//! "robot.model" = { choice = ["puma560", "ur5"] }
//! ```

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use toml::{Table, Value};

use crate::scenario::Scenario;

/// Why a sweep file cannot be used; the text names the file and the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{origin}: {message}")]
pub struct SweepError {
    pub origin: String,
    pub message: String,
}

/// How a random key is drawn.
#[derive(Debug, Clone, PartialEq)]
pub enum Draw {
    /// Uniform on `[lo, hi]`.
    Uniform(f64, f64),
    /// Normal with mean and standard deviation.
    Normal(f64, f64),
    /// One of the values, each as likely.
    Choice(Vec<Value>),
    /// One of the rows, each as likely, for keys that go together (a random key written
    /// `"a, b"`, each choice a list of one value per key): a cylinder's radius and the axis
    /// that keeps its top where the path is.
    Linked(Vec<Vec<Value>>),
}

/// The keys of a random key as written: `"a, b"` names keys that are drawn together.
fn sub_keys(key: &str) -> Vec<String> {
    key.split(',').map(|k| k.trim().to_owned()).collect()
}

/// A parsed sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSpec {
    /// The base scenario, as `visforce run` takes it.
    pub base: String,
    pub seed: u64,
    /// Draws of the random keys per grid point (1 without random keys).
    pub samples: usize,
    /// The grid's keys and their values, in key order.
    pub grid: Vec<(String, Vec<Value>)>,
    /// The random keys, in key order.
    pub random: Vec<(String, Draw)>,
}

/// One case: its index, seed and the assignments that make it (`key=value`, as `--set`).
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub index: usize,
    pub seed: u64,
    pub sets: Vec<(String, String)>,
}

/// The most cases one sweep may have.
pub const MAX_CASES: usize = 1_000_000;

fn number(v: &Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// `key`'s `[lo, hi]`-like pair of numbers.
fn pair(v: &Value) -> Option<(f64, f64)> {
    let a = v.as_array()?;
    match a.as_slice() {
        [x, y] => Some((number(x)?, number(y)?)),
        _ => None,
    }
}

impl SweepSpec {
    /// Parses the sweep in `text` (from `origin`, for messages) and checks every value against
    /// the base scenario's keys and ranges: a bad key or value is refused here, naming it.
    pub fn parse(text: &str, origin: &str) -> Result<Self, SweepError> {
        let err = |message: String| SweepError {
            origin: origin.to_string(),
            message,
        };
        let table: Table = text.parse().map_err(|e| err(format!("not TOML: {e}")))?;
        for key in table.keys() {
            if !["base", "seed", "samples", "grid", "random"].contains(&key.as_str()) {
                return Err(err(format!(
                    "unknown key `{key}` (base, seed, samples, [grid], [random])"
                )));
            }
        }
        let base = match table.get("base") {
            Some(Value::String(s)) => s.clone(),
            Some(v) => return Err(err(format!("base = {v}: expected a scenario name or file"))),
            None => {
                return Err(err(
                    "no `base` (a built-in scenario or a scenario file)".into()
                ))
            }
        };
        let seed = match table.get("seed") {
            None => 1,
            Some(Value::Integer(i)) if *i >= 0 => *i as u64,
            Some(v) => return Err(err(format!("seed = {v}: expected an integer ≥ 0"))),
        };
        let samples = match table.get("samples") {
            None => 1,
            Some(Value::Integer(i)) if (1..=MAX_CASES as i64).contains(i) => *i as usize,
            Some(v) => {
                return Err(err(format!(
                    "samples = {v}: expected an integer 1–{MAX_CASES}"
                )))
            }
        };
        let section = |name: &str| -> Result<Table, SweepError> {
            match table.get(name) {
                None => Ok(Table::new()),
                Some(Value::Table(t)) => Ok(t.clone()),
                Some(v) => Err(err(format!("{name} = {v}: expected a table [{name}]"))),
            }
        };
        let mut grid = Vec::new();
        for (key, v) in section("grid")? {
            let values = match &v {
                Value::Array(a) if !a.is_empty() => a.clone(),
                Value::Table(t) => {
                    let (from, to, count) = (
                        t.get("from").and_then(number),
                        t.get("to").and_then(number),
                        t.get("count").and_then(Value::as_integer),
                    );
                    match (from, to, count) {
                        (Some(a), Some(b), Some(n)) if (1..=MAX_CASES as i64).contains(&n) && t.len() == 3 => {
                            let n = n as usize;
                            (0..n)
                                .map(|i| {
                                    // The ends exactly (a + (b − a)·1 may miss b by an ulp).
                                    let x = if i == 0 {
                                        a
                                    } else if i + 1 == n {
                                        b
                                    } else {
                                        a + (b - a) * i as f64 / (n - 1) as f64
                                    };
                                    Value::Float(x)
                                })
                                .collect()
                        }
                        _ => {
                            return Err(err(format!(
                                "grid.\"{key}\" = {v}: expected {{ from = a, to = b, count = n }} (n ≥ 1)"
                            )))
                        }
                    }
                }
                _ => {
                    return Err(err(format!(
                        "grid.\"{key}\" = {v}: expected a non-empty list or {{ from, to, count }}"
                    )))
                }
            };
            grid.push((key, values));
        }
        let mut random = Vec::new();
        for (key, v) in section("random")? {
            let draw = match v.as_table().filter(|t| t.len() == 1) {
                Some(t) if t.contains_key("uniform") => match pair(&t["uniform"]) {
                    Some((lo, hi)) if lo <= hi => Draw::Uniform(lo, hi),
                    _ => return Err(err(format!("random.\"{key}\": uniform = [lo, hi] with lo ≤ hi"))),
                },
                Some(t) if t.contains_key("normal") => match pair(&t["normal"]) {
                    Some((mean, sd)) if sd >= 0.0 && sd.is_finite() => Draw::Normal(mean, sd),
                    _ => return Err(err(format!("random.\"{key}\": normal = [mean, σ] with σ ≥ 0"))),
                },
                Some(t) if t.contains_key("choice") && key.contains(',') => {
                    let width = sub_keys(&key).len();
                    let rows = t["choice"].as_array().and_then(|a| {
                        let rows: Option<Vec<Vec<Value>>> = a
                            .iter()
                            .map(|row| row.as_array().filter(|r| r.len() == width).cloned())
                            .collect();
                        rows.filter(|r| !r.is_empty())
                    });
                    match rows {
                        Some(rows) => Draw::Linked(rows),
                        None => {
                            return Err(err(format!(
                                "random.\"{key}\": choice = [a non-empty list of lists of {width} values, one per key]"
                            )))
                        }
                    }
                }
                Some(t) if t.contains_key("choice") => match t["choice"].as_array() {
                    Some(a) if !a.is_empty() => Draw::Choice(a.clone()),
                    _ => return Err(err(format!("random.\"{key}\": choice = [a non-empty list]"))),
                },
                _ => {
                    return Err(err(format!(
                        "random.\"{key}\" = {v}: expected {{ uniform = [lo, hi] }}, {{ normal = [mean, σ] }} or {{ choice = [...] }}"
                    )))
                }
            };
            if key.contains(',') && !matches!(draw, Draw::Linked(_)) {
                return Err(err(format!(
                    "random.\"{key}\": keys drawn together take {{ choice = [[…], …] }}"
                )));
            }
            for k in sub_keys(&key) {
                if grid.iter().any(|(g, _)| *g == k) {
                    return Err(err(format!("\"{k}\" is both in [grid] and in [random]")));
                }
            }
            random.push((key, draw));
        }
        let swept: Vec<String> = grid
            .iter()
            .map(|(k, _)| k.clone())
            .chain(random.iter().flat_map(|(k, _)| sub_keys(k)))
            .collect();
        for (i, key) in swept.iter().enumerate() {
            if swept[..i].contains(key) {
                return Err(err(format!("\"{key}\" is swept twice")));
            }
            if ["seed", "name", "description"].contains(&key.as_str()) {
                return Err(err(format!(
                    "\"{key}\" cannot be swept: each case's seed is the sweep's seed + its number, and its name the base's"
                )));
            }
        }
        let spec = SweepSpec {
            base,
            seed,
            samples: if random.is_empty() { 1 } else { samples },
            grid,
            random,
        };
        let count = spec.case_count();
        if count == 0 || count > MAX_CASES {
            return Err(err(format!("{count} cases: expected 1–{MAX_CASES}")));
        }
        if seed
            .checked_add(count as u64 - 1)
            .is_none_or(|last| last > i64::MAX as u64)
        {
            return Err(err(format!(
                "seed = {seed}: the last case's seed, seed + {}, must be at most {} (a TOML integer)",
                count - 1,
                i64::MAX
            )));
        }
        spec.check_values().map_err(err)?;
        Ok(spec)
    }

    /// The number of cases: the grid's points times `samples`.
    pub fn case_count(&self) -> usize {
        self.grid
            .iter()
            .try_fold(self.samples, |n, (_, v)| n.checked_mul(v.len()))
            .unwrap_or(usize::MAX)
    }

    /// Every grid value, each choice and each uniform bound applied to the base alone.
    fn check_values(&self) -> Result<(), String> {
        let base =
            Scenario::load(&self.base).map_err(|e| format!("base = {:?}: {e}", self.base))?;
        let mut probes: Vec<(String, Value)> = Vec::new();
        for (key, values) in &self.grid {
            probes.extend(values.iter().map(|v| (key.clone(), v.clone())));
        }
        // Keys drawn together are tried together.
        for (key, draw) in &self.random {
            if let Draw::Linked(rows) = draw {
                for row in rows {
                    let mut s = base.clone();
                    for (k, v) in sub_keys(key).iter().zip(row) {
                        s.set(&format!("{k}={}", text_of(v))).map_err(|e| {
                            format!("{key} = {}: {e}", text_of(&Value::Array(row.clone())))
                        })?;
                    }
                }
            }
        }
        for (key, draw) in &self.random {
            match draw {
                Draw::Uniform(lo, hi) => {
                    probes.push((key.clone(), Value::Float(*lo)));
                    probes.push((key.clone(), Value::Float(*hi)));
                }
                Draw::Normal(mean, _) => probes.push((key.clone(), Value::Float(*mean))),
                Draw::Choice(values) => {
                    probes.extend(values.iter().map(|v| (key.clone(), v.clone())))
                }
                Draw::Linked(_) => {}
            }
        }
        for (key, value) in probes {
            let mut s = base.clone();
            s.set(&format!("{key}={}", text_of(&value)))
                .map_err(|e| format!("{key} = {}: {e}", text_of(&value)))?;
        }
        Ok(())
    }

    /// Case `index` (`0..case_count()`).
    pub fn case(&self, index: usize) -> Case {
        let mut sets = Vec::new();
        let mut rest = index / self.samples;
        // The last grid key varies fastest.
        let mut picks = vec![0; self.grid.len()];
        for (k, (_, values)) in self.grid.iter().enumerate().rev() {
            picks[k] = rest % values.len();
            rest /= values.len();
        }
        for ((key, values), &pick) in self.grid.iter().zip(&picks) {
            sets.push((key.clone(), text_of(&values[pick])));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(index as u64),
        );
        for (key, draw) in &self.random {
            let value = match draw {
                Draw::Uniform(lo, hi) => Value::Float(if lo == hi {
                    *lo
                } else {
                    rng.random_range(*lo..=*hi)
                }),
                Draw::Normal(mean, sd) => {
                    // Box–Muller.
                    let u1: f64 = 1.0 - rng.random::<f64>();
                    let u2: f64 = rng.random();
                    let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                    Value::Float(mean + sd * z)
                }
                Draw::Choice(values) => values[rng.random_range(0..values.len())].clone(),
                Draw::Linked(rows) => {
                    let row = &rows[rng.random_range(0..rows.len())];
                    for (k, v) in sub_keys(key).into_iter().zip(row) {
                        sets.push((k, text_of(v)));
                    }
                    continue;
                }
            };
            sets.push((key.clone(), text_of(&value)));
        }
        Case {
            index,
            seed: self.seed.wrapping_add(index as u64),
            sets,
        }
    }

    /// The scenario of `case`: the base, its seed, its assignments.
    pub fn scenario(&self, case: &Case) -> Result<Scenario, crate::SimError> {
        let mut scenario = Scenario::load(&self.base)?;
        scenario.seed = case.seed;
        for (key, value) in &case.sets {
            scenario.set(&format!("{key}={value}"))?;
        }
        Ok(scenario)
    }

    /// The swept keys, grid first.
    pub fn keys(&self) -> Vec<String> {
        self.grid
            .iter()
            .map(|(k, _)| k.clone())
            .chain(self.random.iter().flat_map(|(k, _)| sub_keys(k)))
            .collect()
    }
}

/// A value as `--set` takes it: TOML (a float keeps its decimal point).
fn text_of(value: &Value) -> String {
    match value {
        Value::Float(f) if f.fract() == 0.0 && f.is_finite() => format!("{f:.1}"),
        Value::Float(f) => format!("{f}"),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC: &str = r#"
base = "flat"
seed = 7
samples = 3
[grid]
"surface.stiffness_n_per_m" = [2000.0, 5000.0]
"surface.tilt_deg" = { from = 0.0, to = 20.0, count = 3 }
[random]
"camera.tilt_deg" = { uniform = [0.0, 8.0] }
"robot.model" = { choice = ["puma560", "ur5"] }
"#;

    #[test]
    fn keys_written_together_are_drawn_together_row_by_row() {
        let text = r#"
base = "flat"
samples = 40
[random]
"surface.kind, surface.radius_m, surface.center_m" = { choice = [
    ["plane", 0.3, [0.6, 0.025, 0.2]],
    ["cylinder", 0.5, [0.6, 0.0, -0.3]],
] }
"camera.tilt_deg" = { uniform = [0.0, 8.0] }
"#;
        let spec = SweepSpec::parse(text, "s.toml").unwrap();
        assert_eq!(
            spec.keys(),
            [
                "camera.tilt_deg",
                "surface.kind",
                "surface.radius_m",
                "surface.center_m"
            ]
        );
        let mut kinds = [0; 2];
        for i in 0..spec.case_count() {
            let case = spec.case(i);
            let value = |k: &str| {
                case.sets
                    .iter()
                    .find(|(key, _)| key == k)
                    .unwrap()
                    .1
                    .clone()
            };
            let cylinder = value("surface.kind") == "\"cylinder\"";
            kinds[usize::from(cylinder)] += 1;
            let (radius, centre) = if cylinder {
                ("0.5", "[0.6, 0.0, -0.3]")
            } else {
                ("0.3", "[0.6, 0.025, 0.2]")
            };
            assert_eq!(value("surface.radius_m"), radius);
            assert_eq!(value("surface.center_m"), centre);
            // The scenario takes the row whole: the cylinder's top is at 0.2 m.
            let scenario = spec.scenario(&case).unwrap();
            if cylinder {
                let top = scenario.surface.center_m[2] + scenario.surface.radius_m;
                assert!((top - 0.2).abs() < 1e-12);
            }
        }
        assert!(kinds[0] > 5 && kinds[1] > 5, "{kinds:?}");
        // A row of the wrong width, a law other than choice, a key swept twice: refused.
        for (bad, says) in [
            ("\"surface.kind, surface.radius_m\" = { choice = [[\"plane\"]] }", "2 values"),
            ("\"surface.tilt_deg, surface.radius_m\" = { uniform = [0.0, 1.0] }", "together"),
            (
                "\"surface.tilt_deg, surface.radius_m\" = { choice = [[1.0, 0.3]] }\n\"surface.radius_m\" = { uniform = [0.2, 1.0] }",
                "twice",
            ),
        ] {
            let e = SweepSpec::parse(&format!("base = \"flat\"\n[random]\n{bad}"), "s.toml")
                .unwrap_err();
            assert!(e.message.contains(says), "{bad}: {e}");
        }
        // A row the base refuses as a whole names the keys and the row.
        let e = SweepSpec::parse(
            "base = \"flat\"\n[random]\n\"surface.kind, surface.radius_m\" = { choice = [[\"cylinder\", -1.0]] }",
            "s.toml",
        )
        .unwrap_err();
        assert!(e.message.contains("surface.kind, surface.radius_m"), "{e}");
    }

    #[test]
    fn lists_and_ranges_make_a_grid_and_random_keys_are_drawn_samples_times() {
        let spec = SweepSpec::parse(SPEC, "s.toml").unwrap();
        assert_eq!(spec.case_count(), 2 * 3 * 3);
        let keys = spec.keys();
        assert_eq!(keys.len(), 4);
        // Every grid point appears `samples` times, the last grid key fastest.
        let c0 = spec.case(0);
        let c3 = spec.case(3);
        let c17 = spec.case(17);
        let value = |c: &Case, k: &str| c.sets.iter().find(|(key, _)| key == k).unwrap().1.clone();
        assert_eq!(value(&c0, "surface.tilt_deg"), "0.0");
        assert_eq!(value(&c3, "surface.tilt_deg"), "10.0");
        assert_eq!(value(&c17, "surface.stiffness_n_per_m"), "5000.0");
        assert_eq!(value(&c17, "surface.tilt_deg"), "20.0");
        assert_eq!((c17.index, c17.seed), (17, 24));
        // Draws are within their law, depend only on the seed and the index, and vary.
        let tilts: Vec<f64> = (0..18)
            .map(|i| value(&spec.case(i), "camera.tilt_deg").parse().unwrap())
            .collect();
        assert!(tilts.iter().all(|t| (0.0..=8.0).contains(t)));
        assert!(tilts.windows(2).any(|w| w[0] != w[1]));
        assert_eq!(
            spec.case(5),
            SweepSpec::parse(SPEC, "again").unwrap().case(5)
        );
        let models: Vec<String> = (0..18)
            .map(|i| value(&spec.case(i), "robot.model"))
            .collect();
        assert!(models.iter().all(|m| m == "\"puma560\"" || m == "\"ur5\""));
        // A case's scenario carries its seed and values.
        let s = spec.scenario(&c17).unwrap();
        assert_eq!(s.seed, 24);
        assert_eq!(s.surface.stiffness_n_per_m, 5000.0);
        assert_eq!(s.surface.tilt_deg, 20.0);
    }

    #[test]
    fn a_bad_key_value_or_law_is_refused_naming_it() {
        for (text, says) in [
            ("seed = 1", "no `base`"),
            (
                "base = \"flat\"\n[grid]\n\"surface.nope\" = [1.0]",
                "surface.nope",
            ),
            (
                "base = \"flat\"\n[grid]\n\"surface.tilt_deg\" = [500.0]",
                "surface.tilt_deg = 500.0",
            ),
            (
                "base = \"flat\"\n[random]\n\"surface.tilt_deg\" = { uniform = [5.0, 1.0] }",
                "lo ≤ hi",
            ),
            (
                "base = \"flat\"\n[random]\n\"surface.tilt_deg\" = { gamma = 1 }",
                "expected { uniform",
            ),
            (
                "base = \"flat\"\n[grid]\n\"surface.tilt_deg\" = []",
                "non-empty",
            ),
            ("base = \"flat\"\nsampels = 3", "unknown key `sampels`"),
            ("base = \"no-such\"", "base = \"no-such\""),
            ("base = \"flat\"\n[grid]\n\"seed\" = [1, 2]", "cannot be swept"),
            (
                "base = \"flat\"\nseed = 9223372036854775807\n[grid]\n\"surface.tilt_deg\" = [1.0, 2.0]",
                "must be at most",
            ),
        ] {
            let e = SweepSpec::parse(text, "s.toml").unwrap_err();
            assert!(e.to_string().starts_with("s.toml: "), "{e}");
            assert!(e.to_string().contains(says), "{text}: {e}");
        }
    }

    #[test]
    fn a_range_ends_exactly_at_its_bounds() {
        // 0.15 + (2.0 − 0.15)·1 is 2.0000000000000004, past the key's range.
        let spec = SweepSpec::parse(
            "base = \"flat\"\n[grid]\n\"surface.friction\" = { from = 0.15, to = 2.0, count = 4 }",
            "s",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(spec.grid[0].1.last(), Some(&Value::Float(2.0)));
        assert_eq!(spec.grid[0].1.first(), Some(&Value::Float(0.15)));
    }

    #[test]
    fn without_random_keys_samples_is_one_and_a_normal_law_is_seeded() {
        let spec = SweepSpec::parse(
            "base = \"flat\"\nsamples = 9\n[grid]\n\"surface.tilt_deg\" = [1.0, 2.0]",
            "s",
        )
        .unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(spec.case_count(), 2);
        let spec = SweepSpec::parse(
            "base = \"flat\"\nsamples = 200\n[random]\n\"surface.friction\" = { normal = [0.2, 0.01] }",
            "s",
        )
        .unwrap();
        let xs: Vec<f64> = (0..200)
            .map(|i| spec.case(i).sets[0].1.parse().unwrap())
            .collect();
        let mean = xs.iter().sum::<f64>() / 200.0;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 199.0).sqrt();
        assert!(
            (mean - 0.2).abs() < 0.003 && (sd - 0.01).abs() < 0.002,
            "{mean} {sd}"
        );
    }
}
