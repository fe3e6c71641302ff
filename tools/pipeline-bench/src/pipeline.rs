//! One measured run of the real pipeline: writes the derived config, starts
//! `services/start.sh --sim --no-build` in a process group of its own (it gets SIGTERM if this
//! program dies: `PR_SET_PDEATHSIG`), waits the warm-up, runs `latency-probe --json` for the
//! window while sampling every process's CPU, reads the watchdog's journal, waits for start.sh
//! to stop and checks its exit code. A [`StartSh`] never outlives its scope: dropping it sends
//! SIGTERM and waits (SIGKILL to its group as a last resort).

use std::fs::File;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow, bail};
use glide_runtime::progress::Progress;
use serde::Serialize;

use crate::derive::{self, Changes};
use crate::journal::{self, JournalCounts};
use crate::probe::{self, ProbeFigures};
use crate::procstat::{self, CpuSampler, CpuUse};

/// Set by SIGINT / SIGTERM.
pub static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Routes SIGINT, SIGTERM and SIGHUP to [`STOP`].
pub fn install_signal_handlers() {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
        unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(sig, &action, std::ptr::null_mut());
        }
    }
}

fn interrupted() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// CLOCK_MONOTONIC, ns (the clock of the journals' `t_ns`).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn signal(pid: u32, sig: libc::c_int) {
    if let Ok(pid) = i32::try_from(pid)
        && pid > 0
    {
        // SAFETY: kill(2) on a process (or group, negative) we started.
        unsafe { libc::kill(pid, sig) };
    }
}

/// Where the repository and its binaries are.
#[derive(Debug, Clone)]
pub struct Env {
    /// The workspace root.
    pub root: PathBuf,
    /// `target/release`.
    pub bin_dir: PathBuf,
    /// The text of `config/workcell.toml`.
    pub base_config: String,
}

/// The binaries a run needs.
pub const BINARIES: [&str; 11] = [
    "glide-launch",
    "glide-watchdog",
    "glide-report",
    "glide-camera",
    "glide-detector",
    "glide-supervisor",
    "glide-control",
    "glide-device-io",
    "glide-ur-sim",
    "glide-wearable-sim",
    "latency-probe",
];

impl Env {
    /// Checks the repository layout and the release binaries.
    pub fn new(root: &Path) -> Result<Self> {
        let start = root.join("services/start.sh");
        if !start.is_file() {
            bail!(
                "{} is not the workspace root (no services/start.sh); run from /work/main or pass --root",
                root.display()
            );
        }
        let config = root.join("config/workcell.toml");
        let base_config = std::fs::read_to_string(&config)
            .with_context(|| format!("read {}", config.display()))?;
        let bin_dir = root.join("target/release");
        let missing: Vec<String> = BINARIES
            .iter()
            .filter(|b| !glide_runtime::process::is_executable(&bin_dir.join(b)))
            .map(|b| format!("target/release/{b}"))
            .collect();
        if !missing.is_empty() {
            bail!(
                "missing: {}; build them with `cargo build --release --workspace --bins` (in {})",
                missing.join(", "),
                root.display()
            );
        }
        Ok(Self {
            root: root.to_owned(),
            bin_dir,
            base_config,
        })
    }
}

/// What one run does.
#[derive(Debug, Clone, Serialize)]
pub struct RunSpec {
    /// A short name: `720p`, `720p-60hz`, ...
    pub label: String,
    /// Image width, px.
    pub width_px: u32,
    /// Image height, px.
    pub height_px: u32,
    /// Camera rate, Hz.
    pub fps_hz: f64,
    /// Scenario of the simulated workcell.
    pub scenario: String,
    /// Seconds from start.sh to the probe.
    pub warmup_s: f64,
    /// The probe's window, seconds.
    pub measure_s: f64,
    /// Busy processes competing for the cores for the whole run (0: none).
    pub load: u32,
    /// Play a pre-rendered video of the scenario instead of rendering live: this many seconds
    /// of it, played there and back (so the loop has no jump), looped.
    pub video_s: Option<f64>,
    /// The instance name (unique).
    pub instance: String,
    /// The folder of this run (derived config, start.sh output, the run folder `run/`).
    pub dir: PathBuf,
}

