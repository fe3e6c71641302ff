//! Recording and replay on the real processes: a simulated run recorded by `start.sh --record`
//! (`glide-record` attached read-only over iceoryx2), read back, and played by `glide-replay`
//! into a fresh instance where only the supervisor and control run, which then go through the
//! same modes as in the recorded run; and the figures `glide-report --plots` draws from it.

use std::process::{Command, Stdio};

use glide_e2e::{bin, run_scenario_with, serial, t_ns, unique_instance, workcell_config};
use glide_record::Topic;
use glide_record::replay::Recording;

/// The supervisor's modes in `journal`, consecutive repeats folded, from events in `window`.
fn modes(journal: &[serde_json::Value], window: std::ops::Range<u64>) -> Vec<u64> {
    let mut out: Vec<u64> = Vec::new();
    for e in journal.iter().filter(|e| e["stage"] == "supervisor" && e["event"] == "mode" && window.contains(&t_ns(e))) {
        let m = e["mode"].as_u64().expect("mode");
        if out.last() != Some(&m) {
            out.push(m);
        }
    }
    out
}

#[test]
fn a_recorded_run_replays_into_supervisor_and_control_with_the_same_modes() {
    let _serial = serial();
    let instance = unique_instance("e2e-record");
    let run = run_scenario_with("occlusion", 12, &instance, &["--record", "--plots"], || {});
    let file = run.dir.path().join("run.mcap");
    let bytes = std::fs::read(&file).expect("run.mcap written");
    let recording = Recording::read(&bytes).expect("a readable recording");

    // Every service's channel, with what the run published at its rate (no drops), and the
    // journal as log messages.
    let count = |t: Topic| recording.messages.iter().filter(|m| m.topic == t).count();
    let span_s = (recording.messages.last().expect("messages").log_time_ns - recording.start_ns()) as f64 * 1e-9;
    assert!(span_s > 8.0, "only {span_s:.1} s recorded");
    let robot_hz = count(Topic::RobotState) as f64 / span_s;
    assert!(robot_hz > 300.0, "robot states at {robot_hz:.0} Hz over {span_s:.1} s");
    for t in Topic::all() {
        assert!(count(t) > 0, "nothing recorded on {}", t.name());
    }
    assert!(run.stdout.contains(", 0 lost;"), "the recorder lost messages: {}", run.stdout);
    assert_eq!(recording.journal.len(), run.journal.len(), "the journal in the recording");
    assert_eq!(recording.metadata.get("instance"), Some(&instance));
    // Each journal line names its pipeline and its run (the run folder's name), as the recording does.
    let run_id = recording.metadata.get("run_id").expect("the run id in the recording");
    assert_eq!(Some(run_id.as_str()), run.dir.path().file_name().and_then(|n| n.to_str()));
    for e in &run.journal {
        assert!(e["instance"] == instance.as_str() && e["run_id"] == run_id.as_str() && e["unix_ns"].as_u64().is_some_and(|t| t > 1_600_000_000_000_000_000), "{e}");
    }

    // The figures, drawn by start.sh --plots from the recording: each a PNG of its size with
    // the data drawn (the data series are blue, the tracked hand green; the axes, grid and
    // mode bands are not).
    use opencv::prelude::*;
    for (name, (width, height)) in glide_report::plots::FIGURES {
        let path = run.dir.path().join("plots").join(name);
        let image = opencv::imgcodecs::imread(&path.to_string_lossy().into_owned(), opencv::imgcodecs::IMREAD_COLOR).expect("imread");
        assert_eq!((image.cols(), image.rows()), (width as i32, height as i32), "{} (from start.sh: {})", path.display(), run.stdout);
        let count = |bgr: fn(u8, u8, u8) -> bool| {
            let mut n = 0;
            for row in 0..image.rows() {
                for col in 0..image.cols() {
                    let p = image.at_2d::<opencv::core::Vec3b>(row, col).expect("pixel");
                    n += usize::from(bgr(p[0], p[1], p[2]));
                }
            }
            n
        };
        let blue = count(|b, g, r| b > 200 && g < 130 && r < 130);
        assert!(blue > 300, "{name}: {blue} pixels of data drawn");
        if name == "path.png" {
            let green = count(|b, g, r| g > 120 && b < 60 && r < 60);
            assert!(green > 100, "{name}: {green} pixels of the hand's path");
        }
    }

    // Played back into supervisor and control alone.
    let replay_instance = unique_instance("e2e-replay");
    let dir = tempfile::tempdir().expect("dir");
    let config = workcell_config();
    let launch = |name: &str| {
        Command::new(bin(name))
            .args(["--config".as_ref(), config.as_os_str(), "--instance".as_ref(), replay_instance.as_ref(), "--journal".as_ref(), dir.path().join(format!("{name}.jsonl")).as_os_str()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("launch")
    };
    let mut supervisor = launch("glide-supervisor");
    let mut control = launch("glide-control");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let began = ipc_types::monotonic_now_ns();
    let replay = Command::new(bin("glide-replay")).arg(&file).args(["--instance", &replay_instance]).output().expect("glide-replay");
    let ended = ipc_types::monotonic_now_ns();
    assert!(replay.status.success(), "glide-replay: {}", String::from_utf8_lossy(&replay.stderr));
    for child in [&mut supervisor, &mut control] {
        // SAFETY: kill on our own child's pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        assert!(child.wait().expect("wait").success());
    }
    let replayed: Vec<serde_json::Value> = std::fs::read_to_string(dir.path().join("glide-supervisor.jsonl"))
        .expect("supervisor journal")
        .lines()
        .map(|l| serde_json::from_str(l).expect("json"))
        .collect();
    // Compared while the recorded supervisor ran: the recording goes on a little after it
    // stopped (device-io stops last), and those inputs are news to the replayed one.
    let stdout = String::from_utf8_lossy(&replay.stdout);
    let clock_line = stdout.lines().find_map(|l| l.strip_prefix("glide-replay: clock: recorded ")).expect("the replay's clock line");
    let numbers: Vec<u64> = clock_line.split_whitespace().filter_map(|w| w.parse().ok()).collect();
    let clock = glide_record::replay::Clock { from_ns: numbers[0], to_ns: numbers[1], speed: 1.0 };
    let stopped = recording.journal.iter().find(|e| e["stage"] == "supervisor" && e["event"] == "stage_stopped").map(t_ns).expect("the recorded supervisor stopped");
    let recorded_modes = modes(&recording.journal, 0..stopped);
    let replayed_modes = modes(&replayed, 0..clock.map(stopped).min(ended));
    assert!(clock.to_ns >= began, "the replay's clock starts before the replay");
    println!("record-replay: {} messages over {span_s:.1} s; modes recorded {recorded_modes:?}, replayed {replayed_modes:?}", recording.messages.len());
    assert!(recorded_modes.len() >= 3, "too few modes to compare: {recorded_modes:?}");
    assert_eq!(replayed_modes, recorded_modes, "the replay's modes");
}

#[test]
fn what_is_not_a_recording_is_refused_with_its_name() {
    let dir = tempfile::tempdir().expect("dir");
    let bad = dir.path().join("notes.mcap");
    std::fs::write(&bad, b"not an mcap file").expect("write");
    let out = Command::new(bin("glide-replay")).arg(&bad).args(["--instance", "e2e-replay-bad"]).output().expect("glide-replay");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("notes.mcap") && err.contains("not a readable MCAP file"), "{err}");
    let report = Command::new(bin("glide-report")).args(["--run-dir".as_ref(), dir.path().as_os_str(), "--plots".as_ref(), "--recording".as_ref(), bad.as_os_str()]).output().expect("glide-report");
    assert_eq!(report.status.code(), Some(2));
    let err = String::from_utf8_lossy(&report.stderr);
    assert!(err.contains("notes.mcap") && err.contains("not a readable MCAP file"), "{err}");
    let missing = Command::new(bin("glide-replay")).arg(dir.path().join("nosuch.mcap")).args(["--instance", "e2e-replay-bad"]).output().expect("glide-replay");
    assert_eq!(missing.status.code(), Some(2));
}
