//! `visforce model info` and `visforce model eval` (SPEC §9).

use std::io::{self, BufRead, BufWriter, Write};

use anyhow::{bail, Context, Result};
use clap::Subcommand;
use serde::{Deserialize, Serialize};
use visforce_model::{
    coriolis_torque, crba, forward_kinematics, gravity_torque, point_bias_acceleration,
    point_jacobian, puma560, AttachedPoint, Data, JointVector, Model, NJ,
};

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

fn joint_vector(field: &str, values: &[f64]) -> Result<JointVector> {
    if values.len() != NJ {
        bail!(
            "field `{field}`: expected {NJ} numbers, got {}",
            values.len()
        );
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        bail!("field `{field}`[{i}]: not a finite number ({})", values[i]);
    }
    Ok(JointVector::from_column_slice(values))
}

fn parse_state(text: &str) -> Result<(JointVector, JointVector, JointVector)> {
    let state: StateLine = serde_json::from_str(text).context("not a valid state object")?;
    Ok((
        joint_vector("q", &state.q)?,
        joint_vector("qd", &state.qd)?,
        joint_vector("qdd", &state.qdd)?,
    ))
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
/// skipped; the first bad line stops the stream with an error naming it.
fn eval_stream(model: &Model, input: impl BufRead, mut output: impl Write) -> Result<()> {
    let mut data = Data::new(model);
    for (index, line) in input.lines().enumerate() {
        let number = index + 1;
        let line = line.with_context(|| format!("stdin line {number}: cannot read"))?;
        if line.trim().is_empty() {
            continue;
        }
        let (q, qd, qdd) = parse_state(&line).with_context(|| format!("stdin line {number}"))?;
        let record = evaluate(model, &mut data, &q, &qd, &qdd);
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
