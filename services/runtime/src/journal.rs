//! The run journal: one JSON line per safety-relevant event (mode changes, FDCM entry and exit
//! and why, overrides, stage starts and stops), stamped with `CLOCK_MONOTONIC` (`t_ns`, what
//! every deadline and message stamp uses) and, for a person correlating it with other records,
//! the wall clock (`unix_ns`), the pipeline's instance and the run's id (`run_id`, from
//! [`RUN_ID_ENV`], which `services/start.sh` sets to the run folder's name; absent without it).
//! Each stage appends to a file of its own; `services/start.sh` merges them in time order into
//! the run's `journal.jsonl`.
//!
//! [`Event`] is the one definition of what a journal holds: the stages write it, and
//! `glide-report`, `pipeline-bench` and the end-to-end tests read it back as [`Entry`]. A line's
//! `event` field is the variant's name in snake case ([`Event::name`]); the variant's fields
//! follow it in the same object.
//!
//! **A journal survives a full disk.** Each line is written whole from memory (one `write` of
//! the serialised line, the rest of a short write resumed where it stopped), so a failed write
//! leaves no line torn unless the process dies in it. A line that cannot be written is kept, with
//! every later one, in memory ([`PENDING_LINES`] at most; beyond that the oldest are dropped and
//! counted) and written again at the next event and at every heartbeat ([`retry_pending`]). The
//! first failure is said on stderr at once; the counts travel in the stage's heartbeat
//! ([`health`], `ipc_types::Heartbeat`'s journal fields), so the console says it even when the
//! log beside the journal cannot be written either; and once the journal writes again, a
//! [`Event::JournalResumed`] line says how many events came late and how many were lost.
//! Readers ([`parse_lines`]) skip a torn last line (a killed writer) and a malformed line, and
//! say which.

use std::collections::VecDeque;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, Weak};
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};

/// The journal cannot be opened.
#[derive(Debug, thiserror::Error)]
#[error("cannot open journal {path}: {source}")]
pub struct JournalError {
    /// The file.
    pub path: PathBuf,
    /// What the OS said.
    pub source: std::io::Error,
}

/// The environment variable naming the run a stage belongs to (every process of a run
/// inherits it from `services/start.sh`).
pub const RUN_ID_ENV: &str = "GLIDE_RUN_ID";

/// The most lines a journal holds in memory while its file cannot be written (about 200 bytes
/// each): minutes of a stage's events, not hours.
pub const PENDING_LINES: usize = 4096;

/// How often the heartbeat retries a journal's held lines at most.
const RETRY_EVERY: Duration = Duration::from_millis(200);

/// A stage's journal (or none).
pub struct Journal {
    out: Option<Arc<Mutex<Writer>>>,
}

/// The file of a journal and the lines it could not take yet.
struct Writer {
    file: File,
    path: PathBuf,
    stage: &'static str,
    instance: String,
    run_id: Option<String>,
    /// Lines not yet wholly written, oldest first; the front's first `written` bytes are on disk.
    pending: VecDeque<Vec<u8>>,
    written: usize,
    /// Writes that failed since the journal was opened.
    failed_writes: u64,
    /// Lines dropped because `pending` was full, since the journal was opened.
    lost: u64,
    /// The failure now in progress (None: none): the lines held in memory at its last failed
    /// write, and `lost` when it began.
    failing: Option<(u64, u64)>,
    last_retry: Option<Instant>,
}

/// What the journals of this process could not write: the heartbeat's journal fields.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct JournalHealth {
    /// Writes that failed since the journals were opened.
    pub failed_writes: u64,
    /// Lines held in memory now, not yet written.
    pub pending: u64,
    /// Lines dropped for want of room in memory since the journals were opened.
    pub lost: u64,
}

/// The open journals of this process (the heartbeat retries them and reports their health).
static OPEN: Mutex<Vec<Weak<Mutex<Writer>>>> = Mutex::new(Vec::new());

/// Calls `f` on each open journal of this process. Allocates nothing: the stage runtime calls it
/// with every heartbeat, and a stage's steady state allocates only for what it journals.
fn for_each_writer(mut f: impl FnMut(&mut Writer)) {
    let mut open = OPEN.lock().unwrap_or_else(|e| e.into_inner());
    open.retain(|w| w.strong_count() > 0);
    for w in open.iter().filter_map(Weak::upgrade) {
        f(&mut w.lock().unwrap_or_else(|e| e.into_inner()));
    }
}

/// The journals' counts, summed over this process's open journals.
pub fn health() -> JournalHealth {
    let mut h = JournalHealth::default();
    for_each_writer(|w| {
        h.failed_writes += w.failed_writes;
        h.pending += w.pending.len() as u64;
        h.lost += w.lost;
    });
    h
}

