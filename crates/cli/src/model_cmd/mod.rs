//! `visforce model info` and `visforce model eval` (SPEC §9), for any arm: a built-in or a URDF
//! file.

use std::io::{self, BufRead, BufWriter, Write};
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use clap::{Args, Subcommand};
use serde::{Deserialize, Serialize};
use visforce_model::urdf::Urdf;
use visforce_model::{
    coriolis_torque, crba, forward_kinematics, gravity_torque, point_bias_acceleration,
    tip_jacobian, AttachedPoint, BuiltinRobot, Data, JointVector, Model, GRAVITY,
};
use visforce_sim::fmt_value;

mod export;
mod info;
use info::info_table;

/// Which arm, and where its chain ends.
#[derive(Debug, Clone, Args)]
pub struct RobotArgs {
    /// A built-in (`puma560`, `ur5`, `panda`) or the path of a URDF file.
    #[arg(long, default_value = "puma560")]
    robot: String,
    /// The link the chain ends at (default: the built-in's tip link — `flange`, `tool0`,
    /// `panda_hand_tcp` — or a URDF file's only leaf link).
    #[arg(long)]
    tip_link: Option<String>,
}

#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// Print an arm's chain: joints, placements, axes, limits, masses.
    Info {
        #[command(flatten)]
        robot: RobotArgs,
    },
    /// Evaluate the model on JSON lines `{"q":[n],"qd":[n],"qdd":[n]}` from stdin; print one
    /// JSON object per line with tau, M, g, c, T, J, Jdot_qd of the tip link, no tool (SPEC §9).
    Eval {
        #[command(flatten)]
        robot: RobotArgs,
        /// Include the reflected motor inertia (off: the rigid body alone). Built-ins only: the
        /// PUMA's Jm·G² of SPEC §8, 0.1 kg·m² per joint on the UR5 and Panda.
        #[arg(long)]
        armature: bool,
    },
    /// Print the arm `model eval` evaluates as one JSON object: each joint's placement, axis,
    /// armature and body, the tip's placement, gravity (for another library to build the same
    /// arm: `bench/peers/`).
    Export {
        #[command(flatten)]
        robot: RobotArgs,
        /// Include the reflected motor inertia, as `model eval --armature`.
        #[arg(long)]
        armature: bool,
    },
}

pub fn run(cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Export { robot, armature } => {
            let arm = load(&robot)?;
            if armature && arm.builtin.is_none() {
                return Err(anyhow!(
                    "--armature: {} is a URDF file, which has no motor inertia",
                    robot.robot
                ));
            }
            let json = export::export_json(&arm.model.with_armature(armature))?;
            let mut out = io::stdout().lock();
            writeln!(out, "{json}")
                .and_then(|()| out.flush())
                .context("writing to stdout")
        }
        ModelCommand::Info { robot } => {
            let arm = load(&robot)?;
            let mut out = io::stdout().lock();
            out.write_all(info_table(&arm).as_bytes())
                .and_then(|()| out.flush())
                .context("writing to stdout")
        }
        ModelCommand::Eval { robot, armature } => {
            let arm = load(&robot)?;
            if armature && arm.builtin.is_none() {
                return Err(anyhow!(
                    "--armature: {} is a URDF file, which has no motor inertia (the built-ins' values are stated in `visforce model info`; a scenario sets robot.armature)",
                    robot.robot
                ));
            }
            let model = arm.model.with_armature(armature);
            let stdin = io::stdin();
            let stdout = io::stdout();
            eval_stream(&model, stdin.lock(), BufWriter::new(stdout.lock()))
        }
    }
}

/// An arm loaded for `model`: its model to the tip link, and where it came from.
struct Arm {
    model: Model,
    builtin: Option<BuiltinRobot>,
    source: String,
}

