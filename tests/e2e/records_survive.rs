//! The run's records survive what kills them:
//! - a run recorded onto a small file system (a tmpfs this test mounts where it runs as root;
//!   skipped, said, where it cannot): the recorder stops before the disk fills, its file
//!   finished; the console says so at once; the pipeline runs its whole duration with no stage
//!   restarted and no FDCM the watchdog forced; the run's safety record (`journal.jsonl`,
//!   `summary.json`) is written whole; and the recording opens in Python's `mcap` reader;
//! - a recorder killed mid-run (SIGKILL): its unfinished file, recovered by
//!   `glide-record recover`, opens in Python's `mcap` reader with the messages up to its last
//!   whole chunk;
//! - a recording split into parts (`--record-split-s`): each part a finished file Python's
//!   `mcap` reader opens, none longer than the split, and together the whole run with no robot
//!   state lost between parts, read as one by our reader and by `glide-report --plots`.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use glide_harness::{
    ActionKind, Event, bin, config_with, parse_journal, serial, start_sh, unique_instance,
};
use ipc_types::fdcm_reason;

/// A tmpfs of `size` mounted at a fresh folder, unmounted when dropped.
struct Tmpfs {
    dir: tempfile::TempDir,
}

impl Tmpfs {
    /// None (said) where this process may not mount one: not root, or no mount permission.
    fn mount(size: &str) -> Option<Self> {
        let dir = tempfile::tempdir().expect("mount point");
        let out = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .output();
        match out {
            Ok(o) if o.status.success() => Some(Self { dir }),
            Ok(o) => {
                eprintln!(
                    "skipped: cannot mount a tmpfs here (run as root to test a full disk): {}",
                    String::from_utf8_lossy(&o.stderr).trim()
                );
                None
            }
            Err(e) => {
                eprintln!("skipped: no mount command ({e})");
                None
            }
        }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

/// The recording read by Python's `mcap` package: its message count and whether it has the
/// summary section (an indexed, finished file).
fn python_reads(file: &Path) -> (u64, bool) {
    let script = r#"
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    n = sum(1 for _ in reader.iter_messages())
print(n, summary is not None)
"#;
    let stdout = glide_harness::run_python(script, &[file.as_os_str()]);
    let text = String::from_utf8_lossy(&stdout);
    let mut words = text.split_whitespace();
    let n = words.next().and_then(|w| w.parse().ok()).expect("a count");
    (n, words.next() == Some("True"))
}

/// What start.sh left: its exit status, the console's lines each with the monotonic time it
/// arrived, the console as one text, and the host's stalls while it ran.
struct Ended {
    status: std::process::ExitStatus,
    console: Vec<(u64, String)>,
    text: String,
    host_stalls: Vec<glide_harness::Stall>,
}

/// Waits for start.sh `child` (stdout and stderr piped) to end, watching the host's stalls.
fn to_the_end(mut child: std::process::Child) -> Ended {
    let watch = glide_harness::StallWatch::start();
    let read = |pipe: Box<dyn std::io::Read + Send>| {
        std::thread::spawn(move || {
            BufReader::new(pipe)
                .lines()
                .map_while(Result::ok)
                .map(|l| (ipc_types::monotonic_now_ns(), l))
                .collect::<Vec<_>>()
        })
    };
    let out = read(Box::new(child.stdout.take().expect("stdout")));
    let err = read(Box::new(child.stderr.take().expect("stderr")));
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().expect("poll start.sh") {
            break s;
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "start.sh did not stop"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    let host_stalls = watch.finish();
    let mut console = out.join().expect("stdout");
    console.extend(err.join().expect("stderr"));
    let text: String = console.iter().map(|(_, l)| format!("{l}\n")).collect();
    Ended {
        status,
        console,
        text,
        host_stalls,
    }
}

/// The pipeline ran on from the arm's first motion to the watchdog's stop: no stage exited or
/// was killed, and nothing forced FDCM (the watchdog, a late pipeline). Returns when the arm
/// first moved and when the stop began; a run in which each override came with a stall of the
/// host itself ([`glide_harness::stall`]) says nothing about the pipeline and is to be run again.
fn assert_ran_on(
    journal: &[glide_harness::Entry],
    ended: &Ended,
) -> Result<(u64, u64), glide_harness::HostStalled> {
    let text = &ended.text;
    let moving_ns = journal
        .iter()
        .find(|e| {
            matches!(
                e.event,
                Event::RobotAction {
                    action: ActionKind::JointSpeed,
                    ..
                }
            )
        })
        .map(|e| e.t_ns)
        .unwrap_or_else(|| panic!("the arm never moved\n{text}"));
    // The stop begins with the watchdog's own override ("ShuttingDown").
    let stopping_ns = journal
        .iter()
        .find(|e| match &e.event {
            Event::Stopping { .. } => true,
            Event::OverrideRaised { cause, .. } => cause == "ShuttingDown",
            _ => false,
        })
        .map_or(u64::MAX, |e| e.t_ns);
    assert!(moving_ns < stopping_ns, "{text}");
    let window = |e: &&glide_harness::Entry| e.t_ns > moving_ns && e.t_ns < stopping_ns;
    let overrides: Vec<_> = journal
        .iter()
        .filter(window)
        .filter(|e| matches!(e.event, Event::OverrideRaised { .. }))
        .collect();
    if !overrides.is_empty()
        && overrides.iter().all(|e| {
            glide_harness::stall::explaining(&ended.host_stalls, e.t_ns, 500_000_000).is_some()
        })
    {
        return Err(glide_harness::HostStalled(format!(
            "the watchdog's overrides {overrides:?} came with the host's stalls {:?}",
            ended.host_stalls
        )));
    }
    for e in journal.iter().filter(window) {
        assert!(
            !matches!(
                e.event,
                Event::StageExited { .. }
                    | Event::StageKilled { .. }
                    | Event::OverrideRaised { .. }
            ),
            "{e:?}"
        );
        if let Event::RobotAction {
            action: ActionKind::Freedrive,
            reason,
        } = e.event
        {
            let forced =
                fdcm_reason::OVERRIDE | fdcm_reason::WATCHDOG_STALE | fdcm_reason::PIPELINE_LATE;
            assert!(reason & forced == 0, "{e:?}");
        }
    }
    Ok((moving_ns, stopping_ns))
}

#[test]
fn a_recording_on_a_small_disk_stops_before_it_fills_and_the_run_keeps_its_record() {
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        // 4 MB, 1.5 of them kept free: the recording (about 0.2 MB a second) reaches the floor
        // about 10 s into a 25 s run.
        let Some(disk) = Tmpfs::mount("4m") else {
            return Ok(());
        };
        let scratch = tempfile::tempdir().expect("config dir");
        let config = config_with(scratch.path(), &[("min_free_mb = 64", "min_free_mb = 1.5")]);
        let run_dir: PathBuf = disk.path().join("run");
        let instance = unique_instance("diskfull");
        let child = start_sh(&instance, &run_dir)
            .args([
                "--sim",
                "--scenario",
                "no-person",
                "--duration",
                "25",
                "--record",
            ])
            .arg("--config")
            .arg(&config)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start.sh");
        let ended = to_the_end(child);
        let (status, console, text) = (ended.status, &ended.console, &ended.text);
        assert_eq!(status.code(), Some(0), "start.sh\n{text}");

        // The recorder journalled its stop, and the console said it within a second.
        let record_journal = std::fs::read_to_string(run_dir.join(glide_record::RECORDER_JOURNAL))
            .unwrap_or_else(|e| panic!("the recorder's journal: {e}\n{text}"));
        let stopped = parse_journal(&record_journal)
            .into_iter()
            .find(|e| matches!(e.event, Event::RecordingStopped { .. }))
            .unwrap_or_else(|| panic!("no recording_stopped event\n{text}"));
        let Event::RecordingStopped { why, free_mb } = &stopped.event else {
            unreachable!()
        };
        assert!(why.contains("under [record] min_free_mb 1.5"), "{why}");
        assert!(free_mb.is_some_and(|f| f < 1.5 && f > 0.5), "{free_mb:?}");
        let (said_ns, said) = console
            .iter()
            .find(|(_, l)| l.starts_with("start.sh: the recording stopped: the disk has"))
            .unwrap_or_else(|| panic!("the console never said the recording stopped\n{text}"));
        let after_s = (*said_ns as f64 - stopped.t_ns as f64) * 1e-9;
        assert!(
            (0.0..1.0).contains(&after_s),
            "said {after_s:.2} s after the recorder stopped: {said}"
        );

        // The run's safety record, whole: the merged journal with the supervisor's modes and the
        // recorder's stop, and the summary; and glide-report reads it again.
        let journal = parse_journal(
            &std::fs::read_to_string(run_dir.join("journal.jsonl")).expect("journal.jsonl"),
        );
        assert!(
            journal
                .iter()
                .any(|e| e.stage == "supervisor" && matches!(e.event, Event::Mode { .. })),
            "no mode in journal.jsonl"
        );
        assert!(
            journal
                .iter()
                .any(|e| matches!(e.event, Event::RecordingStopped { .. })),
            "the recorder's stop is not in journal.jsonl"
        );
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary.json"),
        )
        .expect("summary.json is JSON");
        assert_eq!(summary["journal_lines_skipped"], 0, "{summary}");
        assert!(summary["fdcm_entries"].as_u64().is_some(), "{summary}");
        let report = Command::new(bin("glide-report"))
            .arg("--run-dir")
            .arg(&run_dir)
            .output()
            .expect("glide-report");
        assert!(
            report.status.success(),
            "glide-report: {}",
            String::from_utf8_lossy(&report.stderr)
        );

        // The pipeline ran on, and the recording stopped while it did.
        let (moving_ns, stopping_ns) = assert_ran_on(&journal, &ended)?;
        assert!(
            moving_ns < stopped.t_ns && stopped.t_ns < stopping_ns,
            "{text}"
        );
        assert!(
            journal
                .iter()
                .any(|e| e.t_ns > stopped.t_ns && matches!(e.event, Event::WaypointReached { .. })),
            "the task made no progress after the recording stopped\n{text}"
        );

        // The recording: finished, indexed, read by an independent reader.
        let (messages, indexed) = python_reads(&run_dir.join("run.mcap"));
        assert!(
            messages > 1000 && indexed,
            "{messages} messages, indexed {indexed}"
        );
        Ok(())
    })
}

