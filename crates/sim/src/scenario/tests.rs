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
    scenario.controller.velocity_estimator = VelocityMethod::FilteredDifference;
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
    // SPEC §5: a stylus on foam slides with friction.
    assert_eq!(flat.surface.friction, 0.3);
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
    assert_eq!(sloped.surface.friction, 0.3);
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
    // SPEC §5: on the metal cylinder, μ = 0.2.
    assert_eq!(surface.friction, 0.2);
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
fn the_gains_are_the_controller_sections_own_keys() {
    let mut scenario = builtin("flat");
    assert_eq!(scenario.set("controller.kp=150"), Ok(()));
    assert_eq!(scenario.set("controller.kpf=0.5"), Ok(()));
    let expected = Gains {
        kp: 150.0,
        kpf: 0.5,
        ..Gains::default()
    };
    assert_eq!(scenario.controller.gains, expected);
    let text = scenario.to_toml_string();
    assert!(
        text.contains("[controller]\nkp = 150.0\nkv = 30.0\n"),
        "{text}"
    );
    assert_eq!(Scenario::from_toml(&text, "test"), Ok(scenario));
    // Without the key checker, serde alone: absent gains take their defaults, an unknown key
    // beside the flattened gains is still refused.
    let read: ControllerConfig = toml::from_str("kv = 25.0").unwrap();
    assert_eq!(
        read.gains,
        Gains {
            kv: 25.0,
            ..Gains::default()
        }
    );
    assert!(toml::from_str::<ControllerConfig>("kv = 25.0\nkpp = 1.0").is_err());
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
        "--set: surface.stiffness_n_per_m: expected in [100, 1e6] N/m (soft foam to steel behind a stylus), got -5"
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
        "my.toml: surface.stiffness_n_per_m: expected in [100, 1e6] N/m (soft foam to steel behind a stylus), got -5"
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

/// Puts the number `x` at a concrete path (`surface.center_m[1]`, `task.markers[0][0]`).
fn put(table: &mut Table, path: &str, x: f64) {
    let (base, selectors) = path.split_at(path.find('[').unwrap_or(path.len()));
    let mut segments = base.split('.');
    let Some(mut slot) = segments.next().and_then(|s| table.get_mut(s)) else {
        panic!("{path}: no such section");
    };
    for segment in segments {
        let Some(next) = slot.as_table_mut().and_then(|t| t.get_mut(segment)) else {
            panic!("{path}: no such key");
        };
        slot = next;
    }
    for index in selectors
        .split(['[', ']'])
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<usize>().unwrap_or(0))
    {
        // A list of numbers (`robot.armature`) is empty by default: give it the element.
        if let Some(list) = slot.as_array_mut().filter(|a| a.len() == index) {
            list.push(Value::Float(0.0));
        }
        let Some(next) = slot.as_array_mut().and_then(|a| a.get_mut(index)) else {
            panic!("{path}: no element {index}");
        };
        slot = next;
    }
    // An integer key takes an integer where the number is one (TOML would write it so).
    *slot = match slot {
        Value::Integer(_) if x.fract() == 0.0 && x.abs() < 9e15 => Value::Integer(x as i64),
        _ => Value::Float(x),
    };
}

/// Whether the default scenario holds an integer at `path`.
fn integer_at(path: &str) -> bool {
    let Ok(table) = Scenario::default().to_table("test") else {
        return false;
    };
    let (section, key) = path.split_once('.').unwrap_or((path, ""));
    matches!(
        table.get(section).and_then(|t| t.get(key)),
        Some(Value::Integer(_))
    )
}

/// The scenario with the number at `path` replaced, validated as a file would be.
fn with_number(path: &str, x: f64) -> Result<Scenario, ScenarioError> {
    let Ok(mut table) = Scenario::default().to_table("test") else {
        panic!("the defaults have no table");
    };
    put(&mut table, path, x);
    Scenario::from_table(table, "test")
}

/// A concrete path of a range's key: the first marker for `task.markers[*][i]`.
fn concrete(key: &str) -> String {
    key.replace("[*]", "[0]")
}

#[test]
fn every_numeric_key_has_a_range_and_every_range_a_key() {
    let mut scenario = Scenario::default();
    scenario.task.markers = vec![[0.5, 0.0], [0.6, 0.1], [0.7, 0.0]];
    scenario.robot.armature = vec![0.1, 0.2, 0.3];
    scenario.robot.home_deg = vec![0.0, 10.0, 20.0];
    let Ok(table) = scenario.to_table("test") else {
        panic!("no table");
    };
    let mut paths = Vec::new();
    validate::numeric_paths(&table, "", &mut paths);
    assert!(paths.len() > 50, "{paths:?}");
    for path in &paths {
        assert!(range_of(path).is_some(), "{path} has no range in RANGES");
    }
    for range in RANGES {
        let found = validate::numbers_at(&table, range.key);
        assert!(!found.is_empty(), "{} matches no key", range.key);
        if range.key.contains("[*]") {
            assert_eq!(found.len(), 3, "{}", range.key);
        }
    }
}

