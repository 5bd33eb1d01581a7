//! Key-level checking of scenario TOML against the defaults' structure: unknown keys, wrong
//! types and non-finite numbers are named by their dotted path before serde sees the table.

use super::robot::NUMBER_LISTS;
use super::{
    Engine, FaultPhase, Guidance, MoveAxis, NormalLaw, OrientationMode, ScenarioError, SurfaceKind,
    ToolPoint, VelocityMethod,
};
use crate::fmt::fmt_value;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::sync::OnceLock;
use toml::{Table, Value};

/// An enum a scenario key takes: serde (`rename_all`, `rename`) spells its variants, and
/// [`ALL`](Self::ALL) lists every one of them, in the order the choices are shown.
trait Choices: Serialize + DeserializeOwned + Copy + 'static {
    /// Every variant.
    const ALL: &'static [Self];
}

/// Implements [`Choices`] for an enum from the list of its variants. The list is also the
/// arms of a `match`, so that the compiler refuses a list that misses a variant.
macro_rules! choices {
    ($ty:ty: $($variant:path),+ $(,)?) => {
        impl Choices for $ty {
            const ALL: &'static [Self] = &[$($variant),+];
        }
        const _: () = {
            fn _every_variant_listed(variant: $ty) {
                match variant {
                    $($variant)|+ => {}
                }
            }
        };
    };
}

choices!(SurfaceKind: SurfaceKind::Plane, SurfaceKind::Cylinder, SurfaceKind::Bump);
choices!(MoveAxis: MoveAxis::Optical, MoveAxis::Vertical);
choices!(Guidance: Guidance::Vision, Guidance::KnownPath);
choices!(ToolPoint: ToolPoint::Tip, ToolPoint::Marker);
choices!(NormalLaw: NormalLaw::Projected, NormalLaw::PaperW);
choices!(
    VelocityMethod: VelocityMethod::Observer,
    VelocityMethod::FilteredDifference,
);
choices!(
    OrientationMode: OrientationMode::Constant,
    OrientationMode::AlignNormal,
);
choices!(Engine: Engine::Builtin, Engine::Mujoco);
choices!(
    FaultPhase: FaultPhase::Run,
    FaultPhase::Tare,
    FaultPhase::Calibrate,
    FaultPhase::Approach,
    FaultPhase::Ramp,
    FaultPhase::Track,
    FaultPhase::Hold,
    FaultPhase::Lost,
    FaultPhase::Done,
);

/// An enum-valued key and what serde makes of its enum.
struct EnumKey {
    /// The dotted key, e.g. `surface.kind`.
    key: &'static str,
    /// The spelling of every variant, in [`Choices::ALL`] order.
    spellings: fn() -> Vec<String>,
    /// How many variants the enum lists.
    #[cfg(test)]
    variants: usize,
    /// Reads a string as the enum and writes the variant back: `None` if serde refuses it.
    #[cfg(test)]
    read_back: fn(&str) -> Option<String>,
}

impl EnumKey {
    const fn of<T: Choices>(key: &'static str) -> Self {
        Self {
            key,
            spellings: spellings::<T>,
            #[cfg(test)]
            variants: T::ALL.len(),
            #[cfg(test)]
            read_back: read_back::<T>,
        }
    }
}

/// The enum-valued keys of a scenario.
const ENUM_KEYS: [EnumKey; 9] = [
    EnumKey::of::<SurfaceKind>("surface.kind"),
    EnumKey::of::<MoveAxis>("camera.move_axis"),
    EnumKey::of::<Guidance>("task.guidance"),
    EnumKey::of::<ToolPoint>("controller.tool_point"),
    EnumKey::of::<NormalLaw>("controller.normal_law"),
    EnumKey::of::<VelocityMethod>("controller.velocity_estimator"),
    EnumKey::of::<OrientationMode>("controller.orientation"),
    EnumKey::of::<Engine>("sim.engine"),
    EnumKey::of::<FaultPhase>("faults.phase"),
];

/// A variant as serde writes it into TOML: a string for the unit variants of a
/// `rename_all`/`rename` enum.
fn spelling<T: Serialize>(variant: &T) -> Option<String> {
    match Value::try_from(variant) {
        Ok(Value::String(text)) => Some(text),
        _ => None,
    }
}

/// The spelling of every variant of `T`. A variant that serde does not write as a string
/// (not a unit variant) is a programming error that the tests catch; it is left out.
fn spellings<T: Choices>() -> Vec<String> {
    T::ALL.iter().filter_map(spelling).collect()
}

#[cfg(test)]
fn read_back<T: Choices>(text: &str) -> Option<String> {
    let variant: T = Value::String(text.to_owned()).try_into().ok()?;
    spelling(&variant)
}

/// The accepted strings of each enum-valued key, as serde spells them (`rename_all`,
/// `rename`), from the list of the enum's variants ([`Choices::ALL`]).
pub(super) fn enum_choices(key: &str) -> Option<&'static [String]> {
    static CHOICES: OnceLock<Vec<(&'static str, Vec<String>)>> = OnceLock::new();
    CHOICES
        .get_or_init(|| ENUM_KEYS.iter().map(|k| (k.key, (k.spellings)())).collect())
        .iter()
        .find(|(k, _)| *k == key)
        .map(|(_, choices)| choices.as_slice())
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
                Some(choices) if !choices.iter().any(|c| c == s) => {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Scenario;

    #[test]
    fn every_choice_reads_back_through_serde_and_a_bogus_string_is_refused() {
        for entry in &ENUM_KEYS {
            let Some(choices) = enum_choices(entry.key) else {
                panic!("{} has no choices", entry.key);
            };
            assert_eq!(
                choices.len(),
                entry.variants,
                "{}: a variant is not a string",
                entry.key
            );
            for (i, choice) in choices.iter().enumerate() {
                assert_eq!(
                    (entry.read_back)(choice).as_deref(),
                    Some(choice.as_str()),
                    "{}",
                    entry.key
                );
                assert!(
                    !choices[..i].contains(choice),
                    "{}: {choice} twice",
                    entry.key
                );
            }
            for bogus in ["bogus", "", "Plane", "PLANE"] {
                assert_eq!((entry.read_back)(bogus), None, "{}: {bogus}", entry.key);
            }
        }
        assert_eq!(enum_choices("surface.height_m"), None);
    }

    #[test]
    fn every_enum_key_is_a_string_of_the_defaults() {
        let defaults = Scenario::default().to_table("test").unwrap();
        for entry in &ENUM_KEYS {
            let (section, leaf) = entry.key.split_once('.').unwrap();
            let value = defaults
                .get(section)
                .and_then(Value::as_table)
                .and_then(|t| t.get(leaf));
            let Some(Value::String(default)) = value else {
                panic!(
                    "{} is not a string key of the defaults: {value:?}",
                    entry.key
                );
            };
            assert!(
                enum_choices(entry.key).unwrap().contains(default),
                "{}",
                entry.key
            );
        }
    }

    #[test]
    fn the_choices_are_the_serde_names_in_the_listed_order() {
        let choices = |key| enum_choices(key).unwrap().join(" ");
        assert_eq!(choices("surface.kind"), "plane cylinder bump");
        assert_eq!(choices("controller.tool_point"), "tip paper");
        assert_eq!(choices("controller.orientation"), "constant normal");
        assert_eq!(
            choices("controller.velocity_estimator"),
            "observer filtered_difference"
        );
        assert_eq!(
            choices("faults.phase"),
            "run tare calibrate approach ramp track hold lost done"
        );
    }
}