/// Writes the lines this process's journals hold in memory, if any, at most every
/// [`RETRY_EVERY`] (the stage runtime calls it with every heartbeat).
pub fn retry_pending() {
    for_each_writer(|w| {
        if w.pending.is_empty() || w.last_retry.is_some_and(|t| t.elapsed() < RETRY_EVERY) {
            return;
        }
        w.last_retry = Some(Instant::now());
        w.flush();
    });
}

impl Writer {
    /// Queues `event`, stamped now, and writes what it can.
    fn record(&mut self, event: &Event) {
        let entry = EntryRef {
            t_ns: ipc_types::monotonic_now_ns(),
            stage: self.stage,
            event,
            unix_ns: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_nanos() as u64),
            instance: &self.instance,
            run_id: self.run_id.as_deref(),
        };
        // An entry is plain data (strings, numbers, options): it always serialises.
        let Ok(mut line) = serde_json::to_vec(&entry) else {
            return;
        };
        line.push(b'\n');
        self.pending.push_back(line);
        if self.pending.len() > PENDING_LINES {
            // The oldest line not partly written goes: its event is lost, and counted.
            let oldest = usize::from(self.written > 0);
            self.pending.remove(oldest);
            self.lost += 1;
        }
        self.flush();
    }

    /// Writes the held lines, oldest first, until one fails.
    fn flush(&mut self) {
        while let Some(front) = self.pending.front() {
            match self.file.write(&front[self.written..]) {
                Ok(0) => {
                    self.failed(std::io::Error::from(std::io::ErrorKind::WriteZero));
                    return;
                }
                Ok(n) => {
                    self.written += n;
                    if self.written == front.len() {
                        self.pending.pop_front();
                        self.written = 0;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.failed(e);
                    return;
                }
            }
        }
        if let Some((held, lost_before)) = self.failing.take() {
            let lost = self.lost - lost_before;
            crate::say_err!(
                "{}: journal {}: written again ({held} events came late, {lost} were lost)",
                self.stage,
                self.path.display()
            );
            self.record(&Event::JournalResumed {
                held,
                lost,
                failed_writes: self.failed_writes,
            });
        }
    }

    fn failed(&mut self, e: std::io::Error) {
        self.failed_writes += 1;
        let held = self.pending.len() as u64;
        let lost_before = match self.failing {
            Some((_, before)) => before,
            None => {
                // Said once a failure (the next lines may not reach the log either: the heartbeat
                // carries the counts on).
                crate::say_err!(
                    "{}: journal {}: {e}; its events are held in memory (at most {PENDING_LINES}) and written again at the next event and heartbeat",
                    self.stage,
                    self.path.display()
                );
                self.lost
            }
        };
        self.failing = Some((held, lost_before));
    }
}

impl Journal {
    /// Appends to `path` the events of `stage` of the pipeline `instance`, or journals nothing
    /// when `None`.
    pub fn open(
        path: Option<&Path>,
        stage: &'static str,
        instance: &str,
    ) -> Result<Self, JournalError> {
        let out = match path {
            None => None,
            Some(p) => {
                let file = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|source| JournalError {
                        path: p.to_owned(),
                        source,
                    })?;
                let writer = Arc::new(Mutex::new(Writer {
                    file,
                    path: p.to_owned(),
                    stage,
                    instance: instance.to_owned(),
                    run_id: std::env::var(RUN_ID_ENV).ok().filter(|id| !id.is_empty()),
                    pending: VecDeque::new(),
                    written: 0,
                    failed_writes: 0,
                    lost: 0,
                    failing: None,
                    last_retry: None,
                }));
                OPEN.lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .push(Arc::downgrade(&writer));
                Some(writer)
            }
        };
        Ok(Self { out })
    }

    /// Records `event`, written at once (a crash must not lose it); held in memory and written
    /// again later when the file cannot take it (a journal that cannot be written must not stop
    /// a safety stage, nor lose its record).
    pub fn event(&mut self, event: &Event) {
        if let Some(out) = self.out.as_ref() {
            out.lock().unwrap_or_else(|e| e.into_inner()).record(event);
        }
    }
}

/// One safety-relevant event, as a stage journals it (`event` is the variant's name in snake
/// case). Times are in milliseconds where the field says `_ms`, distances in metres (`_m`), in
/// the robot's base frame; `reason` fields are `ipc_types::fdcm_reason` bits; `subject` names the
/// stage a watchdog event is about (`StageId::as_str`).
#[derive(
    Debug, Clone, PartialEq, Serialize, Deserialize, strum::IntoStaticStr, strum::VariantNames,
)]
#[serde(tag = "event", rename_all = "snake_case")]
#[strum(serialize_all = "snake_case")]
pub enum Event {
    /// A stage is up (written by every stage, with what it started with).
    StageStarted(StartDetails),
    /// A stage stopped cleanly (written by every stage, with its counts).
    StageStopped(StageSummary),

