use super::*;

fn builtin(name: &str) -> Scenario {
    match Scenario::builtin(name) {
        Ok(scenario) => scenario,
        Err(e) => panic!("built-in {name}: {e}"),
    }
}

const S_PATH_MARKERS: usize = 9;

#[test]
fn every_builtin_loads_and_validates() {
    assert_eq!(
        Scenario::builtin_names(),
        ["flat", "sloped", "curved", "camera-moved"]
    );
    for name in Scenario::builtin_names() {
        let scenario = builtin(name);
        assert_eq!(scenario.name, *name);
        assert!(!scenario.description.is_empty());
        assert_eq!(scenario.validate(), Ok(()));
        assert_eq!(Scenario::load(name), Ok(scenario));
    }
}

#[test]
fn defaults_validate() {
    assert_eq!(Scenario::default().validate(), Ok(()));
}

#[test]
fn to_toml_string_round_trips_every_builtin() {
    for name in Scenario::builtin_names() {
        let scenario = builtin(name);
        let text = scenario.to_toml_string();
        assert_eq!(
            Scenario::from_toml(&text, "shown.toml"),
            Ok(scenario),
            "{text}"
        );
    }
}

#[test]
fn to_toml_string_round_trips_unusual_values() {
    let mut scenario = builtin("curved");
    scenario.seed = i64::MAX as u64;
    scenario.name = "quote \" and\nnewline".to_owned();
    scenario.surface.height_m = 0.1 + 0.2;
    scenario.ft_sensor.resolution_n = 1.0 / 3.0;
    scenario.encoder.resolution_rad = 1e-300;
    scenario.task.approach_dir = [-0.0, 1e-7, -1.0];
    scenario.controller.gain_schedule = false;
    scenario.controller.velocity_estimator = VelocityEstimator::FilteredDifference;
    let text = scenario.to_toml_string();
    assert_eq!(Scenario::from_toml(&text, "shown.toml"), Ok(scenario));
}

#[test]
fn flat_is_the_horizontal_foam_plane() {
    let flat = builtin("flat");
    assert_eq!(flat.surface.kind, SurfaceKind::Plane);
    assert_eq!(flat.surface.height_m, 0.20);
    assert_eq!(flat.surface.center_m, [0.60, 0.025, 0.20]);
    assert_eq!(flat.surface.tilt_deg, 0.0);
    assert_eq!(flat.surface.stiffness_n_per_m, 5e3);
    assert_eq!(flat.surface.damping_ns_per_m, 30.0);
    assert_eq!(flat.task.force_n, 2.942);
    assert_eq!(flat.task.markers, S_PATH.to_vec());
    assert_eq!(flat.camera.move_deg, 0.0);
}

#[test]
fn sloped_is_tilted_20_deg_about_the_30_deg_axis() {
    let sloped = builtin("sloped");
    assert_eq!(sloped.surface.kind, SurfaceKind::Plane);
    assert_eq!(sloped.surface.tilt_deg, 20.0);
    assert_eq!(sloped.surface.tilt_axis_deg, 30.0);
    assert_eq!(sloped.surface.center_m, [0.60, 0.025, 0.20]);
    assert_eq!(sloped.surface.height_m, sloped.surface.center_m[2]);
    assert_eq!(sloped.surface.stiffness_n_per_m, 5e3);
    assert_eq!(sloped.task.force_n, 2.942);
    assert_eq!(sloped.task.markers.len(), S_PATH_MARKERS);
    assert_eq!(sloped.camera.move_deg, 0.0);
}

#[test]
fn curved_is_the_metal_cylinder_with_top_at_0_20() {
    let curved = builtin("curved");
    let surface = &curved.surface;
    assert_eq!(surface.kind, SurfaceKind::Cylinder);
    assert_eq!(surface.radius_m, 0.30);
    assert_eq!(surface.center_m, [0.60, 0.0, -0.10]);
    assert!((surface.center_m[2] + surface.radius_m - 0.20).abs() < 1e-12);
    assert_eq!(surface.stiffness_n_per_m, 5e4);
    assert_eq!(surface.damping_ns_per_m, 100.0);
    assert_eq!(curved.task.force_n, 4.903);
    let markers = &curved.task.markers;
    assert_eq!(markers.len(), 9);
    assert_eq!(markers.first(), Some(&[0.48, 0.00]));
    assert_eq!(markers.last(), Some(&[0.72, 0.08]));
    for (i, marker) in markers.iter().enumerate() {
        let t = i as f64 / 8.0;
        assert!((marker[0] - (0.48 + 0.24 * t)).abs() < 1e-12, "{marker:?}");
        assert!((marker[1] - 0.08 * t).abs() < 1e-12, "{marker:?}");
    }
}

