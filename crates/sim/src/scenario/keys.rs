//! Key-level checking of scenario TOML against the defaults' structure: unknown keys, wrong
//! types and non-finite numbers are named by their dotted path before serde sees the table.

use super::robot::NUMBER_LISTS;
use super::ScenarioError;
use crate::fmt::fmt_value;
use toml::{Table, Value};

/// The accepted strings of each enum-valued key, as serde spells them (`rename_all`).
pub(super) fn enum_choices(key: &str) -> Option<&'static [&'static str]> {
    Some(match key {
        "surface.kind" => &["plane", "cylinder", "bump"],
        "camera.move_axis" => &["optical", "vertical"],
        "task.guidance" => &["vision", "known_path"],
        "controller.tool_point" => &["tip", "paper"],
        "controller.normal_law" => &["projected", "paper_w"],
        "controller.velocity_estimator" => &["observer", "filtered_difference"],
        "controller.orientation" => &["constant", "normal"],
        "sim.engine" => &["builtin", "mujoco"],
        "faults.phase" => &[
            "run",
            "tare",
            "calibrate",
            "approach",
            "ramp",
            "track",
            "hold",
            "lost",
            "done",
        ],
        _ => return None,
    })
}

/// Checks `given` key by key against `reference` (the defaults with every key), and turns
/// integers into floats where floats are expected.
pub(super) fn check_table(
    given: &mut Table,
    reference: &Table,
    origin: &str,
) -> Result<(), ScenarioError> {
    Checker {
        origin,
        root: reference,
    }
    .table(given, reference, "")
}

struct Checker<'a> {
    origin: &'a str,
    root: &'a Table,
}

impl Checker<'_> {
    fn table(
        &self,
        given: &mut Table,
        reference: &Table,
        prefix: &str,
    ) -> Result<(), ScenarioError> {
        for (name, value) in given.iter_mut() {
            let key = if prefix.is_empty() {
                name.clone()
            } else {
                format!("{prefix}.{name}")
            };
            let Some(expected) = reference.get(name) else {
                return Err(ScenarioError::UnknownKey {
                    origin: self.origin.to_owned(),
                    suggestion: suggest(&key, self.root),
                    key: shorten(&key),
                });
            };
            self.value(value, expected, &key)?;
        }
        Ok(())
    }

    fn value(&self, given: &mut Value, reference: &Value, key: &str) -> Result<(), ScenarioError> {
        match (reference, &mut *given) {
            (Value::Table(r), Value::Table(g)) => self.table(g, r, key),
            (Value::Float(_), Value::Float(x)) if x.is_finite() => Ok(()),
            (Value::Float(_), Value::Float(_)) => Err(ScenarioError::NonFinite {
                origin: self.origin.to_owned(),
                key: key.to_owned(),
            }),
            (Value::Float(_), Value::Integer(i)) => {
                let x = *i as f64;
                *given = Value::Float(x);
                Ok(())
            }
            (Value::Integer(_), Value::Integer(i)) if *i >= 0 => Ok(()),
            (Value::Integer(_), Value::Integer(i)) => Err(ScenarioError::Invalid {
                origin: self.origin.to_owned(),
                key: key.to_owned(),
                value: fmt_value(*i as f64),
                requirement: "an integer ≥ 0".to_owned(),
            }),
            (Value::Boolean(_), Value::Boolean(_)) | (Value::Datetime(_), Value::Datetime(_)) => {
                Ok(())
            }
            (Value::String(_), Value::String(s)) => match enum_choices(key) {
                Some(choices) if !choices.contains(&s.as_str()) => {
                    Err(self.wrong(key, reference, given))
                }
                _ => Ok(()),
            },
            (Value::Array(_), Value::Array(items)) if NUMBER_LISTS.contains(&key) => {
                let number = Value::Float(0.0);
                for (i, item) in items.iter_mut().enumerate() {
                    self.value(item, &number, &format!("{key}[{i}]"))?;
                }
                Ok(())
            }
            (Value::Array(r), Value::Array(items)) if !is_list(r) && items.len() != r.len() => {
                Err(self.wrong(key, reference, given))
            }
            (Value::Array(r), Value::Array(items)) => {
                let is_list = is_list(r);
                for (i, item) in items.iter_mut().enumerate() {
                    let element = if is_list { r.first() } else { r.get(i) };
                    if let Some(element) = element {
                        self.value(item, element, &format!("{key}[{i}]"))?;
                    }
                }
                Ok(())
            }
            _ => Err(self.wrong(key, reference, given)),
        }
    }

    fn wrong(&self, key: &str, reference: &Value, given: &Value) -> ScenarioError {
        ScenarioError::WrongType {
            origin: self.origin.to_owned(),
            key: key.to_owned(),
            expected: describe(reference, key),
            got: show(given),
        }
    }
}

/// Whether a default array is a variable-length list (of arrays) rather than a fixed-size
/// vector of numbers.
fn is_list(reference: &[Value]) -> bool {
    matches!(reference.first(), Some(Value::Array(_)))
}

/// What a key takes, from its default value.
fn describe(reference: &Value, key: &str) -> String {
    match reference {
        Value::Table(_) => "a table".to_owned(),
        Value::Float(_) => "a number".to_owned(),
        Value::Integer(_) => "an integer".to_owned(),
        Value::Boolean(_) => "true or false".to_owned(),
        Value::Datetime(_) => "a date-time".to_owned(),
        Value::String(_) => match enum_choices(key) {
            Some(choices) => {
                let quoted: Vec<String> = choices.iter().map(|c| format!("\"{c}\"")).collect();
                format!("one of {}", quoted.join(", "))
            }
            None => "a string".to_owned(),
        },
        Value::Array(_) if NUMBER_LISTS.contains(&key) => "a list of numbers".to_owned(),
        Value::Array(items) => match items.first() {
            Some(first @ Value::Array(_)) => {
                format!("a list, each {}", describe(first, key))
            }
            _ => format!("an array of {} numbers", items.len()),
        },
    }
}