    // The safety supervisor.
    /// The safety mode changed (1 free … 4 lost, `ipc_types::SafetyMode`).
    Mode {
        /// The new mode.
        mode: u8,
        /// The closest hand–arm separation then, m (none without a hand).
        d_ro_m: Option<f64>,
    },
    /// The supervisor asked for FDCM.
    FdcmEntered {
        /// Why (`fdcm_reason` bits).
        reason: u32,
        /// The separation then, m.
        d_ro_m: Option<f64>,
        /// The separation below which FDCM is required, m (the speed-and-separation bound).
        threshold_m: Option<f64>,
        /// The arm's link closest to the person.
        arm_link: Option<String>,
    },
    /// The supervisor released FDCM.
    FdcmLeft {
        /// The separation then, m.
        d_ro_m: Option<f64>,
    },
    /// FDCM holds for another reason.
    FdcmReason {
        /// The reasons now (`fdcm_reason` bits).
        reason: u32,
    },
    /// The pipeline's latency broke its bound.
    PipelineLate {
        /// The latency that broke it, s.
        latency_s: Option<f64>,
    },

    // APF control.
    /// The task's waypoint was reached.
    WaypointReached {
        /// Task cycles completed so far.
        cycles: u32,
    },
    /// The controller's case changed (avoidance types 1 and 2 alternating is not journalled).
    ControlCase {
        /// The case now.
        case: ControlCaseName,
        /// Why the controller holds FDCM (`fdcm_reason` bits; 0 while it drives).
        reason: u32,
    },

    // Device I/O.
    /// What device-io sent the robot changed.
    RobotAction {
        /// The command kind.
        action: ActionKind,
        /// Why FDCM or stop (`fdcm_reason` bits; 0 for joint speeds).
        reason: u32,
    },
    /// A held FDCM reason came back before its release: the link comes and goes.
    LinkFlapping {
        /// The reason held.
        reason: u32,
        /// Flaps so far.
        flaps: u64,
    },
    /// The robot link failed.
    RobotLinkLost {
        /// The driver's error.
        why: String,
    },
    /// The robot link is back.
    RobotLinkBack,
    /// The robot's state arrives slower than the configured rate.
    RobotLinkSlow {
        /// The driver's complaint.
        why: String,
    },
    /// The robot's state rate is back within bounds.
    RobotLinkRateOk,
    /// Something the robot driver reported (connection, program upload, refusals).
    RobotNotice {
        /// The driver's words.
        text: String,
    },
    /// Something the wearable driver reported.
    WearableNotice {
        /// The driver's words.
        text: String,
    },
    /// The wearable's link came up.
    WearableLinkUp {
        /// What a loss of the link does (`wearable.on_link_loss`).
        policy: String,
    },
    /// The wearable's link was lost.
    WearableLinkLost {
        /// What the loss does (`wearable.on_link_loss`).
        policy: String,
    },

    // The watchdog.
    /// A stage left running by this run's previous watchdog was taken over.
    StageAdopted {
        /// The stage.
        subject: String,
        /// Its process.
        pid: u32,
    },
    /// A stage was started.
    StageLaunched {
        /// The stage.
        subject: String,
        /// Its process.
        pid: u32,
        /// How often it was restarted before (0 for the first start).
        restarts: u32,
    },
    /// Something the launcher reported about a start (e.g. a priority refused).
    LaunchNotice {
        /// The stage.
        subject: String,
        /// The launcher's words.
        text: String,
    },
    /// A stage could not be started.
    LaunchFailed {
        /// The stage.
        subject: String,
        /// Why.
        error: String,
    },
    /// The watchdog is stopping the pipeline.
    Stopping {
        /// Whether device-io confirmed FDCM before the stages were stopped.
        freedrive_confirmed: bool,
    },
    /// A stage was stopped at the pipeline's stop.
    StageStop {
        /// The stage.
        subject: String,
        /// How it ended.
        how: String,
        /// Whether it had to be killed.
        killed: bool,
    },
    /// A stage became healthy.
    StageHealthy {
        /// The stage.
        subject: String,
        /// Its time since start or since it went unhealthy, ms.
        gap_ms: f64,
    },
    /// A stage missed its heartbeat deadline.
    MissedDeadline {
        /// The stage.
        subject: String,
        /// How long it had been silent, ms.
        silent_ms: f64,
    },
    /// A stage's process ended.
    StageExited {
        /// The stage.
        subject: String,
        /// How it ended.
        how: String,
    },
    /// A stage was killed.
    StageKilled {
        /// The stage.
        subject: String,
        /// Why (`hung`, `never_started`, …).
        reason: String,
        /// How long it had been silent, ms.
        silent_ms: f64,
    },
    /// A stage restarts after a back-off.
    BackingOff {
        /// The stage.
        subject: String,
        /// The back-off, ms.
        delay_ms: f64,
    },
    /// A stage ended by itself (its input ended): not restarted.
    StageFinished {
        /// The stage.
        subject: String,
    },
    /// The watchdog forced FDCM.
    OverrideRaised {
        /// The stage that caused it (`none` for the pipeline as a whole).
        subject: String,
        /// Why (`Late`, `Dead`, `Starting`, `ShuttingDown`, …).
        cause: String,
    },
    /// The watchdog released FDCM.
    OverrideLifted {
        /// How long it was forced, ms.
        forced_ms: f64,
    },
    /// A stage refused its configuration: the pipeline stops.
    ConfigRefused {
        /// The stage.
        subject: String,
    },
    /// The watchdog itself ran late.
    WatchdogLate {
        /// Its gap, ms.
        gap_ms: f64,
    },

