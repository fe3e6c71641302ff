//! What the user of a run sees on the console beside the watchdog's event lines: at the start,
//! where the run folder is and how to watch the run ([`intro`]); while the pipeline runs, its
//! status in one line: the safety mode, the separation `d_RO` and the FDCM threshold in force,
//! FDCM and its reasons, the task's progress, and the camera's frames with the share of them in
//! which the detector found the marker.
//!
//! - [`render`]: the line, from a plain [`Reading`] of what the sources said;
//! - [`Sources`]: reads them without ever waiting: the supervisor's safety states and the
//!   camera's and the detector's heartbeats (their `processed`/`succeeded` counters) through
//!   iceoryx2 subscribers of a node of ours that handles no signal (the launcher's own handlers
//!   stay in charge), and control's and device-io's journals (the task's progress; what the arm
//!   was last told, the truth of FDCM), only the bytes written since the last look;
//! - [`Console`]: shows it. On a terminal it is redrawn in place about once a second (`\r`, then
//!   clear to the end of the line, no newline), and the launcher's standard output and error
//!   pass through it meanwhile, so that every other line (the watchdog's events it relays, its
//!   own) clears the status line first and redraws it after. Elsewhere (a pipe, a file, or `CI`
//!   set) it is a plain line every [`PLAIN_PERIOD`].
//!
//! The subscribers take one slot of [`glide_runtime::stage::MAX_SUBSCRIBERS`] on the safety
//! service and on the camera's and the detector's health services, beside the recorder,
//! `--status` and the latency probe; a failure to subscribe is shown on the line, never fatal.

use glide_runtime::{say, say_err};
use std::fs::File;
use std::io::{BufRead, BufReader, IsTerminal, Write};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use glide_record::RECORDER_JOURNAL;
use glide_record::journal_tail::FileTail;
use glide_runtime::Ipc;
use glide_runtime::journal::{ActionKind, Entry, Event};
use glide_runtime::stage::{SUBSCRIBER_BUFFER, node_builder, open_pubsub, quiet_iceoryx2_logs};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{Heartbeat, SafetyMode, SafetyState, ServiceNames, StageId, fdcm_reason};

/// The longest status line (a terminal narrower than it gets a shorter one).
pub const MAX_WIDTH: usize = 150;

/// A source silent for longer than this is shown with the age of what it last said, seconds.
pub const STALE_S: f64 = 2.0;

/// How often the sources are read, and the line redrawn on a terminal.
pub const REDRAW_PERIOD: Duration = Duration::from_secs(1);

/// How often the line is printed when the console is no terminal.
pub const PLAIN_PERIOD: Duration = Duration::from_secs(5);

/// How long after a failed subscription (or a receive that failed) it is tried again.
pub const REOPEN_PERIOD: Duration = Duration::from_secs(5);

/// The most of control's journal read in one look (the rest waits for the next).
const JOURNAL_CHUNK: u64 = 256 * 1024;

/// The lines said once the run folder is known: where it is, how to watch the run live, and
/// how to see the pipeline's health from another terminal.
pub fn intro(run_dir: &Path, instance: &str, live_port: Option<u16>) -> Vec<String> {
    let live = match live_port {
        Some(port) => format!(
            "start.sh: watch it live: open ws://127.0.0.1:{port} in Foxglove (served once the pipeline is up)"
        ),
        None => format!(
            "start.sh: to watch it live, start it with --live and open ws://127.0.0.1:{} in Foxglove",
            crate::args::DEFAULT_LIVE_PORT
        ),
    };
    vec![
        format!(
            "start.sh: the run folder is {}: <stage>.log as it runs, journal.jsonl and summary.json at the end",
            run_dir.display()
        ),
        live,
        format!(
            "start.sh: its health from another terminal: services/start.sh --status --instance {instance}"
        ),
    ]
}

/// A value a source said, and how long ago it arrived.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Seen<T> {
    /// The newest value.
    pub value: T,
    /// Seconds since it arrived.
    pub age_s: f64,
}

/// Control's progress through its task, from its journal.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Task {
    /// Waypoints reached (`waypoint_reached` events, over every start of control).
    pub waypoints: u64,
    /// Task cycles completed, as the last of those events says.
    pub cycles: u32,
}

/// What device-io last told the arm (its `robot_action` events): the truth of FDCM at the arm,
/// whatever the supervisor believes (device-io holds FDCM on its own when the watchdog or the
/// commands go stale).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ArmAction {
    /// Follow speeds, freedrive, or stop.
    pub action: ActionKind,
    /// The [`fdcm_reason`] bits (0 while following speeds).
    pub reason: u32,
}

/// What the sources said, as the status line shows it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reading {
    /// Seconds since the pipeline was started.
    pub elapsed_s: f64,
    /// Whether the watchdog has said it started (nothing else is read before).
    pub watchdog_up: bool,
    /// Why the services cannot be read (shown instead of the safety state and the frames).
    pub unavailable: Option<String>,
    /// The supervisor's newest safety state.
    pub safety: Option<Seen<SafetyState>>,
    /// Control's progress (`None`: control has journalled nothing yet).
    pub task: Option<Task>,
    /// What device-io last told the arm (`None`: nothing journalled yet).
    pub arm: Option<ArmAction>,
    /// The camera's newest heartbeat (`processed`: frames sent).
    pub camera: Option<Seen<Heartbeat>>,
    /// The detector's newest heartbeat (`processed`: frames looked at; `succeeded`: those with
    /// the marker found).
    pub detector: Option<Seen<Heartbeat>>,
}

