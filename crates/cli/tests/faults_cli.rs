//! `visforce faults`: the catalogue's report and exit code.

use std::process::Command;

fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("visforce-faults-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn faults(dir: &std::path::Path, only: &str) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(["faults", "--out", "f", "--only", only])
        .current_dir(dir)
        .output()
        .expect("spawn visforce")
}

#[test]
fn passing_cases_exit_zero_with_a_report_row_each() {
    let dir = temp_dir("pass");
    let o = faults(&dir, "ft-spike,encoder-glitch");
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report = std::fs::read_to_string(dir.join("f/report.md")).unwrap();
    for needle in [
        "| `ft-spike` |",
        "| `encoder-glitch` |",
        "2 of 2 cases pass",
    ] {
        assert!(report.contains(needle), "{needle} missing:\n{report}");
    }
    let lines = std::fs::read_to_string(dir.join("f/summaries.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 2);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_unknown_case_is_bad_input() {
    let dir = temp_dir("unknown");
    let o = faults(&dir, "no-such-case");
    assert_eq!(o.status.code(), Some(2));
    assert!(!dir.join("f").exists());
    std::fs::remove_dir_all(dir).unwrap();
}