    // Any writer of a journal, and the recorder.
    /// The journal is written again after its file could not take it (a full disk): the
    /// events held in memory meanwhile follow this line's predecessors, written late.
    JournalResumed {
        /// Events held in memory and written late.
        held: u64,
        /// Events dropped for want of room in memory.
        lost: u64,
        /// Writes that failed since the journal was opened.
        failed_writes: u64,
    },
    /// The recorder stopped recording before the run ended (its file complete up to here);
    /// the pipeline runs on.
    RecordingStopped {
        /// Why: the disk's free space under `[record] min_free_mb`, or the write that failed.
        why: String,
        /// The free space of the recording's file system then, MB (none when not known).
        free_mb: Option<f64>,
    },
}

impl Event {
    /// The `event` field's value for this event.
    pub fn name(&self) -> &'static str {
        self.into()
    }

    /// Whether `name` is the name of an event (the tests check the names they look for).
    pub fn is_name(name: &str) -> bool {
        Self::names().contains(&name)
    }

    /// Every event's name, as the `event` field spells it.
    pub fn names() -> &'static [&'static str] {
        <Self as strum::VariantNames>::VARIANTS
    }

    /// The stage a watchdog event is about (its `subject`), for the events that name one.
    pub fn subject(&self) -> Option<&str> {
        match self {
            Event::StageAdopted { subject, .. }
            | Event::StageLaunched { subject, .. }
            | Event::LaunchNotice { subject, .. }
            | Event::LaunchFailed { subject, .. }
            | Event::StageStop { subject, .. }
            | Event::StageHealthy { subject, .. }
            | Event::MissedDeadline { subject, .. }
            | Event::StageExited { subject, .. }
            | Event::StageKilled { subject, .. }
            | Event::BackingOff { subject, .. }
            | Event::StageFinished { subject }
            | Event::OverrideRaised { subject, .. }
            | Event::ConfigRefused { subject } => Some(subject),
            _ => None,
        }
    }

    /// The FDCM reasons (`ipc_types::fdcm_reason` bits) an event carries, for the events that
    /// carry them (0 where the event says "none": a joint-speed action, a driving case).
    pub fn fdcm_reason(&self) -> Option<u32> {
        match self {
            Event::FdcmEntered { reason, .. }
            | Event::FdcmReason { reason }
            | Event::ControlCase { reason, .. }
            | Event::RobotAction { reason, .. }
            | Event::LinkFlapping { reason, .. } => Some(*reason),
            _ => None,
        }
    }
}

/// What a stage says when it starts (the fields of `stage_started`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StartDetails {
    /// The camera: its source.
    Camera {
        /// `FrameSource::describe`.
        source: String,
    },
    /// Device I/O: how it runs.
    DeviceIo {
        /// Whether the robot program requires the watchdog's override to move.
        watchdog_override_required: bool,
        /// Whether a wearable is connected.
        wearable: bool,
    },
    /// The watchdog: what it found.
    Watchdog {
        /// Dead iceoryx2 nodes it cleaned up.
        dead_nodes_cleaned: u64,
        /// Stages it adopted from this run's previous watchdog.
        adopted: u64,
        /// Its own SCHED_FIFO priority (0: refused).
        realtime_priority: u8,
    },
    /// The detector, the supervisor and control say nothing more (last: it matches any line).
    Plain {},
}

