//! Scenario input fuzzed with proptest (fixed seeds, fixed case counts): arbitrary bytes,
//! strings and TOML-like documents through `Scenario::from_toml`, and arbitrary `key=value`
//! assignments through `Scenario::set`. Never a panic; either a scenario that validates (and
//! prints back to itself) or a typed error on one line, with `set` leaving the scenario
//! unchanged on error.

use std::cell::Cell;

use proptest::prelude::*;
use proptest::test_runner::{RngSeed, TestRunner};
use visforce_sim::scenario::{range_of, KeyRange, RANGES};
use visforce_sim::Scenario;

/// Cases of the `from_toml` test.
const TOML_CASES: u32 = 2000;
/// Cases of the `set` test (each applies 1 to 4 assignments).
const SET_CASES: u32 = 2000;

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: None,
        ..ProptestConfig::with_cases(cases)
    }
}

/// Every dotted key of a complete scenario, sections included (`surface`, `surface.kind`).
fn real_keys() -> Vec<String> {
    let text = Scenario::default().to_toml_string();
    let table: toml::Table = toml::from_str(&text).expect("the defaults print as TOML");
    let mut keys = Vec::new();
    for (name, value) in &table {
        keys.push(name.clone());
        if let toml::Value::Table(section) = value {
            keys.extend(section.keys().map(|k| format!("{name}.{k}")));
        }
    }
    keys
}

/// The scalar keys of the range table (no array components).
fn scalar_ranges() -> Vec<&'static KeyRange> {
    RANGES.iter().filter(|r| !r.key.contains('[')).collect()
}

/// A number at, just beyond or inside a range, or anywhere.
fn near(range: KeyRange) -> impl Strategy<Value = f64> {
    let (lo, hi) = (range.min, range.max);
    let step = |x: f64| 1e-9 * (1.0 + x.abs());
    prop_oneof![
        1 => Just(lo),
        1 => Just(hi),
        1 => Just(lo - step(lo)),
        1 => Just(hi + step(hi)),
        4 => lo..=hi,
        1 => any::<f64>(),
    ]
}

/// A float as TOML text: `{:e}` for finite values (always valid TOML), TOML's own spelling of
/// the others.
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".to_owned()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.to_owned()
    } else {
        format!("{x:e}")
    }
}

/// Scalars that TOML reads, or nearly does.
fn odd_scalar() -> impl Strategy<Value = String> {
    prop_oneof![
        prop::sample::select(vec![
            "1e308",
            "-1e308",
            "1e309",
            "-0",
            "-0.0",
            "+0",
            "nan",
            "-nan",
            "inf",
            "-inf",
            "+inf",
            "0",
            "1",
            "-1",
            "1e-308",
            "5e-324",
            "9223372036854775807",
            "9223372036854775808",
            "-9223372036854775808",
            "18446744073709551615",
            "0x10",
            "1_000",
            "true",
            "false",
            "\"\"",
            "\"vision\"",
            "known_path",
            "vision",
            "plane",
            "cylinder",
            "bump",
            "optical",
            "1979-05-27T07:32:00Z",
            "07:32:00",
            "{}",
            "{ a = 1 }",
            "[]",
            "[[]]",
            "[[0.6, 0], [0.6, 0.05], [0.6, 0]]",
            "[0.6, 0.025, 0.2]",
            "'literal'",
            "\"unterminated",
            "[1, 2",
        ])
        .prop_map(str::to_owned),
        any::<f64>().prop_map(toml_float),
        any::<f64>().prop_map(|x| x.to_string()),
        any::<i64>().prop_map(|i| i.to_string()),
        "\\PC{0,30}",
    ]
}

/// A TOML-like value: a scalar, an array of up to 2000 scalars, or a list of marker pairs.
fn odd_value() -> impl Strategy<Value = String> {
    let pair = (0.3..0.9f64, -0.4..0.4f64).prop_map(|(x, y)| format!("[{x}, {y}]"));
    prop_oneof![
        4 => odd_scalar(),
        1 => prop::collection::vec(odd_scalar(), 0..2000).prop_map(|v| format!("[{}]", v.join(", "))),
        1 => prop::collection::vec(pair, 0..40).prop_map(|v| format!("[{}]", v.join(", "))),
    ]
}

