//! Bad input stops a command with a message naming the file, field or value and what was
//! expected, a non-zero exit code, and no panic.

use glide_harness::{bin, config_with, repo_root, run_to_end};

fn assert_refused(output: &std::process::Output, code: i32, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(code),
        "exit code; stderr:\n{stderr}"
    );
    assert!(!stderr.contains("panicked"), "panicked:\n{stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "stderr lacks `{needle}`:\n{stderr}"
        );
    }
}

#[test]
fn missing_config_file_is_named() {
    let out = run_to_end(
        &bin("glide-camera"),
        &["--config", "/no/such/workcell.toml"],
    );
    assert_refused(&out, 2, &["/no/such/workcell.toml"]);
    let out = run_to_end(
        &bin("glide-detector"),
        &["--config", "/no/such/workcell.toml"],
    );
    assert_refused(&out, 2, &["/no/such/workcell.toml"]);
}

#[test]
fn malformed_config_names_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(dir.path(), &[("side_m = 0.08", "side_m = 0.0")]);
    let out = run_to_end(
        &bin("glide-detector"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_refused(
        &out,
        2,
        &["markers.hand.side_m", "greater than 0", "workcell.toml"],
    );

    let config = config_with(
        dir.path(),
        &[(
            "dictionary = \"DICT_4X4_50\"",
            "dictionary = \"DICT_4X4_51\"",
        )],
    );
    let out = run_to_end(
        &bin("glide-camera"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_refused(&out, 2, &["DICT_4X4_51"]);

    let config = config_with(dir.path(), &[("fps_hz = 30.0", "fps_hz = 30.0\nfps = 5")]);
    let out = run_to_end(
        &bin("glide-camera"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_refused(&out, 2, &["fps"]);
}

#[test]
fn malformed_calibration_names_the_file_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let yaml = dir.path().join("camera.yaml");
    std::fs::write(&yaml, "%YAML:1.0\nimage_width: 1280\nimage_height: 720\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 730., 0., 640., 0., 730. ]\n").expect("write");
    let config = config_with(
        dir.path(),
        &[(
            "intrinsics_file = \"",
            &format!("intrinsics_file = \"{}\" #", yaml.display()),
        )],
    );
    let out = run_to_end(
        &bin("glide-calibrate"),
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--output",
            dir.path().join("x.toml").to_str().expect("utf-8"),
        ],
    );
    assert_refused(&out, 2, &["camera.yaml", "camera_matrix"]);
    assert!(
        !dir.path().join("x.toml").exists(),
        "nothing written on failure"
    );
}

#[test]
fn missing_extrinsics_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(
        dir.path(),
        &[(
            "extrinsics_file = \"",
            "extrinsics_file = \"/no/such/extrinsics.toml\" #",
        )],
    );
    let out = run_to_end(
        &bin("glide-detector"),
        &["--config", config.to_str().expect("utf-8")],
    );
    assert_refused(&out, 2, &["/no/such/extrinsics.toml"]);
}

#[test]
fn camera_index_that_does_not_exist() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(
        dir.path(),
        &[
            ("source = \"sim\"", "source = \"device\""),
            ("device = \"0\"", "device = \"57\""),
        ],
    );
    // Asked whether the config is good (as start.sh does before anything starts): refused.
    let out = run_to_end(
        &bin("glide-camera"),
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--instance",
            "bad-device",
            "--check-config",
        ],
    );
    assert_refused(&out, 2, &["camera device '57'", "camera.device.device"]);
    // Running, a webcam that cannot be opened has gone away: a failure (1), so the watchdog
    // restarts the camera until it is back; the message is the same.
    let out = run_to_end(
        &bin("glide-camera"),
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--instance",
            "bad-device",
        ],
    );
    assert_refused(&out, 1, &["camera device '57'", "camera.device.device"]);
}

#[test]
fn unreadable_video_for_the_file_source() {
    let dir = tempfile::tempdir().expect("tempdir");
    let video = dir.path().join("broken.mp4");
    std::fs::write(&video, b"not a video at all").expect("write");
    let config = config_with(
        dir.path(),
        &[
            ("source = \"sim\"", "source = \"file\""),
            ("path = \"", &format!("path = \"{}\" #", video.display())),
        ],
    );
    let out = run_to_end(
        &bin("glide-camera"),
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--instance",
            "bad-video",
            "--check-config",
        ],
    );
    assert_refused(&out, 2, &["broken.mp4"]);
}

