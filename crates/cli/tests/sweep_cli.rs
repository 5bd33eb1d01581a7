//! `visforce sweep` (issue 11): cases.csv, report.md and plots; continuing where it stopped;
//! another sweep's directory, a directory another sweep is writing to, and a bad key refused
//! with exit 2.

use std::path::PathBuf;
use std::process::{Command, Output};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("visforce-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn sweep(spec: &PathBuf, out: &PathBuf) -> Output {
    Command::new(env!("CARGO_BIN_EXE_visforce"))
        .arg("sweep")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

const SPEC: &str = r#"
base = "flat"
seed = 3
samples = 2
[grid]
"task.guidance" = ["known_path"]
"surface.stiffness_n_per_m" = [3000.0, 8000.0]
[random]
"surface.tilt_deg" = { uniform = [0.0, 10.0] }
"#;

#[test]
fn a_sweep_writes_every_case_and_continues_where_it_stopped() {
    let dir = temp_dir("runs");
    let spec = dir.join("sweep.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let out = dir.join("out");
    let first = sweep(&spec, &out);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let csv = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5, "{csv}");
    assert!(lines[0].starts_with(
        "case,seed,pass,misses,surface.stiffness_n_per_m,task.guidance,surface.tilt_deg,"
    ));
    assert!(lines[0].contains("force_rms_pct") && lines[0].contains("path_max_mm"));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("of 4 cases pass SPEC §7"), "{report}");
    assert!(report.contains("visforce run flat --seed "), "{report}");
    assert!(out
        .join("plots/force_max_pct-vs-surface_stiffness_n_per_m.png")
        .exists());
    // Tilt and stiffness are both swept: their pass / miss map is drawn (friction and force
    // are not: theirs is not).
    assert!(
        report.contains("## Pass and miss over two keys"),
        "{report}"
    );
    assert!(out
        .join("plots/pass-surface_stiffness_n_per_m-vs-surface_tilt_deg.png")
        .exists());
    assert!(!out
        .join("plots/pass-task_force_n-vs-surface_friction.png")
        .exists());

    // Two rows lost (as if stopped): the same command runs only those two.
    let kept: Vec<&str> = lines[..3].to_vec();
    std::fs::write(out.join("cases.csv"), kept.join("\n") + "\n").unwrap();
    let second = sweep(&spec, &out);
    assert!(second.status.success());
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(
        stderr.contains("continuing: 2 of 4 cases already done"),
        "{stderr}"
    );
    let again = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(again.lines().count(), 5);
    // The rerun cases are the ones lost, with the same figures as before.
    let mut before: Vec<&str> = lines[1..].to_vec();
    let mut after: Vec<&str> = again.lines().skip(1).collect();
    before.sort();
    after.sort();
    let strip = |row: &str| -> String {
        // The wall time and the tick time differ between runs.
        let header: Vec<&str> = lines[0].split(',').collect();
        row.split(',')
            .zip(&header)
            .filter(|(_, h)| !["wall_s", "realtime_factor", "control_tick_ns"].contains(h))
            .map(|(v, _)| v)
            .collect::<Vec<_>>()
            .join(",")
    };
    let before: Vec<String> = before.iter().map(|r| strip(r)).collect();
    let after: Vec<String> = after.iter().map(|r| strip(r)).collect();
    assert_eq!(before, after);

    // Another sweep in the same directory is refused, and so is a bad key.
    std::fs::write(&spec, SPEC.replace("samples = 2", "samples = 3")).unwrap();
    let other = sweep(&spec, &out);
    assert_eq!(other.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&other.stderr).contains("holds another sweep"));
    std::fs::write(&spec, SPEC.replace("surface.tilt_deg", "surface.tilt_degs")).unwrap();
    let bad = sweep(&spec, &dir.join("bad"));
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("surface.tilt_degs"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_case_the_base_refuses_is_reported_not_run_and_a_cut_row_runs_again() {
    let dir = temp_dir("refused");
    let spec = dir.join("sweep.toml");
    // σ = 1000° puts every draw outside the tilt's ±60° range.
    std::fs::write(
        &spec,
        "base = \"flat\"\nseed = 5\nsamples = 3\n[grid]\n\"task.guidance\" = [\"known_path\"]\n[random]\n\"surface.tilt_deg\" = { normal = [0.0, 1000.0] }\n",
    )
    .unwrap();
    let out = dir.join("out");
    let run = sweep(&spec, &out);
    assert_eq!(
        run.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("3 cases were refused before running"),
        "{report}"
    );
    assert!(
        report.contains("surface.tilt_deg: expected in [-60, 60]"),
        "{report}"
    );

    // A row cut short mid-write is dropped on the next run, and its case runs again.
    std::fs::write(&spec, SPEC).unwrap();
    let out = dir.join("cut");
    assert!(sweep(&spec, &out).status.success());
    let csv = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    let cut = &csv[..csv.len() - 40];
    std::fs::write(out.join("cases.csv"), cut).unwrap();
    let again = sweep(&spec, &out);
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    assert!(String::from_utf8_lossy(&again.stderr).contains("dropped an incomplete last row"));
    let repaired = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(repaired.lines().count(), 5, "{repaired}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_directory_another_process_is_writing_to_is_refused() {
    let dir = temp_dir("locked");
    let spec = dir.join("sweep.toml");
    std::fs::write(&spec, SPEC).unwrap();
    let out = dir.join("out");
    // Another process holds OUT's lock (`OUT.lock`, flock) while it runs — here, this test —
    // and a sweep is refused at once.
    let holder = std::fs::File::create(dir.join("out.lock")).unwrap();
    std::io::Write::write_all(
        &mut &holder,
        format!("visforce lock\npid = {}\n", std::process::id()).as_bytes(),
    )
    .unwrap();
    holder.lock().unwrap();
    let refused = sweep(&spec, &out);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("in use by another visforce process"),
        "{stderr}"
    );
    assert!(!out.join("cases.csv").exists(), "nothing written");
    // Once it has let go the sweep runs, and leaves no lock behind.
    drop(holder);
    std::fs::remove_file(dir.join("out.lock")).unwrap();
    let run = sweep(&spec, &out);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(out.join("cases.csv").exists());
    assert!(!dir.join("out.lock").exists());
}