/// ` (5 s old)` for a value older than [`STALE_S`].
fn age_note(age_s: f64) -> String {
    if age_s > STALE_S {
        format!(" ({age_s:.0} s old)")
    } else {
        String::new()
    }
}

/// `line`, cut to `width` characters (marked by `...`).
fn fit(line: String, width: usize) -> String {
    if line.chars().count() <= width {
        return line;
    }
    let mut cut: String = line.chars().take(width.saturating_sub(3)).collect();
    cut.push_str("...");
    cut
}

/// The safety part: mode, separation and threshold, FDCM (`in_fdcm`; `stopped`: a protective
/// stop instead) with the first `shown` of `reasons`.
fn safety_part(
    s: &Seen<SafetyState>,
    (in_fdcm, stopped): (bool, bool),
    reasons: &[&str],
    shown: usize,
) -> String {
    let v = &s.value;
    let mode = SafetyMode::from_u8(v.mode).map_or_else(|| "?".to_owned(), |m| format!("{m:?}"));
    let separation = if v.separation_known != 0 {
        format!(
            "d_RO {:.2} m (FDCM at {:.2} m)",
            v.d_ro_m, v.fdcm_threshold_m
        )
    } else {
        "d_RO ? (FDCM at ?)".to_owned()
    };
    let yes = if stopped { "stopped" } else { "FDCM yes" };
    let fdcm = if !in_fdcm {
        "FDCM no".to_owned()
    } else if reasons.is_empty() {
        yes.to_owned()
    } else if shown == 0 {
        format!("{yes} ({} reasons)", reasons.len())
    } else {
        let more = reasons.len() - shown;
        let more = if more > 0 {
            format!(" +{more}")
        } else {
            String::new()
        };
        format!("{yes}: {}{more}", reasons[..shown].join("|"))
    };
    format!(
        "mode {} {mode}{} | {separation} | {fdcm}",
        v.mode,
        age_note(s.age_s)
    )
}

/// The frames part: the camera's frames and the share with the marker found.
fn frames_part(r: &Reading) -> String {
    let Some(camera) = &r.camera else {
        return "waiting for the camera".to_owned();
    };
    let marker = match &r.detector {
        None => ", waiting for the detector".to_owned(),
        Some(d) if d.value.processed == 0 => format!(", marker ?{}", age_note(d.age_s)),
        Some(d) => format!(
            ", marker {:.1} %{}",
            100.0 * d.value.succeeded as f64 / d.value.processed as f64,
            age_note(d.age_s)
        ),
    };
    format!(
        "frames {}{}{marker}",
        camera.value.processed,
        age_note(camera.age_s)
    )
}

/// The status line of `r`, at most `width` characters (FDCM reasons beyond what fits are
/// counted, not named).
pub fn render(r: &Reading, width: usize) -> String {
    // Whole seconds gone, as a clock shows them.
    let head = format!("{} s", r.elapsed_s.max(0.0).floor());
    if !r.watchdog_up {
        return fit(format!("{head} | waiting for the watchdog"), width);
    }
    let task = r.task.map_or_else(
        || "waiting for control".to_owned(),
        |t| format!("cycles {}, waypoints {}", t.cycles, t.waypoints),
    );
    if let Some(why) = &r.unavailable {
        return fit(
            format!("{head} | {task} | status unavailable: {why}"),
            width,
        );
    }
    // FDCM as the arm is told it (device-io), else as the supervisor decided it.
    let (fdcm, reason) = match (r.arm, r.safety) {
        (Some(a), _) => (
            (
                a.action != ActionKind::JointSpeed,
                a.action == ActionKind::Stop,
            ),
            a.reason,
        ),
        (None, Some(s)) => ((s.value.fdcm != 0, false), s.value.fdcm_reason),
        (None, None) => ((false, false), 0),
    };
    let names = if fdcm.0 && reason != 0 {
        fdcm_reason::describe(reason)
    } else {
        String::new()
    };
    let reasons: Vec<&str> = names.split('|').filter(|n| !n.is_empty()).collect();
    let line = |shown: usize| {
        let safety = r.safety.as_ref().map_or_else(
            || "waiting for the supervisor".to_owned(),
            |s| safety_part(s, fdcm, &reasons, shown),
        );
        format!("{head} | {safety} | {task} | {}", frames_part(r))
    };
    for shown in (1..=reasons.len()).rev() {
        let l = line(shown);
        if l.chars().count() <= width {
            return l;
        }
    }
    fit(line(0), width)
}

/// A stage's journal, read as it grows ([`FileTail`]: a line torn by a write under way is kept
/// for the next look), each event folded into a state `S` (control's: the task's progress;
/// device-io's: the arm's last action); a journal replaced by a shorter one is folded again from
/// its start.
#[derive(Debug)]
pub struct JournalFollower<S> {
    path: PathBuf,
    tail: FileTail,
    state: Option<S>,
    fold: fn(&mut S, &Event),
}