/// Most characters of a value quoted in an error message.
const MAX_SHOWN_CHARS: usize = 60;

/// A given value as short TOML-like text for an error message, numbers with at most 6
/// significant digits.
fn show(value: &Value) -> String {
    if value.is_table() {
        return "a table".to_owned();
    }
    let mut text = String::new();
    render(value, &mut text);
    shorten(&text)
}

/// User text for a one-line message: cut to [`MAX_SHOWN_CHARS`] characters (with `…` when
/// cut) and control characters escaped (`\n`, `\u{7}`).
pub(super) fn shorten(text: &str) -> String {
    let mut out = String::new();
    for (i, c) in text.chars().enumerate() {
        if i == MAX_SHOWN_CHARS {
            out.push('…');
            break;
        }
        if c.is_control() {
            out.extend(c.escape_debug());
        } else {
            out.push(c);
        }
    }
    out
}

/// Writes `value` into `out`, stopping once `out` is longer than a message shows.
fn render(value: &Value, out: &mut String) {
    match value {
        Value::Float(x) => out.push_str(&fmt_value(*x)),
        Value::Integer(i) => out.push_str(&fmt_value(*i as f64)),
        Value::Array(items) => {
            out.push('[');
            for (i, item) in items.iter().enumerate() {
                if out.len() > 4 * MAX_SHOWN_CHARS {
                    break;
                }
                if i > 0 {
                    out.push_str(", ");
                }
                render(item, out);
            }
            out.push(']');
        }
        Value::Table(_) => out.push_str("{…}"),
        other => out.push_str(&other.to_string()),
    }
}

/// The closest existing key to an unknown `key`: the same last segment in another section,
/// else the nearest by edit distance if it is near.
fn suggest(key: &str, root: &Table) -> Option<String> {
    let mut paths = Vec::new();
    collect_paths(root, "", &mut paths);
    let leaf = key.rsplit('.').next().unwrap_or(key);
    if let Some(same_leaf) = paths
        .iter()
        .find(|p| p.rsplit('.').next() == Some(leaf) && p.as_str() != key)
    {
        return Some(same_leaf.clone());
    }
    let (best, distance) = paths
        .iter()
        .map(|p| (p, edit_distance(key, p)))
        .min_by_key(|&(_, d)| d)?;
    let near = (key.chars().count() / 8).max(2);
    (distance <= near).then(|| best.clone())
}

fn collect_paths(table: &Table, prefix: &str, out: &mut Vec<String>) {
    for (name, value) in table {
        let path = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}.{name}")
        };
        if let Value::Table(inner) = value {
            collect_paths(inner, &path, out);
        }
        out.push(path);
    }
}

/// Levenshtein distance over chars.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitute = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitute.min(row[j] + 1).min(diagonal + 1);
        }
    }
    row[b.len()]
}

/// Parses the value of `--set key=value` as TOML; a bare word that is not TOML is a string.
pub(super) fn parse_value(key: &str, text: &str, origin: &str) -> Result<Value, ScenarioError> {
    let parse_error = |message: String| ScenarioError::Parse {
        origin: origin.to_owned(),
        message: format!("{}: {message}", shorten(key)),
    };
    if text.is_empty() {
        return Err(parse_error("empty value".to_owned()));
    }
    match text.parse::<Value>() {
        Ok(value) => Ok(value),
        Err(_) if !text.starts_with(['[', '{', '"', '\'']) => Ok(Value::String(text.to_owned())),
        Err(e) => Err(parse_error(format!(
            "`{}` is not a TOML value: {}",
            shorten(text),
            one_line(e.message())
        ))),
    }
}

/// Puts `value` at the dotted `key` of `table`, which must exist and not be a section.
pub(super) fn replace(
    table: &mut Table,
    key: &str,
    value: Value,
    origin: &str,
) -> Result<(), ScenarioError> {
    let Some(slot) = lookup_mut(table, key) else {
        return Err(ScenarioError::UnknownKey {
            origin: origin.to_owned(),
            key: shorten(key),
            suggestion: suggest(key, table),
        });
    };
    if slot.is_table() {
        return Err(ScenarioError::WrongType {
            origin: origin.to_owned(),
            key: key.to_owned(),
            expected: format!("a single value (`{key}` is a section: set `{key}.<key>`)"),
            got: show(&value),
        });
    }
    *slot = value;
    Ok(())
}

fn lookup_mut<'t>(table: &'t mut Table, key: &str) -> Option<&'t mut Value> {
    let mut segments = key.split('.');
    let mut current = table.get_mut(segments.next()?)?;
    for segment in segments {
        current = current.as_table_mut()?.get_mut(segment)?;
    }
    Some(current)
}

/// A TOML parse error as one line with its line and column.
pub(super) fn describe_toml_error(error: &toml::de::Error, text: &str) -> String {
    let message = one_line(error.message());
    match error.span().and_then(|span| text.get(..span.start)) {
        Some(before) => {
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().unwrap_or(before).chars().count() + 1;
            format!("line {line}, column {column}: {message}")
        }
        None => message,
    }
}

/// A possibly multi-line message on one line.
pub(super) fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|line| !line.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}
