//! A documented range of a numeric scenario key ([`KeyRange`]) and its constructors; the
//! table of every key's range, and its lookups, are `range_table.rs`'s. The
//! validator checks every number against it, `scenario show --full` prints it as comments,
//! and the README's key list is written from it.
//!
//! Array keys have one entry per component: `surface.center_m[0]` is the x of the centre;
//! `task.markers[*][1]` is the y of every marker. Checks that involve two keys or a whole
//! list (`task.vmax_m_s ≥ task.vmin_m_s`, the marker spacing, the plant rate being a multiple
//! of the control rate) are in `validate.rs`; their `note` here says so.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