/// Control's progress from its `waypoint_reached` events.
pub fn fold_task(task: &mut Task, event: &Event) {
    if let Event::WaypointReached { cycles } = event {
        task.waypoints += 1;
        task.cycles = *cycles;
    }
}

/// The arm's last action from device-io's `robot_action` events.
pub fn fold_arm(arm: &mut Option<ArmAction>, event: &Event) {
    if let Event::RobotAction { action, reason } = event {
        *arm = Some(ArmAction {
            action: *action,
            reason: *reason,
        });
    }
}

impl<S: Default + Clone> JournalFollower<S> {
    /// Follows the journal at `path` (it may not exist yet), folding its events with `fold`.
    pub fn new(path: PathBuf, fold: fn(&mut S, &Event)) -> Self {
        Self {
            path,
            tail: FileTail::default(),
            state: None,
            fold,
        }
    }

    /// The state as of what is written now (`None` while there is no journal).
    pub fn poll(&mut self) -> Option<S> {
        let Some(tailed) = self.tail.poll(&self.path, JOURNAL_CHUNK) else {
            return self.state.clone();
        };
        if tailed.restarted {
            self.state = None;
        }
        let state = self.state.get_or_insert_with(S::default);
        for line in &tailed.lines {
            if let Ok(entry) = Entry::parse(line) {
                (self.fold)(state, &entry.event);
            }
        }
        self.state.clone()
    }
}

/// A newest value and when it arrived.
type Arrived<T> = Option<(T, Instant)>;

/// What arrived, as seen at `now`.
fn seen<T>(arrived: Arrived<T>, now: Instant) -> Option<Seen<T>> {
    arrived.map(|(value, at)| Seen {
        value,
        age_s: now.saturating_duration_since(at).as_secs_f64(),
    })
}

/// The subscribers, opened together.
struct Subscriptions {
    safety: Subscriber<Ipc, SafetyState, ()>,
    /// Every stage's health, in [`StageId::ALL`]'s order.
    health: Vec<Subscriber<Ipc, Heartbeat, ()>>,
    // Declared last: dropped after its ports.
    _node: Node<Ipc>,
}

/// What the console says at once about a stage's journal, from its heartbeats' journal
/// fields: `None` while its journal writes, else the failed writes it had when said.
pub fn journal_notice(stage: StageId, said: &mut Option<u64>, beat: &Heartbeat) -> Option<String> {
    match (*said, beat.journal_pending) {
        (None, 0) => None,
        (None, pending) => {
            *said = Some(beat.journal_failed_writes);
            Some(format!(
                "{stage} cannot write its journal ({pending} events held in memory, {} writes failed): is the run folder's disk full? It retries at every heartbeat",
                beat.journal_failed_writes
            ))
        }
        (Some(_), 0) => {
            *said = None;
            Some(format!(
                "{stage} writes its journal again{}",
                match beat.journal_lost {
                    0 => " (no event lost)".to_owned(),
                    n => format!(" ({n} events lost since it started)"),
                }
            ))
        }
        (Some(_), _) => None,
    }
}

/// Why the recording stopped, from the recorder's `recording_stopped` event.
pub fn fold_recording(stopped: &mut Option<String>, event: &Event) {
    if let Event::RecordingStopped { why, .. } = event {
        *stopped = Some(why.clone());
    }
}

/// A subscriber to `name` with the pipeline's QoS.
fn subscribe<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<Subscriber<Ipc, T, ()>, String> {
    let service = open_pubsub::<T>(node, name).map_err(|e| e.to_string())?;
    service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| format!("subscribe to {name}: {e:?}"))
}

/// Takes what `subscriber` has queued, keeping the newest with `now` in `keep`.
fn drain<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    subscriber: &Subscriber<Ipc, T, ()>,
    keep: &mut Arrived<T>,
    now: Instant,
) -> Result<(), String> {
    loop {
        match subscriber.receive() {
            Ok(Some(sample)) => *keep = Some((*sample.payload(), now)),
            Ok(None) => return Ok(()),
            Err(e) => return Err(format!("receive: {e:?}")),
        }
    }
}

impl Subscriptions {
    fn open(instance: &str) -> Result<Self, String> {
        quiet_iceoryx2_logs();
        let names = ServiceNames::new(instance).map_err(|e| e.to_string())?;
        // No name: the watchdog takes a live node named `…@<instance>` for another pipeline.
        // No signal handling: SIGINT and SIGTERM stay the launcher's (this node never waits).
        let node = node_builder()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| format!("create node: {e:?}"))?;
        Ok(Self {
            safety: subscribe(&node, &names.safety())?,
            health: StageId::ALL
                .iter()
                .map(|&id| subscribe(&node, &names.health(id)))
                .collect::<Result<_, _>>()?,
            _node: node,
        })
    }
}

