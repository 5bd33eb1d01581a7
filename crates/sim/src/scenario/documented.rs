//! The complete scenario as TOML with every key's unit and range as a comment
//! (`visforce scenario show NAME --full`). The comments come from [`RANGES`] and the enum
//! choices, so the text cannot disagree with the validator; `Scenario::from_toml` reads it
//! back to the same scenario.

use super::keys::enum_choices;
use super::range_table::ranges_of_key;
use super::ranges::KeyRange;
use super::validate::{
    MAX_MARKERS, MAX_VISION_MARKERS, MIN_MARKERS, MIN_SEGMENT_M, MIN_VISION_SPACING_M,
};
use super::{Scenario, Sections};
use crate::fmt::fmt_value;
use toml::Value;

impl Scenario {
    /// [`to_toml_string`](Self::to_toml_string) with comments: each numeric key followed by
    /// its unit and range (`stiffness_n_per_m = 5000.0  # N/m, in [100, 1e6]; …`), an array
    /// key preceded by one comment line per component, enum keys by their choices. Reading
    /// it back with [`from_toml`](Self::from_toml) gives the identical scenario.
    pub fn to_toml_string_documented(&self) -> String {
        let mut out = String::from(
            "# Every key with its unit and allowed range (`# unit, in [min, max]`; a parenthesis\n\
             # excludes its bound). Edit and run with `visforce run FILE`.\n\n",
        );
        out.push_str("# a short name, used for the output directory\n");
        out.push_str(&format!("name = {}\n", Value::String(self.name.clone())));
        out.push_str("# one line for reports\n");
        out.push_str(&format!(
            "description = {}\n",
            Value::String(self.description.clone())
        ));
        out.push_str(&format!(
            "seed = {}  # an integer in [0, 2^63 − 1]; the same seed gives a bit-identical log\n",
            self.seed
        ));
        let sections = match toml::to_string(&Sections::of(self)) {
            Ok(text) => text,
            // As in `to_toml_string`: reading the text back fails rather than taking defaults.
            Err(e) => format!("serialization_error = {}\n", Value::String(e.to_string())),
        };
        let mut section = String::new();
        for line in sections.lines() {
            if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = name.to_owned();
                out.push('\n');
                out.push_str(line);
                out.push('\n');
                continue;
            }
            if line.is_empty() {
                continue;
            }
            match line.split_once(" = ") {
                Some((key, _)) if is_bare_key(key) && !section.is_empty() => {
                    out.push_str(&annotated(line, &format!("{section}.{key}")));
                }
                _ => {
                    out.push_str(line);
                    out.push('\n');
                }
            }
        }
        out
    }
}

/// `line` (`key = value`) with the documentation of the dotted `key`: on the same line for a
/// single value, on the lines above for the components of an array.
fn annotated(line: &str, key: &str) -> String {
    let leaf = key.rsplit('.').next().unwrap_or(key);
    let ranges: Vec<&KeyRange> = ranges_of_key(key).collect();
    match ranges.as_slice() {
        [single] if single.key == key => format!("{line}  # {}\n", single.comment()),
        [] => match enum_choices(key) {
            Some(choices) => {
                let quoted: Vec<String> = choices.iter().map(|c| format!("\"{c}\"")).collect();
                format!("{line}  # one of {}\n", quoted.join(", "))
            }
            None if line.ends_with(" true") || line.ends_with(" false") => {
                format!("{line}  # true or false\n")
            }
            None => match string_doc(key) {
                Some(doc) => format!("{line}  # {doc}\n"),
                None => format!("{line}\n"),
            },
        },
        components => {
            let mut text = String::new();
            if key == "task.markers" {
                text.push_str(&format!(
                    "# {leaf}: {MIN_MARKERS} to {MAX_MARKERS} markers ({MAX_VISION_MARKERS} with vision), \
                     consecutive ones ≥ {} mm apart; with vision any two ≥ {} mm apart\n",
                    fmt_value(MIN_SEGMENT_M * 1e3),
                    fmt_value(MIN_VISION_SPACING_M * 1e3),
                ));
            }
            for range in components {
                let component = range.key.strip_prefix(key).unwrap_or(range.key);
                text.push_str(&format!("# {leaf}{component}: {}\n", range.comment()));
            }
            text.push_str(line);
            text.push('\n');
            text
        }
    }
}

