//! Nothing a user owns is lost (issue 7): visforce replaces only directories it marked, locks
//! what it writes, refuses bad output paths before running, answers SIGINT/SIGTERM/SIGHUP with
//! a valid truncated run, and ends quietly on a closed stdout.

use std::fs;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const KNOWN: &[&str] = &["--set", "task.guidance=known_path"];

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_visforce"))
}

fn visforce_in(dir: &Path, args: &[&str]) -> Output {
    bin()
        .args(args)
        .current_dir(dir)
        .output()
        .expect("spawn visforce")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("visforce-safety-{}-{name}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn run_args<'a>(scenario: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", scenario];
    args.extend_from_slice(KNOWN);
    args.extend_from_slice(extra);
    args
}

#[test]
fn a_directory_that_merely_holds_a_summary_is_not_replaced() {
    let root = temp_dir("summary");
    fs::create_dir_all(root.join("p/s")).unwrap();
    fs::write(root.join("p/summary.json"), "{}").unwrap();
    let o = visforce_in(&root, &run_args("flat", &["--out", "p"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("not made by visforce"),
        "{}",
        stderr(&o)
    );
    assert!(
        root.join("p/s").is_dir(),
        "the user's directory was deleted"
    );
    assert_eq!(
        fs::read_to_string(root.join("p/summary.json")).unwrap(),
        "{}"
    );
    assert!(!root.join("p.partial").exists());
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn the_working_directory_is_never_an_output() {
    let root = temp_dir("dot");
    fs::write(root.join("mine.txt"), "keep").unwrap();
    for out in [".", "..", "./", "sub/.."] {
        let o = visforce_in(&root, &run_args("flat", &["--out", out]));
        assert_eq!(o.status.code(), Some(2), "--out {out}: {}", stderr(&o));
    }
    assert_eq!(fs::read_to_string(root.join("mine.txt")).unwrap(), "keep");
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn scenario_names_that_are_not_plain_file_names_are_refused_before_running() {
    let root = temp_dir("names");
    let work = root.join("a/b");
    fs::create_dir_all(&work).unwrap();
    for name in ["\"../../victim\"", "\"\"", "\"a/b\"", "\".hidden\""] {
        let assignment = format!("name={name}");
        let o = visforce_in(&work, &run_args("flat", &["--set", &assignment]));
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert!(stderr(&o).contains("plain file name"), "{}", stderr(&o));
    }
    assert!(!root.join("victim").exists());
    assert!(!work.join("out").exists(), "something was written");
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn a_partial_directory_visforce_did_not_make_is_left_alone() {
    let root = temp_dir("partial");
    fs::create_dir_all(root.join("r.partial")).unwrap();
    fs::write(root.join("r.partial/mine.txt"), "keep").unwrap();
    let o = visforce_in(&root, &run_args("flat", &["--out", "r"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(root.join("r.partial/mine.txt")).unwrap(),
        "keep"
    );
    assert!(!root.join("r").exists());
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn frames_inside_or_equal_to_the_output_are_refused() {
    let root = temp_dir("frames");
    for frames in ["r", "r/frames", "r.partial", "."] {
        let o = visforce_in(
            &root,
            &run_args("flat", &["--out", "r", "--frames", frames]),
        );
        assert_eq!(
            o.status.code(),
            Some(2),
            "--frames {frames}: {}",
            stderr(&o)
        );
    }
    // A frames directory holding someone else's files is not written into.
    fs::create_dir_all(root.join("f")).unwrap();
    fs::write(root.join("f/reference.png"), "mine").unwrap();
    let o = visforce_in(&root, &run_args("flat", &["--out", "r", "--frames", "f"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(root.join("f/reference.png")).unwrap(),
        "mine"
    );
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn a_run_replaces_its_own_earlier_output_but_not_a_file_the_user_added() {
    let root = temp_dir("replace");
    let o = visforce_in(&root, &run_args("flat", &["--out", "r", "--json"]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(root.join("r/.visforce-run").is_file());
    let o = visforce_in(&root, &run_args("flat", &["--out", "r", "--json"]));
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    fs::write(root.join("r/notes.txt"), "mine").unwrap();
    let o = visforce_in(&root, &run_args("flat", &["--out", "r", "--json"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("notes.txt"), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(root.join("r/notes.txt")).unwrap(),
        "mine"
    );
    assert!(
        root.join("r/log.csv").is_file(),
        "the earlier run was damaged"
    );
    fs::remove_dir_all(root).unwrap();
}

/// A run that is long by construction, whatever the machine's speed: the approach creeps at
/// 1 µm/s towards a surface 2 cm below the tip (3.6 mm in the simulated hour the run may last),
/// so it is still running when a test signals it (the tests check that it is before they do).
const LONG: &[&str] = &[
    "--set",
    "task.approach_speed_m_s=1e-6",
    "--set",
    "sim.max_duration_s=3600",
];

/// Guards a test against a hang, never a measure of speed: a run writes its first rows within
/// a second on any machine this project runs on.
const HANG_GUARD: Duration = Duration::from_secs(120);

/// Polls until `log` holds at least one record after its header (the child has locked its
/// output and made progress), asserting on every poll that the child is still running.
fn wait_for_records(log: &Path, child: &mut Child) {
    let started = Instant::now();
    loop {
        assert!(
            child.try_wait().unwrap().is_none(),
            "the run ended before {} held a record",
            log.display()
        );
        let records = fs::read_to_string(log)
            .map(|text| text.lines().count().saturating_sub(1))
            .unwrap_or(0);
        if records > 0 {
            return;
        }
        assert!(
            started.elapsed() < HANG_GUARD,
            "no record in {}",
            log.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Signals a child that is still running (asserted first, so that a run that ended on its own
/// is reported as such and not as a wrong exit code).
fn signal_running(child: &mut Child, signal: &str) {
    assert!(
        child.try_wait().unwrap().is_none(),
        "the run ended before SIG{signal} was sent"
    );
    kill(child, signal);
}

fn spawn_in(dir: &Path, args: &[&str]) -> Child {
    bin()
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn visforce")
}

fn kill(child: &Child, signal: &str) {
    let status = Command::new("kill")
        .arg(format!("-{signal}"))
        .arg(child.id().to_string())
        .status()
        .expect("kill");
    assert!(status.success());
}

#[test]
fn a_second_run_into_a_locked_output_is_refused_with_the_holders_pid() {
    let root = temp_dir("lock");
    let mut first = spawn_in(
        &root,
        &run_args("flat", &[&["--out", "r", "--json"], LONG].concat()),
    );
    wait_for_records(&root.join("r.partial/log.csv"), &mut first);
    let o = visforce_in(&root, &run_args("flat", &["--out", "r"]));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains(&format!("pid {}", first.id())),
        "{}",
        stderr(&o)
    );
    assert!(!root.join("r").exists(), "the refused run wrote the output");
    signal_running(&mut first, "INT");
    let status = first.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    let summary = fs::read_to_string(root.join("r/summary.json")).unwrap();
    assert!(summary.contains("\"seed\": 1"), "{summary}");
    assert!(!root.join("r.lock").exists(), "the lock was left behind");
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn sigint_sigterm_and_sighup_end_a_run_the_same_way() {
    let root = temp_dir("signals");
    for (signal, code) in [("INT", 130), ("TERM", 143), ("HUP", 129)] {
        let out = format!("r-{signal}");
        let args = run_args("flat", &[&["--out", out.as_str(), "--json"], LONG].concat());
        let mut child = spawn_in(&root, &args);
        wait_for_records(&root.join(format!("{out}.partial/log.csv")), &mut child);
        signal_running(&mut child, signal);
        let status = child.wait().unwrap();
        assert_eq!(status.code(), Some(code), "SIG{signal}");
        let dir = root.join(&out);
        assert!(!root.join(format!("{out}.partial")).exists(), "SIG{signal}");
        let summary: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
        assert_eq!(summary["interrupted"], true, "SIG{signal}");
        // The truncated log is well formed: every row has the header's columns.
        let log = fs::read_to_string(dir.join("log.csv")).unwrap();
        let mut rows = log.lines();
        let columns = rows.next().unwrap().split(',').count();
        let mut count = 0;
        for row in rows {
            assert_eq!(row.split(',').count(), columns, "SIG{signal}: {row}");
            count += 1;
        }
        assert!(count > 0, "SIG{signal}: empty log");
    }
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn an_interrupted_paper_keeps_the_earlier_complete_result() {
    let root = temp_dir("paper");
    let o = visforce_in(
        &root,
        &["paper", "--out", "p", "--set", "task.guidance=known_path"],
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let before = fs::read_to_string(root.join("p/report.md")).unwrap();
    let mut child = spawn_in(&root, &[&["paper", "--out", "p"], LONG].concat());
    wait_for_records(&root.join("p.partial/flat.partial/log.csv"), &mut child);
    signal_running(&mut child, "INT");
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(130));
    assert_eq!(
        fs::read_to_string(root.join("p/report.md")).unwrap(),
        before,
        "the complete earlier result was replaced"
    );
    for name in ["flat", "sloped", "curved", "camera-moved"] {
        assert!(root.join("p").join(name).join("summary.json").is_file());
    }
    let report = fs::read_to_string(root.join("p.interrupted/report.md")).unwrap();
    assert!(report.contains("**Interrupted.**"), "{report}");
    // Runs that never started leave no stub.
    for entry in fs::read_dir(root.join("p.interrupted")).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            let summary = fs::read_to_string(path.join("summary.json")).unwrap();
            let s: serde_json::Value = serde_json::from_str(&summary).unwrap();
            assert!(
                s["duration_s"].as_f64().unwrap() > 0.0,
                "{}",
                path.display()
            );
        }
    }
    assert!(!root.join("p.partial").exists());
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn paper_checks_every_output_before_running_anything() {
    let root = temp_dir("paper-check");
    let o = visforce_in(&root, &["paper", "--out", "p", "--seeds", "1,1"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("given twice"), "{}", stderr(&o));
    assert!(!root.join("p").exists() && !root.join("p.partial").exists());
    // A foreign directory where one scenario would go: refused before any run writes.
    fs::create_dir_all(root.join("q/sloped")).unwrap();
    fs::write(root.join("q/sloped/data.txt"), "mine").unwrap();
    let o = visforce_in(&root, &["paper", "--out", "q"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    // Refused before any run started: no run wrote its partial output.
    assert!(!root.join("q.partial").exists(), "a run started first");
    assert_eq!(
        fs::read_to_string(root.join("q/sloped/data.txt")).unwrap(),
        "mine"
    );
    assert!(!root.join("q.partial").exists());
    assert_eq!(
        fs::read_to_string(root.join("q/sloped/data.txt")).unwrap(),
        "mine"
    );
    fs::remove_dir_all(root).unwrap();
}

#[test]
fn a_closed_stdout_ends_quietly_with_141() {
    for args in [
        &["scenario", "list"][..],
        &["model", "info"][..],
        &["scenario", "show", "flat"][..],
    ] {
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let o = bin()
            .args(args)
            .stdout(writer)
            .stderr(Stdio::piped())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(141), "{args:?}: {}", stderr(&o));
        assert!(o.stderr.is_empty(), "{args:?}: {}", stderr(&o));
    }
}

#[test]
fn a_full_stdout_is_an_environment_failure() {
    let full = fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = bin()
        .args(["scenario", "list"])
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("No space left"), "{}", stderr(&o));
}

#[test]
fn an_output_that_cannot_be_created_is_an_environment_failure() {
    let root = temp_dir("uncreatable");
    fs::write(root.join("file"), "a file, not a directory").unwrap();
    let o = visforce_in(&root, &run_args("flat", &["--out", "file/r"]));
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert_eq!(
        fs::read_to_string(root.join("file")).unwrap(),
        "a file, not a directory"
    );
    fs::remove_dir_all(root).unwrap();
}
