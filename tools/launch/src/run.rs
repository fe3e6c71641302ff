//! One run of the pipeline, from the checked command line to the run's records: the simulated
//! hardware, the watchdog (restarted with the config's back-off if it dies: the stages run on
//! meanwhile, device-io holding the arm in FDCM), the recorder once the watchdog is up, the
//! stop on a signal or after `--duration`, the stages a dead watchdog left behind, and the
//! run's report and summary.

use glide_runtime::{say, say_err};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use std::time::{Duration, Instant};

use glide_config::WorkcellConfig;
use glide_runtime::journal::{Entry, Event, StartDetails};
use glide_runtime::process::{exe_of, is_alive, is_executable, signal};
use glide_runtime::{EXIT_BAD_INPUT, EXIT_RUNTIME, Fatal};
use glide_watchdog::params::WatchdogConfig;
use glide_watchdog::policy::ExitKind;
use ipc_types::StageId;

use crate::args::Launch;
use crate::console::{Console, intro};
use crate::simulators::Simulators;
use glide_runtime::process::{Output, Supervised, last_line_of};

/// A watchdog that ran this long is healthy: its next restart waits the initial back-off.
pub const WATCHDOG_HEALTHY: Duration = Duration::from_secs(10);

/// The recorder's SCHED_FIFO priority: below every stage of the safety chain, above the camera
/// and the detector (the recorder's queues hold 0.128 s; starved longer, it would lose
/// messages).
pub const RECORDER_REALTIME_PRIORITY: u8 = 10;

/// How often the launcher looks at its children, the clock and the signals.
const TICK: Duration = Duration::from_millis(50);

/// The back-off between restarts of a dead watchdog: the one the watchdog restarts its stages
/// with (`watchdog.backoff_initial_s`, doubling up to `watchdog.backoff_max_s`), back to the
/// initial one after a run of [`WATCHDOG_HEALTHY`].
#[derive(Debug, Clone, PartialEq)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    next: Duration,
}

impl Backoff {
    /// The config's back-off.
    pub fn of(watchdog: &WatchdogConfig) -> Self {
        let initial = Duration::from_secs_f64(watchdog.backoff_initial_s);
        Self {
            initial,
            max: Duration::from_secs_f64(watchdog.backoff_max_s),
            next: initial,
        }
    }

    /// The wait before restarting a watchdog that ran for `ran`.
    pub fn after(&mut self, ran: Duration) -> Duration {
        if ran > WATCHDOG_HEALTHY {
            self.next = self.initial;
        }
        let wait = self.next;
        self.next = (self.next * 2).min(self.max);
        wait
    }
}

/// How many watchdogs of the run say, in its journal `text`, that they started (the first: the
/// instance is then this run's, no other pipeline of it runs; a restarted one: it has adopted
/// the stages and handles its signals).
pub fn watchdog_starts(text: &str) -> usize {
    text.lines()
        .filter_map(|l| Entry::parse(l).ok())
        .filter(|e| matches!(e.event, Event::StageStarted(StartDetails::Watchdog { .. })))
        .count()
}

/// How long a restarted watchdog may take to say it started before `--duration`'s stop is
/// sent to it anyway.
const RESTART_UP_WITHIN: Duration = Duration::from_secs(10);

/// The run's local start time as a run folder name, `YYYYmmdd-HHMMSS`.
fn timestamp() -> String {
    // SAFETY: time(NULL) and localtime_r into a zeroed tm of ours.
    let tm = unsafe {
        let now = libc::time(std::ptr::null_mut());
        let mut tm: libc::tm = std::mem::zeroed();
        libc::localtime_r(&now, &mut tm);
        tm
    };
    format!(
        "{:04}{:02}{:02}-{:02}{:02}{:02}",
        tm.tm_year + 1900,
        tm.tm_mon + 1,
        tm.tm_mday,
        tm.tm_hour,
        tm.tm_min,
        tm.tm_sec
    )
}

