//! The `visforce model` commands as a user runs them: exit codes and messages.

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn visforce(args: &[&str], stdin: &str) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(args)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn visforce");
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(stdin.as_bytes())
        .expect("write stdin");
    child.wait_with_output().expect("wait")
}

#[test]
fn eval_prints_one_line_per_state_and_exits_zero() {
    let state = r#"{"q":[0,0.7853981633974483,-3.141592653589793,0,0.7853981633974483,0],"qd":[0.1,0.2,0.3,0.4,0.5,0.6],"qdd":[0,0,0,0,0,0]}"#;
    let out = visforce(&["model", "eval"], &format!("{state}\n{state}\n"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 2);
    let v: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    let g: Vec<f64> = serde_json::from_value(v["g"].clone()).unwrap();
    assert!(
        (g[1] - 31.6399).abs() < 1e-4 && (g[2] - 6.03514).abs() < 1e-4,
        "{g:?}"
    );
}

#[test]
fn eval_with_armature_adds_it_to_the_mass_matrix_diagonal() {
    let state = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#;
    let diag = |args: &[&str]| {
        let out = visforce(args, state);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        v["M"][1][1].as_f64().unwrap()
    };
    let delta = diag(&["model", "eval", "--armature"]) - diag(&["model", "eval"]);
    assert!((delta - 2.32481).abs() < 1e-12, "{delta}");
}

#[test]
fn eval_bad_line_exits_2_naming_line_and_field() {
    let good = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#;
    let bad = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0]}"#;
    let out = visforce(&["model", "eval"], &format!("{good}\n{bad}\n"));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("line 2") && err.contains("`qdd`"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn info_prints_the_table() {
    let out = visforce(&["model", "info"], "");
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("PUMA 560") && text.contains("0.43180"),
        "{text}"
    );
}

#[test]
fn eval_never_prints_null_and_exits_2_for_a_speed_beyond_its_bound() {
    let good = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#;
    let huge = r#"{"q":[0,0,0,0,0,0],"qd":[1e308,0,0,0,0,0],"qdd":[0,0,0,0,0,0]}"#;
    let out = visforce(&["model", "eval"], &format!("{good}\n\n{huge}\n"));
    assert_eq!(out.status.code(), Some(2));
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(!stdout.contains("null"), "{stdout}");
    assert_eq!(stdout.lines().count(), 1, "the good line is written");
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(
        err.trim(),
        "error: stdin line 3: field `qd`[0] = 1e308: expected |qd| ≤ 1000 rad/s"
    );

    let fast = r#"{"q":[0,0,0,0,0,0],"qd":[0,0,0,0,0,0],"qdd":[0,0,0,0,-2e5,0]}"#;
    let out = visforce(&["model", "eval"], fast);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("line 1") && err.contains("`qdd`[4]"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn eval_at_the_bounds_prints_finite_numbers() {
    let state = r#"{"q":[100,-100,3,0,0,0],"qd":[1000,-1000,1000,-1000,1000,-1000],"qdd":[1e5,-1e5,1e5,-1e5,1e5,-1e5]}"#;
    let out = visforce(&["model", "eval", "--armature"], state);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(!text.contains("null"), "{text}");
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    let tau: Vec<f64> = serde_json::from_value(v["tau"].clone()).unwrap();
    assert!(tau.iter().all(|t| t.is_finite()), "{tau:?}");
}