/// A stage's counts when it stops (the fields of `stage_stopped`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StageSummary {
    /// The safety supervisor.
    Supervisor {
        /// Verdicts published.
        messages: u64,
        /// Times FDCM was entered.
        fdcm_entries: u64,
        /// Time in modes 1–4, s.
        mode_time_s: [f64; 4],
        /// The smallest separation seen, m (none if no hand was seen).
        min_d_ro_m: Option<f64>,
        /// The mean separation, m.
        mean_d_ro_m: Option<f64>,
        /// Lost frames bridged by the observation before them (`safety.marker_lost_grace_s`).
        #[serde(default)]
        lost_frames_bridged: u64,
    },
    /// APF control.
    Control {
        /// Commands published.
        messages: u64,
        /// ... of them FDCM.
        freedrive_commands: u64,
        /// Task cycles completed.
        task_cycles: u32,
        /// Waypoints reached, every cycle's (0 in journals from before it was counted).
        #[serde(default)]
        waypoints_reached: u64,
        /// Waypoints in one cycle of the task (0 in journals from before it was said).
        #[serde(default)]
        task_waypoints: u32,
        /// The TCP's path length, m.
        tcp_path_m: f64,
    },
    /// Marker detection.
    Detector {
        /// Frames observed.
        messages: u64,
        /// ... with the hand's marker visible.
        visible: u64,
        /// Frames skipped (a newer one waiting).
        dropped: u64,
        /// Frames refused (a malformed header).
        rejected: u64,
    },
    /// Camera capture.
    Camera {
        /// Frames published.
        messages: u64,
        /// Frames dropped.
        dropped: u64,
        /// The rate achieved, Hz.
        rate_hz: f64,
    },
    /// Device I/O.
    DeviceIo {
        /// Robot cycles.
        messages: u64,
        /// ... of them in FDCM.
        freedrive_cycles: u64,
    },
    /// The watchdog.
    Watchdog {
        /// Stage restarts.
        restarts: u32,
        /// Stages killed at the stop.
        killed_at_stop: u32,
    },
}

/// The control case named in `control_case`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlCaseName {
    /// FDCM (no case).
    Freedrive,
    /// Going to the waypoint (eq. 1).
    Position,
    /// Avoiding, type 1 (eq. 4).
    AvoidType1,
    /// Avoiding, type 2 (eq. 5).
    AvoidType2,
    /// Critical: stopped at the hand.
    Critical,
}

/// The robot command kind named in `robot_action`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionKind {
    /// Joint speeds.
    JointSpeed,
    /// Free Drive Control Mode.
    Freedrive,
    /// A protective stop.
    Stop,
}

/// One line of a journal: when, which stage, of which run, and the event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// `CLOCK_MONOTONIC`, ns.
    pub t_ns: u64,
    /// The stage that wrote it.
    pub stage: String,
    /// What happened.
    #[serde(flatten)]
    pub event: Event,
    /// The wall clock, ns since the Unix epoch.
    #[serde(default)]
    pub unix_ns: u64,
    /// The pipeline's instance.
    #[serde(default)]
    pub instance: String,
    /// The run (the run folder's name), when started by `services/start.sh`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<String>,
}

impl Entry {
    /// Parses one journal line.
    pub fn parse(line: &str) -> Result<Self, serde_json::Error> {
        serde_json::from_str(line)
    }

    /// The line as written.
    pub fn to_line(&self) -> String {
        // An entry is plain data (strings, numbers, options): it always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// The borrowed form of [`Entry`] the writer serialises (same fields, same order).
#[derive(Serialize)]
struct EntryRef<'a> {
    t_ns: u64,
    stage: &'a str,
    #[serde(flatten)]
    event: &'a Event,
    unix_ns: u64,
    instance: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    run_id: Option<&'a str>,
}

/// A journal file that cannot be read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct ReadError {
    /// The file.
    pub path: PathBuf,
    /// What the OS said.
    pub source: std::io::Error,
}

/// A line of a journal that is not an entry, which the readers skip.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SkippedLine {
    /// 1-based line number.
    pub line: usize,
    /// The file's last line, cut short (no newline after it): a writer killed in its write.
    pub torn: bool,
    /// What serde said (the unknown event, the missing field, the end of the input).
    pub why: String,
}

impl std::fmt::Display for SkippedLine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.torn {
            write!(
                f,
                "line {}: the last line is torn (its writer was killed in its write, or the power failed); skipped",
                self.line
            )
        } else {
            write!(
                f,
                "line {}: not a journal entry of this build ({}); skipped",
                self.line, self.why
            )
        }
    }
}

/// A journal's entries, in file order, and the lines that were none.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JournalText {
    /// The entries.
    pub entries: Vec<Entry>,
    /// The lines skipped.
    pub skipped: Vec<SkippedLine>,
}