#[test]
fn camera_moved_is_sloped_with_a_10_deg_optical_turn() {
    let moved = builtin("camera-moved");
    let sloped = builtin("sloped");
    assert_eq!(moved.surface, sloped.surface);
    assert_eq!(moved.task, sloped.task);
    assert_eq!(moved.camera.move_deg, 10.0);
    assert_eq!(moved.camera.move_axis, MoveAxis::Optical);
    assert_eq!(moved.camera.move_at_s, 58.0);
    let unmoved = CameraConfig {
        move_at_s: 0.0,
        move_deg: 0.0,
        ..moved.camera.clone()
    };
    assert_eq!(unmoved, sloped.camera);
}

#[test]
fn set_overrides_a_float() {
    let mut scenario = builtin("sloped");
    assert_eq!(scenario.set("surface.tilt_deg=25.5"), Ok(()));
    assert_eq!(scenario.surface.tilt_deg, 25.5);
}

#[test]
fn set_accepts_an_integer_for_a_float() {
    let mut scenario = builtin("sloped");
    assert_eq!(scenario.set("surface.tilt_deg = 25"), Ok(()));
    assert_eq!(scenario.surface.tilt_deg, 25.0);
}

#[test]
fn set_overrides_an_enum_quoted_or_bare() {
    let mut scenario = builtin("flat");
    assert_eq!(scenario.set("task.guidance=\"vision\""), Ok(()));
    assert_eq!(scenario.task.guidance, Guidance::Vision);
    assert_eq!(scenario.set("task.guidance=known_path"), Ok(()));
    assert_eq!(scenario.task.guidance, Guidance::KnownPath);
    assert_eq!(scenario.set("controller.normal_law=paper_w"), Ok(()));
    assert_eq!(scenario.controller.normal_law, NormalLaw::PaperW);
}

#[test]
fn every_enum_choice_is_accepted_by_set() {
    for key in [
        "surface.kind",
        "camera.move_axis",
        "task.guidance",
        "controller.tool_point",
        "controller.normal_law",
        "controller.velocity_estimator",
        "controller.orientation",
    ] {
        let Some(choices) = keys::enum_choices(key) else {
            panic!("{key} has no choices");
        };
        for choice in choices {
            let mut scenario = Scenario::default();
            assert_eq!(scenario.set(&format!("{key}={choice}")), Ok(()), "{key}");
            assert!(scenario.to_toml_string().contains(&format!("\"{choice}\"")));
        }
    }
}

#[test]
fn set_overrides_an_array_and_a_bool() {
    let mut scenario = Scenario::default();
    assert_eq!(scenario.set("task.approach_dir=[0, 0.5, -1]"), Ok(()));
    assert_eq!(scenario.task.approach_dir, [0.0, 0.5, -1.0]);
    assert_eq!(scenario.set("task.markers=[[0.5, 0], [0.6, 0.1]]"), Ok(()));
    assert_eq!(scenario.task.markers, vec![[0.5, 0.0], [0.6, 0.1]]);
    assert_eq!(scenario.set("controller.gain_schedule=false"), Ok(()));
    assert!(!scenario.controller.gain_schedule);
}

#[test]
fn set_overrides_the_top_level_seed_and_name() {
    let mut scenario = builtin("flat");
    assert_eq!(scenario.set("seed=5"), Ok(()));
    assert_eq!(scenario.seed, 5);
    assert_eq!(scenario.set("name=my-run"), Ok(()));
    assert_eq!(scenario.name, "my-run");
}

#[test]
fn set_rejects_an_unknown_key_with_a_suggestion() {
    let mut scenario = builtin("flat");
    let before = scenario.clone();
    let err = scenario.set("surface.stiffnes_n_per_m=1e4");
    assert_eq!(
        err,
        Err(ScenarioError::UnknownKey {
            origin: "--set".to_owned(),
            key: "surface.stiffnes_n_per_m".to_owned(),
            suggestion: Some("surface.stiffness_n_per_m".to_owned()),
        })
    );
    assert_eq!(scenario, before);
    let moved_section = scenario.set("surface.force_n=3");
    assert!(
        matches!(&moved_section, Err(ScenarioError::UnknownKey { suggestion: Some(s), .. }) if s == "task.force_n"),
        "{moved_section:?}"
    );
    assert!(matches!(
        scenario.set("nothing.like.this=1"),
        Err(ScenarioError::UnknownKey {
            suggestion: None,
            ..
        })
    ));
}

