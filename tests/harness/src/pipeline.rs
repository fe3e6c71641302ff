//! A whole pipeline under `services/start.sh`, left running so a test can inject faults into
//! its processes and watch what the robot does: the robot state device-io publishes, the
//! watchdog's override, every stage's pid (from the run folder's pid files and heartbeats), and
//! at the end the run's journal.

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use iceoryx2::port::subscriber::Subscriber;
use ipc_types::{
    Heartbeat, Override, RobotMode, RobotState, ServiceNames, StageId, monotonic_now_ns,
};

use crate::Probe;

/// A robot state, as much as the fault tests need.
#[derive(Debug, Clone, Copy)]
pub struct RobotSample {
    /// When device-io published it, ns.
    pub publish_ns: u64,
    /// Its mode.
    pub mode: Option<RobotMode>,
    /// The TCP position, base frame, metres.
    pub tcp_in_base_m: [f64; 3],
}

/// A running `services/start.sh --sim`.
pub struct Pipeline {
    /// Its instance name.
    pub instance: String,
    /// Its run folder.
    pub dir: tempfile::TempDir,
    child: Option<Child>,
    _probe: Probe,
    robot_sub: Subscriber<crate::Ipc, RobotState, ()>,
    override_sub: Subscriber<crate::Ipc, Override, ()>,
    watchdog_health: Subscriber<crate::Ipc, Heartbeat, ()>,
    hand_sub: Subscriber<crate::Ipc, ipc_types::HandObservation, ()>,
    safety_sub: Subscriber<crate::Ipc, ipc_types::SafetyState, ()>,
    wearable_sub: Subscriber<crate::Ipc, ipc_types::WearableState, ()>,
    wearable_cmd_sub: Subscriber<crate::Ipc, ipc_types::WearableCommand, ()>,
    /// The newest wearable state and command.
    pub wearable: (
        Option<ipc_types::WearableState>,
        Option<ipc_types::WearableCommand>,
    ),
    /// Hand observations seen so far, and how many had the marker visible.
    pub hands_seen: (u64, u64),
    /// The newest safety state.
    pub safety: Option<ipc_types::SafetyState>,
    /// Every robot state seen so far.
    pub robot: Vec<RobotSample>,
    /// The newest override seen.
    pub override_: Option<Override>,
    /// Every override seen: (publish time, force_fdcm).
    pub overrides: Vec<(u64, u8)>,
    /// The watchdog's pid from its newest heartbeat.
    pub watchdog_pid: Option<u32>,
}

/// How a pipeline ended.
pub struct Finished {
    /// start.sh's exit code.
    pub code: Option<i32>,
    /// Its stdout and stderr.
    pub output: String,
    /// `journal.jsonl`, in time order.
    pub journal: Vec<crate::Entry>,
}

impl Finished {
    /// The index of the first journal entry at or after `from` (index) with this stage and
    /// event whose `subject` (when given) matches.
    pub fn find(
        &self,
        from: usize,
        stage: &str,
        event: &str,
        subject: Option<&str>,
    ) -> Option<usize> {
        let event = crate::known_event(event);
        (from..self.journal.len()).find(|&i| {
            let e = &self.journal[i];
            e.stage == *stage
                && e.event.name() == event
                && subject.is_none_or(|s| e.event.subject() == Some(s))
        })
    }

    /// The index of the first entry stamped at or after `t_ns`.
    pub fn index_at(&self, t_ns: u64) -> usize {
        self.journal
            .iter()
            .position(|e| e.t_ns >= t_ns)
            .unwrap_or(self.journal.len())
    }

    /// Asserts that the journal, from `t_ns` on, tells `story` in this order (each step
    /// `(stage, event, subject)`); returns the step's indexes.
    pub fn assert_story(&self, t_ns: u64, story: &[(&str, &str, Option<&str>)]) -> Vec<usize> {
        let mut at = self.index_at(t_ns);
        let mut found = Vec::new();
        for (stage, event, subject) in story {
            match self.find(at, stage, event, *subject) {
                Some(i) => {
                    found.push(i);
                    at = i + 1;
                }
                None => panic!(
                    "the journal after t={t_ns} lacks {stage}/{event}/{subject:?} after step {}: {:#?}",
                    found.len(),
                    &self.journal[self.index_at(t_ns)..]
                ),
            }
        }
        found
    }

