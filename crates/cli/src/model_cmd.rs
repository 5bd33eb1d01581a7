//! `visforce model info` and `visforce model eval` (SPEC §9).

use std::io::{self, BufRead, BufWriter, Write};

use anyhow::{Context, Result};
use clap::Subcommand;
use serde::{Deserialize, Serialize};
use visforce_model::{
    coriolis_torque, crba, forward_kinematics, gravity_torque, point_bias_acceleration,
    point_jacobian, puma560, AttachedPoint, Data, JointVector, Model, NJ,
};
use visforce_sim::fmt_value;

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Print the built-in PUMA 560: DH parameters, masses, centres of mass, inertias, limits.
    Info,
    /// Evaluate the model on JSON lines `{"q":[6],"qd":[6],"qdd":[6]}` from stdin; print one
    /// JSON object per line with tau, M, g, c, T, J, Jdot_qd (flange, no tool; SPEC §9).
    Eval {
        /// Include the reflected motor inertia Jm·G² (off: the rigid body alone).
        #[arg(long)]
        armature: bool,
    },
}

pub fn run(cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Info => {
            let mut out = io::stdout().lock();
            out.write_all(info_table(&puma560()).as_bytes())
                .and_then(|()| out.flush())
                .context("writing to stdout")
        }
        ModelCommand::Eval { armature } => {
            let model = puma560().with_armature(armature);
            let stdin = io::stdin();
            let stdout = io::stdout();
            eval_stream(&model, stdin.lock(), BufWriter::new(stdout.lock()))
        }
    }
}

/// One input state of `model eval`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateLine {
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
}

/// One output record of `model eval`; field names as SPEC §9.
#[derive(Debug, Serialize)]
struct EvalLine {
    tau: [f64; NJ],
    #[serde(rename = "M")]
    mass_matrix: [[f64; NJ]; NJ],
    g: [f64; NJ],
    c: [f64; NJ],
    #[serde(rename = "T")]
    base_from_flange: [[f64; 4]; 4],
    #[serde(rename = "J")]
    jacobian: [[f64; NJ]; NJ],
    #[serde(rename = "Jdot_qd")]
    jacobian_dot_qd: [f64; NJ],
}

/// The largest `|q|` accepted, rad (16 turns: beyond it the angle carries no information).
pub const MAX_ABS_Q_RAD: f64 = 100.0;
/// The largest `|q̇|` accepted, rad/s (a PUMA joint moves at ≈ 4 rad/s at most).
pub const MAX_ABS_QD_RAD_S: f64 = 1e3;
/// The largest `|q̈|` accepted, rad/s².
pub const MAX_ABS_QDD_RAD_S2: f64 = 1e5;

/// Why one input line of `model eval` gives no output line.
#[derive(Debug, Clone, PartialEq)]
pub enum LineError {
    /// Not a JSON object with exactly the fields `q`, `qd`, `qdd` of numbers.
    Json(String),
    /// A field with the wrong number of values.
    Length {
        /// `q`, `qd` or `qdd`.
        field: &'static str,
        /// Values given.
        got: usize,
    },
    /// A value beyond the documented bound of its field.
    OutOfRange {
        /// `q`, `qd` or `qdd`.
        field: &'static str,
        /// Joint index, from 0.
        index: usize,
        /// The value given.
        value: f64,
        /// The bound on its magnitude.
        limit: f64,
        /// The field's unit.
        unit: &'static str,
    },
    /// An output that is not a finite number (a model fault: inputs within bounds give finite
    /// outputs).
    NonFiniteOutput {
        /// The output field, e.g. `tau`.
        field: &'static str,
    },
}

impl std::fmt::Display for LineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LineError::Json(message) => write!(f, "not a valid state object: {message}"),
            LineError::Length { field, got } => {
                write!(f, "field `{field}`: expected {NJ} numbers, got {got}")
            }
            LineError::OutOfRange {
                field,
                index,
                value,
                limit,
                unit,
            } => write!(
                f,
                "field `{field}`[{index}] = {}: expected |{field}| ≤ {} {unit}",
                fmt_value(*value),
                fmt_value(*limit)
            ),
            LineError::NonFiniteOutput { field } => {
                write!(f, "output `{field}` is not finite")
            }
        }
    }
}

impl std::error::Error for LineError {}