#[test]
fn set_rejects_a_wrong_type_naming_key_expectation_and_value() {
    let mut scenario = builtin("flat");
    let before = scenario.clone();
    let err = scenario.set("surface.tilt_deg=steep");
    assert_eq!(
        err,
        Err(ScenarioError::WrongType {
            origin: "--set".to_owned(),
            key: "surface.tilt_deg".to_owned(),
            expected: "a number".to_owned(),
            got: "\"steep\"".to_owned(),
        })
    );
    assert_eq!(scenario, before);
    let Err(err) = scenario.set("surface.kind=cone") else {
        panic!("a cone is no surface kind");
    };
    assert_eq!(
        err.to_string(),
        "--set: surface.kind: expected one of \"plane\", \"cylinder\", \"bump\", got \"cone\""
    );
    assert!(matches!(
        scenario.set("task.approach_dir=[0, -1]"),
        Err(ScenarioError::WrongType { key, .. }) if key == "task.approach_dir"
    ));
    assert!(matches!(
        scenario.set("seed=1.5"),
        Err(ScenarioError::WrongType { key, .. }) if key == "seed"
    ));
    assert!(matches!(
        scenario.set("surface={ kind = \"bump\" }"),
        Err(ScenarioError::WrongType { key, .. }) if key == "surface"
    ));
}

#[test]
fn set_rejects_nan_and_infinity() {
    let mut scenario = builtin("flat");
    for value in ["nan", "inf", "-inf"] {
        assert_eq!(
            scenario.set(&format!("task.force_n={value}")),
            Err(ScenarioError::NonFinite {
                origin: "--set".to_owned(),
                key: "task.force_n".to_owned(),
            })
        );
    }
    assert_eq!(
        scenario.set("surface.center_m=[0.6, nan, 0.2]"),
        Err(ScenarioError::NonFinite {
            origin: "--set".to_owned(),
            key: "surface.center_m[1]".to_owned(),
        })
    );
}

#[test]
fn set_negative_stiffness_names_the_key() {
    let mut scenario = builtin("flat");
    let Err(err) = scenario.set("surface.stiffness_n_per_m=-5") else {
        panic!("a negative stiffness was accepted");
    };
    assert_eq!(
        err.to_string(),
        "--set: surface.stiffness_n_per_m: expected > 0, got -5"
    );
}

#[test]
fn set_rejects_a_malformed_assignment() {
    let mut scenario = builtin("flat");
    for bad in [
        "surface.tilt_deg",
        "surface.tilt_deg=",
        "task.approach_dir=[0, 0",
    ] {
        assert!(
            matches!(scenario.set(bad), Err(ScenarioError::Parse { .. })),
            "{bad}"
        );
    }
}

#[test]
fn partial_toml_takes_defaults_elsewhere() {
    let scenario = Scenario::from_toml("[surface]\nstiffness_n_per_m = 1e4\n", "my.toml");
    let expected = Scenario {
        surface: SurfaceConfig {
            stiffness_n_per_m: 1e4,
            ..SurfaceConfig::default()
        },
        ..Scenario::default()
    };
    assert_eq!(scenario, Ok(expected));
}

#[test]
fn unknown_key_in_a_file_names_the_file_and_the_key() {
    let Err(err) = Scenario::from_toml("[surface]\nstiffnes_n_per_m = 1e4\n", "my.toml") else {
        panic!("a misspelt key was accepted");
    };
    assert_eq!(
        err.to_string(),
        "my.toml: surface.stiffnes_n_per_m: unknown key (did you mean `surface.stiffness_n_per_m`?)"
    );
    assert!(matches!(
        Scenario::from_toml("colour = 3\n", "my.toml"),
        Err(ScenarioError::UnknownKey { key, .. }) if key == "colour"
    ));
}

#[test]
fn invalid_value_in_a_file_names_the_file_and_the_key() {
    let Err(err) = Scenario::from_toml("[surface]\nstiffness_n_per_m = -5\n", "my.toml") else {
        panic!("a negative stiffness was accepted");
    };
    assert_eq!(
        err.to_string(),
        "my.toml: surface.stiffness_n_per_m: expected > 0, got -5"
    );
}

#[test]
fn syntax_error_gives_line_and_column_on_one_line() {
    let Err(err) = Scenario::from_toml("[surface]\nstiffness_n_per_m = = 3\n", "my.toml") else {
        panic!("broken TOML was accepted");
    };
    let text = err.to_string();
    assert!(text.starts_with("my.toml: line 2, column"), "{text}");
    assert!(!text.contains('\n'), "{text}");
}