#[test]
fn offline_tracking_refuses_bad_arguments() {
    let dir = tempfile::tempdir().expect("tempdir");
    let calibration = repo_root().join("config/camera-sim-720p.yaml");
    let calibration = calibration.to_str().expect("utf-8");
    let output = dir.path().join("poses.jsonl");
    let output = output.to_str().expect("utf-8");
    let images = dir.path().to_str().expect("utf-8");
    let track = |dict: &str, length: &str, input: &str, calib: &str| {
        run_to_end(
            &bin("glide-detector"),
            &[
                "track",
                "--input",
                input,
                "--calibration",
                calib,
                "--dictionary",
                dict,
                "--marker-length",
                length,
                "--output",
                output,
            ],
        )
    };
    assert_refused(
        &track("DICT_9X9_7", "0.08", images, calibration),
        2,
        &["DICT_9X9_7", "DICT_4X4_50"],
    );
    assert_refused(
        &track("DICT_4X4_50", "0", images, calibration),
        2,
        &["--marker-length", "greater than 0"],
    );
    assert_refused(
        &track("DICT_4X4_50", "0.08", "/no/such/video.mp4", calibration),
        2,
        &["/no/such/video.mp4"],
    );
    assert_refused(
        &track("DICT_4X4_50", "0.08", images, "/no/such/cam.yaml"),
        2,
        &["/no/such/cam.yaml"],
    );
    let junk = dir.path().join("junk.avi");
    std::fs::write(&junk, b"garbage").expect("write");
    assert_refused(
        &track(
            "DICT_4X4_50",
            "0.08",
            junk.to_str().expect("utf-8"),
            calibration,
        ),
        2,
        &["junk.avi"],
    );
}

#[test]
fn config_that_cannot_be_safe_is_refused_with_the_field_and_rule() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases: [(&str, &str, &[&str]); 7] = [
        (
            "d_act_m = 0.10",
            "d_act_m = 0.35",
            &["safety.d_act_m", "d_ACT < d_AT"],
        ),
        (
            "d_dct_m = 0.15",
            "d_dct_m = 0.10",
            &["safety.d_dct_m", "d_DCT > d_ACT"],
        ),
        (
            "tau_per_m = 5.0",
            "tau_per_m = 0.0",
            &["control.tau_per_m", "greater than 0"],
        ),
        (
            "k_pc1_m_s = 0.2",
            "k_pc1_m_s = -0.2",
            &["control.k_pc1_m_s", "greater than 0"],
        ),
        (
            "max_tcp_speed_m_s = 0.2",
            "max_tcp_speed_m_s = 3.5",
            &["control.max_tcp_speed_m_s", "3 m/s"],
        ),
        (
            "[0.75, 0.45, 0.25],",
            "[1.40, 0.45, 0.25],",
            &["control.waypoints_base_m[0]", "1.3 m"],
        ),
        // A tool given in millimetres.
        (
            "tcp_offset = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "tcp_offset = [0.0, 0.0, 150.0, 0.0, 0.0, 0.0]",
            &["robot.tcp_offset", "150", "within 0.6 m of the flange"],
        ),
    ];
    for (from, to, needles) in cases {
        let config = config_with(dir.path(), &[(from, to)]);
        for stage in ["glide-supervisor", "glide-control", "glide-device-io"] {
            let out = run_to_end(
                &bin(stage),
                &[
                    "--config",
                    config.to_str().expect("utf-8"),
                    "--instance",
                    "bad-safety",
                ],
            );
            assert_refused(&out, 2, needles);
        }
    }
}

#[test]
fn bodies_and_separation_monitoring_that_cannot_be_safe_are_refused_with_the_field_and_rule() {
    let dir = tempfile::tempdir().expect("tempdir");
    let cases: [(&str, &str, &[&str]); 7] = [
        (
            "forearm_radius_m = 0.06",
            "forearm_radius_m = -0.06",
            &["separation.arm.forearm_radius_m", "-0.06", "radius"],
        ),
        (
            "buffer_m = 0.02",
            "buffer_m = nan",
            &["separation.arm.buffer_m", "NaN"],
        ),
        // A forearm given in centimetres, or over a metre.
        (
            "forearm_length_m = 0.30",
            "forearm_length_m = 1.2",
            &["separation.person.forearm_length_m", "1.2", "0.1 to 0.5"],
        ),
        (
            "tracking_margin_m = 0.02",
            "tracking_margin_m = -0.01",
            &["separation.person.tracking_margin_m", "-0.01"],
        ),
        (
            "hand_speed_floor_m_s = 0.2",
            "hand_speed_floor_m_s = 3.5",
            &["separation.ssm.hand_speed_floor_m_s", "3.5", "from 0 to 3"],
        ),
        (
            "forearm_axis_marker = [-1.0, 0.0, 0.0]",
            "forearm_axis_marker = [-1.0, 1.0, 0.0]",
            &["separation.person.forearm_axis_marker", "unit vector"],
        ),
        // A d_ACT the stopping model cannot keep for a still hand at the arm's top speed: with
        // a 0.5 s reaction bound, 0.2 m/s already needs about 0.14 m.
        (
            "max_reaction_s = 0.15",
            "max_reaction_s = 0.5",
            &[
                "safety.d_act_m",
                "protective separation distance of a still hand",
                "max_reaction_s",
            ],
        ),
    ];
    for (from, to, needles) in cases {
        let config = config_with(dir.path(), &[(from, to)]);
        for stage in ["glide-supervisor", "glide-control", "glide-camera"] {
            let out = run_to_end(
                &bin(stage),
                &[
                    "--config",
                    config.to_str().expect("utf-8"),
                    "--instance",
                    "bad-separation",
                ],
            );
            assert_refused(&out, 2, needles);
        }
    }
}

