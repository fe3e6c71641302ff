//! The campaign binary as a user runs it: a short lock-step campaign passes with zero contacts
//! under motion and writes its JSON; bad arguments are refused with exit code 2.

use std::process::Command;

fn campaign() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glide-safety-campaign"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    c
}

#[test]
fn a_lockstep_campaign_has_no_contact_under_motion() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("campaign.json");
    let out = campaign()
        .args(["--paths", "120", "--seed", "7", "--json"])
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
    assert!(stdout.contains("| all | 0.2-1.6 | 120 | 0 |"), "{stdout}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let verdicts = doc["verdicts"].as_array().expect("verdicts");
    assert_eq!(verdicts.len(), 120);
    assert!(
        verdicts.iter().all(|v| v["contact_cycles"] == 0),
        "a contact under motion"
    );
    // The paths did come close: most reached within d_AT of the arm, some touched it (stopped).
    let close = verdicts
        .iter()
        .filter(|v| v["min_separation_m"].as_f64().is_some_and(|d| d < 0.3))
        .count();
    let touched = verdicts
        .iter()
        .filter(|v| v["min_separation_m"].as_f64().is_some_and(|d| d <= 0.0))
        .count();
    assert!(
        close > 100 && touched > 10,
        "{close} paths within d_AT, {touched} touching"
    );
    for kind in ["approach", "linger", "reach_over"] {
        assert!(verdicts.iter().any(|v| v["kind"] == kind), "no {kind} path");
    }
}

#[test]
fn bad_arguments_are_refused() {
    let out = campaign()
        .args(["--paths", "5", "--dropout", "2"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--dropout 2"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = campaign()
        .args(["--paths", "5", "--config", "/nonexistent/workcell.toml"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/workcell.toml"));
    let out = campaign()
        .args(["--paths", "5", "--real", "6"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
}