/// A change that breaks one range rule.
type Breakage = fn(&mut Scenario);

#[test]
fn validate_checks_the_ranges() {
    let cases: [(&str, Breakage); 12] = [
        ("surface.damping_ns_per_m", |s| {
            s.surface.damping_ns_per_m = -1.0
        }),
        ("surface.radius_m", |s| {
            s.surface.kind = SurfaceKind::Cylinder;
            s.surface.radius_m = 0.0;
        }),
        ("surface.bump_width_m", |s| {
            s.surface.kind = SurfaceKind::Bump;
            s.surface.bump_width_m = 0.0;
        }),
        ("camera.tilt_deg", |s| s.camera.tilt_deg = -80.0),
        ("ft_sensor.saturation_n", |s| s.ft_sensor.saturation_n = 0.0),
        ("encoder.resolution_rad", |s| {
            s.encoder.resolution_rad = 0.01
        }),
        ("task.vmax_m_s", |s| s.task.vmax_m_s = 0.005),
        ("task.approach_dir", |s| s.task.approach_dir = [0.0; 3]),
        ("task.markers", |s| s.task.markers.truncate(1)),
        ("sim.plant_rate_hz", |s| s.sim.plant_rate_hz = 2500.0),
        ("log.rate_hz", |s| s.log.rate_hz = 1001.0),
        ("seed", |s| s.seed = u64::MAX),
    ];
    for (key, break_it) in cases {
        let mut scenario = Scenario::default();
        break_it(&mut scenario);
        assert!(
            matches!(scenario.validate(), Err(ScenarioError::Invalid { key: k, .. }) if k == key),
            "{key}: {:?}",
            scenario.validate()
        );
    }
    let mut scenario = Scenario::default();
    scenario.task.markers[3][1] = f64::NAN;
    assert_eq!(
        scenario.validate(),
        Err(ScenarioError::NonFinite {
            origin: "scenario custom".to_owned(),
            key: "task.markers[3][1]".to_owned(),
        })
    );
}

#[test]
fn vision_guidance_is_valid_here() {
    let mut scenario = builtin("sloped");
    assert_eq!(scenario.set("task.guidance=vision"), Ok(()));
    assert_eq!(scenario.validate(), Ok(()));
}

#[test]
fn load_tells_unknown_names_from_unreadable_files() {
    let Err(err) = Scenario::load("slopped") else {
        panic!("an unknown name loaded");
    };
    assert_eq!(
        err,
        ScenarioError::UnknownScenario {
            name: "slopped".to_owned(),
            available: "flat, sloped, curved, camera-moved".to_owned(),
        }
    );
    assert!(matches!(
        Scenario::load("no/such/dir/my.toml"),
        Err(ScenarioError::Read { path, .. }) if path == "no/such/dir/my.toml"
    ));
}

#[test]
fn load_reads_a_file_and_names_it_in_errors() {
    let dir = std::env::temp_dir().join(format!("visforce-scenario-{}", std::process::id()));
    assert!(std::fs::create_dir_all(&dir).is_ok());
    let path = dir.join("mine.toml");
    let path_text = path.to_string_lossy().into_owned();
    assert!(std::fs::write(&path, "name = \"mine\"\n[task]\nforce_n = 3.5\n").is_ok());
    let loaded = Scenario::load(&path_text);
    assert!(std::fs::write(&path, "[task]\nforce = 3.5\n").is_ok());
    let broken = Scenario::load(&path_text);
    assert!(std::fs::remove_dir_all(&dir).is_ok());

    let Ok(loaded) = loaded else {
        panic!("{loaded:?}");
    };
    assert_eq!(loaded.name, "mine");
    assert_eq!(loaded.task.force_n, 3.5);
    assert!(matches!(
        broken,
        Err(ScenarioError::UnknownKey { origin, key, .. }) if origin == path_text && key == "task.force"
    ));
}

#[test]
fn odd_values_give_errors_not_panics() {
    let mut scenario = Scenario::default();
    for assignment in [
        "task.guidance=[{ a = 1 }, { b = [1, 2] }]",
        "task.markers=[{ a = 1 }]",
        "surface.kind=1979-05-27T07:32:00Z",
        "camera.target_m=[[1, 2], 3, \"x\"]",
        "seed=99999999999999999999",
        "=3",
        "surface..kind=plane",
    ] {
        assert!(scenario.set(assignment).is_err(), "{assignment}");
    }
    assert_eq!(scenario, Scenario::default());
}
