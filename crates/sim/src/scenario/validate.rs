//! Range checks of a parsed scenario: every number against its entry of [`RANGES`], then the
//! checks that involve more than one key. Reachability of the markers is the simulator's check.

use super::range_table::RANGES;
use super::{Guidance, Scenario, ScenarioError};
use crate::fmt::fmt_value;
use crate::render::MARKER_DIAMETER_M;
use toml::{Table, Value};
use visforce_vision::perception::MarkerMap;

/// The control rate, Hz; the plant rate must be a multiple of it.
const CONTROL_RATE_HZ: f64 = 1000.0;
/// Consecutive markers closer than this (m) make a segment with no direction.
pub(super) const MIN_SEGMENT_M: f64 = 1e-3;
/// With vision guidance, two markers closer than this (m) merge into one dark blob.
pub(super) const MIN_VISION_SPACING_M: f64 = 2.0 * MARKER_DIAMETER_M;
/// Fewest markers of a path.
pub(super) const MIN_MARKERS: usize = 2;
/// Most markers of a known path.
pub(super) const MAX_MARKERS: usize = 1000;
/// Most markers the camera's marker map holds.
pub(super) const MAX_VISION_MARKERS: usize = MarkerMap::CAPACITY;

/// The error for a seed with no TOML form (TOML integers are signed 64-bit).
pub(super) fn seed_out_of_range(scenario: &Scenario, origin: &str) -> ScenarioError {
    ScenarioError::Invalid {
        origin: origin.to_owned(),
        key: "seed".to_owned(),
        value: fmt_value(scenario.seed as f64),
        requirement: format!(
            "≤ 2^63 − 1 ≈ {} (a TOML integer)",
            fmt_value(i64::MAX as f64)
        ),
    }
}

/// Checks every number finite and in its documented range, then the rules between keys.
pub(super) fn check(scenario: &Scenario, origin: &str) -> Result<(), ScenarioError> {
    let table = scenario.to_table(origin)?;
    all_finite(&table, "", origin)?;
    let invalid = |key: &str, value: String, requirement: String| ScenarioError::Invalid {
        origin: origin.to_owned(),
        key: key.to_owned(),
        value,
        requirement,
    };
    for range in RANGES {
        for (path, x) in numbers_at(&table, range.key) {
            if !range.contains(x) {
                return Err(invalid(&path, fmt_value(x), range.requirement()));
            }
        }
    }

    let faults = &scenario.faults;
    let spike_max = 0.8 * scenario.ft_sensor.saturation_n;
    if faults.ft_spike_n > spike_max {
        return Err(invalid(
            "faults.ft_spike_n",
            fmt_value(faults.ft_spike_n),
            format!(
                "≤ 0.8 × ft_sensor.saturation_n = {} N (a larger spike saturates the sensor: that is \
                 a saturation fault, not a spike)",
                fmt_value(spike_max)
            ),
        ));
    }

    let task = &scenario.task;
    if task.vmax_m_s < task.vmin_m_s {
        return Err(invalid(
            "task.vmax_m_s",
            fmt_value(task.vmax_m_s),
            format!("≥ task.vmin_m_s = {}", fmt_value(task.vmin_m_s)),
        ));
    }
    // The simulator normalises the direction; a vector this short has no direction to keep.
    let largest = task
        .approach_dir
        .iter()
        .fold(0.0_f64, |m, c| m.max(c.abs()));
    if largest <= 1e-9 {
        return Err(invalid(
            "task.approach_dir",
            show_vector(&task.approach_dir),
            "a non-zero vector (largest component > 1e-9)".to_owned(),
        ));
    }
    check_markers(scenario, origin)?;

    let plant_rate = scenario.sim.plant_rate_hz;
    if plant_rate % CONTROL_RATE_HZ != 0.0 {
        return Err(invalid(
            "sim.plant_rate_hz",
            fmt_value(plant_rate),
            "a multiple of the 1000 Hz control rate".to_owned(),
        ));
    }
    Ok(())
}