/// How a child ended, in the watchdog's words for its stages' ends.
fn describe(status: Option<ExitStatus>) -> String {
    status.map_or_else(
        || "an unknown status".into(),
        |s| ExitKind::from(s).describe(),
    )
}

/// Where the run's binaries are and which of them it needs.
pub struct Binaries {
    /// The folder (canonical).
    pub dir: PathBuf,
}

impl Binaries {
    /// `name` in the folder, checked to be an executable file.
    pub fn get(&self, name: &str) -> Result<PathBuf, Fatal> {
        let path = self.dir.join(name);
        if is_executable(&path) {
            Ok(path)
        } else {
            Err(Fatal::runtime(format!(
                "{} is missing or not executable (build with cargo build --release)",
                path.display()
            )))
        }
    }
}

/// Runs the pipeline `launch` asks for, until `--duration` or a signal (`stop`); returns the
/// exit code (0: every stage stopped cleanly, 1: something failed, 2: a stage refused its
/// configuration).
pub fn run(
    launch: &Launch,
    root: &Path,
    bins: &Binaries,
    stop: Arc<AtomicBool>,
) -> Result<u8, Fatal> {
    let stopping = || stop.load(Ordering::SeqCst);
    let mut config = WorkcellConfig::load(&launch.config)?;
    config.apply_overrides(launch.instance.as_deref(), launch.scenario.as_deref())?;
    // The simulated hardware goes with the simulated workcell's frames: rendered live ("sim")
    // or played from a video of it ("file"); never with a real webcam.
    use glide_camera::params::SourceKind;
    if launch.sim && config.camera.source == SourceKind::Device {
        return Err(Fatal::bad_input(format!(
            "--sim needs a config whose camera.source is \"sim\" or \"file\" (a video of the simulated workcell); '{}' is not one",
            launch.config.display()
        )));
    }
    if let Some(port) = launch.live_port {
        // Said now, not after the pipeline is up: another live view (or anything) on the port.
        let address = std::net::SocketAddr::from(([127, 0, 0, 1], port));
        if std::net::TcpStream::connect_timeout(&address, Duration::from_secs(1)).is_ok() {
            return Err(Fatal::bad_input(format!(
                "--live: port {port} on 127.0.0.1 is in use (another live view?); choose one with --live-port"
            )));
        }
    }
    let watchdog = bins.get("glide-watchdog")?;
    let report = bins.get("glide-report")?;
    let recorder = if launch.recorder() {
        Some(bins.get("glide-record")?)
    } else {
        None
    };

    let run_dir = launch
        .run_dir
        .clone()
        .unwrap_or_else(|| root.join("runs").join(timestamp()));
    // Refused before anything starts: a run without its folder has nowhere for its record.
    std::fs::create_dir_all(&run_dir).map_err(|e| {
        Fatal::bad_input(format!(
            "cannot create run folder {}: {e}",
            run_dir.display()
        ))
    })?;
    if launch.record {
        // A floor the run folder's whole disk cannot keep free would never let it record.
        let space = glide_record::disk::disk_space(&run_dir)
            .map_err(|e| Fatal::bad_input(format!("run folder {}: {e}", run_dir.display())))?;
        if config.record.min_free_bytes() >= space.total_bytes {
            return Err(Fatal::bad_input(format!(
                "{}: [record] min_free_mb = {}: more than the whole file system of the run folder {} ({:.1} MB)",
                config.source_path.display(),
                config.record.min_free_mb,
                run_dir.display(),
                space.total_bytes as f64 / 1e6
            )));
        }
        launch
            .split
            .check_disk(crate::args::SPLIT_FLAGS.0, &run_dir, space.total_bytes)
            .map_err(|e| Fatal::bad_input(e.to_string()))?;
    }
    let run_dir = std::path::absolute(&run_dir)
        .map_err(|e| Fatal::runtime(format!("run folder {}: {e}", run_dir.display())))?;
    // Every journal line of the run names it (the run folder's name), and so does a recording.
    let run_id = run_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();

    let mut sims = Simulators::none(&run_dir);
    if launch.sim {
        // GLIDE_UR_SIM_ARGS: extra simulator arguments for tests (e.g. --stream-divisor 10, a
        // controller streaming at a tenth of its rate).
        let extra: Vec<String> = std::env::var("GLIDE_UR_SIM_ARGS")
            .unwrap_or_default()
            .split_whitespace()
            .map(str::to_owned)
            .collect();
        sims = match Simulators::start(&config, &bins.dir, &run_dir, &extra, &stopping) {
            Ok(s) => s,
            Err(_) if stopping() => {
                say_err!("start.sh: stopped by a signal before the pipeline started");
                return Ok(EXIT_RUNTIME);
            }
            Err(e) => {
                say_err!("start.sh: {e}");
                return Ok(EXIT_RUNTIME);
            }
        };
    }

    let journal = run_dir.join("watchdog.journal.jsonl");
    let mut watchdog_args: Vec<OsString> = vec![
        "--config".into(),
        launch.config.clone().into(),
        "--run-dir".into(),
        run_dir.clone().into(),
        "--bin-dir".into(),
        bins.dir.clone().into(),
        "--journal".into(),
        journal.clone().into(),
        "--exit-with-parent".into(),
    ];
    if let Some(i) = &launch.instance {
        watchdog_args.extend(["--instance".into(), i.into()]);
    }
    if let Some(s) = &launch.scenario {
        watchdog_args.extend(["--scenario".into(), s.into()]);
    }
    watchdog_args.extend(sims.watchdog_args.iter().cloned());

    let instance_note = launch
        .instance
        .as_ref()
        .map(|i| format!(", instance {i}"))
        .unwrap_or_default();
    let scenario_note = launch
        .scenario
        .as_ref()
        .map(|s| format!(", scenario {s}"))
        .unwrap_or_default();
    say!(
        "start.sh: config {}{instance_note}{scenario_note}; run folder {}",
        launch.config.display(),
        run_dir.display()
    );
    for line in intro(&run_dir, &config.instance, launch.live_port) {
        say!("{line}");
    }
    let started = Instant::now();
    // The status line, from now until the pipeline is down.
    let mut console = Console::start(&config.instance, &run_dir, started);
    let mut status = 0u8;
    let mut backoff = Backoff::of(&config.watchdog);
    // Watchdogs that said they started (the journal is appended to by each).
    let mut starts = 0;
    let mut recording: Option<Supervised> = None;
    let mut recorder_tried = false;
    let env = [("GLIDE_RUN_ID", run_id.as_str())];
    let mut watchdog_started_once = false;
    // `--duration` is over: the watchdog is asked to stop (and one that died meanwhile is
    // started again first, so it adopts the stages and stops them in order, FDCM first).
    let timed_out = || launch.duration.is_some_and(|d| started.elapsed() >= d);
    loop {
        if stopping() && !watchdog_started_once {
            // A signal while the simulators came up: no pipeline, no records to write.
            sims.stop();
            say_err!("start.sh: stopped by a signal before the pipeline started");
            return Ok(EXIT_RUNTIME);
        }
        if stopping() {
            // A signal while the watchdog was dead: the stages it left are stopped below.
            break;
        }
        watchdog_started_once = true;
        let mut wd = match Supervised::start(
            &watchdog,
            &watchdog_args,
            Output::Console(&run_dir.join("watchdog.log")),
            &env,
            0,
        ) {
            Ok(p) => p,
            Err(e) => {
                say_err!("start.sh: {e}");
                status = EXIT_RUNTIME;
                break;
            }
        };
        let wd_started = Instant::now();
        let mut asked_to_stop = false;
        let starts_before = starts;
        let mut this_up = false;
        let look = |starts: &mut usize, this_up: &mut bool| {
            if !*this_up {
                *starts =
                    std::fs::read_to_string(&journal).map_or(*starts, |t| watchdog_starts(&t));
                *this_up = *starts > starts_before;
            }
        };
        while wd.exited().is_none() {
            look(&mut starts, &mut this_up);
            let came_up = starts > 0;
            console.tick(came_up);
            if came_up
                && !recorder_tried
                && !asked_to_stop
                && let Some(recorder) = &recorder
            {
                recorder_tried = true;
                recording = start_recorder(recorder, launch, &run_dir, &run_id);
                if recording.is_none() {
                    status = EXIT_RUNTIME;
                }
            }
            // After `--duration`, a watchdog just restarted is let come up first (it then adopts the
            // stages and stops them in order; stopped before, the stages would be left to us).
            let may_stop_now =
                this_up || starts_before == 0 || wd_started.elapsed() > RESTART_UP_WITHIN;
            if (stopping() || (timed_out() && may_stop_now)) && !asked_to_stop {
                wd.signal(libc::SIGTERM);
                asked_to_stop = true;
            }
            std::thread::sleep(TICK);
        }
        let exit = wd.wait();
        // It may have come up within the last tick.
        look(&mut starts, &mut this_up);
        let came_up = starts > 0;
        let code = exit.and_then(|s| s.code());
        if asked_to_stop || stopping() {
            if code == Some(i32::from(EXIT_BAD_INPUT)) {
                say_err!(
                    "start.sh: a stage refused its configuration; the pipeline is down (see above)"
                );
                status = EXIT_BAD_INPUT;
            } else if code != Some(0) {
                say_err!(
                    "start.sh: the watchdog exited with {} while stopping; see {}",
                    describe(exit),
                    run_dir.join("watchdog.log").display()
                );
                status = EXIT_RUNTIME;
            }
            break;
        }
        if !came_up {
            // Bad config, a missing stage binary, or another pipeline of this instance: nothing
            // was started, so there is nothing to keep alive.
            say_err!(
                "start.sh: the watchdog could not start the pipeline (exit {}); see above",
                describe(exit)
            );
            // One that died while launching may have left a stage behind.
            stop_leftover_stages(&run_dir, &bins.dir);
            sims.stop();
            return Ok(if code == Some(i32::from(EXIT_BAD_INPUT)) {
                EXIT_BAD_INPUT
            } else {
                EXIT_RUNTIME
            });
        }
        if code == Some(i32::from(EXIT_BAD_INPUT)) {
            // A stage refused its configuration while running: the watchdog did not restart it,
            // brought the pipeline down with FDCM first and said why (above).
            say_err!(
                "start.sh: a stage refused its configuration; the pipeline is down (see above)"
            );
            status = EXIT_BAD_INPUT;
            break;
        }
        let wait = backoff.after(wd_started.elapsed());
        say_err!(
            "start.sh: the watchdog exited ({}); the stages run on with the robot in FDCM (device-io sees no override); restarting it in {} s",
            describe(exit),
            wait.as_secs_f64()
        );
        let until = Instant::now() + wait;
        while Instant::now() < until && !stopping() && !timed_out() {
            console.tick(true);
            std::thread::sleep(TICK);
        }
    }
    console.finish();

    if stop_leftover_stages(&run_dir, &bins.dir) {
        status = EXIT_RUNTIME;
    }
    sims.stop();

    // The run's records: journal.jsonl (every stage's events in time order) and summary.json.
    let report_args = |extra: &[&str]| {
        let mut args: Vec<OsString> = vec!["--run-dir".into(), run_dir.clone().into()];
        if let Some(b) = &launch.baseline {
            args.extend(["--baseline".into(), b.clone().into()]);
        }
        args.extend(extra.iter().map(OsString::from));
        args
    };
    if !run_tool(&report, &report_args(&[])) {
        status = EXIT_RUNTIME;
    }
    if let Some(mut rec) = recording {
        rec.signal(libc::SIGTERM);
        let ended = rec.wait();
        let log = run_dir.join("record.log");
        if ended.is_some_and(|s| s.success()) {
            say!(
                "start.sh: {}",
                last_line_of(&log, |l| l.starts_with("glide-record: ")
                    && (l.contains(" messages")
                        || l.contains(" served")
                        || l.contains("ended early")))
            );
            if launch.plots && !run_tool(&report, &report_args(&["--plots"])) {
                status = EXIT_RUNTIME;
            }
        } else {
            say_err!(
                "start.sh: the recorder failed ({}): {}",
                describe(ended),
                last_line_of(&log, |l| l.starts_with("glide-record"))
            );
            // A recorder killed in its work leaves its file (its last part) unfinished: say how
            // to open it.
            let files = glide_record::parts::recording_files(&run_dir.join("run.mcap"));
            let file = files.last().cloned().unwrap_or_default();
            if launch.record
                && std::fs::read(&file).is_ok_and(|b| !glide_record::recover::is_finished(&b))
            {
                say_err!(
                    "start.sh: {} is not finished; recover what it holds with: {} recover {}",
                    file.display(),
                    recorder
                        .as_ref()
                        .map_or("glide-record".into(), |r| r.display().to_string()),
                    file.display()
                );
            }
            status = EXIT_RUNTIME;
        }
    }
    say!(
        "start.sh: summary after {:.1} s (logs, journal.jsonl and summary.json in {})",
        started.elapsed().as_secs_f64(),
        run_dir.display()
    );
    // The camera's and the detector's last summaries and the restarts, from the journals' typed
    // events.
    if !run_tool(
        &report,
        &[
            "--run-dir".into(),
            run_dir.clone().into(),
            "--print-summary".into(),
        ],
    ) {
        status = EXIT_RUNTIME;
    }
    Ok(status)
}

