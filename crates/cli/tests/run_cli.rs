//! `visforce run` and `visforce scenario` as a user runs them: outputs, exit codes, errors.

use std::path::PathBuf;
use std::process::{Command, Output};

fn visforce(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(args)
        .output()
        .expect("spawn visforce")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("visforce-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn run_writes_log_summary_and_figures_and_exits_zero() {
    let dir = temp_dir("flat");
    let out = dir.join("flat");
    let o = visforce(&["run", "flat", "--out", out.to_str().unwrap(), "--json"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for file in [
        "log.csv",
        "summary.json",
        "force.svg",
        "force.png",
        "path.svg",
        "path.png",
    ] {
        let meta = std::fs::metadata(out.join(file)).unwrap_or_else(|_| panic!("{file} missing"));
        assert!(meta.len() > 0, "{file} empty");
    }
    assert!(
        !dir.join("flat.partial").exists(),
        "partial directory left behind"
    );
    // --json prints the summary object; it matches summary.json.
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json on stdout");
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(printed["force_rms_pct"], saved["force_rms_pct"]);
    for key in [
        "scenario",
        "seed",
        "completed",
        "force_rms_n",
        "force_rms_pct",
        "force_max_pct",
        "path_rms_mm",
        "path_max_mm",
        "contact_losses",
        "lost_time_s",
        "camera_angle_error_deg",
        "reprojection_rms_px",
        "recalibrations",
        "penetration_mm",
        "min_jacobian_sigma",
        "mean_speed_mm_s",
        "control_tick_ns",
        "duration_s",
        "wall_s",
        "realtime_factor",
        "interrupted",
        "failure_reason",
        "gains",
    ] {
        assert!(saved.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(saved["completed"], true);
    // log.csv has SPEC §5's columns and one row per 10 ms.
    let log = std::fs::read_to_string(out.join("log.csv")).unwrap();
    let header: Vec<&str> = log.lines().next().unwrap().split(',').collect();
    for col in [
        "t",
        "state",
        "q1",
        "tau6",
        "tip_x",
        "tip_d_z",
        "lambda_true",
        "lambda_est",
        "lambda_d",
        "n_est_x",
        "n_true_z",
        "tool_u",
        "target_v",
    ] {
        assert!(header.contains(&col), "log.csv lacks {col}");
    }
    let rows = log.lines().count() - 1;
    let duration = saved["duration_s"].as_f64().unwrap();
    assert!(
        (rows as f64 - duration * 100.0).abs() < 3.0,
        "{rows} rows for {duration} s"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_exits_2_with_a_one_line_error_and_writes_nothing() {
    let dir = temp_dir("bad");
    let out = dir.join("run");
    let cases: [(&[&str], &str); 6] = [
        (
            &["--set", "surface.stiffness_n_per_m=-5"],
            "surface.stiffness_n_per_m",
        ),
        (&["--set", "surface.stifness_n_per_m=5"], "unknown key"),
        (&["--set", "task.force_n=nan"], "task.force_n"),
        (&["--set", "task.force_n=\"heavy\""], "task.force_n"),
        (
            &["--set", "task.markers=[[1.5,0.0],[1.6,0.0]]"],
            "task.markers[0]",
        ),
        (&["--set", "task.approach_dir=[1,0,0]"], "task.approach_dir"),
    ];
    for (extra, expected) in cases {
        let mut args = vec!["run", "flat", "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        let o = visforce(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(expected), "{extra:?}: {err}");
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{extra:?}: not one line: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
        assert!(
            !out.exists() && !dir.join("run.partial").exists(),
            "{extra:?} wrote output"
        );
    }
    let o = visforce(&["run", "no-such-scenario", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("flat"),
        "lists the built-ins"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_uncompleted_task_exits_1_with_the_reason() {
    let dir = temp_dir("short");
    let out = dir.join("short");
    let o = visforce(&[
        "run",
        "flat",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "sim.max_duration_s=5",
    ]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("max_duration"));
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(saved["completed"], false);
    assert!(saved["failure_reason"]
        .as_str()
        .unwrap()
        .contains("max_duration"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scenario_show_round_trips_through_a_file() {
    let dir = temp_dir("show");
    std::fs::create_dir_all(&dir).unwrap();
    let o = visforce(&["scenario", "show", "sloped", "--full"]);
    assert!(o.status.success());
    let file = dir.join("my.toml");
    std::fs::write(&file, &o.stdout).unwrap();
    let again = visforce(&["scenario", "show", file.to_str().unwrap(), "--full"]);
    assert_eq!(
        String::from_utf8_lossy(&again.stdout),
        String::from_utf8_lossy(&o.stdout)
    );
    let list = visforce(&["scenario", "list"]);
    let text = String::from_utf8_lossy(&list.stdout);
    for name in ["flat", "sloped", "curved", "camera-moved"] {
        assert!(text.contains(name), "{text}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ctrl_c_keeps_the_outputs_records_the_interruption_and_exits_130() {
    let dir = temp_dir("interrupt");
    let out = dir.join("slow");
    // Long by construction, whatever the machine's speed: the approach creeps at 1 µm/s
    // towards a surface 2 cm below the tip, in a run that may last a simulated hour.
    let mut child = Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(["run", "flat", "--json", "--out", out.to_str().unwrap()])
        .args(["--set", "task.guidance=known_path"])
        .args(["--set", "task.approach_speed_m_s=1e-6"])
        .args(["--set", "sim.max_duration_s=3600"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let log = dir.join("slow.partial").join("log.csv");
    let partial = dir.join("slow.partial");
    // Poll for a first record (progress), never sleep for a guessed time; 120 s only guards
    // against a hang.
    let started = std::time::Instant::now();
    loop {
        assert!(child.try_wait().unwrap().is_none(), "the run ended first");
        let records = std::fs::read_to_string(&log)
            .map(|t| t.lines().count().saturating_sub(1))
            .unwrap_or(0);
        if records > 0 {
            break;
        }
        assert!(started.elapsed().as_secs() < 120, "no record in log.csv");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(child.try_wait().unwrap().is_none(), "the run ended first");
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(status.success());
    let o = child.wait_with_output().expect("wait");
    assert_eq!(
        o.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("summary on stdout");
    assert_eq!(printed["interrupted"], true);
    let saved: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(saved["interrupted"], true);
    assert!(out.join("log.csv").exists() && !partial.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn paper_runs_the_four_scenarios_and_writes_the_report() {
    let dir = temp_dir("paper");
    let o = visforce(&["paper", "--out", dir.to_str().unwrap()]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    let stdout = String::from_utf8_lossy(&o.stdout);
    for name in ["flat", "sloped", "curved", "camera-moved"] {
        assert!(
            report.contains(&format!("| {name} |")),
            "report lacks {name}"
        );
        assert!(
            stdout.contains(&format!("| {name} |")),
            "stdout lacks {name}"
        );
        for file in ["log.csv", "summary.json", "force.png", "path.svg"] {
            assert!(dir.join(name).join(file).exists(), "{name}/{file}");
        }
    }
    let bad = visforce(&[
        "paper",
        "--out",
        dir.join("bad").to_str().unwrap(),
        "--set",
        "task.force_n=-1",
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(!dir.join("bad").exists(), "bad input wrote output");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn frames_are_saved_as_png_every_nth_and_the_annotated_frame_is_written() {
    let dir = temp_dir("frames");
    let out = dir.join("run");
    let frames = dir.join("frames");
    let o = visforce(&[
        "run",
        "flat",
        "--out",
        out.to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--frame-every",
        "100",
        "--json",
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let names: Vec<String> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().any(|n| n == "reference.png"), "{names:?}");
    // The camera's 30 Hz over the run (≈ 60 s: ≈ 1800 frames): every 100th keeps ≈ 18; the
    // frames before the reference image and the last partial hundred make the slack.
    let printed: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json on stdout");
    let frames_sent = printed["duration_s"].as_f64().unwrap() * 30.0;
    let kept = names.iter().filter(|n| n.starts_with("frame-")).count();
    let expected = frames_sent / 100.0;
    assert!(
        (kept as f64) <= expected + 1.0 && (kept as f64) >= expected - 3.0,
        "{kept} frames kept of ≈ {frames_sent:.0} sent"
    );
    let png = image::open(frames.join("reference.png"))
        .expect("decodes")
        .to_luma8();
    assert_eq!(png.dimensions(), (256, 256));
    assert!(out.join("frame.png").exists(), "annotated frame");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn out_never_replaces_a_directory_that_is_not_an_earlier_run() {
    let dir = temp_dir("precious");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("thesis.tex"), "do not delete").unwrap();
    let o = visforce(&[
        "run",
        "flat",
        "--out",
        dir.to_str().unwrap(),
        "--set",
        "task.guidance=known_path",
    ]);
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stderr).contains("not replacing"));
    assert!(dir.join("thesis.tex").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
