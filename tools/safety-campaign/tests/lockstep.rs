//! The campaign binary as a user runs it: a short lock-step campaign passes with zero contacts
//! under motion and writes its JSON, with every path's task progress against the no-person
//! baseline; bad arguments are refused with exit code 2.

use std::process::Command;

fn campaign() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_glide-safety-campaign"));
    c.current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    c
}

/// The campaign's stdout, after asserting it exited 0.
fn succeeded(out: &std::process::Output) -> String {
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    stdout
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
    let stdout = succeeded(&out);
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
    // Every path's task progress, against the no-person baseline at the same time.
    assert!(
        stdout.contains("task progress vs no person p50 / p10"),
        "{stdout}"
    );
    assert!(
        stdout.contains("the person leaves the arm's way again (approach, reach_over):")
            && stdout.contains("the person lingers (linger):"),
        "{stdout}"
    );
    assert_progress_is_sane(verdicts, 1.6);
    let rows = doc["table"].as_array().expect("table");
    assert!(
        rows.iter()
            .all(|r| r["progress_ratio"].as_array().is_some_and(|q| q.len() == 2)),
        "{rows:?}"
    );
    let groups = doc["progress_summary"]
        .as_array()
        .expect("progress summary");
    assert_eq!(groups.len(), 4, "{groups:?}");
    // Beside every ratio, what an ideal stop-and-go arm kept beside the same person: at most the
    // whole task (it follows the reference's own path), and less where the person lingers.
    assert!(
        verdicts.iter().all(|v| v["ideal_stop_ratio"]
            .as_f64()
            .is_some_and(|r| (0.0..=1.0 + 1e-9).contains(&r))),
        "a path without its ideal stop-and-go ratio"
    );
    let lingers = groups[1]["ideal_stop_ratio"][0].as_f64();
    assert!(lingers.is_some_and(|r| r > 0.0 && r < 1.0), "{}", groups[1]);
    assert!(stdout.contains("(an ideal stop-and-go arm: "), "{stdout}");
    // One no-person run's ratio to the baseline (the mean of 32) spreads with its measurement
    // noise; their mean must be about 1. With nobody near, a lone lost frame is bridged
    // ([safety] marker_lost_grace_s), so lost frames cost the task little (under 5 %; with the
    // paper's rule, every lost frame FDCM, they cost about 30 %).
    let check = &doc["no_person_check"];
    assert_eq!(
        check["verdicts"].as_array().map(Vec::len),
        Some(32),
        "{check}"
    );
    let mean = check["progress_ratio_mean_p10_p50_p90"][0].as_f64();
    assert!(mean.is_some_and(|m| (m - 1.0).abs() < 0.1), "{check}");
    let cost = doc["baseline"]["lost_frames_cost"].as_f64();
    assert!(
        cost.is_some_and(|c| (-0.05..0.05).contains(&c)),
        "{}",
        doc["baseline"]
    );
}

/// Every verdict has its progress and baseline: the baseline moved the task on, the ratio is
/// the two's quotient and within [0, `max_ratio`], the waypoints are counted both ways.
fn assert_progress_is_sane(verdicts: &[serde_json::Value], max_ratio: f64) {
    for v in verdicts {
        let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        let (own, base, ratio) = (
            f("progress_m"),
            f("baseline_progress_m"),
            f("progress_ratio"),
        );
        assert!(own >= 0.0 && base > 0.0, "{v}");
        assert!((0.0..=max_ratio).contains(&ratio), "{v}");
        assert!((ratio - own / base).abs() < 1e-9, "{v}");
        assert!(f("progress_window_s") > 1.0, "{v}");
        assert!(v["waypoints_reached"].as_u64().is_some(), "{v}");
        // The mean over the baseline's runs: some had not reached the first waypoint yet.
        assert!(f("baseline_waypoints_reached") > 0.0, "{v}");
    }
}

#[test]
fn without_lost_frames_a_no_person_run_matches_its_baseline() {
    // With no frame lost the no-person runs differ only in position noise and latency, which
    // do not touch a hand parked out of reach: each check run's ratio is 1, read at its own
    // length from the baseline's timeline. The paths then lose only what the person costs.
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("campaign.json");
    let out = campaign()
        .args([
            "--paths",
            "24",
            "--seed",
            "7",
            "--dropout",
            "0",
            "--baseline-runs",
            "4",
            "--json",
        ])
        .arg(&json)
        .output()
        .expect("run the campaign");
    succeeded(&out);
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let checks = doc["no_person_check"]["verdicts"]
        .as_array()
        .expect("checks");
    assert_eq!(checks.len(), 4);
    for c in checks {
        let ratio = c["progress_ratio"].as_f64();
        assert!(ratio.is_some_and(|r| (r - 1.0).abs() < 0.01), "{c}");
    }
    assert!(
        doc["baseline"]["lost_frames_cost"]
            .as_f64()
            .is_some_and(|c| c.abs() < 0.01),
        "{}",
        doc["baseline"]
    );
    assert_progress_is_sane(doc["verdicts"].as_array().expect("verdicts"), 1.2);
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
    let out = campaign()
        .args(["--paths", "5", "--baseline-runs", "0"])
        .output()
        .expect("run");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--baseline-runs 0"));
}