fn joint_vector(
    field: &'static str,
    values: &[f64],
    limit: f64,
    unit: &'static str,
) -> Result<JointVector, LineError> {
    if values.len() != NJ {
        return Err(LineError::Length {
            field,
            got: values.len(),
        });
    }
    // `!(|v| ≤ limit)` also catches NaN, which JSON cannot spell but a caller might pass.
    if let Some(index) = values.iter().position(|v| v.is_nan() || v.abs() > limit) {
        return Err(LineError::OutOfRange {
            field,
            index,
            value: values[index],
            limit,
            unit,
        });
    }
    Ok(JointVector::from_column_slice(values))
}

fn parse_state(text: &str) -> Result<(JointVector, JointVector, JointVector), LineError> {
    let state: StateLine =
        serde_json::from_str(text).map_err(|e| LineError::Json(e.to_string()))?;
    Ok((
        joint_vector("q", &state.q, MAX_ABS_Q_RAD, "rad")?,
        joint_vector("qd", &state.qd, MAX_ABS_QD_RAD_S, "rad/s")?,
        joint_vector("qdd", &state.qdd, MAX_ABS_QDD_RAD_S2, "rad/s²")?,
    ))
}

/// One line of `model eval`: the state parsed and checked (`|q| ≤ 100 rad`,
/// `|q̇| ≤ 1e3 rad/s`, `|q̈| ≤ 1e5 rad/s²`), evaluated, and every output checked finite, so
/// that no `null` is ever written.
fn eval_line(model: &Model, data: &mut Data, text: &str) -> Result<EvalLine, LineError> {
    let (q, qd, qdd) = parse_state(text)?;
    let record = evaluate(model, data, &q, &qd, &qdd);
    record.check_finite()?;
    Ok(record)
}

impl EvalLine {
    /// The first output field holding a non-finite number, as an error.
    fn check_finite(&self) -> Result<(), LineError> {
        fn all_finite<'a>(values: impl IntoIterator<Item = &'a f64>) -> bool {
            values.into_iter().all(|v| v.is_finite())
        }
        let fields: [(&'static str, bool); 7] = [
            ("tau", all_finite(&self.tau)),
            ("M", all_finite(self.mass_matrix.iter().flatten())),
            ("g", all_finite(&self.g)),
            ("c", all_finite(&self.c)),
            ("T", all_finite(self.base_from_flange.iter().flatten())),
            ("J", all_finite(self.jacobian.iter().flatten())),
            ("Jdot_qd", all_finite(&self.jacobian_dot_qd)),
        ];
        match fields.iter().find(|(_, finite)| !finite) {
            Some((field, _)) => Err(LineError::NonFiniteOutput { field }),
            None => Ok(()),
        }
    }
}

/// Evaluates every state: `g = RNEA(q,0,0)`, `c = RNEA(q,q̇,0) − g`, `τ = M q̈ + c + g`.
fn evaluate(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: &JointVector,
) -> EvalLine {
    let g = *gravity_torque(model, data, q);
    let c = *coriolis_torque(model, data, q, qd);
    let mass = *crba(model, data, q);
    let tau = mass * qdd + c + g;
    let pose = forward_kinematics(model, data, q).to_homogeneous();
    let jacobian = *point_jacobian(model, data, q, &AttachedPoint::FLANGE);
    let jdot_qd = point_bias_acceleration(model, data, q, qd, &AttachedPoint::FLANGE);
    EvalLine {
        tau: tau.into(),
        mass_matrix: rows(&mass),
        g: g.into(),
        c: c.into(),
        base_from_flange: std::array::from_fn(|r| std::array::from_fn(|k| pose[(r, k)])),
        jacobian: rows(&jacobian),
        jacobian_dot_qd: jdot_qd.into(),
    }
}

fn rows(m: &nalgebra::Matrix6<f64>) -> [[f64; NJ]; NJ] {
    std::array::from_fn(|r| std::array::from_fn(|k| m[(r, k)]))
}