/// The pid of the `glide-record` attached to `instance`, once it runs.
fn recorder_pid(instance: &str) -> Option<u32> {
    let out = Command::new("pgrep")
        .args(["-f", &format!("glide-record .*--instance {instance}( |$)")])
        .output()
        .ok()?;
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .next()
        .and_then(|l| l.trim().parse().ok())
}

#[test]
fn a_recording_whose_recorder_was_killed_is_recovered_up_to_its_last_whole_chunk() {
    let _serial = serial();
    let run = tempfile::tempdir().expect("run dir");
    let instance = unique_instance("reckill");
    let child = start_sh(&instance, run.path())
        .args([
            "--sim",
            "--scenario",
            "no-person",
            "--duration",
            "16",
            "--record",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start.sh");
    // Killed once it has written a few chunks (about 0.2 MB a second).
    let file = run.path().join("run.mcap");
    let started = Instant::now();
    let pid = loop {
        let written = std::fs::metadata(&file).map_or(0, |m| m.len());
        if written > 1_500_000
            && let Some(pid) = recorder_pid(&instance)
        {
            break pid;
        }
        assert!(
            started.elapsed() < Duration::from_secs(40),
            "the recorder never wrote 1.5 MB ({written} bytes)"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let killed = Command::new("kill")
        .args(["-KILL", &pid.to_string()])
        .status()
        .expect("kill");
    assert!(killed.success());
    let output = child.wait_with_output().expect("start.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    // The run itself went on; its recorder's failure is its exit code and said, with the cure.
    assert!(
        text.contains("is not finished; recover what it holds with:") && text.contains(" recover "),
        "{text}"
    );
    assert!(run.path().join("summary.json").exists(), "{text}");
    let bytes = std::fs::read(&file).expect("run.mcap");
    assert!(!glide_record::recover::is_finished(&bytes));

    let recovered = run.path().join("run-recovered.mcap");
    let out = Command::new(bin("glide-record"))
        .arg("recover")
        .arg(&file)
        .output()
        .expect("glide-record recover");
    let said = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{said}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        said.contains("recovered into") && said.contains("not whole"),
        "{said}"
    );
    let (messages, indexed) = python_reads(&recovered);
    // 1.5 MB of robot states, safety states and the view: thousands of messages.
    assert!(
        messages > 5000 && indexed,
        "{messages} messages, indexed {indexed}"
    );
    // Our replay reads it as a recording of this build's pipeline.
    glide_record::replay::Recording::read(&std::fs::read(&recovered).expect("recovered"))
        .expect("the recovered file is a recording of ours");
}

#[test]
fn a_recording_split_into_parts_is_complete_files_that_read_as_one() {
    let _serial = serial();
    let instance = unique_instance("recsplit");
    let run = glide_harness::run_scenario_with(
        "no-person",
        12,
        &instance,
        &["--record", "--record-split-s", "3", "--plots"],
        || {},
    );
    let whole = run.dir.path().join("run.mcap");
    assert!(!whole.exists(), "a split recording has no run.mcap");
    assert!(
        run.stdout
            .contains("run-001.mcap, ... (parts of at most 3 s;"),
        "{}",
        run.stdout
    );
    let files = glide_record::parts::recording_files(&whole);
    // About 11 s recorded in parts of 3 s.
    assert!(files.len() >= 3, "{files:?}");
    for (n, file) in files.iter().enumerate() {
        assert_eq!(file, &glide_record::parts::part_path(&whole, n as u32 + 1));
        let (messages, indexed) = python_reads(file);
        assert!(
            messages > 500 && indexed,
            "{}: {messages} messages, indexed {indexed}",
            file.display()
        );
        let part = glide_record::replay::Recording::read(&std::fs::read(file).expect("part"))
            .expect("a part opens alone");
        let first = part.messages.first().map_or(0, |m| m.log_time_ns);
        let last = part.messages.last().map_or(0, |m| m.log_time_ns);
        // A part closes at the first message 3 s after its first (the journal, added at the
        // end, is in the last part with its own times).
        assert!(
            last - first <= 3_100_000_000,
            "{}: {:.2} s",
            file.display(),
            (last - first) as f64 * 1e-9
        );
    }
    let (recording, read) = glide_record::replay::Recording::open(&whole).expect("as one");
    assert_eq!(read, files);
    let seqs: Vec<u64> = recording
        .messages
        .iter()
        .filter(|m| m.topic == glide_record::Topic::RobotState)
        .map(|m| {
            glide_record::format::decode::<ipc_types::RobotState>(m.topic, &m.bytes)
                .expect("a robot state")
                .stamp
                .seq
        })
        .collect();
    let gaps = glide_harness::sequence_gaps(&seqs);
    assert!(
        seqs.len() > 2000 && gaps.is_empty(),
        "{} robot states, gaps {gaps:?}",
        seqs.len()
    );
    assert!(
        recording.journal.iter().any(|e| e.stage == "supervisor"),
        "the run's journal, in the last part"
    );
    assert!(
        run.dir.path().join("plots/path.png").exists(),
        "glide-report --plots drew from the parts: {}",
        run.stdout
    );
}

#[test]
fn a_journal_and_logs_that_cannot_be_written_are_said_at_once_and_the_run_goes_on() {
    let _serial = serial();
    glide_harness::retry_on_host_stall(|| {
        // /dev/full answers every write with ENOSPC, as a full disk does: the supervisor's journal
        // and every stage's log written to it.
        if !Path::new("/dev/full").exists() {
            eprintln!("skipped: no /dev/full here");
            return Ok(());
        }
        let run = tempfile::tempdir().expect("run dir");
        let run_dir = run.path().to_owned();
        std::os::unix::fs::symlink("/dev/full", run_dir.join("supervisor.journal.jsonl"))
            .expect("symlink");
        for stage in ["camera", "detector", "supervisor", "control", "device-io"] {
            std::os::unix::fs::symlink("/dev/full", run_dir.join(format!("{stage}.log")))
                .expect("symlink");
        }
        let instance = unique_instance("journalfull");
        let child = start_sh(&instance, &run_dir)
            .args(["--sim", "--scenario", "occlusion", "--duration", "16"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start.sh");
        // Mid-run, the status view says it on the supervisor's line.
        std::thread::sleep(Duration::from_secs(9));
        let status = glide_harness::start_sh_status(&instance)
            .output()
            .expect("start.sh --status");
        let status = String::from_utf8_lossy(&status.stdout).into_owned();
        let ended = to_the_end(child);
        let (exit, console, text) = (ended.status, &ended.console, &ended.text);
        assert_eq!(exit.code(), Some(0), "start.sh\n{text}");
        let row = |stage: &str| {
            status
                .lines()
                .find(|l| l.starts_with(&format!("{stage} ")))
                .unwrap_or_else(|| panic!("no row for {stage}:\n{status}"))
                .to_owned()
        };
        assert!(row("supervisor").contains("FAILING: "), "{status}");
        assert!(row("control").ends_with("  ok"), "{status}");

        // The console said it within a second of the supervisor's first events (its start: the
        // pipeline's first second).
        let first_ns = console.iter().map(|(t, _)| *t).min().unwrap_or(0);
        let (said_ns, said) = console
            .iter()
            .find(|(_, l)| l.starts_with("start.sh: supervisor cannot write its journal ("))
            .unwrap_or_else(|| panic!("the console never said it\n{text}"));
        assert!(said.contains("writes failed"), "{said}");
        assert!(
            (said_ns - first_ns) as f64 * 1e-9 < 15.0,
            "said {:.1} s into the run",
            (said_ns - first_ns) as f64 * 1e-9
        );

        // The report names the journal it could not read and reports the run from the others.
        assert!(
            text.contains("supervisor.journal.jsonl: not a regular file")
                && text.contains("left out of the report"),
            "{text}"
        );
        let journal = parse_journal(
            &std::fs::read_to_string(run_dir.join("journal.jsonl")).expect("journal.jsonl"),
        );
        assert!(!journal.iter().any(|e| e.stage == "supervisor"), "{text}");
        let summary: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("summary.json")).expect("summary.json"),
        )
        .expect("summary.json is JSON");
        assert_eq!(
            summary["journals_unreadable"][0]["file"], "supervisor.journal.jsonl",
            "{summary}"
        );
        // No stage died of its log or its journal: the pipeline ran its whole duration.
        assert_ran_on(&journal, &ended)?;
        assert!(text.contains("watchdog: 0 stage restarts"), "{text}");
        Ok(())
    })
}