    /// Journal entries with `stage` and `event`.
    pub fn events<'a>(
        &'a self,
        stage: &'a str,
        event: &'a str,
    ) -> impl Iterator<Item = &'a crate::Entry> + 'a {
        let event = crate::known_event(event);
        self.journal
            .iter()
            .filter(move |e| e.stage == stage && e.event.name() == event)
    }

    /// Every journal entry of `stage`.
    pub fn events_of<'a>(&'a self, stage: &'a str) -> impl Iterator<Item = &'a crate::Entry> + 'a {
        self.journal.iter().filter(move |e| e.stage == stage)
    }
}

impl Pipeline {
    /// Starts `services/start.sh --sim --scenario <scenario>` under `instance` with `config`
    /// (the shipped one when `None`) and extra environment (fault plans), and waits until the
    /// robot is released and moving.
    pub fn start(
        scenario: &str,
        instance: &str,
        config: Option<&Path>,
        env: &[(String, String)],
    ) -> Self {
        let dir = tempfile::tempdir().expect("run dir");
        Self::start_in(dir, scenario, instance, config, env)
    }

    /// As [`Pipeline::start`], in the run folder `dir`.
    pub fn start_in(
        dir: tempfile::TempDir,
        scenario: &str,
        instance: &str,
        config: Option<&Path>,
        env: &[(String, String)],
    ) -> Self {
        let mut args = vec![
            "--sim".to_owned(),
            "--scenario".to_owned(),
            scenario.to_owned(),
        ];
        if let Some(c) = config {
            args.extend(["--config".to_owned(), c.display().to_string()]);
        }
        let mut p = Self::launch(dir, instance, &args, env);
        p.wait_released_and_moving(Duration::from_secs(60), "the pipeline starting");
        p
    }

    /// Starts the pipeline of `config` (any camera source) and waits until every stage runs
    /// and the watchdog publishes its override, released or not.
    pub fn start_unreleased(dir: tempfile::TempDir, instance: &str, config: &Path) -> Self {
        let mut p = Self::launch(
            dir,
            instance,
            &["--config".to_owned(), config.display().to_string()],
            &[],
        );
        p.wait_until("every stage running", Duration::from_secs(60), |p| {
            p.override_.is_some() && p.stage_pids().iter().all(|(_, pid)| pid.is_some())
        });
        p
    }

    /// Starts `services/start.sh <args> --no-build --instance <instance> --run-dir <dir>`.
    pub fn launch(
        dir: tempfile::TempDir,
        instance: &str,
        args: &[String],
        env: &[(String, String)],
    ) -> Self {
        let probe = Probe::new(&format!("test-{}", std::process::id()));
        let names = ServiceNames::new(instance).expect("instance name");
        let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
        let override_sub = probe.subscriber::<Override>(&names.override_());
        let watchdog_health = probe.subscriber::<Heartbeat>(&names.health(StageId::Watchdog));
        let hand_sub = probe.subscriber::<ipc_types::HandObservation>(&names.hand());
        let safety_sub = probe.subscriber::<ipc_types::SafetyState>(&names.safety());
        let wearable_sub = probe.subscriber::<ipc_types::WearableState>(&names.wearable_state());
        let wearable_cmd_sub =
            probe.subscriber::<ipc_types::WearableCommand>(&names.wearable_cmd());
        let mut command = crate::start_sh(instance, dir.path());
        command.args(args);
        for (k, v) in env {
            command.env(k, v);
        }
        let out = std::fs::File::create(dir.path().join("start.out")).expect("start.out");
        let err = out.try_clone().expect("start.out");
        let child = command.stdout(out).stderr(err).spawn().expect("start.sh");
        Self {
            instance: instance.to_owned(),
            dir,
            child: Some(child),
            _probe: probe,
            robot_sub,
            override_sub,
            watchdog_health,
            hand_sub,
            safety_sub,
            wearable_sub,
            wearable_cmd_sub,
            wearable: (None, None),
            hands_seen: (0, 0),
            safety: None,
            robot: Vec::new(),
            override_: None,
            overrides: Vec::new(),
            watchdog_pid: None,
        }
    }