#[test]
fn every_range_rejects_values_beyond_both_bounds_and_accepts_inclusive_bounds() {
    for range in RANGES.iter().filter(|r| r.key != "seed") {
        let path = concrete(range.key);
        let step = |bound: f64| 1e-9 * (1.0 + bound.abs());
        let integer_outside = [range.min - 1.0, range.max + 1.0];
        let float_outside = [
            if range.min_inclusive {
                range.min - step(range.min)
            } else {
                range.min
            },
            if range.max_inclusive {
                range.max + step(range.max)
            } else {
                range.max
            },
            1e308,
            -1e308,
        ];
        let outside: &[f64] = if integer_at(&path) {
            &integer_outside
        } else {
            &float_outside
        };
        for &x in outside {
            match with_number(&path, x) {
                Err(ScenarioError::Invalid {
                    key,
                    value,
                    requirement,
                    ..
                }) => {
                    assert_eq!(key, path, "{x:e}");
                    assert!(value.len() <= 12, "{path}: value `{value}`");
                    // A negative integer is refused by the type check ("an integer ≥ 0").
                    if !(integer_at(&path) && x < 0.0) {
                        assert!(requirement.starts_with("in "), "{requirement}");
                        assert!(requirement.contains(&range.interval()), "{requirement}");
                    }
                }
                other => panic!("{path} = {x:e}: expected Invalid, got {other:?}"),
            }
        }
        for (x, inclusive) in [
            (range.min, range.min_inclusive),
            (range.max, range.max_inclusive),
        ] {
            if !inclusive {
                continue;
            }
            // Another rule may object (vmin above vmax, a spike above 0.8 × the sensor's
            // saturation); this key's range must not.
            if let Err(ScenarioError::Invalid {
                key, requirement, ..
            }) = with_number(&path, x)
            {
                assert!(
                    key != path || !requirement.starts_with("in "),
                    "{path} = {x:e} is inside its range"
                );
            }
        }
    }
}

#[test]
fn upper_bounds_reject_what_used_to_run_with_short_numbers_in_the_message() {
    let mut scenario = builtin("flat");
    for (assignment, message) in [
        (
            "sim.plant_rate_hz=1e9",
            "--set: sim.plant_rate_hz: expected in [2000, 20000] Hz (a multiple of the 1000 Hz control rate), got 1e9",
        ),
        (
            "surface.stiffness_n_per_m=1e308",
            "--set: surface.stiffness_n_per_m: expected in [100, 1e6] N/m (soft foam to steel behind a stylus), got 1e308",
        ),
        (
            "surface.drop_m=1e308",
            "--set: surface.drop_m: expected in [-0.005, 0.05] m (along the surface normal: + away from the tool, − towards it; 0: none), got 1e308",
        ),
        (
            "task.force_n=0.000123456789",
            "",
        ),
        (
            "camera.distortion_k1=-0.1",
            "--set: camera.distortion_k1: expected in [0, 2] (pincushion; barrel distortion (k1 < 0) is not modelled), got -0.1",
        ),
        (
            "log.rate_hz=0",
            "--set: log.rate_hz: expected in (0, 1000] Hz (at most the 1000 Hz control rate), got 0",
        ),
    ] {
        let result = scenario.set(assignment);
        if message.is_empty() {
            assert_eq!(result, Ok(()), "{assignment}");
            continue;
        }
        let Err(err) = result else {
            panic!("{assignment} was accepted");
        };
        assert_eq!(err.to_string(), message);
    }
    assert_eq!(scenario.task.force_n, 0.000123456789);
    assert!(matches!(
        scenario.set("sim.plant_rate_hz=2500"),
        Err(ScenarioError::Invalid { key, requirement, .. })
            if key == "sim.plant_rate_hz" && requirement == "a multiple of the 1000 Hz control rate"
    ));
    assert_eq!(scenario.set("surface.drop_m=-0.005"), Ok(()));
    assert_eq!(scenario.set("sim.plant_rate_hz=20000"), Ok(()));
}

#[test]
fn wrong_type_messages_show_short_numbers_and_short_arrays() {
    let mut scenario = Scenario::default();
    let Err(err) = scenario.set("task.guidance=1e308") else {
        panic!("a number was taken for a guidance");
    };
    assert!(err.to_string().ends_with("got 1e308"), "{err}");
    let huge = format!("[{}]", vec!["123456789.123"; 5000].join(", "));
    let Err(err) = scenario.set(&format!("task.approach_dir={huge}")) else {
        panic!("5000 numbers were taken for a direction");
    };
    let text = err.to_string();
    assert!(text.contains("got [1.23457e8, 1.23457e8"), "{text}");
    assert!(text.chars().count() < 200, "{text}");
    let Err(err) = scenario.set("seed=-3") else {
        panic!("a negative seed was accepted");
    };
    assert!(err.to_string().ends_with("got -3"), "{err}");
    scenario.seed = u64::MAX;
    assert_eq!(
        scenario.validate().map_err(|e| e.to_string()),
        Err(
            "scenario custom: seed: expected ≤ 2^63 − 1 ≈ 9.22337e18 (a TOML integer), got 1.84467e19"
                .to_owned()
        )
    );
}