/// Where the status line's figures come from, read without waiting.
pub struct Sources {
    instance: String,
    journal: JournalFollower<Task>,
    arm: JournalFollower<Option<ArmAction>>,
    subscriptions: Option<Subscriptions>,
    unavailable: Option<String>,
    next_open: Option<Instant>,
    safety: Arrived<SafetyState>,
    /// Every stage's newest heartbeat, in [`StageId::ALL`]'s order.
    beats: [Arrived<Heartbeat>; StageId::ALL.len()],
    /// Per stage, whether the console has said its journal cannot be written.
    journal_said: [Option<u64>; StageId::ALL.len()],
    recording: JournalFollower<Option<String>>,
    recording_said: bool,
    /// What to say at once, beside the status line.
    notices: Vec<String>,
}

impl Sources {
    /// The sources of `instance`'s pipeline, whose run folder is `run_dir`; nothing is opened
    /// before the first [`Sources::poll`].
    pub fn new(instance: &str, run_dir: &Path) -> Self {
        Self {
            instance: instance.to_owned(),
            journal: JournalFollower::new(
                run_dir.join(format!("{}.journal.jsonl", StageId::Control)),
                fold_task,
            ),
            arm: JournalFollower::new(
                run_dir.join(format!("{}.journal.jsonl", StageId::DeviceIo)),
                fold_arm,
            ),
            subscriptions: None,
            unavailable: None,
            next_open: None,
            safety: None,
            beats: [None; StageId::ALL.len()],
            journal_said: [None; StageId::ALL.len()],
            recording: JournalFollower::new(run_dir.join(RECORDER_JOURNAL), fold_recording),
            recording_said: false,
            notices: Vec::new(),
        }
    }

    /// What to say at once since the last call: a stage's journal failing or back (read with
    /// the heartbeats, once a second), the recording stopped early (read from the recorder's
    /// journal at every call: the launcher's tick).
    pub fn take_notices(&mut self) -> Vec<String> {
        if let (false, Some(why)) = (self.recording_said, self.recording.poll().flatten()) {
            self.recording_said = true;
            self.notices.push(format!(
                "the recording stopped: {why}; the pipeline runs on"
            ));
        }
        std::mem::take(&mut self.notices)
    }

    /// What the sources say at `now` (the subscribers opened first, or again [`REOPEN_PERIOD`]
    /// after a failure); `elapsed_s` and `watchdog_up` are the caller's to fill.
    pub fn poll(&mut self, now: Instant) -> Reading {
        if self.subscriptions.is_none() && self.next_open.is_none_or(|t| now >= t) {
            match Subscriptions::open(&self.instance) {
                Ok(s) => {
                    self.subscriptions = Some(s);
                    self.unavailable = None;
                }
                Err(e) => {
                    self.unavailable = Some(e);
                    self.next_open = Some(now + REOPEN_PERIOD);
                }
            }
        }
        if let Some(s) = &self.subscriptions {
            let mut got = drain(&s.safety, &mut self.safety, now);
            for (subscriber, beat) in s.health.iter().zip(self.beats.iter_mut()) {
                got = got.and_then(|()| drain(subscriber, beat, now));
            }
            if let Err(e) = got {
                self.subscriptions = None;
                self.unavailable = Some(e);
                self.next_open = Some(now + REOPEN_PERIOD);
            }
        }
        for ((id, beat), said) in StageId::ALL
            .iter()
            .zip(&self.beats)
            .zip(self.journal_said.iter_mut())
        {
            if let Some((beat, _)) = beat
                && let Some(n) = journal_notice(*id, said, beat)
            {
                self.notices.push(n);
            }
        }
        let beat = |id: StageId| {
            let i = StageId::ALL.iter().position(|s| *s == id);
            i.and_then(|i| seen(self.beats[i], now))
        };
        Reading {
            elapsed_s: 0.0,
            watchdog_up: true,
            unavailable: self.unavailable.clone(),
            safety: seen(self.safety, now),
            task: self.journal.poll(),
            arm: self.arm.poll().flatten(),
            camera: beat(StageId::Camera),
            detector: beat(StageId::Detector),
        }
    }

    /// Drops the subscribers (the pipeline is down).
    pub fn close(&mut self) {
        self.subscriptions = None;
    }
}

/// The columns of the terminal on `fd` (`None`: unknown).
fn columns(fd: RawFd) -> Option<usize> {
    // SAFETY: TIOCGWINSZ writes a winsize into the zeroed one of ours.
    let mut size: libc::winsize = unsafe { std::mem::zeroed() };
    let ok = unsafe { libc::ioctl(fd, libc::TIOCGWINSZ, &mut size) } == 0;
    (ok && size.ws_col > 0).then_some(usize::from(size.ws_col))
}

/// A copy of `fd` of our own (close-on-exec: no child gets it).
fn duplicate(fd: RawFd) -> std::io::Result<OwnedFd> {
    // SAFETY: F_DUPFD_CLOEXEC makes a new descriptor, which only the OwnedFd then owns.
    let copy = unsafe { libc::fcntl(fd, libc::F_DUPFD_CLOEXEC, 3) };
    if copy < 0 {
        return Err(std::io::Error::last_os_error());
    }
    // SAFETY: `copy` is open and owned by nothing else.
    Ok(unsafe { OwnedFd::from_raw_fd(copy) })
}

/// Points `fd` at `to`'s file.
fn redirect(fd: RawFd, to: RawFd) -> std::io::Result<()> {
    // SAFETY: dup2(2) on two open descriptors; `fd` (1 or 2) then names `to`'s file.
    if unsafe { libc::dup2(to, fd) } < 0 {
        Err(std::io::Error::last_os_error())
    } else {
        Ok(())
    }
}

