//! `visforce scenario show --full` documents every key's range, and scenario checks that
//! refuse a run before it starts (exit 2).

use std::process::{Command, Output};

fn visforce(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_visforce"))
        .args(args)
        .output()
        .expect("spawn visforce")
}

#[test]
fn show_full_prints_each_key_with_its_unit_and_range() {
    let o = visforce(&["scenario", "show", "curved", "--full"]);
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    for line in [
        "stiffness_n_per_m = 50000.0  # N/m, in [100, 1e6]; soft foam to steel behind a stylus",
        "plant_rate_hz = 2000.0  # Hz, in [2000, 20000]; a multiple of the 1000 Hz control rate",
        "resolution_rad = 0.000006  # rad, in [0, 0.01); per count; 0: exact",
        "force_n = 4.903  # N, in (0, 50]",
        "# markers[*][0]: m, in [0.4, 0.8]; x of each marker: SPEC §1's path box x ∈ [0.48, 0.72] widened by 8 cm",
    ] {
        assert!(text.lines().any(|l| l == line), "no line `{line}` in\n{text}");
    }
    let keys = text
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains(" = "))
        .count();
    let documented = text
        .lines()
        .filter(|l| !l.starts_with('#') && l.contains(" = ") && l.contains("  # "))
        .count();
    // name, description and the eight array keys are documented on the lines above.
    assert!(
        keys >= 55 && keys - documented == 10,
        "{documented} of {keys}\n{text}"
    );
}

#[test]
fn markers_one_blob_apart_are_refused_before_the_run() {
    let dir = std::env::temp_dir().join(format!("visforce-scenario-cli-{}", std::process::id()));
    let out = dir.join("run");
    let o = visforce(&[
        "run",
        "flat",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "task.markers=[[0.6,0],[0.6,0.05],[0.6,0]]",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("task.markers[0] and task.markers[2] are 0 mm apart"),
        "{err}"
    );
    assert!(!out.exists() && !dir.join("run.partial").exists());
    let o = visforce(&[
        "run",
        "flat",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "sim.plant_rate_hz=1e9",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("got 1e9") && err.contains("[2000, 20000]"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 7 defect 5: a surface dropped by 1e308 m hung the path plot, deaf to Ctrl-C. The key's
/// range refuses it now, before anything runs (and the plot drops points beyond 100 m).
#[test]
fn an_absurd_surface_drop_is_refused_at_once() {
    let o = visforce(&[
        "run",
        "flat",
        "--set",
        "task.guidance=known_path",
        "--set",
        "surface.drop_at_s=15",
        "--set",
        "surface.drop_m=1e308",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("surface.drop_m") && err.contains("1e308"),
        "{err}"
    );
    // Refused by the key's range, before a run: no progress line, no run error.
    assert!(err.contains("in ["), "not the range check: {err}");
}

/// Issue 7 defect 12: a seed error names `--seed`, not `--set`; an upper bound names its range.
#[test]
fn errors_blame_the_flag_that_caused_them() {
    let o = visforce(&["run", "flat", "--seed", "18446744073709551615"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.starts_with("error: --seed 18446744073709551615:"),
        "{err}"
    );
    let o = visforce(&["run", "flat", "--set", "sim.plant_rate_hz=1e9"]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("in [2000, 20000] Hz") && err.contains("got 1e9"),
        "{err}"
    );
    // One line, each cause said once.
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
}
