//! Recording and replay on the real processes: a simulated run recorded by `start.sh --record`
//! (`glide-record` attached read-only over iceoryx2), read back, and played by `glide-replay`
//! into a fresh instance where only the supervisor and control run, which then go through the
//! same modes as in the recorded run; and the figures `glide-report --plots` draws from it.

use std::process::{Command, Stdio};

use glide_harness::{
    ActionKind, Entry, Event, StartDetails, bin, is_action, parse_journal, run_scenario_with,
    serial, t_ns, unique_instance, workcell_config,
};
use glide_record::Topic;
use glide_record::replay::Recording;

/// Every channel of the MCAP file `file` as Python's `mcap` package reads it: topic → schema
/// name, message encoding, message count, first and last log time;
/// and every image on `/view/camera` written as `<n>.jpg` into `images`.
fn python_mcap_channels(
    file: &std::path::Path,
    images: &std::path::Path,
) -> std::collections::BTreeMap<String, serde_json::Value> {
    let script = r#"
import json, os, sys
from mcap.reader import make_reader

def varint(b, i):
    n = shift = 0
    while True:
        n |= (b[i] & 0x7F) << shift
        i += 1
        if b[i - 1] < 0x80:
            return n, i
        shift += 7

def jpeg(b):
    # foxglove.CompressedImage: field 2 (length-delimited) is the data.
    i = 0
    while i < len(b):
        key, i = varint(b, i)
        length, i = varint(b, i)
        if key == (2 << 3 | 2):
            return b[i:i + length]
        i += length
    return b""

channels = {}
with open(sys.argv[1], "rb") as f:
    for schema, channel, message in make_reader(f).iter_messages():
        if channel.topic == "/view/camera":
            n = channels.get(channel.topic, {"count": 0})["count"]
            open(os.path.join(sys.argv[2], "%04d.jpg" % n), "wb").write(jpeg(message.data))
        c = channels.setdefault(channel.topic, {"schema": schema.name if schema else "", "encoding": channel.message_encoding, "count": 0, "first_ns": message.log_time, "last_ns": 0})
        c["count"] += 1
        c["first_ns"] = min(c["first_ns"], message.log_time)
        c["last_ns"] = max(c["last_ns"], message.log_time)
print(json.dumps(channels))
"#;
    let stdout = glide_harness::run_python(script, &[file.as_os_str(), images.as_os_str()]);
    serde_json::from_slice(&stdout).expect("the script's JSON")
}

/// The supervisor's modes in `journal` that its inputs' content decided, consecutive repeats
/// folded, from events in `window`.
///
/// An FDCM mode (3 or 4) whose only cause is an input arriving late (the hand or the robot
/// state stale, the pipeline late; no person too close, no marker lost) says how the host
/// scheduled the processes at that moment, not what the data said: a stall of the recording
/// host leaves a gap the replay plays again, and a stall of the replaying host makes one of its
/// own. Those modes are left out on both sides, so what is compared is what the data decided.
fn modes(journal: &[Entry], window: std::ops::Range<u64>) -> Vec<u8> {
    use ipc_types::fdcm_reason::{
        HAND_STALE, HAND_TOO_CLOSE, MARKER_LOST, PIPELINE_LATE, ROBOT_STATE_STALE, SAFETY_STALE,
    };
    let supervisor: Vec<&Entry> = journal.iter().filter(|e| e.stage == "supervisor").collect();
    // The reason in force once every event of the mode's own step is read (the supervisor
    // journals a step's mode first, then its FDCM entry, exit or new reason).
    let reason_after = |i: usize| -> u32 {
        let mut reason = 0;
        for e in &supervisor[..i] {
            match e.event {
                Event::FdcmLeft { .. } => reason = 0,
                ref event => reason = event.fdcm_reason().unwrap_or(reason),
            }
        }
        for e in &supervisor[i + 1..] {
            match e.event {
                Event::Mode { .. } => break,
                Event::FdcmLeft { .. } => reason = 0,
                ref event => reason = event.fdcm_reason().unwrap_or(reason),
            }
        }
        reason
    };
    let late_only = |reason: u32| {
        reason & (HAND_STALE | ROBOT_STATE_STALE | SAFETY_STALE | PIPELINE_LATE) != 0
            && reason & (HAND_TOO_CLOSE | MARKER_LOST) == 0
    };
    let mut out: Vec<u8> = Vec::new();
    for (i, e) in supervisor.iter().enumerate() {
        if !window.contains(&e.t_ns) {
            continue;
        }
        if let Event::Mode { mode, .. } = e.event
            && !(matches!(mode, 3 | 4) && late_only(reason_after(i)))
            && out.last() != Some(&mode)
        {
            out.push(mode);
        }
    }
    out
}