    /// Takes what arrived.
    pub fn poll(&mut self) {
        while let Ok(Some(s)) = self.robot_sub.receive() {
            let s = s.payload();
            self.robot.push(RobotSample {
                publish_ns: s.stamp.publish_ns,
                mode: RobotMode::from_u32(s.mode),
                tcp_in_base_m: s.tcp_in_base_m,
            });
        }
        while let Ok(Some(o)) = self.override_sub.receive() {
            self.override_ = Some(*o.payload());
            self.overrides
                .push((o.payload().stamp.publish_ns, o.payload().force_fdcm));
        }
        while let Ok(Some(h)) = self.watchdog_health.receive() {
            self.watchdog_pid = Some(h.payload().pid);
        }
        while let Ok(Some(h)) = self.hand_sub.receive() {
            self.hands_seen.0 += 1;
            self.hands_seen.1 += u64::from(h.payload().visible != 0);
        }
        while let Ok(Some(s)) = self.safety_sub.receive() {
            self.safety = Some(*s.payload());
        }
        while let Ok(Some(w)) = self.wearable_sub.receive() {
            self.wearable.0 = Some(*w.payload());
        }
        while let Ok(Some(w)) = self.wearable_cmd_sub.receive() {
            self.wearable.1 = Some(*w.payload());
        }
    }

