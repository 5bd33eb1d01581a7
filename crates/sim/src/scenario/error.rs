//! The one error type of scenario loading, overriding and checking.

use thiserror::Error;

/// What went wrong while loading, overriding (`--set`) or checking a scenario.
///
/// Every variant displays as one line that names where the input came from (`origin`: a file
/// path, a built-in scenario, or `--set`), the dotted key and the reason, e.g.
/// `my.toml: surface.stiffness_n_per_m: expected in [100, 1e6] N/m (…), got -5`. Numbers in
/// the messages have at most 6 significant digits ([`fmt_value`](crate::fmt_value)).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ScenarioError {
    /// The name is neither a built-in scenario nor a path to a `.toml` file.
    #[error("unknown scenario `{name}`: not a built-in ({available}) and not a .toml file")]
    UnknownScenario {
        /// The name that was asked for.
        name: String,
        /// The built-in names, comma separated.
        available: String,
    },
    /// A scenario file could not be read.
    #[error("{path}: cannot read: {message}")]
    Read {
        /// The path as given.
        path: String,
        /// The operating system's reason.
        message: String,
    },
    /// The text is not valid TOML (or not a valid `--set` assignment).
    #[error("{origin}: {message}")]
    Parse {
        /// Where the text came from.
        origin: String,
        /// What is wrong, with the line and column where known.
        message: String,
    },
    /// A key that no scenario has (a typo, or a key in the wrong section).
    #[error("{origin}: {key}: unknown key{}", did_you_mean(.suggestion))]
    UnknownKey {
        /// Where the key came from.
        origin: String,
        /// The dotted key path, e.g. `surface.stiffnes_n_per_m`.
        key: String,
        /// The closest existing key, when one is close.
        suggestion: Option<String>,
    },
    /// A value of the wrong type (a string where a number is expected, an array of the wrong
    /// length, an unknown enum value, …).
    #[error("{origin}: {key}: expected {expected}, got {got}")]
    WrongType {
        /// Where the value came from.
        origin: String,
        /// The dotted key path.
        key: String,
        /// What the key takes, e.g. `a number` or `one of "plane", "cylinder", "bump"`.
        expected: String,
        /// The value given, as TOML text.
        got: String,
    },
    /// A NaN or infinite number.
    #[error("{origin}: {key}: expected a finite number, got NaN or infinity")]
    NonFinite {
        /// Where the value came from.
        origin: String,
        /// The dotted key path, with an index for array elements (`task.markers[2][0]`).
        key: String,
    },
    /// A well-typed value outside its allowed range.
    #[error("{origin}: {key}: expected {requirement}, got {value}")]
    Invalid {
        /// Where the value came from.
        origin: String,
        /// The dotted key path.
        key: String,
        /// The offending value.
        value: String,
        /// What is required, e.g. `in (0, 50] N`.
        requirement: String,
    },
    /// Two markers of `task.markers` too close together: consecutive ones make a segment of
    /// no length, and with vision guidance any two closer than two marker diameters are one
    /// blob in the image.
    #[error("{origin}: task.markers[{first}] and task.markers[{second}] are {distance_mm} mm apart: expected {requirement}")]
    MarkersTooClose {
        /// Where the markers came from.
        origin: String,
        /// The index of the earlier marker.
        first: usize,
        /// The index of the later marker.
        second: usize,
        /// Their distance in the (x, y) plane, mm.
        distance_mm: String,
        /// The spacing required and why.
        requirement: String,
    },
}

fn did_you_mean(suggestion: &Option<String>) -> String {
    suggestion
        .as_ref()
        .map(|s| format!(" (did you mean `{s}`?)"))
        .unwrap_or_default()
}
