//! The end-to-end harness: starts the real stage binaries as child processes under an
//! instance name of their own, reads what they publish over real iceoryx2 shared memory, and
//! stops them with SIGTERM the way an operator would.
//!
//! Tests that start processes take [`serial`] first: on a 2-core CI machine, pipelines run
//! one at a time so their timing does not depend on each other.

pub mod pipeline;
pub mod stall;

pub use stall::{HostStalled, Stall, StallWatch, retry_on_host_stall};

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

pub use glide_runtime::stage::Ipc;
use glide_runtime::stage::open_pubsub;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

static SERIAL: Mutex<()> = Mutex::new(());

/// Holds the one-pipeline-at-a-time lock (a failed test does not poison it for the rest).
pub fn serial() -> MutexGuard<'static, ()> {
    SERIAL
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The folder with the stage binaries: `GLIDE_BIN_DIR`, or the profile folder this test (or
/// tool) runs from.
pub fn bin_dir() -> PathBuf {
    if let Some(dir) = std::env::var_os("GLIDE_BIN_DIR") {
        return PathBuf::from(dir);
    }
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe.parent().expect("the executable's folder");
    // Tests run from target/<profile>/deps; tools built on this harness from target/<profile>.
    if dir.file_name().is_some_and(|n| n == "deps") {
        dir.parent().expect("target/<profile>").to_owned()
    } else {
        dir.to_owned()
    }
}

/// A stage or tool binary; panics with a hint when it was not built.
pub fn bin(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the workspace binaries first (tests/run.sh does)",
        path.display()
    );
    path
}

/// An instance name no other test or pipeline on this machine uses.
pub fn unique_instance(prefix: &str) -> String {
    static COUNTER: AtomicU32 = AtomicU32::new(0);
    let n = COUNTER.fetch_add(1, Ordering::SeqCst);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("{prefix}-{}-{n}-{}", std::process::id(), nanos % 100_000)
}

/// The shipped workcell configuration.
pub fn workcell_config() -> PathBuf {
    repo_root().join("config/workcell.toml")
}

/// Runs a binary to completion and returns its output.
pub fn run_to_end(program: &Path, args: &[&str]) -> Output {
    Command::new(program)
        .args(args)
        .current_dir(repo_root())
        .output()
        .expect("spawn")
}

/// A child process stopped with SIGTERM (then SIGKILL) when dropped.
pub struct Stage {
    /// Its name, for messages.
    pub name: String,
    child: Option<Child>,
}

impl Stage {
    /// Spawns `program args` in the repository root, output captured.
    pub fn spawn(name: &str, program: &Path, args: &[&str]) -> Self {
        let child = Command::new(program)
            .args(args)
            .current_dir(repo_root())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("spawn {}: {e}", program.display()));
        Self {
            name: name.to_owned(),
            child: Some(child),
        }
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// True while the process runs.
    pub fn is_running(&mut self) -> bool {
        matches!(self.child.as_mut().map(Child::try_wait), Some(Ok(None)))
    }

    /// Sends SIGTERM and waits up to `timeout` for the exit; SIGKILL after that. Returns the
    /// exit status and the captured output.
    pub fn stop(&mut self, timeout: Duration) -> (Option<ExitStatus>, String) {
        let Some(child) = self.child.take() else {
            return (None, String::new());
        };
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        wait_with_timeout(child, timeout)
    }

    /// Waits up to `timeout` for the process to exit by itself (SIGKILL after that).
    pub fn wait(&mut self, timeout: Duration) -> (Option<ExitStatus>, String) {
        let Some(child) = self.child.take() else {
            return (None, String::new());
        };
        wait_with_timeout(child, timeout)
    }
}

fn wait_with_timeout(mut child: Child, timeout: Duration) -> (Option<ExitStatus>, String) {
    let start = Instant::now();
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if start.elapsed() < timeout => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
        }
    };
    let output = child.wait_with_output().map(|o| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (status, output.unwrap_or_default())
}

impl Drop for Stage {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self.stop(Duration::from_secs(3));
        }
    }
}

/// A test's own iceoryx2 node, to read (and write) the pipeline's services.
pub struct Probe {
    /// The node.
    pub node: Node<Ipc>,
}

impl Probe {
    /// A node named after the test.
    pub fn new(name: &str) -> Self {
        glide_runtime::stage::quiet_iceoryx2_logs();
        let node_name = NodeName::new(name).expect("node name");
        let node = glide_runtime::stage::node_builder()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .expect("test node");
        Self { node }
    }