/// A key that no scenario has, or a mangled real one.
fn junk_key(real: Vec<String>) -> impl Strategy<Value = String> {
    prop_oneof![
        "[a-z_.]{0,24}",
        "\\PC{0,12}",
        "[a-z.\\n\\t\\r\\x07\\x1b]{1,12}",
        (prop::sample::select(real), 0..40usize, any::<char>()).prop_map(|(k, at, c)| {
            let mut chars: Vec<char> = k.chars().collect();
            let at = at.min(chars.len());
            chars.insert(at, c);
            chars.into_iter().collect()
        }),
        prop::sample::select(vec![
            "", "=", ".", "a..b", ".seed", "seed.x", "surface.", " "
        ])
        .prop_map(str::to_owned),
    ]
}

/// An assignment that is often valid: a scalar key with a number near its range, a vector
/// key with near-range components, markers of any count near the path box.
fn near_assignment() -> impl Strategy<Value = String> {
    let scalar = prop::sample::select(scalar_ranges()).prop_flat_map(|r| {
        near(*r).prop_map(move |x| {
            if r.key == "seed" {
                format!("seed={}", x.abs().min(1e19) as u64)
            } else {
                format!("{}={}", r.key, toml_float(x))
            }
        })
    });
    let component = |key: &str| {
        let Some(range) = range_of(key) else {
            panic!("{key} has no range");
        };
        near(*range)
    };
    let vector = prop::sample::select(vec![
        "surface.center_m",
        "camera.target_m",
        "task.approach_dir",
    ])
    .prop_flat_map(move |key| {
        (
            component(&format!("{key}[0]")),
            component(&format!("{key}[1]")),
            component(&format!("{key}[2]")),
        )
            .prop_map(move |(a, b, c)| {
                format!(
                    "{key}=[{}, {}, {}]",
                    toml_float(a),
                    toml_float(b),
                    toml_float(c)
                )
            })
    });
    let marker = (
        component("task.markers[*][0]"),
        component("task.markers[*][1]"),
    )
        .prop_map(|(x, y)| format!("[{}, {}]", toml_float(x), toml_float(y)));
    let markers = prop::collection::vec(marker, 0..40)
        .prop_map(|m| format!("task.markers=[{}]", m.join(", ")));
    let choice = prop::sample::select(vec![
        "task.guidance=vision",
        "task.guidance=known_path",
        "surface.kind=cylinder",
        "surface.kind=bump",
        "camera.move_axis=vertical",
        "controller.gain_schedule=false",
    ])
    .prop_map(str::to_owned);
    prop_oneof![4 => scalar, 1 => vector, 2 => markers, 1 => choice]
}