/// Runs a tool to its end with our console; true when it succeeded.
fn run_tool(program: &Path, args: &[OsString]) -> bool {
    std::process::Command::new(program)
        .args(args)
        .stdin(std::process::Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The recorder, attached to the running instance (`None`, said, when it cannot start).
fn start_recorder(
    recorder: &Path,
    launch: &Launch,
    run_dir: &Path,
    run_id: &str,
) -> Option<Supervised> {
    let mut args: Vec<OsString> = vec!["--config".into(), launch.config.clone().into()];
    if let Some(i) = &launch.instance {
        args.extend(["--instance".into(), i.into()]);
    }
    if launch.record {
        args.extend([
            "--out".into(),
            run_dir.join("run.mcap").into(),
            "--journal".into(),
            run_dir.join("journal.jsonl").into(),
            "--events".into(),
            run_dir.join(glide_record::RECORDER_JOURNAL).into(),
        ]);
        if let Some(bytes) = launch.split.max_bytes {
            args.extend(["--split-mb".into(), (bytes as f64 / 1e6).to_string().into()]);
        }
        if let Some(ns) = launch.split.max_span_ns {
            args.extend(["--split-s".into(), (ns as f64 / 1e9).to_string().into()]);
        }
    }
    if let Some(port) = launch.live_port {
        args.extend([
            "--live-port".into(),
            port.to_string().into(),
            "--journal-dir".into(),
            run_dir.into(),
        ]);
    }
    args.extend([
        "--frames".into(),
        launch.frames.clone().into(),
        "--run-id".into(),
        run_id.into(),
    ]);
    let log = run_dir.join("record.log");
    // Refused SCHED_FIFO: the normal scheduler (the recorder says what it lost, if anything).
    match Supervised::start(
        recorder,
        &args,
        Output::Log(&log),
        &[],
        RECORDER_REALTIME_PRIORITY,
    ) {
        Ok(p) => {
            if launch.record {
                let whole = run_dir.join("run.mcap");
                let into = if launch.split.splits() {
                    format!(
                        "{}, ... (parts of at most {}; glide-replay and glide-report read them as {})",
                        glide_record::parts::part_path(&whole, 1).display(),
                        launch.split.limits(),
                        whole.display()
                    )
                } else {
                    whole.display().to_string()
                };
                say!("start.sh: recording into {into} (log {})", log.display());
            }
            if let Some(port) = launch.live_port {
                say!(
                    "start.sh: live view on ws://127.0.0.1:{port} (open it in Foxglove; log {})",
                    log.display()
                );
            }
            Some(p)
        }
        Err(e) => {
            say_err!("start.sh: the recorder: {e}");
            None
        }
    }
}

/// Stops every stage a dead watchdog left running (its pid file names it, and it runs one of
/// the run's binaries); true when there was one.
fn stop_leftover_stages(run_dir: &Path, bin_dir: &Path) -> bool {
    let mut found = false;
    // Control first (no more commands), device-io last (it holds the arm in FDCM to the end).
    for stage in [
        StageId::Control,
        StageId::Camera,
        StageId::Detector,
        StageId::Supervisor,
        StageId::DeviceIo,
    ] {
        let pid_file = run_dir.join("pids").join(format!("{stage}.pid"));
        let Ok(text) = std::fs::read_to_string(&pid_file) else {
            continue;
        };
        if let Ok(pid) = text.trim().parse::<u32>()
            && is_alive(pid)
            && exe_of(pid).is_some_and(|exe| exe.starts_with(bin_dir))
        {
            say_err!("start.sh: {stage} (pid {pid}) still runs after the watchdog; stopping it");
            signal(pid, libc::SIGCONT);
            signal(pid, libc::SIGTERM);
            let until = Instant::now() + Duration::from_secs(5);
            while is_alive(pid) && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(100));
            }
            if is_alive(pid) {
                signal(pid, libc::SIGKILL);
            }
            found = true;
        }
        let _ = std::fs::remove_file(&pid_file);
    }
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_watchdogs_backoff_is_the_configs_doubling_and_reset_by_a_healthy_run() {
        let shipped = WorkcellConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/workcell.toml"),
        )
        .expect("shipped config");
        let w = WatchdogConfig {
            backoff_initial_s: 0.5,
            backoff_max_s: 1.5,
            ..shipped.watchdog.clone()
        };
        let mut b = Backoff::of(&w);
        let short = Duration::from_secs(1);
        let waits: Vec<f64> = (0..4).map(|_| b.after(short).as_secs_f64()).collect();
        assert_eq!(waits, [0.5, 1.0, 1.5, 1.5]);
        assert_eq!(
            b.after(WATCHDOG_HEALTHY + short),
            Duration::from_millis(500)
        );
        assert_eq!(
            Backoff::of(&shipped.watchdog).after(short).as_secs_f64(),
            shipped.watchdog.backoff_initial_s
        );
    }

    #[test]
    fn each_watchdog_that_says_it_started_is_counted() {
        let line = |event: Event| {
            Entry {
                t_ns: 1,
                stage: "watchdog".into(),
                event,
                unix_ns: 0,
                instance: "i".into(),
                run_id: None,
            }
            .to_line()
        };
        let started = line(Event::StageStarted(StartDetails::Watchdog {
            dead_nodes_cleaned: 0,
            adopted: 0,
            realtime_priority: 40,
        }));
        let camera = Entry {
            stage: "camera".into(),
            ..Entry::parse(&line(Event::StageStarted(StartDetails::Camera {
                source: "sim".into(),
            })))
            .expect("entry")
        }
        .to_line();
        assert_eq!(watchdog_starts(""), 0);
        assert_eq!(watchdog_starts(&format!("{camera}\n{{\"t_ns\":")), 0);
        assert_eq!(
            watchdog_starts(&format!("{camera}\n{started}\n{{\"t_ns\":")),
            1
        );
        assert_eq!(
            watchdog_starts(&format!("{started}\n{camera}\n{started}\n")),
            2
        );
    }

    #[test]
    fn a_run_folder_is_named_by_its_local_start_time() {
        let t = timestamp();
        assert_eq!(t.len(), 15, "{t}");
        assert!(
            t.chars()
                .enumerate()
                .all(|(i, c)| if i == 8 { c == '-' } else { c.is_ascii_digit() }),
            "{t}"
        );
    }
}