/// What the thread that owns the terminal is told.
enum ToTerminal {
    /// Draw this status line (already fitted).
    Status(String),
    /// A line written to our standard output (`false`) or error (`true`).
    Line(bool, Vec<u8>),
    /// Remove the status line for good.
    Clear,
}

/// The thread that owns the terminal: every write to it, so the launcher's loop never waits on
/// a terminal that does not take output (stopped with Ctrl-S, gone with SIGHUP).
fn own_terminal(
    mut out: File,
    mut err: Option<File>,
    messages: mpsc::Receiver<ToTerminal>,
    done: mpsc::Sender<()>,
) {
    const CLEAR: &[u8] = b"\r\x1b[K";
    let mut status = String::new();
    // A terminal that has gone loses the output, never the launcher's messages.
    for message in messages {
        match message {
            ToTerminal::Status(s) => {
                status = s;
                let mut bytes = CLEAR.to_vec();
                bytes.extend_from_slice(status.as_bytes());
                let _ = out.write_all(&bytes);
            }
            ToTerminal::Clear => {
                if !status.is_empty() {
                    let _ = out.write_all(CLEAR);
                }
                status.clear();
            }
            ToTerminal::Line(to_err, mut line) => {
                if !line.ends_with(b"\n") {
                    line.push(b'\n');
                }
                if status.is_empty() {
                    let _ = match (to_err, err.as_mut()) {
                        (true, Some(e)) => e.write_all(&line),
                        _ => out.write_all(&line),
                    };
                    continue;
                }
                match (to_err, err.as_mut()) {
                    (true, Some(e)) => {
                        let _ = out.write_all(CLEAR);
                        let _ = e.write_all(&line);
                        let mut again = CLEAR.to_vec();
                        again.extend_from_slice(status.as_bytes());
                        let _ = out.write_all(&again);
                    }
                    _ => {
                        let mut bytes = CLEAR.to_vec();
                        bytes.extend_from_slice(&line);
                        bytes.extend_from_slice(CLEAR);
                        bytes.extend_from_slice(status.as_bytes());
                        let _ = out.write_all(&bytes);
                    }
                }
            }
        }
    }
    if !status.is_empty() {
        let _ = out.write_all(CLEAR);
    }
    let _ = done.send(());
}

/// Our standard output (1) or error (2) passing through a pipe to the terminal's thread, line
/// by line; `original` is where it went before.
struct Relay {
    fd: RawFd,
    original: OwnedFd,
}

/// Points `fd` (1 or 2) at a pipe whose lines a thread hands to the terminal's thread.
fn relay(fd: RawFd, to: mpsc::Sender<ToTerminal>) -> std::io::Result<Relay> {
    let original = duplicate(fd)?;
    let (reader, writer) = std::io::pipe()?;
    {
        // No line half written while the descriptor changes under it (the watchdog's output is
        // copied to our standard output by a thread of its own).
        let mut out = std::io::stdout().lock();
        let _ = out.flush();
        let _err = std::io::stderr().lock();
        redirect(fd, writer.as_raw_fd())?;
    }
    drop(writer);
    let to_err = fd == libc::STDERR_FILENO;
    std::thread::spawn(move || {
        let mut reader = BufReader::new(reader);
        let mut line = Vec::new();
        while reader.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
            if to
                .send(ToTerminal::Line(to_err, std::mem::take(&mut line)))
                .is_err()
            {
                break;
            }
        }
    });
    Ok(Relay { fd, original })
}

/// The console on a terminal: the status line redrawn in place, our output relayed around it.
struct Terminal {
    to: Option<mpsc::Sender<ToTerminal>>,
    done: mpsc::Receiver<()>,
    relays: Vec<Relay>,
    /// The terminal (our standard output before the relay), for its width.
    tty: OwnedFd,
}

impl Terminal {
    /// The terminal on our standard output, our standard error relayed too when it is one.
    fn start() -> std::io::Result<Self> {
        let out = duplicate(libc::STDOUT_FILENO)?;
        let err = if std::io::stderr().is_terminal() {
            Some(File::from(duplicate(libc::STDERR_FILENO)?))
        } else {
            None
        };
        let tty = duplicate(out.as_raw_fd())?;
        let (to, messages) = mpsc::channel();
        let (done_tx, done) = mpsc::channel();
        let out = File::from(out);
        let mut terminal = Self {
            to: Some(to.clone()),
            done,
            relays: Vec::new(),
            tty,
        };
        let relay_err = err.is_some();
        std::thread::spawn(move || own_terminal(out, err, messages, done_tx));
        terminal
            .relays
            .push(relay(libc::STDOUT_FILENO, to.clone())?);
        if relay_err {
            // Not relayed (it never is when no terminal): its lines may then cut into the
            // status line, nothing worse.
            if let Ok(r) = relay(libc::STDERR_FILENO, to) {
                terminal.relays.push(r);
            }
        }
        Ok(terminal)
    }

    fn show(&self, line: String) {
        if let Some(to) = &self.to {
            let _ = to.send(ToTerminal::Status(line));
        }
    }