/// start.sh refuses a config before it starts anything, naming the field (here the watchdog's
/// back-off, which it also restarts a dead watchdog with), and a bad option names the option;
/// exit code 2 for both, no simulator or stage started.
#[test]
fn start_sh_refuses_a_bad_config_or_option_before_anything_starts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(
        dir.path(),
        &[("backoff_max_s = 8.0", "backoff_max_s = 0.1")],
    );
    let config = config.to_str().expect("utf-8");
    let cases: [(&[&str], &[&str]); 4] = [
        (
            &["--sim", "--config", config],
            &["watchdog.backoff_max_s", "0.1"],
        ),
        (
            &["--sim", "--duration", "soon"],
            &["--duration 'soon'", "positive number of seconds"],
        ),
        (
            &["--sim", "--frames", "every:0", "--record"],
            &["--frames 'every:0'", "every:N"],
        ),
        (
            &[
                "--sim",
                "--record",
                "--frames",
                "all",
                "--live-port",
                "99999",
            ],
            &["--live-port '99999'", "1 to 65535"],
        ),
    ];
    for (i, (args, needles)) in cases.into_iter().enumerate() {
        let run_dir = dir.path().join(format!("run-{i}"));
        let out = glide_harness::start_sh(&glide_harness::unique_instance("bad-start"), &run_dir)
            .args(args)
            .output()
            .expect("start.sh");
        assert_refused(&out, 2, needles);
        assert!(
            !run_dir.join("ur-sim.log").exists() && !run_dir.join("camera.log").exists(),
            "{args:?} started something"
        );
    }
}

#[test]
fn a_recording_floor_split_size_or_run_folder_that_cannot_work_is_refused_before_anything_starts() {
    let dir = tempfile::tempdir().expect("tempdir");
    let bad = |floor: &str| {
        let sub = dir.path().join(format!("config-{floor}"));
        std::fs::create_dir_all(&sub).expect("config dir");
        config_with(
            &sub,
            &[("min_free_mb = 64", &format!("min_free_mb = {floor}"))],
        )
    };
    // start.sh --sim --record with the floor `floor`, its run folder `run-<floor>`.
    let record_with = |floor: &str| {
        glide_harness::start_sh(
            &glide_harness::unique_instance("bad-floor"),
            &dir.path().join(format!("run-{floor}")),
        )
        .args(["--sim", "--record", "--config"])
        .arg(bad(floor))
        .output()
        .expect("start.sh")
    };
    // A negative or zero floor: refused by the config's own check, recording or not.
    for floor in ["-5", "0"] {
        assert_refused(
            &record_with(floor),
            2,
            &["record.min_free_mb", floor, "MB of free disk space"],
        );
    }
    // A floor larger than the run folder's disk: no recording could ever start.
    assert_refused(
        &record_with("9000000"),
        2,
        &[
            "[record] min_free_mb = 9000000",
            "more than the whole file system",
        ],
    );
    let run_dir = dir.path().join("run-9000000");
    assert!(!run_dir.join("ur-sim.log").exists(), "it started something");
    // A split size larger than the run folder's disk, or one too small to hold a part.
    let split_with = |mb: &str| {
        glide_harness::start_sh(
            &glide_harness::unique_instance("bad-split"),
            &dir.path().join(format!("run-split-{mb}")),
        )
        .args(["--sim", "--record", "--record-split-mb", mb])
        .output()
        .expect("start.sh")
    };
    assert_refused(
        &split_with("9000000000"),
        2,
        &[
            "--record-split-mb 9000000000",
            "more than the whole file system",
        ],
    );
    assert_refused(
        &split_with("0"),
        2,
        &["--record-split-mb 0", "a size in MB of at least 4"],
    );
    assert!(
        !dir.path().join("run-split-9000000000/ur-sim.log").exists(),
        "it started something"
    );
    // A run folder that cannot be created (a file stands where its parent would be).
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").expect("write");
    let out = glide_harness::start_sh(
        &glide_harness::unique_instance("bad-dir"),
        &file.join("run"),
    )
    .args(["--sim"])
    .output()
    .expect("start.sh");
    assert_refused(&out, 2, &["cannot create run folder", "a-file/run"]);
}