/// Reads JSON lines from `input`, writes one result line per state to `output`. Blank lines are
/// skipped; the first bad line stops the stream with an error naming it and the field (lines
/// before it are written).
fn eval_stream(model: &Model, input: impl BufRead, mut output: impl Write) -> Result<()> {
    let mut data = Data::new(model);
    for (index, line) in input.lines().enumerate() {
        let number = index + 1;
        let line = line.with_context(|| format!("stdin line {number}: cannot read"))?;
        if line.trim().is_empty() {
            continue;
        }
        let record =
            eval_line(model, &mut data, &line).with_context(|| format!("stdin line {number}"))?;
        serde_json::to_writer(&mut output, &record)?;
        output.write_all(b"\n")?;
    }
    output.flush()?;
    Ok(())
}

/// The human-readable description of a model printed by `model info`.
fn info_table(model: &Model) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "PUMA 560 (SPEC §8), standard DH  A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)"
    );
    let g = model.gravity();
    let _ = writeln!(
        s,
        "gravity [{:.2}, {:.2}, {:.2}] m/s^2; armature {}",
        g.x,
        g.y,
        g.z,
        if model.armature_enabled() {
            "on (default)"
        } else {
            "off"
        }
    );
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:>2} {:>8} {:>8} {:>8} {:>8} {:>8} {:>6}   {:>25}   {:>26} {:>8}",
        "j",
        "a [m]",
        "d [m]",
        "alpha°",
        "qmin°",
        "qmax°",
        "m [kg]",
        "COM r [m] (frame j)",
        "Ixx, Iyy, Izz [kg m^2]",
        "JmG^2"
    );
    for (i, link) in model.links().iter().enumerate() {
        let r = link.body.com;
        let inertia = link.body.inertia_com;
        let _ = writeln!(
            s,
            "{:>2} {:>8.4} {:>8.5} {:>8.1} {:>8.1} {:>8.1} {:>6.2}   {:>7.4}, {:>7.4}, {:>7.4}   {:>8.5}, {:>7.5}, {:>7.5} {:>8.5}",
            i + 1,
            link.dh.a,
            link.dh.d,
            link.dh.alpha.to_degrees(),
            link.q_min.to_degrees(),
            link.q_max.to_degrees(),
            link.body.mass,
            r.x,
            r.y,
            r.z,
            inertia[(0, 0)],
            inertia[(1, 1)],
            inertia[(2, 2)],
            link.armature
        );
    }
    let total: f64 = model.links().iter().map(|l| l.body.mass).sum();
    let _ = writeln!(
        s,
        "\ntotal link mass {total:.2} kg; products of inertia zero; no tool attached"
    );
    s
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use proptest::test_runner::{RngSeed, TestRunner};

    use super::*;

    fn run_eval(input: &str) -> Result<String> {
        let model = puma560().with_armature(false);
        let mut out = Vec::new();
        eval_stream(&model, input.as_bytes(), &mut out)?;
        Ok(String::from_utf8(out).expect("utf-8"))
    }

    #[test]
    fn eval_reproduces_spec_gravity_at_zero() {
        let out = run_eval(r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#)
            .expect("valid line");
        let v: serde_json::Value = serde_json::from_str(out.trim()).expect("json");
        let g: Vec<f64> = serde_json::from_value(v["g"].clone()).expect("g");
        assert!((g[1] - 37.4837).abs() < 1e-4 && (g[2] - 0.24893).abs() < 1e-4);
        for key in ["tau", "M", "g", "c", "T", "J", "Jdot_qd"] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
    }

    #[test]
    fn eval_names_line_and_field_of_a_wrong_length() {
        let input = "{\"q\":[0,0,0,0,0,0],\"qd\":[0,0,0,0,0,0],\"qdd\":[0,0,0,0,0,0]}\n\n{\"q\":[0,0,0,0,0,0],\"qd\":[0,0,0,0,0],\"qdd\":[0,0,0,0,0,0]}\n";
        let err = format!("{:#}", run_eval(input).expect_err("must fail"));
        assert!(
            err.contains("line 3") && err.contains("`qd`") && err.contains("got 5"),
            "{err}"
        );
    }

    #[test]
    fn eval_rejects_non_json_and_missing_fields_with_the_line_number() {
        let err = format!("{:#}", run_eval("not json\n").expect_err("must fail"));
        assert!(err.contains("line 1"), "{err}");
        let err = format!(
            "{:#}",
            run_eval(r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0]}"#).expect_err("must fail")
        );
        assert!(err.contains("line 1") && err.contains("qdd"), "{err}");
    }

    #[test]
    fn eval_rejects_overflowing_numbers() {
        let err = format!(
            "{:#}",
            run_eval(r#"{"q":[1e999,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#)
                .expect_err("must fail")
        );
        assert!(err.contains("line 1"), "{err}");
    }

    #[test]
    fn eval_rejects_speeds_and_accelerations_beyond_their_bounds_naming_the_field() {
        let line = |qd: &str, qdd: &str| {
            format!(r#"{{"q":[0,0,0,0,0,0],"qd":[{qd},0,0,0,0,0],"qdd":[0,0,{qdd},0,0,0]}}"#)
        };
        let err = format!(
            "{:#}",
            run_eval(&format!("{}\n{}\n", line("0", "0"), line("1e308", "0")))
                .expect_err("1e308 rad/s")
        );
        assert_eq!(
            err,
            "stdin line 2: field `qd`[0] = 1e308: expected |qd| ≤ 1000 rad/s"
        );
        let err = format!("{:#}", run_eval(&line("0", "-1.5e5")).expect_err("qdd"));
        assert_eq!(
            err,
            "stdin line 1: field `qdd`[2] = -150000: expected |qdd| ≤ 100000 rad/s²"
        );
        let err = format!(
            "{:#}",
            run_eval(r#"{"q":[0,0,0,1e5,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#)
                .expect_err("q")
        );
        assert!(err.contains("`q`[3]"), "{err}");
        let at_bounds = run_eval(&line("-1000", "100000")).expect("at the bounds");
        assert!(!at_bounds.contains("null"), "{at_bounds}");
    }

    #[test]
    fn non_finite_outputs_are_refused_naming_the_field() {
        let mut record = evaluate(
            &puma560(),
            &mut Data::new(&puma560()),
            &JointVector::zeros(),
            &JointVector::zeros(),
            &JointVector::zeros(),
        );
        assert_eq!(record.check_finite(), Ok(()));
        record.jacobian[2][4] = f64::INFINITY;
        assert_eq!(
            record.check_finite(),
            Err(LineError::NonFiniteOutput { field: "J" })
        );
        record.tau[0] = f64::NAN;
        assert_eq!(
            record.check_finite().map_err(|e| e.to_string()),
            Err("output `tau` is not finite".to_owned())
        );
    }

    /// A JSON number as text: ordinary, at and beyond the bounds, subnormal or huge.
    fn numeric() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<f64>()
                .prop_filter("finite", |x| x.is_finite())
                .prop_map(|x| format!("{x:e}")),
            (-2e5..2e5f64).prop_map(|x| x.to_string()),
            (-10i64..10).prop_map(|i| i.to_string()),
            prop::sample::select(vec![
                "1e308",
                "-1e308",
                "-0",
                "1000",
                "1000.0000001",
                "5e-324"
            ])
            .prop_map(str::to_owned),
        ]
    }

    /// Mostly a number, sometimes a token JSON or the state does not accept.
    fn number() -> impl Strategy<Value = String> {
        let junk = prop::sample::select(vec!["1e999", "NaN", "Infinity", "null", "[]", "\"1\""])
            .prop_map(str::to_owned);
        prop_oneof![20 => numeric(), 1 => junk]
    }

    /// A line of `model eval` input: arbitrary text, or a state object with fields of any
    /// length, missing, repeated or unknown.
    fn line() -> impl Strategy<Value = String> {
        let array =
            prop::collection::vec(number(), 0..9).prop_map(|v| format!("[{}]", v.join(",")));
        let field = (
            prop::sample::select(vec!["q", "qd", "qdd", "Q", "tau", ""]),
            array,
        )
            .prop_map(|(name, value)| format!("\"{name}\":{value}"));
        let object =
            prop::collection::vec(field, 0..5).prop_map(|f| format!("{{{}}}", f.join(",")));
        let joints = || {
            prop_oneof![8 => Just(NJ), 1 => 0..9usize]
                .prop_flat_map(|n| prop::collection::vec(number(), n))
        };
        let state = (joints(), joints(), joints()).prop_map(|(q, qd, qdd)| {
            format!(
                r#"{{"q":[{}],"qd":[{}],"qdd":[{}]}}"#,
                q.join(","),
                qd.join(","),
                qdd.join(",")
            )
        });
        prop_oneof![
            1 => any::<String>(),
            1 => "[{}\\[\\]\":,0-9eE.+-]{0,80}",
            1 => object,
            4 => state,
        ]
    }

    /// Every output number of a written line, for the finiteness check.
    fn numbers(value: &serde_json::Value, out: &mut Vec<Option<f64>>) {
        match value {
            serde_json::Value::Array(items) => items.iter().for_each(|v| numbers(v, out)),
            serde_json::Value::Object(map) => map.values().for_each(|v| numbers(v, out)),
            other => out.push(other.as_f64()),
        }
    }

    /// A state within every bound: it must evaluate.
    fn valid_state() -> impl Strategy<Value = String> {
        let joints = |limit: f64| prop::collection::vec(-limit..=limit, NJ);
        (
            joints(MAX_ABS_Q_RAD),
            joints(MAX_ABS_QD_RAD_S),
            joints(MAX_ABS_QDD_RAD_S2),
        )
            .prop_map(|(q, qd, qdd)| {
                serde_json::json!({ "q": q, "qd": qd, "qdd": qdd }).to_string()
            })
    }

    /// Cases of the line fuzz test: 5000 lines, well under a second in release.
    const LINE_CASES: u32 = 5000;

    #[test]
    fn any_line_gives_finite_numbers_or_a_typed_error() {
        let config = ProptestConfig {
            rng_seed: RngSeed::Fixed(0x5eed_0e7a),
            failure_persistence: None,
            ..ProptestConfig::with_cases(LINE_CASES)
        };
        let mut runner = TestRunner::new(config);
        let model = puma560().with_armature(false);
        // Outcomes seen: evaluated, out of range, wrong length, not a state object.
        let counts = std::cell::Cell::new([0usize; 4]);
        let count = |i: usize| {
            let mut c = counts.get();
            c[i] += 1;
            counts.set(c);
        };
        let lines = prop_oneof![3 => line(), 1 => valid_state()];
        let result = runner.run(&lines, |text| {
            let mut data = Data::new(&model);
            match eval_line(&model, &mut data, &text) {
                Ok(record) => {
                    count(0);
                    let written = serde_json::to_string(&record).expect("serialisable");
                    prop_assert!(!written.contains("null"), "{}", written);
                    let value: serde_json::Value = serde_json::from_str(&written).expect("json");
                    let mut found = Vec::new();
                    numbers(&value, &mut found);
                    prop_assert_eq!(found.len(), 6 + 36 + 6 + 6 + 16 + 36 + 6);
                    prop_assert!(found.iter().all(|x| x.is_some_and(f64::is_finite)));
                }
                Err(LineError::OutOfRange {
                    field,
                    index,
                    value,
                    limit,
                    ..
                }) => {
                    count(1);
                    prop_assert!(["q", "qd", "qdd"].contains(&field) && index < NJ);
                    prop_assert!(value.is_nan() || value.abs() > limit);
                }
                Err(LineError::Length { got, .. }) => {
                    count(2);
                    prop_assert_ne!(got, NJ);
                }
                Err(LineError::Json(message)) => {
                    count(3);
                    prop_assert!(!message.is_empty());
                }
                Err(e @ LineError::NonFiniteOutput { .. }) => {
                    prop_assert!(false, "inputs within bounds gave {}", e);
                }
            }
            Ok(())
        });
        if let Err(e) = result {
            panic!("{e}");
        }
        let [evaluated, out_of_range, length, json] = counts.get();
        eprintln!(
            "model eval fuzz, {LINE_CASES} lines: {evaluated} evaluated, {out_of_range} out of range, {length} of a wrong length, {json} not a state object"
        );
        assert_eq!(
            evaluated + out_of_range + length + json,
            LINE_CASES as usize
        );
        assert!(
            evaluated > 500 && out_of_range > 300 && length > 50 && json > 500,
            "{:?}",
            counts.get()
        );
    }

    #[test]
    fn info_lists_all_six_joints_with_limits() {
        let table = info_table(&puma560());
        assert!(table.contains("17.40") && table.contains("-160.0") && table.contains("266.0"));
        assert_eq!(
            table
                .lines()
                .filter(|l| l.trim_start().starts_with(char::is_numeric))
                .count(),
            6
        );
    }
}
