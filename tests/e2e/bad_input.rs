//! Bad input stops a command with a message naming the file, field or value and what was
//! expected, a non-zero exit code, and no panic.

use glide_e2e::{bin, config_with, repo_root, run_to_end};

fn assert_refused(output: &std::process::Output, code: i32, needles: &[&str]) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(code), "exit code; stderr:\n{stderr}");
    assert!(!stderr.contains("panicked"), "panicked:\n{stderr}");
    for needle in needles {
        assert!(stderr.contains(needle), "stderr lacks `{needle}`:\n{stderr}");
    }
}

#[test]
fn missing_config_file_is_named() {
    let out = run_to_end(&bin("glide-camera"), &["--config", "/no/such/workcell.toml"]);
    assert_refused(&out, 2, &["/no/such/workcell.toml"]);
    let out = run_to_end(&bin("glide-detector"), &["--config", "/no/such/workcell.toml"]);
    assert_refused(&out, 2, &["/no/such/workcell.toml"]);
}

#[test]
fn malformed_config_names_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(dir.path(), &[("side_m = 0.08", "side_m = 0.0")]);
    let out = run_to_end(&bin("glide-detector"), &["--config", config.to_str().expect("utf-8")]);
    assert_refused(&out, 2, &["markers.hand.side_m", "greater than 0", "workcell.toml"]);

    let config = config_with(dir.path(), &[("dictionary = \"DICT_4X4_50\"", "dictionary = \"DICT_4X4_51\"")]);
    let out = run_to_end(&bin("glide-camera"), &["--config", config.to_str().expect("utf-8")]);
    assert_refused(&out, 2, &["DICT_4X4_51"]);

    let config = config_with(dir.path(), &[("fps_hz = 30.0", "fps_hz = 30.0\nfps = 5")]);
    let out = run_to_end(&bin("glide-camera"), &["--config", config.to_str().expect("utf-8")]);
    assert_refused(&out, 2, &["fps"]);
}

#[test]
fn malformed_calibration_names_the_file_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let yaml = dir.path().join("camera.yaml");
    std::fs::write(&yaml, "%YAML:1.0\nimage_width: 1280\nimage_height: 720\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 730., 0., 640., 0., 730. ]\n").expect("write");
    let config = config_with(dir.path(), &[("intrinsics_file = \"", &format!("intrinsics_file = \"{}\" #", yaml.display()))]);
    let out = run_to_end(&bin("glide-calibrate"), &["--config", config.to_str().expect("utf-8"), "--output", dir.path().join("x.toml").to_str().expect("utf-8")]);
    assert_refused(&out, 2, &["camera.yaml", "camera_matrix"]);
    assert!(!dir.path().join("x.toml").exists(), "nothing written on failure");
}

#[test]
fn missing_extrinsics_is_named() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(dir.path(), &[("extrinsics_file = \"", "extrinsics_file = \"/no/such/extrinsics.toml\" #")]);
    let out = run_to_end(&bin("glide-detector"), &["--config", config.to_str().expect("utf-8")]);
    assert_refused(&out, 2, &["/no/such/extrinsics.toml"]);
}

#[test]
fn camera_index_that_does_not_exist() {
    let dir = tempfile::tempdir().expect("tempdir");
    let config = config_with(dir.path(), &[("source = \"sim\"", "source = \"device\""), ("device = \"0\"", "device = \"57\"")]);
    let out = run_to_end(&bin("glide-camera"), &["--config", config.to_str().expect("utf-8"), "--instance", "bad-device"]);
    assert_refused(&out, 2, &["camera device '57'", "camera.device.device"]);
}

#[test]
fn unreadable_video_for_the_file_source() {
    let dir = tempfile::tempdir().expect("tempdir");
    let video = dir.path().join("broken.mp4");
    std::fs::write(&video, b"not a video at all").expect("write");
    let config = config_with(dir.path(), &[("source = \"sim\"", "source = \"file\""), ("path = \"", &format!("path = \"{}\" #", video.display()))]);
    let out = run_to_end(&bin("glide-camera"), &["--config", config.to_str().expect("utf-8"), "--instance", "bad-video"]);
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
        run_to_end(&bin("glide-detector"), &["track", "--input", input, "--calibration", calib, "--dictionary", dict, "--marker-length", length, "--output", output])
    };
    assert_refused(&track("DICT_9X9_7", "0.08", images, calibration), 2, &["DICT_9X9_7", "DICT_4X4_50"]);
    assert_refused(&track("DICT_4X4_50", "0", images, calibration), 2, &["--marker-length", "greater than 0"]);
    assert_refused(&track("DICT_4X4_50", "0.08", "/no/such/video.mp4", calibration), 2, &["/no/such/video.mp4"]);
    assert_refused(&track("DICT_4X4_50", "0.08", images, "/no/such/cam.yaml"), 2, &["/no/such/cam.yaml"]);
    let junk = dir.path().join("junk.avi");
    std::fs::write(&junk, b"garbage").expect("write");
    assert_refused(&track("DICT_4X4_50", "0.08", junk.to_str().expect("utf-8"), calibration), 2, &["junk.avi"]);
}