/// The built-in named `args.robot`, or the URDF file at that path, cut at the tip link.
fn load(args: &RobotArgs) -> Result<Arm> {
    let tip = args.tip_link.as_deref();
    if let Some(builtin) = BuiltinRobot::from_name(&args.robot) {
        let model = builtin.model_to(tip).map_err(|e| anyhow!("{e}"))?;
        return Ok(Arm {
            model,
            builtin: Some(builtin),
            source: format!("built-in `{}`", builtin.name()),
        });
    }
    let path = Path::new(&args.robot);
    if !path.exists() {
        let names: Vec<&str> = BuiltinRobot::ALL.iter().map(|r| r.name()).collect();
        return Err(anyhow!(
            "--robot {}: neither a built-in ({}) nor an existing URDF file",
            args.robot,
            names.join(", ")
        ));
    }
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow!("--robot {}: cannot read it: {e}", path.display()))?;
    let urdf = Urdf::parse(&text, &path.display().to_string()).map_err(|e| anyhow!("{e}"))?;
    let tip = match tip {
        Some(tip) => tip.to_string(),
        None => match urdf.leaf_links().as_slice() {
            [only] => only.to_string(),
            leaves => {
                return Err(anyhow!(
                    "--robot {}: {} leaf links ({}); say which with --tip-link",
                    path.display(),
                    leaves.len(),
                    leaves.join(", ")
                ))
            }
        },
    };
    let chain = urdf.chain(&tip).map_err(|e| anyhow!("{e}"))?;
    let model =
        Model::from_chain(chain, GRAVITY).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(Arm {
        model,
        builtin: None,
        source: path.display().to_string(),
    })
}

/// One input state of `model eval`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateLine {
    q: Vec<f64>,
    qd: Vec<f64>,
    qdd: Vec<f64>,
}