/// `n` busy shell loops on the normal scheduler, competing with the pipeline for the cores
/// while this lives (what else a workcell PC may run); they die with this program.
struct BusyLoad(Vec<std::process::Child>);

impl BusyLoad {
    fn start(n: u32) -> Result<Self> {
        let mut children = Vec::new();
        for _ in 0..n {
            let mut cmd = Command::new("sh");
            cmd.args(["-c", "while :; do :; done"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null());
            glide_runtime::process::die_with_parent(&mut cmd, libc::SIGKILL);
            children.push(cmd.spawn().context("start a busy process (sh)")?);
        }
        Ok(Self(children))
    }
}

impl Drop for BusyLoad {
    fn drop(&mut self) {
        for child in &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Counts from a stage's `summary` line in its log (whole run).
#[derive(Debug, Clone, Default, Serialize)]
pub struct StageSummary {
    /// The line as written.
    pub line: Option<String>,
    /// `frames=`.
    pub frames: Option<u64>,
    /// `dropped=`.
    pub dropped: Option<u64>,
    /// `rate_hz=` (camera).
    pub rate_hz: Option<f64>,
}

/// Everything one run measured.
#[derive(Debug, Clone, Serialize)]
pub struct RunResult {
    /// What was run.
    pub spec: RunSpec,
    /// The derived config.
    pub config: PathBuf,
    /// start.sh's run folder.
    pub run_dir: PathBuf,
    /// start.sh's `--duration`.
    pub start_sh_duration_s: f64,
    /// start.sh's exit code (None: killed by a signal).
    pub start_sh_exit_code: Option<i32>,
    /// The probe's window: CLOCK_MONOTONIC ns.
    pub window_start_ns: u64,
    /// End of the window.
    pub window_end_ns: u64,
    /// The watchdog had released the arm (FDCM lifted) before the window began.
    pub released_before_window: bool,
    /// The probe's figures.
    pub figures: ProbeFigures,
    /// CPU per process over the window, % of one core.
    pub cpu: Vec<CpuUse>,
    /// Sum of the pipeline's processes (stages, watchdog, simulators; not the probe).
    pub cpu_pipeline_total: Option<f64>,
    /// The watchdog's journal over the window.
    pub journal_window: JournalCounts,
    /// ... and over the whole run.
    pub journal_run: JournalCounts,
    /// The camera's summary line.
    pub camera_summary: StageSummary,
    /// The detector's summary line.
    pub detector_summary: StageSummary,
    /// Stages the watchdog had to kill at the stop (`killed_at_stop` of its summary line).
    pub stages_killed_at_stop: Option<u64>,
    /// The probe's report as it printed it.
    pub probe: latency_probe::ProbeReport,
}

/// start.sh running; stopped (SIGTERM, wait) when dropped.
struct StartSh {
    child: Child,
    log: PathBuf,
    status: Option<ExitStatus>,
}

impl StartSh {
    fn spawn(
        env: &Env,
        spec: &RunSpec,
        config: &Path,
        run_dir: &Path,
        duration_s: f64,
    ) -> Result<Self> {
        let log = spec.dir.join("start.sh.log");
        let out = File::create(&log).with_context(|| format!("create {}", log.display()))?;
        let err = out.try_clone().context("duplicate the log handle")?;
        // The launch every test and benchmark shares (glide_harness::start_sh_of).
        let mut cmd = glide_harness::start_sh_of(&env.root, &env.bin_dir, &spec.instance, run_dir);
        cmd.arg("--sim").arg("--config").arg(config);
        // A pre-rendered video has its scenario in its frames.
        if spec.video_s.is_none() {
            cmd.args(["--scenario", &spec.scenario]);
        }
        cmd.args(["--duration", &format!("{duration_s:.1}")])
            .current_dir(&env.root)
            .stdout(out)
            .stderr(err)
            .process_group(0);
        // start.sh then gets SIGTERM (its orderly stop) should this program die.
        glide_runtime::process::die_with_parent(&mut cmd, libc::SIGTERM);
        let child = cmd.spawn().context("start services/start.sh")?;
        Ok(Self {
            child,
            log,
            status: None,
        })
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    fn try_exit(&mut self) -> Option<ExitStatus> {
        if self.status.is_none() {
            self.status = self.child.try_wait().ok().flatten();
        }
        self.status
    }

    fn output(&self) -> String {
        std::fs::read_to_string(&self.log)
            .unwrap_or_else(|e| format!("(cannot read {}: {e})", self.log.display()))
    }

    /// Waits up to `timeout` for it to exit by itself.
    fn wait(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let until = Instant::now() + timeout;
        while Instant::now() < until && !interrupted() {
            if let Some(s) = self.try_exit() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        self.try_exit()
    }

    /// SIGTERM, then up to 60 s for the orderly stop (FDCM first, every stage, the report),
    /// then SIGKILL to its group.
    fn stop(&mut self) {
        if self.try_exit().is_some() {
            return;
        }
        signal(self.pid(), libc::SIGTERM);
        let until = Instant::now() + Duration::from_secs(60);
        while Instant::now() < until {
            if self.try_exit().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        eprintln!(
            "pipeline-bench: start.sh (pid {}) did not stop within 60 s of SIGTERM; killing its process group",
            self.pid()
        );
        signal(self.pid(), libc::SIGTERM);
        std::thread::sleep(Duration::from_secs(2));
        let pgid = -(self.pid() as i64);
        // SAFETY: kill(2) on the process group start.sh leads (it was started with its own).
        unsafe { libc::kill(pgid as i32, libc::SIGKILL) };
        self.status = self.child.wait().ok();
    }
}

impl Drop for StartSh {
    fn drop(&mut self) {
        self.stop();
    }
}

/// A child's output read on a thread of its own (a full pipe never blocks it).
fn read_all(mut r: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut s = String::new();
        let _ = r.read_to_string(&mut s);
        s
    })
}

/// The processes whose CPU is measured, in report order.
pub const PROCESSES: [&str; 10] = [
    "camera",
    "detector",
    "supervisor",
    "control",
    "device-io",
    "watchdog",
    "ur-sim",
    "wearable-sim",
    "latency-probe",
    "start.sh",
];

fn pid_from_file(path: &Path) -> Option<u32> {
    std::fs::read_to_string(path).ok()?.trim().parse().ok()
}

fn summary_of(log: &Path) -> StageSummary {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let Some(line) = text.lines().rfind(|l| l.contains(": summary ")) else {
        return StageSummary::default();
    };
    let field = |k: &str| {
        line.split_whitespace()
            .find_map(|w| w.strip_prefix(k).map(str::to_owned))
    };
    StageSummary {
        frames: field("frames=").and_then(|v| v.parse().ok()),
        dropped: field("dropped=").and_then(|v| v.parse().ok()),
        rate_hz: field("rate_hz=").and_then(|v| v.parse().ok()),
        line: Some(line.to_owned()),
    }
}

/// The intrinsics file for a size: `config/camera-sim-<h>p.yaml` when it is for that size,
/// otherwise one written into the run folder.
fn intrinsics_for(env: &Env, dir: &Path, w: u32, h: u32) -> Result<PathBuf> {
    let shipped = env.root.join(format!("config/camera-sim-{h}p.yaml"));
    if let Ok(text) = std::fs::read_to_string(&shipped)
        && derive::intrinsics_match(&text, w, h)
    {
        return Ok(shipped);
    }
    let own = dir.join(format!("camera-sim-{w}x{h}.yaml"));
    std::fs::write(&own, derive::intrinsics_yaml(w, h))
        .with_context(|| format!("write {}", own.display()))?;
    Ok(own)
}

/// Renders `video_s` seconds of the scenario with the derived (simulated) `config` into the run
/// folder's `video/`, followed by the same frames backwards (`--there-and-back`), so the looped
/// playback has no jump the tracker would flag. Returns the folder.
fn prerender(env: &Env, spec: &RunSpec, config: &Path, video_s: f64) -> Result<PathBuf> {
    let frames = ((video_s * spec.fps_hz).round() as u64).max(2);
    let dir = spec.dir.join("video");
    let out = Command::new(env.bin_dir.join("glide-camera"))
        .arg("--config")
        .arg(config)
        .args([
            "--scenario",
            &spec.scenario,
            "--frames",
            &frames.to_string(),
            "--there-and-back",
            "--render-frames",
        ])
        .arg(&dir)
        .stdin(Stdio::null())
        .output()
        .context("start target/release/glide-camera --render-frames")?;
    if !out.status.success() {
        bail!(
            "glide-camera --render-frames failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(dir)
}

/// start.sh's output and the last lines of the log of every stage that was restarted.
fn diagnostics(start: &StartSh, run_dir: &Path, counts: &JournalCounts) -> String {
    let mut out = format!("start.sh output:\n{}", start.output());
    for stage in counts.restarts_by_stage.keys() {
        let log = run_dir.join(format!("{stage}.log"));
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        out.push_str(&format!(
            "\nlast lines of {}:\n{}",
            log.display(),
            lines[lines.len().saturating_sub(8)..].join("\n")
        ));
    }
    out
}

/// Where a run reports how far it got: seconds of the benchmark's plan, of which this run's
/// begin at `first_s` and last `planned_s` (its warm-up, window and stop).
pub struct RunProgress<'a> {
    /// The benchmark's reporter.
    pub progress: &'a Progress,
    /// The plan's seconds before this run.
    pub first_s: u64,
    /// This run's seconds in the plan.
    pub planned_s: u64,
    /// Shown beside the count: which run this is.
    pub name: String,
}

impl RunProgress<'_> {
    /// The run is in `phase`.
    fn phase(&self, phase: &str) {
        self.progress.set_message(format!("{}: {phase}", self.name));
    }

    /// `elapsed` into the run; a run that overruns its plan stays just short of its end.
    fn at(&self, elapsed: Duration) {
        let into_run = elapsed.as_secs().min(self.planned_s.saturating_sub(1));
        self.progress.set_position(self.first_s + into_run);
    }
}

/// Runs one measurement; an error leaves no pipeline running.
pub fn run(env: &Env, spec: &RunSpec) -> Result<RunResult> {
    run_with_progress(
        env,
        spec,
        &RunProgress {
            progress: &Progress::hidden(),
            first_s: 0,
            planned_s: 0,
            name: String::new(),
        },
    )
}

/// As [`run`], reporting its progress to `progress`.
pub fn run_with_progress(env: &Env, spec: &RunSpec, progress: &RunProgress) -> Result<RunResult> {
    std::fs::create_dir_all(&spec.dir).with_context(|| format!("create {}", spec.dir.display()))?;
    let intrinsics_file = intrinsics_for(env, &spec.dir, spec.width_px, spec.height_px)?;
    let mut changes = Changes {
        width_px: spec.width_px,
        height_px: spec.height_px,
        fps_hz: spec.fps_hz,
        intrinsics_file,
        instance: spec.instance.clone(),
        video: None,
    };
    let config = spec.dir.join("workcell.toml");
    let write_config = |changes: &Changes| -> Result<()> {
        let text = derive::derive(&env.base_config, &env.root.join("config"), changes)?;
        std::fs::write(&config, text).with_context(|| format!("write {}", config.display()))
    };
    write_config(&changes)?;
    if let Some(video_s) = spec.video_s {
        progress.phase("rendering the video");
        changes.video = Some(prerender(env, spec, &config, video_s)?);
        write_config(&changes)?;
    }
    let run_dir = spec.dir.join("run");
    let duration_s = spec.warmup_s + spec.measure_s + 2.0;

    progress.progress.println(format!("pipeline-bench: {}: {}x{} at {} Hz, scenario {}, {}{} busy processes, {:.0} s warm-up + {:.0} s measured (folder {})", spec.label, spec.width_px, spec.height_px, spec.fps_hz, spec.scenario, spec.video_s.map(|s| format!("pre-rendered ({s:.0} s there and back), ")).unwrap_or_default(), spec.load, spec.warmup_s, spec.measure_s, spec.dir.display()));
    let _load = BusyLoad::start(spec.load)?;
    let mut start = StartSh::spawn(env, spec, &config, &run_dir, duration_s)?;
    let started = Instant::now();

    // Warm-up; start.sh must still be running at its end.
    progress.phase("warm-up");
    while started.elapsed().as_secs_f64() < spec.warmup_s {
        progress.at(started.elapsed());
        if interrupted() {
            bail!("interrupted");
        }
        if let Some(status) = start.try_exit() {
            bail!(
                "the pipeline did not start: start.sh exited ({status}) during the warm-up. Its output:\n{}",
                start.output()
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }

    // The window: the probe, and CPU samples every half second. A pipeline whose stages keep
    // restarting and that was never released did not come up.
    let journal_path = run_dir.join("watchdog.journal.jsonl");
    let window_start_ns = monotonic_ns();
    let so_far = journal::count(
        &std::fs::read_to_string(&journal_path).unwrap_or_default(),
        None,
        None,
    );
    let released_before_window = so_far
        .first_release_ns
        .is_some_and(|r| r <= window_start_ns);
    if !released_before_window && so_far.restarts > 0 {
        bail!(
            "the pipeline did not come up within the {:.0} s warm-up: {} stage restarts ({:?}), never released.\n{}",
            spec.warmup_s,
            so_far.restarts,
            so_far.restarts_by_stage,
            diagnostics(&start, &run_dir, &so_far)
        );
    }
    let mut probe = Command::new(env.bin_dir.join("latency-probe"))
        .args([
            "--instance",
            &spec.instance,
            "--duration",
            &format!("{}", spec.measure_s),
            "--json",
            "--wait-s",
            "10",
        ])
        .current_dir(&env.root)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .context("start target/release/latency-probe")?;
    let probe_out = read_all(
        probe
            .stdout
            .take()
            .ok_or_else(|| anyhow!("no probe stdout"))?,
    );
    let probe_err = read_all(
        probe
            .stderr
            .take()
            .ok_or_else(|| anyhow!("no probe stderr"))?,
    );
    let mut sampler = CpuSampler::default();
    let t0 = Instant::now();
    let pids = run_dir.join("pids");
    let start_pid = start.pid();
    let probe_pid = probe.id();
    let sample = |sampler: &mut CpuSampler| {
        let t = t0.elapsed().as_secs_f64();
        for (i, name) in PROCESSES.iter().enumerate() {
            let pid = match *name {
                "watchdog" => procstat::child_named(start_pid, "glide-watchdog"),
                "latency-probe" => Some(probe_pid),
                "start.sh" => Some(start_pid),
                stage => pid_from_file(&pids.join(format!("{stage}.pid"))),
            };
            sampler.sample(i, name, pid, t);
        }
    };
    sample(&mut sampler);
    progress.phase("measuring");
    let deadline = Instant::now() + Duration::from_secs_f64(spec.measure_s + 30.0);
    let probe_status = loop {
        progress.at(started.elapsed());
        if interrupted() || Instant::now() > deadline || start.try_exit().is_some() {
            signal(probe_pid, libc::SIGTERM);
            let _ = probe.wait();
            if interrupted() {
                bail!("interrupted");
            }
            if let Some(status) = start.try_exit() {
                bail!(
                    "start.sh exited ({status}) while the probe measured. Its output:\n{}",
                    start.output()
                );
            }
            bail!(
                "latency-probe did not finish within {:.0} s",
                spec.measure_s + 30.0
            );
        }
        std::thread::sleep(Duration::from_millis(500));
        sample(&mut sampler);
        if let Some(status) = probe.try_wait().context("wait for latency-probe")? {
            break status;
        }
    };
    let window_end_ns = monotonic_ns();
    let out = probe_out.join().unwrap_or_default();
    let err = probe_err.join().unwrap_or_default();
    if !probe_status.success() {
        bail!(
            "latency-probe failed ({probe_status}): {}\nstart.sh output so far:\n{}",
            err.trim(),
            start.output()
        );
    }
    let probe_report: latency_probe::ProbeReport =
        serde_json::from_str(out.trim()).with_context(|| {
            format!(
                "latency-probe printed no JSON object: {:?} (stderr: {})",
                out.trim(),
                err.trim()
            )
        })?;
    let figures = probe::figures(&probe_report);
    if figures.hand_messages == 0 {
        let so_far = journal::count(
            &std::fs::read_to_string(&journal_path).unwrap_or_default(),
            None,
            None,
        );
        bail!(
            "no hand observation in the {:.0} s window: frames do not reach the detector's output.\n{}",
            spec.measure_s,
            diagnostics(&start, &run_dir, &so_far)
        );
    }

    // start.sh stops by itself at its --duration.
    progress.phase("stopping");
    progress.at(started.elapsed());
    let left = (duration_s - started.elapsed().as_secs_f64()).max(0.0);
    let status = match start.wait(Duration::from_secs_f64(left + 60.0)) {
        Some(s) => s,
        None if interrupted() => bail!("interrupted"),
        None => {
            start.stop();
            bail!(
                "start.sh did not stop within 60 s after its --duration {duration_s:.1} s; stopped it. Its output:\n{}",
                start.output()
            )
        }
    };
    let journal_text = std::fs::read_to_string(&journal_path)
        .with_context(|| format!("read {}", journal_path.display()))?;
    let cpu = sampler.report(procstat::clock_ticks_per_s());
    let pipeline: Vec<f64> = cpu
        .iter()
        .filter(|c| !matches!(c.process.as_str(), "latency-probe" | "start.sh"))
        .filter_map(|c| c.percent_of_one_core)
        .collect();
    let result = RunResult {
        config,
        start_sh_duration_s: duration_s,
        start_sh_exit_code: status.code(),
        window_start_ns,
        window_end_ns,
        released_before_window,
        figures,
        cpu_pipeline_total: (!pipeline.is_empty())
            .then(|| (pipeline.iter().sum::<f64>() * 10.0).round() / 10.0),
        cpu,
        journal_window: journal::count(&journal_text, Some(window_start_ns), Some(window_end_ns)),
        journal_run: journal::count(&journal_text, None, None),
        camera_summary: summary_of(&run_dir.join("camera.log")),
        detector_summary: summary_of(&run_dir.join("detector.log")),
        stages_killed_at_stop: start
            .output()
            .lines()
            .filter_map(|l| {
                l.split_whitespace()
                    .find_map(|w| w.strip_prefix("killed_at_stop="))
            })
            .next_back()
            .and_then(|v| v.parse().ok()),
        probe: probe_report,
        run_dir,
        spec: spec.clone(),
    };
    if !status.success() {
        let output = start.output();
        let tail: Vec<&str> = output.lines().rev().take(15).collect();
        progress.progress.println(format!(
            "pipeline-bench: {}: start.sh exited with {status}; its last lines:\n{}",
            spec.label,
            tail.into_iter().rev().collect::<Vec<_>>().join("\n")
        ));
    }
    Ok(result)
}