#[test]
fn a_recorded_run_replays_into_supervisor_and_control_with_the_same_modes() {
    let _serial = serial();
    let instance = unique_instance("e2e-record");
    let run = run_scenario_with(
        "occlusion",
        12,
        &instance,
        &["--record", "--plots", "--frames", "every:5"],
        || {},
    );
    let file = run.dir.path().join("run.mcap");
    let bytes = std::fs::read(&file).expect("run.mcap written");
    let recording = Recording::read(&bytes).expect("a readable recording");

    // Every service's channel, with what the run published at its rate (no drops), and the
    // journal as log messages.
    let count = |t: Topic| recording.messages.iter().filter(|m| m.topic == t).count();
    let span_s = (recording.messages.last().expect("messages").log_time_ns - recording.start_ns())
        as f64
        * 1e-9;
    assert!(span_s > 8.0, "only {span_s:.1} s recorded");
    let robot_hz = count(Topic::RobotState) as f64 / span_s;
    assert!(
        robot_hz > 300.0,
        "robot states at {robot_hz:.0} Hz over {span_s:.1} s"
    );
    for t in Topic::all() {
        assert!(count(t) > 0, "nothing recorded on {}", t.name());
    }
    assert!(
        run.stdout.contains(", 0 lost;"),
        "the recorder lost messages: {}",
        run.stdout
    );
    assert_eq!(
        recording.journal.len(),
        run.journal.len(),
        "the journal in the recording"
    );
    assert_eq!(recording.metadata.get("instance"), Some(&instance));
    // Each journal line names its pipeline and its run (the run folder's name), as the recording does.
    let run_id = recording
        .metadata
        .get("run_id")
        .expect("the run id in the recording");
    assert_eq!(
        Some(run_id.as_str()),
        run.dir.path().file_name().and_then(|n| n.to_str())
    );
    for e in &run.journal {
        assert!(
            e.instance == instance
                && e.run_id.as_ref() == Some(run_id)
                && e.unix_ns > 1_600_000_000_000_000_000,
            "{e:?}"
        );
    }

    // The same file read by Python's mcap reader (not our code): every channel with its schema,
    // and the count our reader found on each.
    let images = tempfile::tempdir().expect("images dir");
    let channels = python_mcap_channels(&file, images.path());
    let config =
        glide_config::WorkcellConfig::load(&workcell_config()).expect("the shipped config");
    for t in Topic::all() {
        let c = channels.get(&t.name()).unwrap_or_else(|| {
            panic!(
                "{} not in the file as Python's mcap reads it: {channels:?}",
                t.name()
            )
        });
        assert_eq!(c["schema"], t.schema_name(), "{}", t.name());
        assert_eq!(
            c["count"].as_u64(),
            Some(count(t) as u64),
            "{}: the count our reader found",
            t.name()
        );
    }
    // Completeness, not this machine's speed: from the first robot state and ground-truth
    // message recorded to the last, every one their publishers sent is in the file (their
    // stamps' sequence numbers have no gap), whatever rate a loaded machine let the simulated
    // controller and the camera reach (their rates are benchmarks' business).
    let seqs = |t: Topic| -> Vec<u64> {
        recording
            .messages
            .iter()
            .filter(|m| m.topic == t)
            .map(|m| match t {
                Topic::RobotState => {
                    glide_record::format::decode::<ipc_types::RobotState>(t, &m.bytes)
                        .expect("a robot state")
                        .stamp
                        .seq
                }
                _ => {
                    glide_record::format::decode::<ipc_types::GroundTruth>(t, &m.bytes)
                        .expect("a ground-truth message")
                        .stamp
                        .seq
                }
            })
            .collect()
    };
    for t in [Topic::RobotState, Topic::GroundTruth] {
        let seqs = seqs(t);
        let gaps = glide_harness::sequence_gaps(&seqs);
        assert!(
            gaps.is_empty(),
            "{}: {} messages recorded, sequence gaps (before, after) {gaps:?}",
            t.name(),
            seqs.len()
        );
        assert_eq!(
            channels[&t.name()]["count"].as_u64(),
            Some(seqs.len() as u64),
            "{}: Python's reader and ours",
            t.name()
        );
    }
    // The recorder attaches once the watchdog is up, so the first observations of a run (the
    // camera and detector start at once) may come before it subscribed: from its first one
    // (within the first second) to the detector's last, every observation is in the file.
    let detector_published = run.summary["stages"]["detector"]["messages"]
        .as_u64()
        .expect("the detector's count in summary.json");
    let hand_seqs: Vec<u64> = recording
        .messages
        .iter()
        .filter(|m| m.topic == Topic::Hand)
        .map(|m| {
            glide_record::format::decode::<ipc_types::HandObservation>(Topic::Hand, &m.bytes)
                .expect("a hand observation")
                .stamp
                .seq
        })
        .collect();
    let first_seq = *hand_seqs.first().expect("hand observations recorded");
    assert!(
        first_seq <= config.camera.fps_hz as u64,
        "the recorder's first hand observation is the detector's {first_seq}th"
    );
    assert_eq!(
        hand_seqs.last().copied(),
        Some(detector_published),
        "the detector's last observation recorded"
    );
    assert_eq!(
        channels["/hand"]["count"].as_u64(),
        Some(detector_published - first_seq + 1),
        "hand observations recorded against published from the first recorded"
    );
    // Every fifth camera frame, as a JPEG with the detected marker outlined in green where the
    // detector saw it (the occlusion scenario hides it part of the time).
    // Chosen by the camera's sequence number (one ground-truth message per camera frame);
    // what the encoder could not take in time is dropped and counted, never silently lost.
    let frames = channels
        .get("/view/camera")
        .and_then(|c| c["count"].as_u64())
        .unwrap_or(0);
    let camera_frames = count(Topic::GroundTruth) as u64;
    let record_log =
        std::fs::read_to_string(run.dir.path().join("record.log")).expect("record.log");
    let line = record_log
        .lines()
        .find(|l| l.contains("camera frames recorded"))
        .unwrap_or_else(|| panic!("no frame count in record.log: {record_log}"));
    let numbers: Vec<u64> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    let (written, dropped) = (numbers[0], numbers[1]);
    assert_eq!(written, frames, "{line}");
    assert!(
        (written + dropped).abs_diff(camera_frames / 5) <= 2,
        "{line}; {camera_frames} camera frames"
    );
    assert!(
        written * 2 >= written + dropped,
        "the encoder kept up with fewer than half: {line}"
    );
    let mut outlined = 0;
    {
        use opencv::prelude::*;
        for entry in std::fs::read_dir(images.path()).expect("images") {
            let path = entry.expect("entry").path();
            let image = opencv::imgcodecs::imread(
                path.to_string_lossy().into_owned(),
                opencv::imgcodecs::IMREAD_COLOR,
            )
            .expect("imread");
            assert_eq!(
                (image.cols(), image.rows()),
                (
                    config.camera.width_px as i32,
                    config.camera.height_px as i32
                ),
                "{}",
                path.display()
            );
            let mut green = 0;
            for row in (0..image.rows()).step_by(2) {
                for col in (0..image.cols()).step_by(2) {
                    let p = image.at_2d::<opencv::core::Vec3b>(row, col).expect("pixel");
                    green += usize::from(p[1] > 180 && p[0] < 80 && p[2] < 80);
                }
            }
            outlined += usize::from(green > 20);
        }
    }
    assert!(
        outlined * 4 >= frames as usize,
        "the marker outlined in only {outlined} of {frames} frames"
    );

    for (topic, schema) in [
        ("/view/camera", "foxglove.CompressedImage"),
        ("/view/scene", "foxglove.SceneUpdate"),
        ("/view/tf", "foxglove.FrameTransforms"),
        ("/plot/safety", "glide.plot.safety"),
        ("/plot/hand", "glide.plot.hand"),
        ("/plot/latency", "glide.plot.latency"),
        ("/journal", "glide::JournalEvent"),
    ] {
        let c = channels
            .get(topic)
            .unwrap_or_else(|| panic!("no {topic}: {channels:?}"));
        assert_eq!(c["schema"], schema, "{topic}");
        assert!(c["count"].as_u64().is_some_and(|n| n > 10), "{topic}: {c}");
    }

    // The figures, drawn by start.sh --plots from the recording: each a PNG of its size with
    // the data drawn (the data series are blue, the tracked hand green; the axes, grid and
    // mode bands are not).
    use opencv::prelude::*;
    for (name, (width, height)) in glide_report::plots::FIGURES {
        let path = run.dir.path().join("plots").join(name);
        let image = opencv::imgcodecs::imread(
            path.to_string_lossy().into_owned(),
            opencv::imgcodecs::IMREAD_COLOR,
        )
        .expect("imread");
        assert_eq!(
            (image.cols(), image.rows()),
            (width as i32, height as i32),
            "{} (from start.sh: {})",
            path.display(),
            run.stdout
        );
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

    // Played back into supervisor and control alone, the robot states from the recording; then
    // again with the controller simulator behind device-io instead (--robot sim), the replayed
    // control's commands moving the simulated arm.
    let config = workcell_config();
    let stopped = recording
        .journal
        .iter()
        .find(|e| e.stage == "supervisor" && matches!(e.event, Event::StageStopped(_)))
        .map(t_ns)
        .expect("the recorded supervisor stopped");
    // From the pipeline being up (the supervisor's start-up FDCM released) to the recorded
    // supervisor stopping: before that, which input reached the supervisor first depends on
    // start-up timing and on what the recorder had subscribed to yet.
    // (From the mode in force at that release, so the window starts with it.)
    let up = |journal: &[Entry]| {
        let released = journal
            .iter()
            .find(|e| e.stage == "supervisor" && matches!(e.event, Event::FdcmLeft { .. }))
            .map(t_ns)
            .expect("the supervisor's start-up FDCM was released");
        journal
            .iter()
            .filter(|e| {
                e.stage == "supervisor"
                    && matches!(e.event, Event::Mode { .. })
                    && e.t_ns <= released
            })
            .map(t_ns)
            .max()
            .unwrap_or(released)
    };
    let recorded_modes = modes(&recording.journal, up(&recording.journal)..stopped);
    assert!(
        recorded_modes.len() >= 3,
        "too few modes to compare: {recorded_modes:?}"
    );
    assert!(
        recorded_modes.contains(&4),
        "the occlusion's Mode 4 is not among the modes compared: {recorded_modes:?}"
    );
    let story = |journal: &[Entry]| -> Vec<String> {
        journal
            .iter()
            .filter(|e| {
                e.stage == "supervisor"
                    && matches!(
                        e.event,
                        Event::Mode { .. }
                            | Event::FdcmEntered { .. }
                            | Event::FdcmLeft { .. }
                            | Event::FdcmReason { .. }
                            | Event::PipelineLate { .. }
                    )
            })
            .map(Entry::to_line)
            .collect()
    };
    for robot_sim in [false, true] {
        let dir = tempfile::tempdir().expect("dir");
        let replayed = replay_into_supervisor_and_control(&file, &config, dir.path(), robot_sim);
        let replayed_modes = modes(
            &replayed.supervisor_journal,
            up(&replayed.supervisor_journal)..replayed.clock.map(stopped).min(replayed.ended_ns),
        );
        println!(
            "record-replay (robot sim: {robot_sim}): {} messages over {span_s:.1} s; modes recorded {recorded_modes:?}, replayed {replayed_modes:?}",
            recording.messages.len()
        );
        assert_eq!(
            replayed_modes,
            recorded_modes,
            "the replay's modes (robot sim: {robot_sim})\nrecorded: {:#?}\nreplayed: {:#?}",
            story(&recording.journal),
            story(&replayed.supervisor_journal)
        );
        if robot_sim {
            // device-io drove the simulated arm for the replay, without a wearable of its own (the
            // recorded one was played), and moved it on the replayed control's commands.
            let journal = read_journal(&dir.path().join("sim/device-io.jsonl"));
            let started = journal
                .iter()
                .find(|e| matches!(e.event, Event::StageStarted(_)))
                .expect("device-io started");
            assert!(
                matches!(
                    started.event,
                    Event::StageStarted(StartDetails::DeviceIo {
                        wearable: false,
                        ..
                    })
                ),
                "{started:?}"
            );
            assert!(
                journal.iter().any(|e| is_action(e, ActionKind::JointSpeed)),
                "the simulated arm was never driven: {journal:#?}"
            );
            assert!(
                journal
                    .iter()
                    .any(|e| matches!(e.event, Event::StageStopped(_))),
                "device-io did not stop cleanly"
            );
            assert!(
                replayed
                    .stdout
                    .contains("robot states from the controller simulator"),
                "{}",
                replayed.stdout
            );
        }
    }
}

/// What a replay into supervisor and control left.
struct Replayed {
    supervisor_journal: Vec<Entry>,
    /// The replay's clock (recorded time → replay time), from its output.
    clock: glide_record::replay::Clock,
    ended_ns: u64,
    stdout: String,
}

fn read_journal(path: &std::path::Path) -> Vec<Entry> {
    parse_journal(
        &std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
}

/// Plays `file` into a fresh instance's supervisor and control (and, with `robot_sim`, the
/// controller simulator behind device-io that glide-replay starts), logs into `dir`.
fn replay_into_supervisor_and_control(
    file: &std::path::Path,
    config: &std::path::Path,
    dir: &std::path::Path,
    robot_sim: bool,
) -> Replayed {
    let replay_instance = unique_instance("e2e-replay");
    // At the real-time priorities they have in a pipeline (the watchdog's, from the config),
    // where the machine allows it, and the player at the simulators' (it stands in for the
    // controller and the detector): on a loaded machine, a late wake-up of any of them ages the
    // hand at the supervisor more than in the recorded run, and the stopping distance with it.
    let stages = glide_config::WorkcellConfig::load(config)
        .expect("the shipped config")
        .stages;
    let realtime = |priority: u32| -> Command {
        let allowed = priority > 0
            && Command::new("chrt")
                .args(["-f", &priority.to_string(), "true"])
                .status()
                .is_ok_and(|s| s.success());
        if allowed {
            let mut c = Command::new("chrt");
            c.args(["-f", &priority.to_string()]);
            c
        } else {
            Command::new("env")
        }
    };
    let launch = |name: &str| {
        let priority = u32::from(if name == "glide-supervisor" {
            stages.supervisor.realtime_priority
        } else {
            stages.control.realtime_priority
        });
        realtime(priority)
            .arg(bin(name))
            .args([
                "--config".as_ref(),
                config.as_os_str(),
                "--instance".as_ref(),
                replay_instance.as_ref(),
                "--journal".as_ref(),
                dir.join(format!("{name}.jsonl")).as_os_str(),
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("launch")
    };
    let mut supervisor = launch("glide-supervisor");
    let mut control = launch("glide-control");
    std::thread::sleep(std::time::Duration::from_millis(500));
    let began = ipc_types::monotonic_now_ns();
    let mut player = realtime(u32::from(
        glide_record::robot_sim::SIMULATOR_REALTIME_PRIORITY,
    ));
    player
        .arg(bin("glide-replay"))
        .arg(file)
        .args(["--instance", &replay_instance]);
    if robot_sim {
        player
            .args(["--robot", "sim"])
            .arg("--config")
            .arg(config)
            .arg("--log-dir")
            .arg(dir.join("sim"));
    }
    let replay = player.output().expect("glide-replay");
    let ended_ns = ipc_types::monotonic_now_ns();
    assert!(
        replay.status.success(),
        "glide-replay: {}{}",
        String::from_utf8_lossy(&replay.stdout),
        String::from_utf8_lossy(&replay.stderr)
    );
    for child in [&mut supervisor, &mut control] {
        // SAFETY: kill on our own child's pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        assert!(child.wait().expect("wait").success());
    }
    // Compared while the recorded supervisor ran: the recording goes on a little after it
    // stopped (device-io stops last), and those inputs are news to the replayed one.
    let stdout = String::from_utf8_lossy(&replay.stdout).into_owned();
    let clock_line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("glide-replay: clock: recorded "))
        .expect("the replay's clock line");
    let numbers: Vec<u64> = clock_line
        .split_whitespace()
        .filter_map(|w| w.parse().ok())
        .collect();
    let clock = glide_record::replay::Clock {
        from_ns: numbers[0],
        to_ns: numbers[1],
        speed: 1.0,
    };
    assert!(
        clock.to_ns >= began,
        "the replay's clock starts before the replay"
    );
    Replayed {
        supervisor_journal: read_journal(&dir.join("glide-supervisor.jsonl")),
        clock,
        ended_ns,
        stdout,
    }
}

#[test]
fn what_is_not_a_recording_is_refused_with_its_name() {
    let dir = tempfile::tempdir().expect("dir");
    let bad = dir.path().join("notes.mcap");
    std::fs::write(&bad, b"not an mcap file").expect("write");
    let out = Command::new(bin("glide-replay"))
        .arg(&bad)
        .args(["--instance", "e2e-replay-bad"])
        .output()
        .expect("glide-replay");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("notes.mcap") && err.contains("not a readable MCAP file"),
        "{err}"
    );
    let report = Command::new(bin("glide-report"))
        .args([
            "--run-dir".as_ref(),
            dir.path().as_os_str(),
            "--plots".as_ref(),
            "--recording".as_ref(),
            bad.as_os_str(),
        ])
        .output()
        .expect("glide-report");
    assert_eq!(report.status.code(), Some(2));
    let err = String::from_utf8_lossy(&report.stderr);
    assert!(
        err.contains("notes.mcap") && err.contains("not a readable MCAP file"),
        "{err}"
    );
    let missing = Command::new(bin("glide-replay"))
        .arg(dir.path().join("nosuch.mcap"))
        .args(["--instance", "e2e-replay-bad"])
        .output()
        .expect("glide-replay");
    assert_eq!(missing.status.code(), Some(2));
    // The simulated arm needs the workcell file it runs with.
    let no_config = Command::new(bin("glide-replay"))
        .arg(&bad)
        .args(["--instance", "e2e-replay-bad", "--robot", "sim"])
        .output()
        .expect("glide-replay");
    assert_eq!(no_config.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&no_config.stderr).contains("--robot sim needs --config"),
        "{}",
        String::from_utf8_lossy(&no_config.stderr)
    );
    let unknown = Command::new(bin("glide-replay"))
        .arg(&bad)
        .args(["--instance", "e2e-replay-bad", "--robot", "ur10"])
        .output()
        .expect("glide-replay");
    assert_eq!(unknown.status.code(), Some(2));
}

/// What a plain client saw of the live view.
#[derive(Debug, Default)]
struct LiveSeen {
    capabilities: Vec<String>,
    topics: Vec<String>,
    messages: std::collections::BTreeMap<String, usize>,
    publish_refused: Option<(u64, String)>,
}

/// Connects to the live view on `port` (retrying while the pipeline comes up), subscribes to
/// `wanted`, counts what arrives on each, then tries to publish and reads the answer.
fn watch_live(
    port: u16,
    wanted: &'static [&'static str],
    deadline: std::time::Instant,
) -> Result<LiveSeen, String> {
    use glide_record::live_client::{Event, LiveClient};
    let mut client =
        LiveClient::connect(port, deadline, |t| wanted.contains(&t) || t == "/journal")
            .map_err(|e| e.to_string())?;
    let mut seen = LiveSeen::default();
    let mut tried_to_publish = false;
    while std::time::Instant::now() < deadline {
        match client
            .next_event()
            .map_err(|e| format!("{e} (so far {seen:?})"))?
        {
            Some(Event::ServerInfo { capabilities, .. }) => seen.capabilities = capabilities,
            Some(Event::Advertised(topics)) => seen.topics.extend(topics),
            Some(Event::Message { topic, .. }) => *seen.messages.entry(topic).or_default() += 1,
            Some(Event::Status { level, message }) if tried_to_publish => {
                seen.publish_refused = Some((level, message))
            }
            Some(Event::Closed) => {
                return Err(format!(
                    "the server closed the connection (so far {seen:?})"
                ));
            }
            _ => {}
        }
        if seen.publish_refused.is_some() && seen.messages.contains_key("/journal") {
            return Ok(seen);
        }
        if !tried_to_publish
            && wanted
                .iter()
                .all(|t| seen.messages.get(*t).is_some_and(|n| *n >= 3))
        {
            // A client that wants to command the pipeline (the override): it must be refused.
            client
                .try_to_publish("/override")
                .map_err(|e| e.to_string())?;
            tried_to_publish = true;
        }
    }
    Ok(seen)
}