    /// A subscriber on the data service `name` with the pipeline's QoS.
    pub fn subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
        &self,
        name: &str,
    ) -> Subscriber<Ipc, T, ()> {
        open_pubsub::<T>(&self.node, name)
            .expect("open service")
            .subscriber_builder()
            .buffer_size(glide_runtime::stage::SUBSCRIBER_BUFFER)
            .create()
            .expect("subscriber")
    }
}

/// Takes every sample waiting on `subscriber`.
pub fn drain<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Subscriber<Ipc, T, ()>,
    into: &mut Vec<T>,
) {
    while let Ok(Some(sample)) = subscriber.receive() {
        into.push(*sample.payload());
    }
}

/// The `q`-quantile (0..1) of `values` (sorted in place).
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    glide_report::stats::nearest_rank(values, q).expect("no values")
}

/// The lines of a run's `journal.jsonl` as typed entries ([`Entry`]: a known event with its
/// fields); a line that is none fails the test.
pub fn parse_journal(text: &str) -> Vec<Entry> {
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| {
            Entry::parse(l)
                .unwrap_or_else(|e| panic!("a journal line that is no journal entry ({e}): {l}"))
        })
        .collect()
}

/// A journal entry's event, matched on its variant by the tests.
pub use glide_runtime::journal::{
    ActionKind, ControlCaseName, Entry, Event, StageSummary, StartDetails,
};

/// Asserts `event` is the name of a journal event (a test looking for a misspelt or renamed
/// event would otherwise find nothing and could pass).
pub fn known_event(event: &str) -> &str {
    assert!(
        glide_runtime::journal::Event::is_name(event),
        "`{event}` is not a journal event (glide_runtime::journal::Event)"
    );
    event
}

/// When a journal entry was written (its `t_ns`, monotonic ns).
pub fn t_ns(entry: &Entry) -> u64 {
    entry.t_ns
}

/// Whether `entry` is device-io's robot action `action`.
pub fn is_action(entry: &Entry, action: ActionKind) -> bool {
    matches!(entry.event, Event::RobotAction { action: a, .. } if a == action)
}

/// Writes a copy of the shipped workcell config with `replacements` (each `(from, to)` must
/// occur) into `dir`, its relative paths made absolute so it works from anywhere.
pub fn config_with(dir: &Path, replacements: &[(&str, &str)]) -> PathBuf {
    let config_dir = repo_root().join("config");
    let mut text = std::fs::read_to_string(workcell_config()).expect("read config/workcell.toml");
    for key in [
        "intrinsics_file",
        "scenarios_dir",
        "extrinsics_file",
        "path",
    ] {
        let prefix = format!("\n{key} = \"");
        if let Some(start) = text.find(&prefix) {
            let value_start = start + prefix.len();
            text.insert_str(value_start, &format!("{}/", config_dir.display()));
        }
    }
    for (from, to) in replacements {
        assert!(text.contains(from), "config/workcell.toml has no `{from}`");
        text = text.replacen(from, to, 1);
    }
    let path = dir.join("workcell.toml");
    std::fs::write(&path, text).expect("write test config");
    path
}

/// The project's Python (`target/py-venv`, made by `tools/install-deps.sh`, with the `mcap`
/// reader the suites check recordings with); a missing one fails the test, saying how to make it.
pub fn python() -> PathBuf {
    let python = repo_root().join("target/py-venv/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run tools/install-deps.sh (it installs the mcap reader)",
        python.display()
    );
    python
}

/// Runs `script` with the project's [`python`] and `args`; a failing script fails the test,
/// saying what it printed on stderr. Returns its standard output.
pub fn run_python(script: &str, args: &[&std::ffi::OsStr]) -> Vec<u8> {
    let out = Command::new(python())
        .args(["-c", script])
        .args(args)
        .output()
        .expect("python");
    assert!(
        out.status.success(),
        "Python's mcap reader: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out.stdout
}

/// Files iceoryx2 keeps in /dev/shm right now.
pub fn shm_files() -> Vec<String> {
    std::fs::read_dir("/dev/shm")
        .map(|entries| {
            entries
                .filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("iox2_"))
                .collect()
        })
        .unwrap_or_default()
}