    /// The status line removed, our output back on the terminal, what was relayed shown.
    fn finish(&mut self) {
        let Some(to) = self.to.take() else { return };
        let _ = to.send(ToTerminal::Clear);
        drop(to);
        for r in self.relays.drain(..) {
            let mut out = std::io::stdout().lock();
            let _ = out.flush();
            let _err = std::io::stderr().lock();
            // The pipe's last write end closes: its thread sees the end and stops.
            let _ = redirect(r.fd, r.original.as_raw_fd());
        }
        // What was written before is shown before what follows (at most a second's wait for a
        // terminal that does not take it).
        let _ = self.done.recv_timeout(Duration::from_secs(1));
    }
}

/// How the status line is shown.
enum Shown {
    Terminal(Terminal),
    /// A plain line, the next at this time.
    Plain(Instant),
    /// Done.
    Finished,
}

/// The run's status on the console while its pipeline runs (see the module's documentation).
pub struct Console {
    sources: Sources,
    started: Instant,
    shown: Shown,
    next_poll: Instant,
}

impl Console {
    /// The console of `instance`'s run in `run_dir`, started at `started`: redrawn in place when
    /// our standard output is a terminal and `CI` is not set, plain lines otherwise.
    pub fn start(instance: &str, run_dir: &Path, started: Instant) -> Self {
        let ci = std::env::var_os("CI").is_some_and(|v| !v.is_empty());
        let plain = || Shown::Plain(started + PLAIN_PERIOD);
        let shown = if !ci && std::io::stdout().is_terminal() {
            match Terminal::start() {
                Ok(t) => Shown::Terminal(t),
                Err(e) => {
                    say_err!("start.sh: the status line is shown as plain lines: {e}");
                    plain()
                }
            }
        } else {
            plain()
        };
        Self {
            sources: Sources::new(instance, run_dir),
            started,
            shown,
            next_poll: started,
        }
    }

    /// Called on every tick of the launcher: about once a second reads the sources (only once
    /// `watchdog_up`) and shows the line; returns at once otherwise.
    pub fn tick(&mut self, watchdog_up: bool) {
        let now = Instant::now();
        if matches!(self.shown, Shown::Finished) {
            return;
        }
        // Said at once, whatever the line's period.
        for n in self.sources.take_notices() {
            say_err!("start.sh: {n}");
        }
        if now < self.next_poll {
            return;
        }
        // On the second (a tick late at most), not drifting by a tick each time.
        self.next_poll += REDRAW_PERIOD;
        if self.next_poll <= now {
            self.next_poll = now + REDRAW_PERIOD;
        }
        let mut reading = if watchdog_up {
            self.sources.poll(now)
        } else {
            Reading::default()
        };
        reading.elapsed_s = now.duration_since(self.started).as_secs_f64();
        match &mut self.shown {
            Shown::Terminal(t) => {
                let width =
                    columns(t.tty.as_raw_fd()).map_or(MAX_WIDTH, |c| c.saturating_sub(1).max(20));
                t.show(render(&reading, width.min(MAX_WIDTH)));
            }
            Shown::Plain(next) => {
                if now >= *next {
                    *next += PLAIN_PERIOD;
                    say!("start.sh: {}", render(&reading, MAX_WIDTH));
                }
            }
            Shown::Finished => {}
        }
    }

    /// The pipeline is down: the status line goes, our output is the terminal's again, the
    /// subscribers are dropped. Also done when dropped.
    pub fn finish(&mut self) {
        if let Shown::Terminal(t) = &mut self.shown {
            t.finish();
        }
        self.shown = Shown::Finished;
        self.sources.close();
    }
}