#[test]
fn identical_consecutive_markers_are_refused_naming_both() {
    for guidance in ["known_path", "vision"] {
        let mut scenario = builtin("flat");
        assert_eq!(scenario.set(&format!("task.guidance={guidance}")), Ok(()));
        let err = scenario.set("task.markers=[[0.5,0],[0.6,0.05],[0.6,0.0505],[0.7,0]]");
        assert_eq!(
            err,
            Err(ScenarioError::MarkersTooClose {
                origin: "--set".to_owned(),
                first: 1,
                second: 2,
                distance_mm: "0.5".to_owned(),
                requirement: "consecutive markers at least 1 mm apart (a segment of no length has no direction)".to_owned(),
            }),
            "{guidance}"
        );
        assert_eq!(scenario.task.markers, S_PATH.to_vec());
    }
}

#[test]
fn vision_refuses_markers_closer_than_two_diameters_in_either_order_of_set() {
    let a_b_a = "task.markers=[[0.6,0],[0.6,0.05],[0.6,0]]";
    // Markers first (refused with the default vision guidance), then with known_path.
    let mut scenario = builtin("flat");
    let Err(err) = scenario.set(a_b_a) else {
        panic!("A, B, A accepted with vision");
    };
    assert!(
        matches!(
            &err,
            ScenarioError::MarkersTooClose {
                first: 0,
                second: 2,
                ..
            }
        ),
        "{err:?}"
    );
    assert_eq!(
        err.to_string(),
        "--set: task.markers[0] and task.markers[2] are 0 mm apart: expected any two markers at least 16 mm (2 marker diameters) apart with task.guidance = \"vision\": one dark blob in the image cannot be two markers"
    );
    assert_eq!(scenario.set("task.guidance=known_path"), Ok(()));
    assert_eq!(scenario.set(a_b_a), Ok(()));
    // Guidance last: switching to vision is refused, and the scenario is unchanged.
    let before = scenario.clone();
    assert!(matches!(
        scenario.set("task.guidance=vision"),
        Err(ScenarioError::MarkersTooClose {
            first: 0,
            second: 2,
            ..
        })
    ));
    assert_eq!(scenario, before);

    let spaced = |gap_mm: f64| format!("task.markers=[[0.6,0],[0.6,{}],[0.7,0]]", gap_mm / 1e3);
    let mut vision = builtin("flat");
    assert!(matches!(
        vision.set(&spaced(15.9)),
        Err(ScenarioError::MarkersTooClose {
            first: 0,
            second: 1,
            ..
        })
    ));
    assert_eq!(vision.set(&spaced(16.1)), Ok(()));
    assert_eq!(vision.validate(), Ok(()));
}

#[test]
fn the_marker_count_is_bounded_and_tighter_with_vision() {
    let list = |n: usize| {
        let items: Vec<String> = (0..n)
            .map(|i| {
                format!(
                    "[{}, {}]",
                    0.45 + 0.3 * i as f64 / n as f64,
                    (i % 2) as f64 * 0.02
                )
            })
            .collect();
        format!("task.markers=[{}]", items.join(", "))
    };
    let mut scenario = builtin("flat");
    assert_eq!(scenario.set("task.guidance=known_path"), Ok(()));
    assert_eq!(scenario.set(&list(33)), Ok(()));
    assert!(matches!(
        scenario.set("task.guidance=vision"),
        Err(ScenarioError::Invalid { key, value, .. }) if key == "task.markers" && value == "33 marker(s)"
    ));
    assert!(matches!(
        scenario.set(&list(1001)),
        Err(ScenarioError::Invalid { key, .. }) if key == "task.markers"
    ));
}

#[test]
fn documented_text_of_a_builtin_validates_with_every_key() {
    let text = builtin("sloped").to_toml_string_documented();
    assert!(
        text.lines().filter(|l| l.contains("# ")).count() > 60,
        "{text}"
    );
    assert_eq!(Scenario::from_toml(&text, "x.toml"), Ok(builtin("sloped")));
}

#[test]
fn messages_stay_on_one_line_whatever_the_key_or_value() {
    let mut scenario = Scenario::default();
    let Err(err) = scenario.set("surf\nace.kind=plane") else {
        panic!("a key with a newline was accepted");
    };
    assert_eq!(
        err.to_string(),
        "--set: surf\\nace.kind: unknown key (did you mean `surface.kind`?)"
    );
    for assignment in ["surface.kind=\"a\nb\"", "x\u{7}=1", "no equals sign\n"] {
        let Err(err) = scenario.set(assignment) else {
            panic!("{assignment:?} was accepted");
        };
        assert!(!err.to_string().contains(['\n', '\u{7}']), "{err}");
    }
    let Err(err) = Scenario::from_toml("[surface]\n\"a\\nb\" = 1\n", "f.toml") else {
        panic!("a quoted key with a newline was accepted");
    };
    assert_eq!(err.to_string(), "f.toml: surface.a\\nb: unknown key");
    let long = "k".repeat(500);
    let Err(err) = scenario.set(&format!("{long}=1")) else {
        panic!("a long key was accepted");
    };
    assert!(err.to_string().chars().count() < 100, "{err}");
}