#[test]
fn a_wearer_parameter_out_of_its_range_is_refused_with_its_field() {
    // The shipped experiment-3 wearer with one parameter made absurd: refused before the
    // camera opens anything, naming the scenario file, the field, the value and the rule.
    let shipped =
        std::fs::read_to_string(repo_root().join("config/scenarios/experiment-3-trial-3.toml"))
            .expect("the shipped scenario");
    let dir = tempfile::tempdir().expect("tempdir");
    for (from, to, field) in [
        (
            "attentiveness = 0.95",
            "attentiveness = 0.95\nreaction_mean_s = 5.0",
            "wearer.reaction_mean_s",
        ),
        (
            "peak_speed_m_s = [0.6, 1.0]",
            "peak_speed_m_s = [0.6, 4.0]",
            "wearer.peak_speed_m_s",
        ),
        (
            "attentiveness = 0.95",
            "attentiveness = nan",
            "wearer.attentiveness",
        ),
        (
            "keep_away_m = 0.30",
            "keep_away_m = -0.1",
            "wearer.keep_away_m",
        ),
    ] {
        assert!(shipped.contains(from), "the shipped scenario has `{from}`");
        let file = dir.path().join("bad-wearer.toml");
        std::fs::write(&file, shipped.replacen(from, to, 1)).expect("write");
        let out = run_to_end(
            &bin("glide-camera"),
            &[
                "--scenario",
                file.to_str().expect("utf-8"),
                "--check-config",
            ],
        );
        assert_refused(&out, 2, &["bad-wearer.toml", field]);
    }
}

#[test]
fn a_simulated_webcam_that_cannot_work_is_refused_with_its_field() {
    // `[camera.sim.webcam]` with an exposure longer than the frame period, and a lens whose
    // distortion folds the image: refused before the camera opens anything, exit 2.
    let dir = tempfile::tempdir().expect("tempdir");
    let shipped_k = repo_root().join("config/camera-sim-720p.yaml");
    let lens = std::fs::read_to_string(repo_root().join("config/camera-sim-720p-c930e.yaml"))
        .expect("the shipped webcam intrinsics");
    let (sound, folding) = ("[ 0.1, -0.1, 0., 0., 0. ]", "[ 0.1, -0.3, 0., 0., 0. ]");
    assert!(lens.contains(sound), "the webcam intrinsics have {sound}");
    let folded = dir.path().join("folded-lens.yaml");
    std::fs::write(&folded, lens.replacen(sound, folding, 1)).expect("write");
    let intrinsics = format!("intrinsics_file = \"{}\"", shipped_k.display());
    let webcam = "seed = 1\n[camera.sim.webcam]\n";
    // (the config's replacements, what the refusal must say)
    type Case<'a> = (Vec<(String, String)>, &'a [&'a str]);
    let cases: [Case; 2] = [
        (
            vec![("seed = 1\n".into(), format!("{webcam}exposure_s = 0.05\n"))],
            &["camera.sim.webcam.exposure_s", "0.05", "frame period"],
        ),
        (
            vec![
                ("seed = 1\n".into(), webcam.into()),
                (
                    intrinsics.clone(),
                    format!("intrinsics_file = \"{}\"", folded.display()),
                ),
            ],
            &[
                "folded-lens.yaml",
                "distortion_coefficients",
                "folds the image",
            ],
        ),
    ];
    for (replacements, needles) in cases {
        let pairs: Vec<(&str, &str)> = replacements
            .iter()
            .map(|(a, b)| (a.as_str(), b.as_str()))
            .collect();
        let config = config_with(dir.path(), &pairs);
        let out = run_to_end(
            &bin("glide-camera"),
            &[
                "--config",
                config.to_str().expect("utf-8"),
                "--check-config",
            ],
        );
        assert_refused(&out, 2, needles);
    }
}