impl Drop for Console {
    fn drop(&mut self) {
        self.finish();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn safety(mode: SafetyMode, fdcm: u32) -> SafetyState {
        SafetyState {
            mode: mode as u8,
            fdcm: u8::from(fdcm != 0),
            fdcm_reason: fdcm,
            separation_known: 1,
            d_ro_m: 0.4123,
            fdcm_threshold_m: 0.25,
            ..SafetyState::default()
        }
    }

    #[test]
    fn a_stage_whose_journal_fails_is_said_once_and_again_when_it_writes() {
        let mut said = None;
        let failing = |pending: u32, failed: u64, lost: u32| Heartbeat {
            journal_pending: pending,
            journal_failed_writes: failed,
            journal_lost: lost,
            ..Heartbeat::default()
        };
        assert_eq!(
            journal_notice(StageId::Control, &mut said, &failing(0, 0, 0)),
            None
        );
        let n = journal_notice(StageId::Control, &mut said, &failing(3, 2, 0)).expect("said");
        assert!(
            n.starts_with(
                "control cannot write its journal (3 events held in memory, 2 writes failed)"
            ),
            "{n}"
        );
        // Said once a failure, however long it lasts.
        assert_eq!(
            journal_notice(StageId::Control, &mut said, &failing(9, 8, 0)),
            None
        );
        let n = journal_notice(StageId::Control, &mut said, &failing(0, 8, 1)).expect("said");
        assert_eq!(
            n,
            "control writes its journal again (1 events lost since it started)"
        );
        assert_eq!(
            journal_notice(StageId::Control, &mut said, &failing(0, 8, 0)),
            None
        );
    }

    #[test]
    fn the_recording_stop_is_read_from_the_recorders_journal() {
        let mut stopped = None;
        fold_recording(&mut stopped, &Event::RobotLinkBack);
        assert_eq!(stopped, None);
        fold_recording(
            &mut stopped,
            &Event::RecordingStopped {
                why: "the disk has 3.0 MB free".into(),
                free_mb: Some(3.0),
            },
        );
        assert_eq!(stopped.as_deref(), Some("the disk has 3.0 MB free"));
    }

    fn beat(processed: u64, succeeded: u64) -> Heartbeat {
        Heartbeat {
            processed,
            succeeded,
            ..Heartbeat::default()
        }
    }

    fn fresh<T>(value: T) -> Option<Seen<T>> {
        Some(Seen { value, age_s: 0.2 })
    }

    fn everything() -> Reading {
        Reading {
            elapsed_s: 12.4,
            watchdog_up: true,
            unavailable: None,
            safety: fresh(safety(SafetyMode::Avoid, 0)),
            task: Some(Task {
                waypoints: 5,
                cycles: 1,
            }),
            arm: None,
            camera: fresh(beat(361, 361)),
            detector: fresh(beat(360, 359)),
        }
    }

    #[test]
    fn every_field_present_is_shown() {
        let line = render(&everything(), MAX_WIDTH);
        assert_eq!(
            line,
            "12 s | mode 2 Avoid | d_RO 0.41 m (FDCM at 0.25 m) | FDCM no | cycles 1, waypoints 5 | frames 361, marker 99.7 %"
        );
    }

    #[test]
    fn what_has_said_nothing_yet_is_waited_for() {
        let starting = Reading {
            elapsed_s: 0.3,
            ..Reading::default()
        };
        assert_eq!(
            render(&starting, MAX_WIDTH),
            "0 s | waiting for the watchdog"
        );
        let up = Reading {
            elapsed_s: 2.0,
            watchdog_up: true,
            ..Reading::default()
        };
        assert_eq!(
            render(&up, MAX_WIDTH),
            "2 s | waiting for the supervisor | waiting for control | waiting for the camera"
        );
        let no_detector = Reading {
            camera: fresh(beat(10, 10)),
            task: Some(Task::default()),
            ..up.clone()
        };
        let line = render(&no_detector, MAX_WIDTH);
        assert!(
            line.ends_with("| cycles 0, waypoints 0 | frames 10, waiting for the detector"),
            "{line}"
        );
        let nothing_detected_yet = Reading {
            detector: fresh(beat(0, 0)),
            ..no_detector
        };
        let line = render(&nothing_detected_yet, MAX_WIDTH);
        assert!(line.ends_with("frames 10, marker ?"), "{line}");
    }

    #[test]
    fn an_unknown_separation_is_a_question_mark() {
        let mut s = safety(SafetyMode::Lost, fdcm_reason::MARKER_LOST);
        s.separation_known = 0;
        s.d_ro_m = 0.0;
        s.fdcm_threshold_m = 0.0;
        let r = Reading {
            safety: fresh(s),
            ..everything()
        };
        let line = render(&r, MAX_WIDTH);
        assert!(
            line.contains("| mode 4 Lost | d_RO ? (FDCM at ?) | FDCM yes: MARKER_LOST |"),
            "{line}"
        );
    }

    #[test]
    fn fdcm_is_shown_with_its_reasons_named() {
        let r = Reading {
            safety: fresh(safety(
                SafetyMode::Critical,
                fdcm_reason::HAND_TOO_CLOSE | fdcm_reason::RELEASE_PENDING,
            )),
            ..everything()
        };
        let line = render(&r, MAX_WIDTH);
        assert!(
            line.contains(
                "| mode 3 Critical | d_RO 0.41 m (FDCM at 0.25 m) | FDCM yes: HAND_TOO_CLOSE|RELEASE_PENDING |"
            ),
            "{line}"
        );
        assert!(
            line.len() <= MAX_WIDTH,
            "{} > {MAX_WIDTH}: {line}",
            line.len()
        );
    }

    #[test]
    fn the_line_keeps_to_its_width() {
        // Every reason at once: those that do not fit are counted.
        let every = fdcm_reason::NAMES.iter().fold(0, |acc, (bit, _)| acc | bit);
        let r = Reading {
            safety: fresh(safety(SafetyMode::Lost, every)),
            ..everything()
        };
        let line = render(&r, MAX_WIDTH);
        assert!(
            line.len() <= MAX_WIDTH,
            "{} > {MAX_WIDTH}: {line}",
            line.len()
        );
        assert!(
            line.contains("| FDCM yes: HAND_TOO_CLOSE|MARKER_LOST +14 |"),
            "{line}"
        );
        // A long run, a supervisor gone quiet: fewer names, its age said.
        let long = Reading {
            elapsed_s: 86_400.0,
            safety: Some(Seen {
                value: safety(SafetyMode::Lost, every),
                age_s: 12.0,
            }),
            task: Some(Task {
                waypoints: 123_456,
                cycles: 9_999,
            }),
            camera: fresh(beat(9_999_999, 9_999_999)),
            ..everything()
        };
        let line = render(&long, MAX_WIDTH);
        assert!(
            line.len() <= MAX_WIDTH,
            "{} > {MAX_WIDTH}: {line}",
            line.len()
        );
        assert!(line.contains("mode 4 Lost (12 s old)"), "{line}");
        assert!(line.contains("FDCM yes"), "{line}");
        // A narrow terminal: reasons counted only, then the line cut.
        let narrow = render(&r, 80);
        assert_eq!(narrow.chars().count(), 80, "{narrow}");
        assert!(
            narrow.contains("FDCM yes (16 reasons)") && narrow.ends_with("..."),
            "{narrow}"
        );
        // Services that cannot be read: said, control's progress still shown.
        let unavailable = Reading {
            unavailable: Some("subscribe to glide/x/safety: ExceedsMaxSupportedSubscribers".into()),
            ..everything()
        };
        let line = render(&unavailable, MAX_WIDTH);
        assert_eq!(
            line,
            "12 s | cycles 1, waypoints 5 | status unavailable: subscribe to glide/x/safety: ExceedsMaxSupportedSubscribers"
        );
    }

    #[test]
    fn fdcm_is_what_device_io_tells_the_arm_once_it_has_said() {
        // The supervisor sees no reason, but device-io holds the arm for a stale override (the
        // watchdog gone): the line says what the arm does.
        let mut r = everything();
        r.arm = Some(ArmAction {
            action: ActionKind::Freedrive,
            reason: fdcm_reason::WATCHDOG_STALE,
        });
        let line = render(&r, MAX_WIDTH);
        assert!(line.contains("| FDCM yes: WATCHDOG_STALE |"), "{line}");
        r.arm = Some(ArmAction {
            action: ActionKind::Stop,
            reason: fdcm_reason::SAFETY_STALE,
        });
        let line = render(&r, MAX_WIDTH);
        assert!(line.contains("| stopped: SAFETY_STALE |"), "{line}");
        r.arm = Some(ArmAction {
            action: ActionKind::JointSpeed,
            reason: 0,
        });
        let line = render(&r, MAX_WIDTH);
        assert!(line.contains("| FDCM no |"), "{line}");
        // The arm's last action from device-io's journal.
        let mut arm = None;
        fold_arm(
            &mut arm,
            &Event::Mode {
                mode: 1,
                d_ro_m: None,
            },
        );
        assert_eq!(arm, None);
        fold_arm(
            &mut arm,
            &Event::RobotAction {
                action: ActionKind::Freedrive,
                reason: fdcm_reason::COMMAND_STALE,
            },
        );
        assert_eq!(
            arm,
            Some(ArmAction {
                action: ActionKind::Freedrive,
                reason: fdcm_reason::COMMAND_STALE
            })
        );
    }

    #[test]
    fn control_journal_is_read_as_it_grows_torn_lines_kept_for_later() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("control.journal.jsonl");
        let mut follower = JournalFollower::new(path.clone(), fold_task);
        assert_eq!(follower.poll(), None, "no journal yet");
        let line = |event: Event| {
            Entry {
                t_ns: 1,
                stage: "control".into(),
                event,
                unix_ns: 0,
                instance: "i".into(),
                run_id: None,
            }
            .to_line()
        };
        let mut file = File::create(&path).expect("journal");
        assert_eq!(follower.poll(), Some(Task::default()));
        let reached = line(Event::WaypointReached { cycles: 0 });
        let (first, rest) = reached.split_at(reached.len() / 2);
        write!(
            file,
            "{}\n{reached}\n{first}",
            line(Event::StageStarted(
                glide_runtime::journal::StartDetails::Plain {}
            ))
        )
        .expect("write");
        assert_eq!(
            follower.poll(),
            Some(Task {
                waypoints: 1,
                cycles: 0
            })
        );
        writeln!(
            file,
            "{rest}\n{}",
            line(Event::WaypointReached { cycles: 1 })
        )
        .expect("write");
        assert_eq!(
            follower.poll(),
            Some(Task {
                waypoints: 3,
                cycles: 1
            })
        );
        assert_eq!(
            follower.poll(),
            Some(Task {
                waypoints: 3,
                cycles: 1
            })
        );
        // Replaced by a shorter one: read again from its start.
        std::fs::write(&path, format!("{reached}\n")).expect("rewrite");
        assert_eq!(
            follower.poll(),
            Some(Task {
                waypoints: 1,
                cycles: 0
            })
        );
    }

    #[test]
    fn the_intro_says_where_the_run_is_and_how_to_watch_it() {
        let dir = Path::new("/r/runs/20250101-000000");
        let lines = intro(dir, "cell", None).join("\n");
        assert!(
            lines.contains("run folder is /r/runs/20250101-000000"),
            "{lines}"
        );
        assert!(
            lines.contains("--live") && lines.contains("ws://127.0.0.1:8765"),
            "{lines}"
        );
        assert!(
            lines.contains("services/start.sh --status --instance cell"),
            "{lines}"
        );
        let live = intro(dir, "cell", Some(9000)).join("\n");
        assert!(
            live.contains("open ws://127.0.0.1:9000 in Foxglove (served once"),
            "{live}"
        );
    }
}