#[test]
fn the_live_view_serves_every_channel_to_foxglove_and_refuses_to_take_any() {
    let _serial = serial();
    let instance = unique_instance("e2e-live");
    // A free port: bound and released (the pipeline starts seconds later; nothing else of ours
    // takes ports in that range meanwhile).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    const WANTED: &[&str] = &["/safety", "/robot_state", "/plot/safety", "/view/scene"];
    let client = std::thread::spawn(move || {
        watch_live(
            port,
            WANTED,
            std::time::Instant::now() + std::time::Duration::from_secs(25),
        )
    });
    let run = run_scenario_with(
        "crossing",
        10,
        &instance,
        &["--live-port", &port.to_string()],
        || {},
    );
    let seen = client
        .join()
        .expect("client thread")
        .expect("the live view");
    assert!(
        run.stdout
            .contains(&format!("live view on ws://127.0.0.1:{port}")),
        "{}",
        run.stdout
    );
    assert!(
        !seen
            .capabilities
            .iter()
            .any(|c| c == "clientPublish" || c == "services" || c == "parameters"),
        "read-only: {:?}",
        seen.capabilities
    );
    for topic in Topic::all().iter().map(|t| t.name()).chain(
        [
            "/view/scene",
            "/view/tf",
            "/view/camera",
            "/plot/safety",
            "/plot/hand",
            "/plot/latency",
            "/journal",
        ]
        .map(String::from),
    ) {
        assert!(
            seen.topics.contains(&topic),
            "{topic} not advertised: {:?}",
            seen.topics
        );
    }
    assert!(
        seen.messages.contains_key("/journal"),
        "no journal event came live: {:?}",
        seen.messages
    );
    for topic in WANTED {
        assert!(
            seen.messages.get(*topic).is_some_and(|n| *n >= 3),
            "messages on {topic}: {:?}",
            seen.messages
        );
    }
    let (level, refusal) = seen
        .publish_refused
        .expect("an answer to the client's advertisement");
    assert!(
        level == 2 && refusal.contains("clientPublish"),
        "{level}: {refusal}"
    );
}

#[test]
fn a_live_port_in_use_is_refused_before_the_pipeline_starts() {
    let _serial = serial();
    let holder = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = holder.local_addr().expect("addr").port();
    let run_dir = tempfile::tempdir().expect("run dir");
    let out = glide_harness::start_sh(&unique_instance("e2e-live-busy"), run_dir.path())
        .args(["--sim", "--duration", "5", "--live-port", &port.to_string()])
        .output()
        .expect("start.sh");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("port {port}")) && err.contains("in use"),
        "{err}"
    );
    assert!(
        !String::from_utf8_lossy(&out.stdout).contains("config "),
        "the pipeline was started: {}",
        String::from_utf8_lossy(&out.stdout)
    );
}