/// What a free-text key takes.
fn string_doc(key: &str) -> Option<&'static str> {
    Some(match key {
        "robot.model" => "\"puma560\", \"ur5\", \"panda\" or the path of a URDF file",
        "robot.tip_link" => {
            "the link holding the stylus; empty: the built-in's (flange, tool0, panda_hand_tcp) or a file's only leaf"
        }
        "robot.sensor_link" => {
            "the link the F/T sensor sits on; empty: the built-in's (flange, tool0, panda_link8) or the tip link"
        }
        _ => return None,
    })
}

/// A TOML bare key: letters, digits, `_` and `-`.
fn is_bare_key(key: &str) -> bool {
    !key.is_empty()
        && key
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

#[cfg(test)]
mod tests {
    use super::super::range_table::{range_of, RANGES};
    use super::super::validate::numeric_paths;
    use super::*;

    fn builtin(name: &str) -> Scenario {
        match Scenario::builtin(name) {
            Ok(s) => s,
            Err(e) => panic!("{name}: {e}"),
        }
    }

    #[test]
    fn documented_toml_reads_back_to_the_identical_scenario() {
        for name in Scenario::builtin_names() {
            let scenario = builtin(name);
            let text = scenario.to_toml_string_documented();
            assert_eq!(
                Scenario::from_toml(&text, "documented.toml"),
                Ok(scenario),
                "{text}"
            );
        }
        let mut odd = builtin("curved");
        odd.name = "quote \" hash # and\nnewline".to_owned();
        odd.description = "# not a comment".to_owned();
        odd.seed = i64::MAX as u64;
        odd.surface.height_m = 0.1 + 0.2;
        odd.task.guidance = super::super::Guidance::KnownPath;
        odd.task.markers = vec![[0.5, 0.0], [0.5, 0.0005 + 0.001], [0.55, 0.01]];
        odd.controller.gain_schedule = false;
        let text = odd.to_toml_string_documented();
        assert_eq!(
            Scenario::from_toml(&text, "documented.toml"),
            Ok(odd),
            "{text}"
        );
    }

    #[test]
    fn every_numeric_key_is_printed_with_its_range() {
        let scenario = builtin("flat");
        let text = scenario.to_toml_string_documented();
        let Ok(table) = scenario.to_table("test") else {
            panic!("no table");
        };
        let mut paths = Vec::new();
        numeric_paths(&table, "", &mut paths);
        // The seed's bound is printed exactly (2^63 − 1 has no 6-digit form).
        assert!(
            text.contains("\nseed = 1  # an integer in [0, 2^63 − 1]"),
            "{text}"
        );
        for path in paths.into_iter().filter(|p| p != "seed") {
            let Some(range) = range_of(&path) else {
                panic!("{path} has no range");
            };
            let comment = range.comment();
            let leaf = path.rsplit('.').next().unwrap_or(&path);
            let base = leaf.split('[').next().unwrap_or(leaf);
            let documented = text.lines().any(|line| {
                (line.starts_with(&format!("{base} = ")) && line.ends_with(&format!("# {comment}")))
                    || (line.starts_with(&format!("# {base}[")) && line.ends_with(&comment))
            });
            assert!(documented, "{path}: no line with `{comment}`\n{text}");
        }
        assert!(
            text.contains("stiffness_n_per_m = 5000.0  # N/m, in [100, 1e6]"),
            "{text}"
        );
        assert!(text.contains("kind = \"plane\"  # one of \"plane\", \"cylinder\", \"bump\""));
        assert!(text.contains("gain_schedule = true  # true or false"));
        assert!(text.contains("# markers: 2 to 1000 markers"));
        assert!(RANGES
            .iter()
            .filter(|r| r.key != "seed")
            .all(|r| text.contains(&r.comment())));
    }
}