/// The journal file `path`: its entries and the lines skipped (blank lines are neither).
pub fn read_file(path: &Path) -> Result<JournalText, ReadError> {
    use std::io::Read as _;
    let fail = |source| ReadError {
        path: path.to_owned(),
        source,
    };
    let mut file = std::fs::File::open(path).map_err(fail)?;
    // A device or a pipe where a journal should be would be read for ever (/dev/zero) or wait
    // for ever (a FIFO): only a regular file is a journal.
    if !file.metadata().map_err(fail)?.is_file() {
        return Err(fail(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file (a device, a pipe or a folder)",
        )));
    }
    let mut text = String::new();
    file.read_to_string(&mut text).map_err(fail)?;
    Ok(parse_lines(&text))
}

/// The entries of `text` and the lines that are none: a last line with no newline after it
/// that does not parse is torn, any other that does not parse is malformed.
pub fn parse_lines(text: &str) -> JournalText {
    let mut out = JournalText::default();
    let last = text.lines().count();
    for (i, l) in text.lines().enumerate() {
        if l.trim().is_empty() {
            continue;
        }
        match Entry::parse(l) {
            Ok(entry) => out.entries.push(entry),
            Err(e) => out.skipped.push(SkippedLine {
                line: i + 1,
                torn: i + 1 == last && !text.ends_with('\n'),
                why: e.to_string(),
            }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One of every event (and of every start and stop shape).
    fn every_event() -> Vec<Event> {
        let s = || "camera".to_owned();
        vec![
            Event::StageStarted(StartDetails::Camera {
                source: "simulated workcell".into(),
            }),
            Event::StageStarted(StartDetails::DeviceIo {
                watchdog_override_required: true,
                wearable: false,
            }),
            Event::StageStarted(StartDetails::Watchdog {
                dead_nodes_cleaned: 1,
                adopted: 0,
                realtime_priority: 40,
            }),
            Event::StageStarted(StartDetails::Plain {}),
            Event::StageStopped(StageSummary::Supervisor {
                messages: 9,
                fdcm_entries: 2,
                mode_time_s: [1.0, 2.0, 0.5, 0.25],
                min_d_ro_m: None,
                mean_d_ro_m: Some(0.4),
                lost_frames_bridged: 3,
            }),
            Event::StageStopped(StageSummary::Control {
                messages: 9,
                freedrive_commands: 1,
                task_cycles: 2,
                waypoints_reached: 13,
                task_waypoints: 6,
                tcp_path_m: 3.5,
            }),
            Event::StageStopped(StageSummary::Detector {
                messages: 9,
                visible: 8,
                dropped: 1,
                rejected: 0,
            }),
            Event::StageStopped(StageSummary::Camera {
                messages: 9,
                dropped: 0,
                rate_hz: 30.0,
            }),
            Event::StageStopped(StageSummary::DeviceIo {
                messages: 9,
                freedrive_cycles: 3,
            }),
            Event::StageStopped(StageSummary::Watchdog {
                restarts: 1,
                killed_at_stop: 0,
            }),
            Event::Mode {
                mode: 2,
                d_ro_m: Some(0.3),
            },
            Event::FdcmEntered {
                reason: 4,
                d_ro_m: None,
                threshold_m: Some(0.1),
                arm_link: Some("forearm".into()),
            },
            Event::FdcmLeft { d_ro_m: Some(0.5) },
            Event::FdcmReason { reason: 8 },
            Event::PipelineLate {
                latency_s: Some(0.2),
            },
            Event::WaypointReached { cycles: 3 },
            Event::ControlCase {
                case: ControlCaseName::AvoidType1,
                reason: 0,
            },
            Event::RobotAction {
                action: ActionKind::Freedrive,
                reason: 1,
            },
            Event::LinkFlapping {
                reason: 1,
                flaps: 2,
            },
            Event::RobotLinkLost { why: "eof".into() },
            Event::RobotLinkBack,
            Event::RobotLinkSlow { why: "slow".into() },
            Event::RobotLinkRateOk,
            Event::RobotNotice {
                text: "connected".into(),
            },
            Event::WearableNotice {
                text: "paired".into(),
            },
            Event::WearableLinkUp {
                policy: "Warn".into(),
            },
            Event::WearableLinkLost {
                policy: "Freedrive".into(),
            },
            Event::StageAdopted {
                subject: s(),
                pid: 7,
            },
            Event::StageLaunched {
                subject: s(),
                pid: 7,
                restarts: 1,
            },
            Event::LaunchNotice {
                subject: s(),
                text: "no priority".into(),
            },
            Event::LaunchFailed {
                subject: s(),
                error: "no binary".into(),
            },
            Event::Stopping {
                freedrive_confirmed: true,
            },
            Event::StageStop {
                subject: s(),
                how: "exit 0".into(),
                killed: false,
            },
            Event::StageHealthy {
                subject: s(),
                gap_ms: 1.5,
            },
            Event::MissedDeadline {
                subject: s(),
                silent_ms: 210.0,
            },
            Event::StageExited {
                subject: s(),
                how: "signal 9".into(),
            },
            Event::StageKilled {
                subject: s(),
                reason: "hung".into(),
                silent_ms: 300.0,
            },
            Event::BackingOff {
                subject: s(),
                delay_ms: 500.0,
            },
            Event::StageFinished { subject: s() },
            Event::OverrideRaised {
                subject: s(),
                cause: "Late".into(),
            },
            Event::OverrideLifted { forced_ms: 1200.0 },
            Event::ConfigRefused { subject: s() },
            Event::WatchdogLate { gap_ms: 60.0 },
            Event::JournalResumed {
                held: 12,
                lost: 0,
                failed_writes: 3,
            },
            Event::RecordingStopped {
                why: "the disk has 63 MB free, under [record] min_free_mb 64".into(),
                free_mb: Some(63.0),
            },
        ]
    }

    #[test]
    fn a_torn_last_line_and_a_malformed_line_are_skipped_and_named() {
        let line = |e: &Event| {
            serde_json::to_string(&EntryRef {
                t_ns: 5,
                stage: "control",
                event: e,
                unix_ns: 0,
                instance: "t",
                run_id: None,
            })
            .expect("an entry serialises")
        };
        let good = line(&Event::WaypointReached { cycles: 1 });
        let text = format!(
            "{good}\n{{\"t_ns\":7,\"event\":\"no_such\"}}\n\n{good}\n{}",
            &good[..40]
        );
        let read = parse_lines(&text);
        assert_eq!(read.entries.len(), 2);
        assert_eq!(read.skipped.len(), 2, "{:?}", read.skipped);
        let (bad, torn) = (&read.skipped[0], &read.skipped[1]);
        assert_eq!((bad.line, bad.torn), (2, false));
        assert!(
            bad.to_string().starts_with("line 2: not a journal entry"),
            "{bad}"
        );
        assert_eq!((torn.line, torn.torn), (5, true));
        assert!(torn.to_string().contains("torn"), "{torn}");
        // The same cut line with its newline is no torn line: the writer finished it so.
        let read = parse_lines(&format!("{good}\n{}\n", &good[..40]));
        assert_eq!(read.skipped.len(), 1);
        assert!(!read.skipped[0].torn);
    }

    #[test]
    fn a_full_disk_holds_the_events_in_memory_and_writes_them_when_there_is_room() {
        // /dev/full fails every write with ENOSPC, as a full disk does.
        if !Path::new("/dev/full").exists() {
            eprintln!("skipped: no /dev/full here");
            return;
        }
        let mut journal =
            Journal::open(Some(Path::new("/dev/full")), "control", "t").expect("open");
        for cycles in 0..3 {
            journal.event(&Event::WaypointReached { cycles });
        }
        let writer = journal.out.clone().expect("a writer");
        {
            let w = writer.lock().expect("lock");
            assert_eq!((w.pending.len(), w.failing), (3, Some((3, 0))));
            assert!(w.failed_writes >= 3);
        }
        assert!(health().pending >= 3);
        // Room again: the file behind the journal becomes a real one.
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("control.journal.jsonl");
        writer.lock().expect("lock").file = File::create(&path).expect("create");
        journal.event(&Event::WaypointReached { cycles: 3 });
        let read = read_file(&path).expect("readable");
        assert_eq!(read.skipped, []);
        let events: Vec<&Event> = read.entries.iter().map(|e| &e.event).collect();
        assert_eq!(events.len(), 5, "{events:?}");
        for (cycles, e) in events[..4].iter().enumerate() {
            assert_eq!(
                **e,
                Event::WaypointReached {
                    cycles: cycles as u32
                }
            );
        }
        assert!(
            matches!(events[4], Event::JournalResumed { held: 3, lost: 0, failed_writes } if *failed_writes >= 3),
            "{:?}",
            events[4]
        );
        assert!(writer.lock().expect("lock").pending.is_empty());
    }

    #[test]
    fn beyond_its_room_a_failing_journal_drops_the_oldest_events_and_counts_them() {
        if !Path::new("/dev/full").exists() {
            eprintln!("skipped: no /dev/full here");
            return;
        }
        let mut journal = Journal::open(Some(Path::new("/dev/full")), "camera", "t").expect("open");
        for cycles in 0..(PENDING_LINES as u32 + 10) {
            journal.event(&Event::WaypointReached { cycles });
        }
        let writer = journal.out.clone().expect("a writer");
        {
            let w = writer.lock().expect("lock");
            assert_eq!((w.pending.len(), w.lost), (PENDING_LINES, 10));
            // The newest are kept.
            let newest = String::from_utf8_lossy(w.pending.back().expect("a line")).into_owned();
            assert!(
                newest.contains(&format!("\"cycles\":{}", PENDING_LINES + 9)),
                "{newest}"
            );
        }
        // Room again: what was kept is written, and the line after it says what was lost.
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("camera.journal.jsonl");
        writer.lock().expect("lock").file = File::create(&path).expect("create");
        retry_pending();
        let read = read_file(&path).expect("readable");
        assert_eq!(read.entries.len(), PENDING_LINES + 1);
        assert!(
            matches!(
                read.entries.last().map(|e| &e.event),
                Some(Event::JournalResumed { held, lost: 10, .. }) if *held == PENDING_LINES as u64
            ),
            "{:?}",
            read.entries.last()
        );
        // The count since it was opened stays for the heartbeat.
        assert_eq!(writer.lock().expect("lock").lost, 10);
    }

    #[test]
    fn every_event_is_written_with_its_name_and_read_back_the_same() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join("camera.journal.jsonl");
        let mut journal = Journal::open(Some(&path), "camera", "test").expect("open");
        let events = every_event();
        for e in &events {
            journal.event(e);
        }
        let text = std::fs::read_to_string(&path).expect("read");
        let read = read_file(&path).expect("readable");
        assert_eq!(read.skipped, [], "every line is an entry");
        let entries = read.entries;
        assert_eq!(entries.len(), events.len());
        for ((entry, event), line) in entries.iter().zip(&events).zip(text.lines()) {
            assert_eq!(&entry.event, event, "{line}");
            assert_eq!(
                (entry.stage.as_str(), entry.instance.as_str()),
                ("camera", "test")
            );
            let value: serde_json::Value = serde_json::from_str(line).expect("json");
            assert_eq!(value["event"], event.name(), "{line}");
            assert!(line.starts_with("{\"t_ns\":"), "{line}");
            assert_eq!(entry.to_line(), line);
        }
        // Every name the enum has is covered above.
        let written: std::collections::BTreeSet<&str> = events.iter().map(Event::name).collect();
        let all: std::collections::BTreeSet<&str> = <Event as strum::VariantNames>::VARIANTS
            .iter()
            .copied()
            .collect();
        assert_eq!(written, all);
        assert!(Event::is_name("fdcm_entered") && !Event::is_name("fdcm_enterd"));
    }

    #[test]
    fn the_subject_and_the_reasons_are_read_from_the_events_that_have_them() {
        let value = |e: &Event| serde_json::to_value(e).expect("an event serialises");
        let subjects: Vec<&str> = every_event()
            .iter()
            .filter_map(|e| e.subject().map(|_| e.name()))
            .collect();
        let with_subject: Vec<&str> = every_event()
            .iter()
            .filter(|e| value(e).get("subject").is_some())
            .map(Event::name)
            .collect();
        assert_eq!(
            subjects, with_subject,
            "subject() misses an event that has one, or invents one"
        );
        let reasons: Vec<&str> = every_event()
            .iter()
            .filter_map(|e| e.fdcm_reason().map(|_| e.name()))
            .collect();
        let with_reason: Vec<&str> = every_event()
            .iter()
            .filter(|e| {
                value(e)
                    .get("reason")
                    .is_some_and(serde_json::Value::is_u64)
            })
            .map(Event::name)
            .collect();
        assert_eq!(
            reasons, with_reason,
            "fdcm_reason() misses an event that has reason bits, or invents them"
        );
    }

    #[test]
    fn a_line_that_is_no_event_is_skipped_with_its_line_number() {
        let text = "{\"t_ns\":1,\"stage\":\"x\",\"event\":\"robot_link_back\"}\n\n{\"t_ns\":2,\"stage\":\"x\",\"event\":\"no_such_event\"}\n";
        let read = parse_lines(text);
        assert_eq!(read.entries.len(), 1);
        let [skipped] = read.skipped.as_slice() else {
            panic!("{:?}", read.skipped)
        };
        assert_eq!((skipped.line, skipped.torn), (3, false));
        assert!(skipped.why.contains("no_such_event"), "{skipped:?}");
        let missing = "{\"t_ns\":1,\"stage\":\"x\",\"event\":\"mode\"}\n";
        assert_eq!(
            parse_lines(missing).skipped.len(),
            1,
            "a mode without its mode"
        );
    }
}