/// Writes `count` 1280×720 frames of the hand marker (id 7 of DICT_4X4_50, 8 cm, the shipped
/// config's) drifting across the view at the wearable's 20°/40° inclination, rendered by the
/// simulated camera with webcam blur and noise, as PNG files into `folder` and as an MJPEG
/// video (`.avi`, OpenCV's FFMPEG writer) at `video`.
pub fn write_marker_frames(folder: &Path, video: &Path, count: usize) {
    use glide_sim_workcell::render::{MarkerInView, Renderer};
    use glide_sim_workcell::scenario::ImageEffects;
    use glide_vision::CameraIntrinsics;
    use glide_vision::markers::ArucoDictionary;
    use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
    use ipc_types::PixelFormat;
    use opencv::core::{CV_8UC3, Mat, Scalar, Size};
    use opencv::prelude::*;
    use opencv::{imgcodecs, videoio};

    let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
    let effects = ImageEffects {
        background_gray: 150,
        noise_sigma: 2.0,
        blur_sigma_px: 0.6,
        clutter_rectangles: 0,
    };
    let mut renderer =
        Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 9).expect("renderer");
    let fourcc = videoio::VideoWriter::fourcc('M', 'J', 'P', 'G').expect("fourcc");
    let mut writer = videoio::VideoWriter::new_with_backend(
        video.to_str().expect("utf-8"),
        videoio::CAP_FFMPEG,
        fourcc,
        30.0,
        Size::new(1280, 720),
        true,
    )
    .expect("video writer");
    assert!(
        writer.is_opened().expect("is_opened"),
        "OpenCV cannot write {}",
        video.display()
    );
    let mut frame =
        Mat::new_rows_cols_with_default(720, 1280, CV_8UC3, Scalar::all(0.0)).expect("frame");
    for i in 0..count {
        let t = i as f64 / count as f64;
        let pose = Pose::from_parts(
            nalgebra::Translation3::new(-0.25 + 0.5 * t, -0.1 + 0.15 * t, 1.1),
            marker_rotation_from_inclinations(0.349, 0.698, 0.3 * t),
        );
        renderer
            .render(
                &[MarkerInView {
                    id: 7,
                    side_m: 0.08,
                    marker_in_cam: pose,
                    occluded: false,
                }],
                &mut frame,
                PixelFormat::Bgr8,
            )
            .expect("render");
        imgcodecs::imwrite_def(folder.join(format!("frame_{i:03}.png")), &frame).expect("png");
        writer.write(&frame).expect("video frame");
    }
    writer.release().expect("close video");
}

/// A finished `services/start.sh --sim` run.
pub struct Run {
    /// Its instance name.
    pub instance: String,
    /// Its run folder (deleted with this value).
    pub dir: tempfile::TempDir,
    /// start.sh's stdout.
    pub stdout: String,
    /// `summary.json`.
    pub summary: serde_json::Value,
    /// `journal.jsonl`, in time order.
    pub journal: Vec<Entry>,
    /// The host's stalls while it ran ([`stall`]).
    pub host_stalls: Vec<Stall>,
}

impl Run {
    /// Journal entries of `stage` with `event`.
    pub fn events<'a>(
        &'a self,
        stage: &'a str,
        event: &'a str,
    ) -> impl Iterator<Item = &'a Entry> + 'a {
        let event = known_event(event);
        self.journal
            .iter()
            .filter(move |e| e.stage == stage && e.event.name() == event)
    }

    /// True when the supervisor's FDCM entry `entry` is the pipeline's answer to being late,
    /// and the truth agrees: held for [`fdcm_reason::PIPELINE_LATE`] alone, and a robot state
    /// the test read (`robot`) in the 0.2 s before it measured a capture → command latency above
    /// `max_reaction_s`. On a machine whose cores are taken away now and then (a loaded CI
    /// host, a hypervisor stealing a third of the CPU), the pipeline is sometimes late, and
    /// FDCM is then the right answer, not a failure of the scenario; any other reason is.
    pub fn fdcm_for_a_late_pipeline(
        &self,
        entry: &Entry,
        robot: &[ipc_types::RobotState],
        max_reaction_s: f64,
    ) -> bool {
        let late_only = entry.event.fdcm_reason() == Some(ipc_types::fdcm_reason::PIPELINE_LATE);
        let at = t_ns(entry);
        let measured_late = robot.iter().any(|r| {
            let (sent, captured) = (r.origin_command_sent_ns, r.stamp.origin_capture_ns);
            (at.saturating_sub(200_000_000)..=at).contains(&r.stamp.publish_ns)
                && captured > 0
                && sent >= captured
                && (sent - captured) as f64 * 1e-9 > max_reaction_s
        });
        late_only && measured_late
    }
}