    /// Polls until `done(self)` holds; panics naming `what` after `timeout`.
    pub fn wait_until(
        &mut self,
        what: &str,
        timeout: Duration,
        mut done: impl FnMut(&Self) -> bool,
    ) {
        let start = Instant::now();
        loop {
            self.poll();
            if done(self) {
                return;
            }
            if start.elapsed() > timeout {
                let last_robot = self
                    .robot
                    .last()
                    .map(|r| format!("{:?} at {:?}", r.mode, r.tcp_in_base_m))
                    .unwrap_or_else(|| "none".into());
                let safety = self
                    .safety
                    .map(|s| {
                        format!(
                            "mode {} fdcm {} reason {:#x} origin {}",
                            s.mode, s.fdcm, s.fdcm_reason, s.stamp.origin_seq
                        )
                    })
                    .unwrap_or_else(|| "none".into());
                panic!(
                    "{what}: not within {timeout:?}\nlast robot state: {last_robot} ({} received); hand observations {} ({} visible); last safety state: {safety}; last wearable state / command: {:?}\nstart.sh so far:\n{}\n{}",
                    self.robot.len(),
                    self.hands_seen.0,
                    self.hands_seen.1,
                    self.wearable
                        .0
                        .map(|w| (w.link_up, w.servo_angle_rad))
                        .zip(self.wearable.1.map(|c| c.servo_angle_rad)),
                    self.console(),
                    self.stage_tails()
                );
            }
            assert!(
                self.start_sh_running(),
                "start.sh ended while waiting for {what}:\n{}",
                self.console()
            );
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Keeps polling for `d`.
    pub fn watch_for(&mut self, d: Duration) {
        let start = Instant::now();
        while start.elapsed() < d {
            self.poll();
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    fn start_sh_running(&mut self) -> bool {
        matches!(self.child.as_mut().map(Child::try_wait), Some(Ok(None)))
    }

    /// What start.sh printed so far.
    pub fn console(&self) -> String {
        std::fs::read_to_string(self.dir.path().join("start.out")).unwrap_or_default()
    }

    /// The last lines of every stage's and simulator's log and journal in the run folder, for
    /// a failure message.
    pub fn stage_tails(&self) -> String {
        let mut out = String::new();
        let mut files: Vec<_> = std::fs::read_dir(self.dir.path())
            .map(|d| d.filter_map(Result::ok).map(|e| e.path()).collect())
            .unwrap_or_default();
        files.sort();
        for path in files.iter().filter(|p| {
            p.extension().is_some_and(|e| e == "log" || e == "jsonl")
                && !p.ends_with("journal.jsonl")
        }) {
            let text = std::fs::read_to_string(path).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            out.push_str(&format!(
                "--- {} (last {} of {} lines)\n",
                path.display(),
                lines.len().min(8),
                lines.len()
            ));
            for line in &lines[lines.len().saturating_sub(8)..] {
                out.push_str(line);
                out.push('\n');
            }
        }
        out
    }

    /// Waits until the override is released and the arm runs and has moved 5 mm.
    pub fn wait_released_and_moving(&mut self, timeout: Duration, what: &str) -> u64 {
        let from = self.robot.len();
        self.wait_until(
            &format!("robot released and moving after {what}"),
            timeout,
            |p| {
                let released = p.override_.is_some_and(|o| o.force_fdcm == 0);
                let running: Vec<_> = p.robot[from..]
                    .iter()
                    .filter(|s| s.mode == Some(RobotMode::Running))
                    .collect();
                released
                    && running.len() > 2
                    && distance(
                        running[0].tcp_in_base_m,
                        running[running.len() - 1].tcp_in_base_m,
                    ) > 0.005
            },
        );
        monotonic_now_ns()
    }

    /// When the first override forcing FDCM after `t_ns` was published.
    pub fn first_forced_after(&self, t_ns: u64) -> Option<u64> {
        self.overrides
            .iter()
            .find(|(t, force)| *t > t_ns && *force == 1)
            .map(|(t, _)| *t)
    }

    /// The first robot state published after `t_ns` in freedrive.
    pub fn first_freedrive_after(&self, t_ns: u64) -> Option<RobotSample> {
        self.robot
            .iter()
            .find(|s| s.publish_ns > t_ns && s.mode == Some(RobotMode::Freedrive))
            .copied()
    }

    /// Robot states published in `[from_ns, to_ns]`.
    pub fn robot_between(&self, from_ns: u64, to_ns: u64) -> impl Iterator<Item = &RobotSample> {
        self.robot
            .iter()
            .filter(move |s| s.publish_ns >= from_ns && s.publish_ns <= to_ns)
    }

    /// The pid the run folder's pid file gives for `stage`.
    pub fn pid(&self, stage: StageId) -> Option<u32> {
        std::fs::read_to_string(self.dir.path().join("pids").join(format!("{stage}.pid")))
            .ok()?
            .trim()
            .parse()
            .ok()
    }

    /// Every supervised stage's pid.
    pub fn stage_pids(&self) -> Vec<(StageId, Option<u32>)> {
        [
            StageId::Camera,
            StageId::Detector,
            StageId::Supervisor,
            StageId::Control,
            StageId::DeviceIo,
        ]
        .map(|s| (s, self.pid(s)))
        .to_vec()
    }

    /// A file in the run folder (for fault switches).
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// The pid of start.sh.
    pub fn start_sh_pid(&self) -> u32 {
        self.child.as_ref().map_or(0, Child::id)
    }

    /// Stops start.sh with SIGTERM and reads the run's records.
    pub fn stop(mut self) -> Finished {
        self.stop_with(libc::SIGTERM)
    }

    /// Stops start.sh with `signal` (sent once) and reads the run's records.
    pub fn stop_with(&mut self, signal: i32) -> Finished {
        let mut child = self.child.take().expect("running");
        send(child.id(), signal);
        let start = Instant::now();
        let code = loop {
            if let Ok(Some(status)) = child.try_wait() {
                break status.code();
            }
            if start.elapsed() > Duration::from_secs(90) {
                let _ = child.kill();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let journal = crate::parse_journal(
            &std::fs::read_to_string(self.dir.path().join("journal.jsonl")).unwrap_or_default(),
        );
        Finished {
            code,
            output: self.console(),
            journal,
        }
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        if self.child.is_some() {
            let _ = self.stop_with(libc::SIGTERM);
        }
    }
}

/// Sends `signal` to `pid`.
pub fn send(pid: u32, signal: i32) {
    // SAFETY: kill(2) on a pid of this test's own pipeline.
    unsafe {
        libc::kill(pid as i32, signal);
    }
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Processes whose command line mentions `--instance <instance>`: what a pipeline left behind.
pub fn processes_of(instance: &str) -> Vec<(u32, String)> {
    let mut found = Vec::new();
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return found;
    };
    for e in entries.flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmd
            .split(|b| *b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let zombie = std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
            s.rsplit_once(')')
                .is_some_and(|(_, r)| r.trim_start().starts_with('Z'))
        });
        if !zombie
            && args
                .windows(2)
                .any(|w| w[0] == "--instance" && w[1] == instance)
        {
            found.push((pid, args.join(" ")));
        }
    }
    found
}