/// One output record of `model eval`; field names as SPEC §9, arrays of the chain's n joints.
#[derive(Debug, Serialize)]
struct EvalLine {
    tau: Vec<f64>,
    #[serde(rename = "M")]
    mass_matrix: Vec<Vec<f64>>,
    g: Vec<f64>,
    c: Vec<f64>,
    #[serde(rename = "T")]
    base_from_tip: [[f64; 4]; 4],
    #[serde(rename = "J")]
    jacobian: Vec<Vec<f64>>,
    #[serde(rename = "Jdot_qd")]
    jacobian_dot_qd: [f64; 6],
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
        /// Joints of the arm.
        expected: usize,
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
            LineError::Length {
                field,
                got,
                expected,
            } => {
                write!(f, "field `{field}`: expected {expected} numbers, got {got}")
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
    dof: usize,
    limit: f64,
    unit: &'static str,
) -> Result<JointVector, LineError> {
    if values.len() != dof {
        return Err(LineError::Length {
            field,
            got: values.len(),
            expected: dof,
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
    let mut v = JointVector::zeros();
    v.rows_mut(0, dof).copy_from_slice(values);
    Ok(v)
}

fn parse_state(
    text: &str,
    dof: usize,
) -> Result<(JointVector, JointVector, JointVector), LineError> {
    let state: StateLine =
        serde_json::from_str(text).map_err(|e| LineError::Json(e.to_string()))?;
    Ok((
        joint_vector("q", &state.q, dof, MAX_ABS_Q_RAD, "rad")?,
        joint_vector("qd", &state.qd, dof, MAX_ABS_QD_RAD_S, "rad/s")?,
        joint_vector("qdd", &state.qdd, dof, MAX_ABS_QDD_RAD_S2, "rad/s²")?,
    ))
}

/// One line of `model eval`: the state parsed and checked (`|q| ≤ 100 rad`,
/// `|q̇| ≤ 1e3 rad/s`, `|q̈| ≤ 1e5 rad/s²`), evaluated, and every output checked finite, so
/// that no `null` is ever written.
fn eval_line(model: &Model, data: &mut Data, text: &str) -> Result<EvalLine, LineError> {
    let (q, qd, qdd) = parse_state(text, model.dof())?;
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
            ("T", all_finite(self.base_from_tip.iter().flatten())),
            ("J", all_finite(self.jacobian.iter().flatten())),
            ("Jdot_qd", all_finite(&self.jacobian_dot_qd)),
        ];
        match fields.iter().find(|(_, finite)| !finite) {
            Some((field, _)) => Err(LineError::NonFiniteOutput { field }),
            None => Ok(()),
        }
    }
}

/// Evaluates every state: `g = RNEA(q,0,0)`, `c = RNEA(q,q̇,0) − g`, `τ = M q̈ + c + g`, and
/// the tip link's pose, Jacobian and `J̇q̇` (SPEC §9).
fn evaluate(
    model: &Model,
    data: &mut Data,
    q: &JointVector,
    qd: &JointVector,
    qdd: &JointVector,
) -> EvalLine {
    let n = model.dof();
    let g = *gravity_torque(model, data, q);
    let c = *coriolis_torque(model, data, q, qd);
    let mass = *crba(model, data, q);
    let tau = mass * qdd + c + g;
    let pose = forward_kinematics(model, data, q).to_homogeneous();
    let jacobian = *tip_jacobian(model, data, q);
    let jdot_qd = point_bias_acceleration(model, data, q, qd, &AttachedPoint::tip(model));
    let vector = |v: &JointVector| v.iter().take(n).copied().collect::<Vec<f64>>();
    EvalLine {
        tau: vector(&tau),
        mass_matrix: (0..n)
            .map(|r| (0..n).map(|k| mass[(r, k)]).collect())
            .collect(),
        g: vector(&g),
        c: vector(&c),
        base_from_tip: std::array::from_fn(|r| std::array::from_fn(|k| pose[(r, k)])),
        jacobian: (0..6)
            .map(|r| (0..n).map(|k| jacobian[(r, k)]).collect())
            .collect(),
        jacobian_dot_qd: jdot_qd.into(),
    }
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

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use proptest::test_runner::{RngSeed, TestRunner};

    use super::*;
    use visforce_model::puma560;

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
            prop_oneof![8 => Just(6), 1 => 0..9usize]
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
        let joints = |limit: f64| prop::collection::vec(-limit..=limit, 6);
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
                    prop_assert!(["q", "qd", "qdd"].contains(&field) && index < 6);
                    prop_assert!(value.is_nan() || value.abs() > limit);
                }
                Err(LineError::Length { got, .. }) => {
                    count(2);
                    prop_assert_ne!(got, 6);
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

    fn arm(robot: &str) -> Arm {
        load(&RobotArgs {
            robot: robot.into(),
            tip_link: None,
        })
        .expect("a built-in")
    }

    #[test]
    fn eval_gives_n_joint_arrays_for_every_arm() {
        for (robot, n) in [("ur5", 6), ("panda", 7)] {
            let model = arm(robot).model.with_armature(false);
            let zeros = vec![0.0; n];
            let line = serde_json::json!({ "q": zeros, "qd": zeros, "qdd": zeros }).to_string();
            let mut out = Vec::new();
            eval_stream(&model, line.as_bytes(), &mut out).expect("evaluates");
            let v: serde_json::Value = serde_json::from_slice(&out).expect("json");
            assert_eq!(v["tau"].as_array().unwrap().len(), n, "{robot}");
            assert_eq!(v["M"].as_array().unwrap().len(), n, "{robot}");
            assert_eq!(v["J"].as_array().unwrap().len(), 6, "{robot}");
            assert_eq!(v["J"][0].as_array().unwrap().len(), n, "{robot}");
            let six = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#;
            let result = eval_stream(&model, six.as_bytes(), Vec::new());
            assert_eq!(result.is_err(), n != 6, "{robot}");
        }
    }

    #[test]
    fn unknown_robots_and_tips_are_named() {
        let err = load(&RobotArgs {
            robot: "kuka".into(),
            tip_link: None,
        })
        .err()
        .expect("not a robot");
        assert!(err.to_string().contains("puma560, ur5, panda"), "{err}");
        let err = load(&RobotArgs {
            robot: "ur5".into(),
            tip_link: Some("hand".into()),
        })
        .err()
        .expect("not a link");
        assert!(err.to_string().contains("no link named `hand`"), "{err}");
        let dir = std::env::temp_dir().join(format!("visforce-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("two_leaves.urdf");
        std::fs::write(
            &file,
            r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
               <joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint>
               <joint name="j2" type="fixed"><parent link="a"/><child link="c"/></joint></robot>"#,
        )
        .unwrap();
        let err = load(&RobotArgs {
            robot: file.display().to_string(),
            tip_link: None,
        })
        .err()
        .expect("two leaves");
        assert!(err.to_string().contains("2 leaf links (b, c)"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn info_prints_the_urdf_chain() {
        let table = info_table(&arm("panda"));
        assert!(
            table.contains("7 revolute joints") && table.contains("panda_joint7"),
            "{table}"
        );
        assert!(
            table.contains("-175.9") || table.contains("-176.0"),
            "{table}"
        );
        let table = info_table(&arm("ur5"));
        assert!(
            table.contains("shoulder_pan_joint") && table.contains("tool0"),
            "{table}"
        );
    }

    #[test]
    fn info_lists_all_six_joints_with_limits() {
        let table = info_table(&arm("puma560"));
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