/// The one way the tests and the benchmarks run a pipeline: `services/start.sh` of the tree at
/// `root` with the binaries of `bin_dir` (never rebuilt: `--no-build`), under `instance`, its
/// records in `run_dir`, no standard input. The caller adds the run's own arguments (`--sim`,
/// `--scenario`, `--duration`, ...), its output and how it waits.
pub fn start_sh_of(root: &Path, bin_dir: &Path, instance: &str, run_dir: &Path) -> Command {
    let mut command = Command::new(root.join("services/start.sh"));
    command
        .args(["--no-build", "--instance", instance])
        .arg("--run-dir")
        .arg(run_dir)
        .env("GLIDE_BIN_DIR", bin_dir)
        .stdin(Stdio::null());
    command
}

/// [`start_sh_of`] this tree and its binaries ([`repo_root`], [`bin_dir`]).
pub fn start_sh(instance: &str, run_dir: &Path) -> Command {
    start_sh_of(&repo_root(), &bin_dir(), instance, run_dir)
}

/// `services/start.sh --status` of `instance` (this tree's binaries).
pub fn start_sh_status(instance: &str) -> Command {
    let mut command = Command::new(repo_root().join("services/start.sh"));
    command
        .args(["--status", "--instance", instance])
        .env("GLIDE_BIN_DIR", bin_dir())
        .stdin(Stdio::null());
    command
}

/// The gaps in a publisher's sequence numbers as recorded: each (before, after) pair of
/// neighbours that are not consecutive.
pub fn sequence_gaps(seqs: &[u64]) -> Vec<(u64, u64)> {
    seqs.windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect()
}

/// Runs `services/start.sh --sim --scenario <scenario> --duration <seconds>` under `instance`
/// (from [`unique_instance`]), calling `poll()` every few milliseconds while it runs; asserts
/// that it exits 0 and returns its records.
pub fn run_scenario(scenario: &str, seconds: u64, instance: &str, poll: impl FnMut()) -> Run {
    run_scenario_with(scenario, seconds, instance, &[], poll)
}

/// [`run_scenario`] with more start.sh arguments (e.g. `--record`).
pub fn run_scenario_with(
    scenario: &str,
    seconds: u64,
    instance: &str,
    extra: &[&str],
    mut poll: impl FnMut(),
) -> Run {
    let instance = instance.to_owned();
    let dir = tempfile::tempdir().expect("run dir");
    let started = Instant::now();
    let watch = StallWatch::start();
    let mut child = start_sh(&instance, dir.path())
        .args([
            "--sim",
            "--scenario",
            scenario,
            "--duration",
            &seconds.to_string(),
        ])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start.sh");
    while child.try_wait().expect("poll start.sh").is_none() {
        poll();
        std::thread::sleep(Duration::from_millis(2));
        assert!(
            started.elapsed() < Duration::from_secs(seconds + 60),
            "start.sh did not stop after --duration"
        );
    }
    poll();
    let host_stalls = watch.finish();
    let output = child.wait_with_output().expect("start.sh output");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    assert_eq!(
        output.status.code(),
        Some(0),
        "start.sh exit code\nstdout:\n{stdout}\nstderr:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let read = |name: &str| {
        std::fs::read_to_string(dir.path().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    let summary = serde_json::from_str(&read("summary.json")).expect("summary.json is JSON");
    let journal = parse_journal(&read("journal.jsonl"));
    Run {
        instance,
        dir,
        stdout,
        summary,
        journal,
        host_stalls,
    }
}

/// The person's true axes from the simulated camera's ground truth, at the instant each holds
/// (its frame's capture plus `truth_after_capture_ns`), in time order (what
/// `glide_separation::truth` judges the robot against).
pub fn truth_samples(
    truth: &[ipc_types::GroundTruth],
) -> Vec<glide_separation::truth::TruthSample> {
    let mut samples: Vec<_> = truth
        .iter()
        .map(|g| glide_separation::truth::TruthSample {
            t_ns: g.stamp.origin_capture_ns + g.truth_after_capture_ns,
            axis: glide_separation::ForearmAxis {
                elbow_base_m: g.elbow_in_base_m.into(),
                wrist_base_m: g.wrist_in_base_m.into(),
                fingertips_base_m: g.fingertips_in_base_m.into(),
            },
        })
        .collect();
    samples.sort_by_key(|s| s.t_ns);
    samples
}