/// Any assignment: near-valid, a real key with an odd value, a junk key, or no `=` at all.
fn assignment(real: Vec<String>) -> impl Strategy<Value = String> {
    prop_oneof![
        3 => near_assignment(),
        3 => (prop::sample::select(real.clone()), odd_value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => (junk_key(real), odd_value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => "\\PC{0,40}",
    ]
}

/// A TOML-like document: sections of real or junk names with `key = value` lines.
fn document(real: Vec<String>) -> impl Strategy<Value = String> {
    let line = prop_oneof![
        3 => near_assignment().prop_map(|a| a.replacen('=', " = ", 1)),
        1 => (prop::sample::select(real.clone()), odd_value()).prop_map(|(k, v)| format!("{k} = {v}")),
        1 => (junk_key(real), odd_value()).prop_map(|(k, v)| format!("{k} = {v}")),
    ];
    let section = prop::option::of(prop::sample::select(vec![
        "surface",
        "camera",
        "task",
        "sim",
        "log",
        "controller",
        "encoder",
        "ft_sensor",
        "junk",
    ]));
    prop::collection::vec((section, prop::collection::vec(line, 0..6)), 0..5).prop_map(|parts| {
        let mut text = String::new();
        for (section, lines) in parts {
            if let Some(name) = section {
                text.push_str(&format!("[{name}]\n"));
            }
            for line in lines {
                // A dotted key inside a section is a sub-key of it: keep the leaf there.
                let line = match section {
                    Some(name) => line
                        .strip_prefix(&format!("{name}."))
                        .unwrap_or(&line)
                        .to_owned(),
                    None => line,
                };
                text.push_str(&line);
                text.push('\n');
            }
        }
        text
    })
}

/// The checks every accepted scenario passes: it validates and prints back to itself, in
/// both forms.
fn accepted(scenario: &Scenario) -> Result<(), TestCaseError> {
    prop_assert_eq!(scenario.validate(), Ok(()));
    prop_assert_eq!(
        Scenario::from_toml(&scenario.to_toml_string(), "printed.toml"),
        Ok(scenario.clone())
    );
    prop_assert_eq!(
        Scenario::from_toml(&scenario.to_toml_string_documented(), "documented.toml"),
        Ok(scenario.clone())
    );
    Ok(())
}

/// An error message: one non-empty line.
fn one_line(message: &str) -> Result<(), TestCaseError> {
    prop_assert!(!message.is_empty());
    prop_assert!(!message.contains('\n'), "{:?}", message);
    Ok(())
}

#[test]
fn from_toml_never_panics_and_accepts_only_valid_scenarios() {
    let mut runner = TestRunner::new(config(TOML_CASES, 0x5eed_7011));
    let (ok, err) = (Cell::new(0usize), Cell::new(0usize));
    let input = prop_oneof![
        1 => prop::collection::vec(any::<u8>(), 0..400)
            .prop_map(|bytes| String::from_utf8_lossy(&bytes).into_owned()),
        1 => any::<String>(),
        4 => document(real_keys()),
    ];
    let result = runner.run(&input, |text| {
        match Scenario::from_toml(&text, "fuzz.toml") {
            Ok(scenario) => {
                ok.set(ok.get() + 1);
                accepted(&scenario)?;
            }
            Err(e) => {
                err.set(err.get() + 1);
                one_line(&e.to_string())?;
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    eprintln!(
        "from_toml fuzz, {TOML_CASES} inputs: {} accepted, {} refused",
        ok.get(),
        err.get()
    );
    assert_eq!(ok.get() + err.get(), TOML_CASES as usize);
    assert!(
        ok.get() > 100 && err.get() > 500,
        "{} / {}",
        ok.get(),
        err.get()
    );
}

#[test]
fn set_never_panics_keeps_the_scenario_on_error_and_valid_on_success() {
    let mut runner = TestRunner::new(config(SET_CASES, 0x5eed_5e70));
    let (ok, err) = (Cell::new(0usize), Cell::new(0usize));
    let input = (
        prop::sample::select(Scenario::builtin_names().to_vec()),
        prop::collection::vec(assignment(real_keys()), 1..5),
    );
    let result = runner.run(&input, |(name, assignments)| {
        let mut scenario = Scenario::builtin(name).expect("built-in");
        for assignment in &assignments {
            let before = scenario.clone();
            match scenario.set(assignment) {
                Ok(()) => {
                    ok.set(ok.get() + 1);
                    accepted(&scenario)?;
                }
                Err(e) => {
                    err.set(err.get() + 1);
                    prop_assert_eq!(&scenario, &before, "{} changed it", assignment);
                    one_line(&e.to_string())?;
                }
            }
        }
        Ok(())
    });
    if let Err(e) = result {
        panic!("{e}");
    }
    eprintln!(
        "set fuzz, {SET_CASES} cases: {} assignments accepted, {} refused",
        ok.get(),
        err.get()
    );
    assert!(
        ok.get() > 500 && err.get() > 500,
        "{} / {}",
        ok.get(),
        err.get()
    );
}
