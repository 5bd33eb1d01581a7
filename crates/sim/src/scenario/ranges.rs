//! The documented range of every numeric scenario key, in one table ([`RANGES`], in
//! `range_table.rs`). The
//! validator checks every number against it, `scenario show --full` prints it as comments,
//! and the README's key list is written from it.
//!
//! Array keys have one entry per component: `surface.center_m[0]` is the x of the centre;
//! `task.markers[*][1]` is the y of every marker. Checks that involve two keys or a whole
//! list (`task.vmax_m_s ≥ task.vmin_m_s`, the marker spacing, the plant rate being a multiple
//! of the control rate) are in `validate.rs`; their `note` here says so.

use super::robot::NUMBER_LISTS;
use crate::fmt::fmt_value;

/// The allowed interval of one numeric key (or one component of an array key).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyRange {
    /// The dotted key; `[i]` names a component of a fixed-size array, `[*]` every element of a
    /// list (`task.markers[*][0]`: the x of each marker).
    pub key: &'static str,
    /// The lower bound.
    pub min: f64,
    /// Whether `min` itself is allowed.
    pub min_inclusive: bool,
    /// The upper bound.
    pub max: f64,
    /// Whether `max` itself is allowed.
    pub max_inclusive: bool,
    /// The unit, e.g. `N/m` (empty for a plain number).
    pub unit: &'static str,
    /// Why these bounds, or what else is required (empty when the range says it all).
    pub note: &'static str,
}

impl KeyRange {
    /// Whether `x` lies in the range (false for NaN).
    pub fn contains(&self, x: f64) -> bool {
        let above = if self.min_inclusive {
            x >= self.min
        } else {
            x > self.min
        };
        let below = if self.max_inclusive {
            x <= self.max
        } else {
            x < self.max
        };
        above && below
    }

    /// The interval in the usual notation with at most 6 significant digits: `[100, 1e6]`,
    /// `(0, 50]`, `[0, 0.01)`.
    pub fn interval(&self) -> String {
        format!(
            "{}{}, {}{}",
            if self.min_inclusive { '[' } else { '(' },
            fmt_value(self.min),
            fmt_value(self.max),
            if self.max_inclusive { ']' } else { ')' },
        )
    }

    /// What an error message says is required: `in [100, 1e6] N/m`, followed by the note in
    /// parentheses when there is one.
    pub fn requirement(&self) -> String {
        let mut text = format!("in {}", self.interval());
        if !self.unit.is_empty() {
            text.push(' ');
            text.push_str(self.unit);
        }
        if !self.note.is_empty() {
            text.push_str(&format!(" ({})", self.note));
        }
        text
    }

    /// The comment `scenario show --full` writes after the key: `N/m, in [100, 1e6]`, then the
    /// note.
    pub fn comment(&self) -> String {
        let mut text = String::new();
        if !self.unit.is_empty() {
            text.push_str(self.unit);
            text.push_str(", ");
        }
        text.push_str("in ");
        text.push_str(&self.interval());
        if !self.note.is_empty() {
            text.push_str("; ");
            text.push_str(self.note);
        }
        text
    }
}

/// `[min, max]`.
pub(super) const fn closed(
    key: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    note: &'static str,
) -> KeyRange {
    KeyRange {
        key,
        min,
        min_inclusive: true,
        max,
        max_inclusive: true,
        unit,
        note,
    }
}

/// `(min, max]`.
pub(super) const fn left_open(
    key: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    note: &'static str,
) -> KeyRange {
    KeyRange {
        min_inclusive: false,
        ..closed(key, min, max, unit, note)
    }
}

/// `[min, max)`.
pub(super) const fn right_open(
    key: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    note: &'static str,
) -> KeyRange {
    KeyRange {
        max_inclusive: false,
        ..closed(key, min, max, unit, note)
    }
}

/// `(min, max)`.
pub(super) const fn open(
    key: &'static str,
    min: f64,
    max: f64,
    unit: &'static str,
    note: &'static str,
) -> KeyRange {
    KeyRange {
        min_inclusive: false,
        max_inclusive: false,
        ..closed(key, min, max, unit, note)
    }
}

pub use super::range_table::RANGES;