/// The number of markers, and their spacing: consecutive markers at least [`MIN_SEGMENT_M`]
/// apart; with vision guidance every two at least [`MIN_VISION_SPACING_M`] apart.
fn check_markers(scenario: &Scenario, origin: &str) -> Result<(), ScenarioError> {
    let task = &scenario.task;
    let markers = &task.markers;
    let vision = task.guidance == Guidance::Vision;
    let most = if vision {
        MAX_VISION_MARKERS
    } else {
        MAX_MARKERS
    };
    if !(MIN_MARKERS..=most).contains(&markers.len()) {
        let why = if vision {
            " with task.guidance = \"vision\" (the camera's marker map holds 32)"
        } else {
            ""
        };
        return Err(ScenarioError::Invalid {
            origin: origin.to_owned(),
            key: "task.markers".to_owned(),
            value: format!("{} marker(s)", markers.len()),
            requirement: format!("{MIN_MARKERS} to {most} markers{why}"),
        });
    }
    let too_close = |first: usize, second: usize, distance: f64, requirement: String| {
        ScenarioError::MarkersTooClose {
            origin: origin.to_owned(),
            first,
            second,
            distance_mm: fmt_value(distance * 1e3),
            requirement,
        }
    };
    let distance = |a: &[f64; 2], b: &[f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    for (i, pair) in markers.windows(2).enumerate() {
        let d = distance(&pair[0], &pair[1]);
        if d < MIN_SEGMENT_M {
            return Err(too_close(
                i,
                i + 1,
                d,
                format!(
                    "consecutive markers at least {} mm apart (a segment of no length has no direction)",
                    fmt_value(MIN_SEGMENT_M * 1e3)
                ),
            ));
        }
    }
    if vision {
        for (i, a) in markers.iter().enumerate() {
            for (j, b) in markers.iter().enumerate().skip(i + 1) {
                let d = distance(a, b);
                if d < MIN_VISION_SPACING_M {
                    return Err(too_close(
                        i,
                        j,
                        d,
                        format!(
                            "any two markers at least {} mm (2 marker diameters) apart with task.guidance = \"vision\": one dark blob in the image cannot be two markers",
                            fmt_value(MIN_VISION_SPACING_M * 1e3)
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

/// `[0, 0, 1e-10]` with short numbers.
fn show_vector(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| fmt_value(*x)).collect();
    format!("[{}]", items.join(", "))
}

/// The numbers at a [`KeyRange`] key, each with its concrete path: `seed`,
/// `surface.center_m[1]`, or every `task.markers[i][0]` for `task.markers[*][0]`. A path that
/// does not resolve gives nothing (a test checks that every entry resolves).
pub(super) fn numbers_at(table: &Table, pattern: &str) -> Vec<(String, f64)> {
    let (base, selectors) = match pattern.find('[') {
        Some(at) => pattern.split_at(at),
        None => (pattern, ""),
    };
    let mut segments = base.split('.');
    let Some(mut value) = segments.next().and_then(|first| table.get(first)) else {
        return Vec::new();
    };
    for segment in segments {
        let Some(next) = value.as_table().and_then(|t| t.get(segment)) else {
            return Vec::new();
        };
        value = next;
    }
    let mut out = Vec::new();
    select(value, base.to_owned(), selectors, &mut out);
    out
}

/// Applies `[i]` / `[*]` selectors to `value`, pushing the numbers reached.
fn select(value: &Value, path: String, selectors: &str, out: &mut Vec<(String, f64)>) {
    if selectors.is_empty() {
        match value {
            Value::Float(x) => out.push((path, *x)),
            Value::Integer(i) => out.push((path, *i as f64)),
            _ => {}
        }
        return;
    }
    let Some(close) = selectors.find(']') else {
        return;
    };
    let (index, rest) = (&selectors[1..close], &selectors[close + 1..]);
    let Value::Array(items) = value else {
        return;
    };
    if index == "*" {
        for (i, item) in items.iter().enumerate() {
            select(item, format!("{path}[{i}]"), rest, out);
        }
    } else if let Some(item) = index.parse::<usize>().ok().and_then(|i| items.get(i)) {
        select(item, format!("{path}[{index}]"), rest, out);
    }
}

/// Every float of the table, arrays included, is finite.
fn all_finite(table: &Table, prefix: &str, origin: &str) -> Result<(), ScenarioError> {
    for (name, value) in table {
        let key = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        finite_value(value, &key, origin)?;
    }
    Ok(())
}

fn finite_value(value: &Value, key: &str, origin: &str) -> Result<(), ScenarioError> {
    match value {
        Value::Float(x) if !x.is_finite() => Err(ScenarioError::NonFinite {
            origin: origin.to_owned(),
            key: key.to_owned(),
        }),
        Value::Table(inner) => all_finite(inner, key, origin),
        Value::Array(items) => items
            .iter()
            .enumerate()
            .try_for_each(|(i, item)| finite_value(item, &format!("{key}[{i}]"), origin)),
        _ => Ok(()),
    }
}

/// Every numeric path of `table` (`surface.center_m[1]`, `task.markers[3][0]`), for the test
/// that each has a range.
#[cfg(test)]
pub(super) fn numeric_paths(table: &Table, prefix: &str, out: &mut Vec<String>) {
    fn walk(value: &Value, path: String, out: &mut Vec<String>) {
        match value {
            Value::Float(_) | Value::Integer(_) => out.push(path),
            Value::Table(inner) => numeric_paths(inner, &path, out),
            Value::Array(items) => {
                for (i, item) in items.iter().enumerate() {
                    walk(item, format!("{path}[{i}]"), out);
                }
            }
            _ => {}
        }
    }
    for (name, value) in table {
        let path = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        walk(value, path, out);
    }
}
