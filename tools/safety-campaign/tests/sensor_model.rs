//! `glide-safety-campaign --sensor-model FILE` as a user runs it: the shipped webcam model
//! (`config/sensor-model-webcam.json`, fitted by `perception-bench webcam --sensor-model`)
//! runs lock-step paths judged by the truth, and a broken model file is refused by name.

use std::process::Command;

fn campaign() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glide-safety-campaign"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    c
}

#[test]
fn the_webcam_model_runs_paths_with_no_contact_and_says_what_it_assumed() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("campaign.json");
    let out = campaign()
        .args(["--paths", "40", "--baseline-runs", "4", "--threads", "1"])
        .args([
            "--sensor-model",
            "config/sensor-model-webcam.json",
            "--json",
        ])
        .arg(&json)
        .output()
        .expect("run the campaign");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("sensor model config/sensor-model-webcam.json"),
        "{stdout}"
    );
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("parse");
    let webcam = &doc["measurement_model"]["webcam"];
    assert!(
        webcam["camera_latency_s"]
            .as_f64()
            .is_some_and(|l| l > 0.03),
        "{webcam}"
    );
    assert_eq!(
        webcam["bands"].as_array().map(Vec::len),
        Some(3),
        "{webcam}"
    );
}

#[test]
fn a_broken_sensor_model_is_refused_naming_the_file_and_the_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let shipped = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/sensor-model-webcam.json"
    ))
    .expect("the shipped model");
    let mut doc: serde_json::Value = serde_json::from_str(&shipped).expect("parse");
    doc["model"]["bands"][2]["stay_lost"] = serde_json::json!(1.5);
    // Its intrinsics beside it, as the shipped model's are.
    doc["intrinsics_file"] = serde_json::json!(
        std::fs::canonicalize(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../config/camera-sim-720p-c930e.yaml"
        ))
        .expect("intrinsics")
    );
    let bad = dir.path().join("bad-model.json");
    std::fs::write(&bad, doc.to_string()).expect("write");
    let not_json = dir.path().join("not-json.json");
    std::fs::write(&not_json, "{ this is not json").expect("write");
    for (file, expected) in [
        (&bad, "bands[2].stay_lost 1.5"),
        (&not_json, "expected the JSON"),
    ] {
        let out = campaign()
            .args(["--paths", "1", "--sensor-model"])
            .arg(file)
            .output()
            .expect("run the campaign");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains(&file.display().to_string()) && stderr.contains(expected),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
}