/// The entry for one concrete numeric path (`surface.center_m[1]`, `task.markers[4][0]`), if
/// any: list indices (an index followed by another) match `[*]`.
pub fn range_of(path: &str) -> Option<&'static KeyRange> {
    let pattern = list_pattern(path);
    RANGES.iter().find(|r| r.key == pattern)
}

/// The entries of a key and its components: `surface.center_m` gives the three
/// `surface.center_m[i]`, `task.markers` the two `task.markers[*][i]`.
pub(super) fn ranges_of_key(key: &str) -> impl Iterator<Item = &'static KeyRange> + '_ {
    RANGES.iter().filter(move |r| {
        r.key == key
            || r.key
                .strip_prefix(key)
                .is_some_and(|rest| rest.starts_with('['))
    })
}

/// `task.markers[4][0]` → `task.markers[*][0]`: an index followed by another index is a list
/// position.
fn list_pattern(path: &str) -> String {
    if let Some(list) = NUMBER_LISTS.iter().find(|list| {
        path.strip_prefix(**list)
            .is_some_and(|i| i.starts_with('['))
    }) {
        return format!("{list}[*]");
    }
    let mut out = String::with_capacity(path.len());
    let mut rest = path;
    while let Some(open) = rest.find('[') {
        out.push_str(&rest[..open]);
        let Some(close) = rest[open..].find(']') else {
            out.push_str(&rest[open..]);
            return out;
        };
        let index = &rest[open..=open + close];
        let after = &rest[open + close + 1..];
        if after.starts_with('[') {
            out.push_str("[*]");
        } else {
            out.push_str(index);
        }
        rest = after;
    }
    out.push_str(rest);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_range_has_two_finite_ordered_bounds() {
        for r in RANGES {
            assert!(r.min.is_finite() && r.max.is_finite(), "{}", r.key);
            assert!(r.min < r.max, "{}: {} ≥ {}", r.key, r.min, r.max);
        }
    }

    #[test]
    fn keys_are_unique() {
        for (i, r) in RANGES.iter().enumerate() {
            assert!(
                RANGES[i + 1..].iter().all(|s| s.key != r.key),
                "{} twice",
                r.key
            );
        }
    }

    #[test]
    fn contains_honours_the_inclusive_flags() {
        let r = right_open("encoder.resolution_rad", 0.0, 0.01, "rad", "");
        assert!(r.contains(0.0) && r.contains(0.009_999) && !r.contains(0.01));
        assert!(!r.contains(-1e-300) && !r.contains(f64::NAN));
        let r = left_open("task.force_n", 0.0, 50.0, "N", "");
        assert!(!r.contains(0.0) && r.contains(1e-300) && r.contains(50.0));
        assert!(!r.contains(50.000_001));
        let r = open("camera.tilt_deg", -80.0, 80.0, "deg", "");
        assert!(!r.contains(-80.0) && !r.contains(80.0) && r.contains(79.9));
    }

    #[test]
    fn interval_and_comment_use_short_numbers() {
        let Some(k) = range_of("surface.stiffness_n_per_m") else {
            panic!("no stiffness range");
        };
        assert_eq!(k.interval(), "[100, 1e6]");
        assert!(
            k.comment().starts_with("N/m, in [100, 1e6]"),
            "{}",
            k.comment()
        );
        assert!(k.requirement().starts_with("in [100, 1e6] N/m"));
        let Some(e) = range_of("encoder.resolution_rad") else {
            panic!("no encoder range");
        };
        assert_eq!(e.interval(), "[0, 0.01)");
    }

    #[test]
    fn list_positions_match_the_star_and_vector_components_match_themselves() {
        assert_eq!(list_pattern("task.markers[12][1]"), "task.markers[*][1]");
        assert_eq!(list_pattern("surface.center_m[2]"), "surface.center_m[2]");
        assert_eq!(list_pattern("log.rate_hz"), "log.rate_hz");
        assert_eq!(list_pattern("a[1"), "a[1");
        assert!(range_of("task.markers[3][0]").is_some());
        assert!(range_of("task.markers[0]").is_none());
        assert_eq!(ranges_of_key("surface.center_m").count(), 3);
        assert_eq!(ranges_of_key("task.markers").count(), 2);
        assert_eq!(ranges_of_key("camera.height_m").count(), 1);
        assert_eq!(ranges_of_key("camera.height").count(), 0);
    }
}
