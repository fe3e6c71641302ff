//! What the watchdog decides, from what it has seen and the clock — plain logic, no processes
//! and no IPC, so unit tests drive it with made-up times.
//!
//! Each supervised stage is in one [`StageState`]. Heartbeats make a stage healthy; a heartbeat
//! older than the stage's deadline makes it late (one deadline miss); a stage late for
//! `restart_after` is hung and is killed; a stage that exited (or was killed) backs off, then
//! starts again, each back-off twice the previous up to a cap, reset once the stage has been
//! healthy for the hold time. A stage that exits with success on its own (its input ended) is
//! finished and is not restarted.
//!
//! The override — FDCM forced at device-io — is raised at once by any fault and lifted only
//! when every stage, and the watchdog itself, has been healthy for the hold time.

use ipc_types::{
    Override, OverrideCause, SUPERVISED_STAGES, StageId, StageState, StageStatus, Stamp,
};

/// Seconds of the config as the policy's nanoseconds (truncated).
pub fn secs_ns(s: f64) -> u64 {
    (s * 1e9) as u64
}

/// The policy's limits, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Every stage healthy this long before the override is lifted.
    pub hold_ns: u64,
    /// Late this long means hung: kill and restart.
    pub restart_after_ns: u64,
    /// The first heartbeat must arrive within this after a start.
    pub startup_timeout_ns: u64,
    /// The first back-off.
    pub backoff_initial_ns: u64,
    /// The longest back-off.
    pub backoff_max_ns: u64,
}

/// Why a stage is killed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KillReason {
    /// Alive but silent for `restart_after`.
    Hung,
    /// No first heartbeat within the start-up timeout.
    StartupTimeout,
}

impl KillReason {
    /// A short name for the journal.
    pub fn as_str(self) -> &'static str {
        match self {
            KillReason::Hung => "hung",
            KillReason::StartupTimeout => "startup_timeout",
        }
    }
}

/// How a process ended, as the launcher saw it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitKind {
    /// Exit code 0.
    Success,
    /// Another exit code.
    Code(i32),
    /// Killed by this signal.
    Signal(i32),
    /// Gone, how is unknown (a process the watchdog adopted and cannot reap).
    Unknown,
}

impl From<std::process::ExitStatus> for ExitKind {
    fn from(status: std::process::ExitStatus) -> Self {
        use std::os::unix::process::ExitStatusExt;
        match (status.code(), status.signal()) {
            (Some(0), _) => ExitKind::Success,
            (Some(c), _) => ExitKind::Code(c),
            (None, Some(s)) => ExitKind::Signal(s),
            (None, None) => ExitKind::Unknown,
        }
    }
}

impl ExitKind {
    /// How it ended, in words for the journal and the console.
    pub fn describe(self) -> String {
        match self {
            ExitKind::Success => "exit code 0".to_owned(),
            ExitKind::Code(c) => format!("exit code {c}"),
            ExitKind::Signal(s) => format!("signal {s}"),
            ExitKind::Unknown => "gone".to_owned(),
        }
    }
}

/// Something the watchdog did or saw: one journal entry and one console line each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// The first heartbeat after a start, or heartbeats again after being late.
    Healthy { stage: StageId, after_ns: u64 },
    /// The heartbeat is overdue.
    MissedDeadline { stage: StageId, silent_ns: u64 },
    /// The process ended without being asked to.
    Exited { stage: StageId, how: ExitKind },
    /// The stage will be killed (the launcher does it).
    Kill {
        stage: StageId,
        reason: KillReason,
        silent_ns: u64,
    },
    /// The next start is due after `delay_ns`.
    BackingOff { stage: StageId, delay_ns: u64 },
    /// The stage ended its work by itself and stays down.
    Finished { stage: StageId },
    /// The stage exited with the configuration-error code ([`EXIT_BAD_CONFIG`]): restarting it
    /// cannot help, so it stays down and the pipeline is brought down (FDCM first).
    ConfigRefused { stage: StageId },
    /// FDCM forced, for this stage and cause.
    OverrideRaised {
        stage: Option<StageId>,
        cause: OverrideCause,
    },
    /// FDCM released after every stage was healthy for the hold time.
    OverrideLifted { forced_ns: u64 },
    /// The watchdog's own loop ran late by `gap_ns` (it was stopped or starved).
    WatchdogLate { gap_ns: u64 },
}

/// The exit code of a stage that refuses its configuration (bad input, as docs/running.md
/// documents for every binary).
pub const EXIT_BAD_CONFIG: i32 = 2;

/// What the launcher must do now.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Start the stage (its back-off is over).
    Start(StageId),
    /// Kill the stage (SIGKILL, then reap it).
    Kill(StageId),
}

#[derive(Debug, Clone, Copy)]
struct Tracked {
    id: StageId,
    deadline_ns: u64,
    state: StageState,
    pid: u32,
    starts: u32,
    misses: u64,
    started_ns: u64,
    last_beat_ns: Option<u64>,
    last_seq: u64,
    healthy_since_ns: u64,
    next_start_ns: u64,
    backoff_ns: u64,
    allocations: u64,
}

/// The watchdog's judgement of the whole pipeline.
#[derive(Debug, Clone)]
pub struct Policy {
    limits: Limits,
    stages: [Tracked; SUPERVISED_STAGES],
    /// The override: `Some((stage, cause, since_ns))` while FDCM is forced.
    forced: Option<(Option<StageId>, OverrideCause, u64)>,
    /// The watchdog itself has run on time since this.
    self_ok_since_ns: u64,
    shutting_down: bool,
    /// The first stage that refused its configuration.
    refused: Option<StageId>,
}

impl Policy {
    /// A policy for `stages` (id and heartbeat deadline, ns, in launch order), none started
    /// yet, FDCM forced with cause `Starting` since `now_ns`.
    pub fn new(limits: Limits, stages: [(StageId, u64); SUPERVISED_STAGES], now_ns: u64) -> Self {
        let stages = stages.map(|(id, deadline_ns)| Tracked {
            id,
            deadline_ns,
            state: StageState::BackingOff,
            pid: 0,
            starts: 0,
            misses: 0,
            started_ns: now_ns,
            last_beat_ns: None,
            last_seq: 0,
            healthy_since_ns: now_ns,
            next_start_ns: now_ns,
            backoff_ns: limits.backoff_initial_ns,
            allocations: 0,
        });
        Self {
            limits,
            stages,
            forced: Some((None, OverrideCause::Starting, now_ns)),
            self_ok_since_ns: now_ns,
            shutting_down: false,
            refused: None,
        }
    }

    fn tracked(&mut self, stage: StageId) -> Option<&mut Tracked> {
        self.stages.iter_mut().find(|t| t.id == stage)
    }

    fn raise(
        &mut self,
        stage: Option<StageId>,
        cause: OverrideCause,
        now_ns: u64,
        events: &mut Vec<Event>,
    ) {
        let since = self.forced.map_or(now_ns, |(_, _, since)| since);
        self.forced = Some((stage, cause, since));
        events.push(Event::OverrideRaised { stage, cause });
    }

    /// The stage was started (or adopted) as process `pid`.
    pub fn on_started(&mut self, stage: StageId, pid: u32, now_ns: u64) {
        if let Some(t) = self.tracked(stage) {
            t.state = StageState::Starting;
            t.pid = pid;
            t.starts += 1;
            t.started_ns = now_ns;
            t.last_beat_ns = None;
            t.last_seq = 0;
        }
    }

    /// The stage could not be started at all (e.g. its binary vanished): it backs off as if it
    /// had exited.
    pub fn on_start_failed(&mut self, stage: StageId, now_ns: u64, events: &mut Vec<Event>) {
        self.back_off(stage, now_ns, events);
        self.raise(Some(stage), OverrideCause::Exited, now_ns, events);
    }

    /// Heartbeat number `seq` from process `pid`, sent at `beat_ns`, reporting `allocations`
    /// (only the newest is seen when several arrived between two rounds). Heartbeats from
    /// another process than the tracked one (a leftover sample of a dead one) are ignored.
    #[allow(clippy::too_many_arguments)]
    pub fn on_heartbeat(
        &mut self,
        stage: StageId,
        pid: u32,
        seq: u64,
        beat_ns: u64,
        allocations: u64,
        now_ns: u64,
        events: &mut Vec<Event>,
    ) {
        let Some(t) = self.tracked(stage) else { return };
        if pid != t.pid
            || !matches!(
                t.state,
                StageState::Starting | StageState::Healthy | StageState::Late
            )
        {
            return;
        }
        // Our own receive time bounds a heartbeat from a clock ahead of ours.
        let beat_ns = beat_ns.min(now_ns);
        if t.last_beat_ns.is_some_and(|last| beat_ns < last) {
            return;
        }
        let previous = t.last_beat_ns.unwrap_or(t.started_ns);
        // Beats sent since the previous one seen: the gap is shared among them.
        let beats = seq.saturating_sub(t.last_seq).max(1);
        t.last_seq = seq;
        t.last_beat_ns = Some(beat_ns);
        t.allocations = allocations;
        if now_ns.saturating_sub(beat_ns) > t.deadline_ns {
            return; // Already overdue when it arrived: changes nothing.
        }
        let gap_ns = beat_ns.saturating_sub(previous);
        if t.state == StageState::Healthy && gap_ns / beats > t.deadline_ns {
            // Late and back before a round saw it late (the watchdog was off the CPU): still a
            // missed deadline, and the hold starts again.
            t.misses += 1;
            t.healthy_since_ns = now_ns;
            events.push(Event::MissedDeadline {
                stage,
                silent_ns: gap_ns,
            });
            self.raise(Some(stage), OverrideCause::MissedDeadline, now_ns, events);
        } else if t.state != StageState::Healthy {
            t.state = StageState::Healthy;
            t.healthy_since_ns = now_ns;
            events.push(Event::Healthy {
                stage,
                after_ns: gap_ns,
            });
        }
    }

    /// The stage's process ended.
    pub fn on_exited(
        &mut self,
        stage: StageId,
        how: ExitKind,
        now_ns: u64,
        events: &mut Vec<Event>,
    ) {
        let shutting_down = self.shutting_down;
        let Some(t) = self.tracked(stage) else { return };
        if t.state == StageState::Stopping || shutting_down {
            t.state = StageState::Stopping;
            t.pid = 0;
            return;
        }
        events.push(Event::Exited { stage, how });
        if how == ExitKind::Success {
            t.state = StageState::Finished;
            t.pid = 0;
            events.push(Event::Finished { stage });
        } else if how == ExitKind::Code(EXIT_BAD_CONFIG) {
            t.state = StageState::Finished;
            t.pid = 0;
            events.push(Event::ConfigRefused { stage });
            self.refused.get_or_insert(stage);
        } else {
            self.back_off(stage, now_ns, events);
        }
        self.raise(Some(stage), OverrideCause::Exited, now_ns, events);
    }

    fn back_off(&mut self, stage: StageId, now_ns: u64, events: &mut Vec<Event>) {
        let max = self.limits.backoff_max_ns;
        let Some(t) = self.tracked(stage) else { return };
        t.state = StageState::BackingOff;
        t.pid = 0;
        t.next_start_ns = now_ns + t.backoff_ns;
        events.push(Event::BackingOff {
            stage,
            delay_ns: t.backoff_ns,
        });
        t.backoff_ns = (t.backoff_ns * 2).min(max);
    }

    /// The watchdog's own loop ran `gap_ns` since its previous round; longer than its own
    /// deadline means it could not watch, so nothing it saw in between counts as healthy.
    pub fn on_own_gap(
        &mut self,
        gap_ns: u64,
        own_deadline_ns: u64,
        now_ns: u64,
        events: &mut Vec<Event>,
    ) {
        if gap_ns > own_deadline_ns && !self.shutting_down {
            self.self_ok_since_ns = now_ns;
            events.push(Event::WatchdogLate { gap_ns });
            self.raise(
                Some(StageId::Watchdog),
                OverrideCause::MissedDeadline,
                now_ns,
                events,
            );
        }
    }

    /// Judges every stage at `now_ns`: deadlines, hung stages, back-offs that ended, and the
    /// override. Decisions go to the launcher; events to the journal.
    pub fn tick(&mut self, now_ns: u64, decisions: &mut Vec<Decision>, events: &mut Vec<Event>) {
        if self.shutting_down {
            return;
        }
        let limits = self.limits;
        let mut raise: Option<(StageId, OverrideCause)> = None;
        for t in self.stages.iter_mut() {
            match t.state {
                StageState::Starting => {
                    if now_ns.saturating_sub(t.started_ns) > limits.startup_timeout_ns {
                        events.push(Event::Kill {
                            stage: t.id,
                            reason: KillReason::StartupTimeout,
                            silent_ns: now_ns - t.started_ns,
                        });
                        decisions.push(Decision::Kill(t.id));
                        raise = Some((t.id, OverrideCause::MissedDeadline));
                    }
                }
                StageState::Healthy | StageState::Late => {
                    let last = t.last_beat_ns.unwrap_or(t.started_ns);
                    let silent = now_ns.saturating_sub(last);
                    if silent > limits.restart_after_ns {
                        events.push(Event::Kill {
                            stage: t.id,
                            reason: KillReason::Hung,
                            silent_ns: silent,
                        });
                        decisions.push(Decision::Kill(t.id));
                        raise = Some((t.id, OverrideCause::MissedDeadline));
                    } else if silent > t.deadline_ns && t.state == StageState::Healthy {
                        t.state = StageState::Late;
                        t.misses += 1;
                        events.push(Event::MissedDeadline {
                            stage: t.id,
                            silent_ns: silent,
                        });
                        raise = Some((t.id, OverrideCause::MissedDeadline));
                    } else if t.state == StageState::Healthy
                        && now_ns.saturating_sub(t.healthy_since_ns) >= limits.hold_ns
                    {
                        // Healthy for a hold time: the next failure starts the back-off afresh.
                        t.backoff_ns = limits.backoff_initial_ns;
                    }
                }
                StageState::BackingOff => {
                    if now_ns >= t.next_start_ns {
                        decisions.push(Decision::Start(t.id));
                    }
                }
                StageState::Finished | StageState::Stopping => {}
            }
        }
        if let Some((stage, cause)) = raise {
            self.raise(Some(stage), cause, now_ns, events);
        }
        if let Some((_, _, since)) = self.forced {
            let all_held = self.stages.iter().all(|t| {
                t.state == StageState::Healthy
                    && now_ns.saturating_sub(t.healthy_since_ns) >= limits.hold_ns
            });
            if all_held && now_ns.saturating_sub(self.self_ok_since_ns) >= limits.hold_ns {
                self.forced = None;
                events.push(Event::OverrideLifted {
                    forced_ns: now_ns.saturating_sub(since),
                });
            }
        }
    }

    /// The earliest time after `now_ns` at which [`Policy::tick`] could judge differently
    /// with no new input: a heartbeat deadline or the restart limit running out, a start-up
    /// timeout, a back-off ending, a hold completing. The watchdog sleeps until then at most.
    pub fn next_due_ns(&self, now_ns: u64) -> Option<u64> {
        if self.shutting_down {
            return None;
        }
        let limits = self.limits;
        let mut due: Option<u64> = None;
        let mut at = |t_ns: u64| {
            if t_ns > now_ns {
                due = Some(due.map_or(t_ns, |d| d.min(t_ns)));
            }
        };
        for t in &self.stages {
            match t.state {
                StageState::Starting => at(t
                    .started_ns
                    .saturating_add(limits.startup_timeout_ns)
                    .saturating_add(1)),
                StageState::Healthy | StageState::Late => {
                    let last = t.last_beat_ns.unwrap_or(t.started_ns);
                    at(last
                        .saturating_add(limits.restart_after_ns)
                        .saturating_add(1));
                    if t.state == StageState::Healthy {
                        at(last.saturating_add(t.deadline_ns).saturating_add(1));
                        at(t.healthy_since_ns.saturating_add(limits.hold_ns));
                    }
                }
                StageState::BackingOff => at(t.next_start_ns.max(now_ns.saturating_add(1))),
                StageState::Finished | StageState::Stopping => {}
            }
        }
        if self.forced.is_some() {
            at(self.self_ok_since_ns.saturating_add(limits.hold_ns));
        }
        due
    }

    /// The watchdog was asked to stop: FDCM from now on, exits expected.
    /// The first stage that refused its configuration, if one did: the pipeline must stop.
    pub fn config_refused(&self) -> Option<StageId> {
        self.refused
    }

    pub fn begin_shutdown(&mut self, now_ns: u64, events: &mut Vec<Event>) {
        if !self.shutting_down {
            self.shutting_down = true;
            self.raise(None, OverrideCause::ShuttingDown, now_ns, events);
        }
    }

    /// Marks a stage as being stopped on purpose (its exit is not a fault).
    pub fn on_stopping(&mut self, stage: StageId) {
        if let Some(t) = self.tracked(stage) {
            t.state = StageState::Stopping;
        }
    }

    /// The override to publish now.
    pub fn override_at(&self, now_ns: u64) -> Override {
        let stamp = Stamp {
            publish_ns: now_ns,
            ..Stamp::default()
        };
        match self.forced {
            Some((stage, cause, since_ns)) => Override {
                stamp,
                force_fdcm: 1,
                stage: stage.map_or(0, |s| s as u32),
                cause: cause as u32,
                since_ns,
                ..Override::default()
            },
            None => Override {
                stamp,
                ..Override::default()
            },
        }
    }

    /// True while FDCM is forced.
    pub fn is_forced(&self) -> bool {
        self.forced.is_some()
    }

    /// The state of `stage`.
    pub fn state(&self, stage: StageId) -> Option<StageState> {
        self.stages.iter().find(|t| t.id == stage).map(|t| t.state)
    }

    /// Restarts of `stage` so far (starts after the first).
    pub fn restarts(&self, stage: StageId) -> u32 {
        self.stages
            .iter()
            .find(|t| t.id == stage)
            .map_or(0, |t| t.starts.saturating_sub(1))
    }

    /// The health view's rows at `now_ns`.
    pub fn status_at(&self, now_ns: u64) -> [StageStatus; SUPERVISED_STAGES] {
        self.stages.map(|t| StageStatus {
            stage: t.id as u32,
            state: t.state as u32,
            pid: t.pid,
            restarts: t.starts.saturating_sub(1),
            deadline_misses: t.misses,
            last_heartbeat_age_ns: t
                .last_beat_ns
                .map_or(u64::MAX, |b| now_ns.saturating_sub(b)),
            backoff_ns: if t.state == StageState::BackingOff {
                t.next_start_ns.saturating_sub(now_ns)
            } else {
                0
            },
            allocations: t.allocations,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000 * MS;

    fn limits() -> Limits {
        Limits {
            hold_ns: S,
            restart_after_ns: S,
            startup_timeout_ns: 10 * S,
            backoff_initial_ns: 250 * MS,
            backoff_max_ns: 2 * S,
        }
    }

    const ORDER: [StageId; 5] = [
        StageId::DeviceIo,
        StageId::Supervisor,
        StageId::Control,
        StageId::Detector,
        StageId::Camera,
    ];

    fn policy() -> Policy {
        Policy::new(limits(), ORDER.map(|s| (s, 200 * MS)), 0)
    }

    /// Starts every stage at `t` as pid 100 + index.
    fn start_all(p: &mut Policy, t: u64) {
        let (mut d, mut e) = (Vec::new(), Vec::new());
        p.tick(t, &mut d, &mut e);
        assert_eq!(
            d,
            ORDER.map(Decision::Start).to_vec(),
            "every stage is due at once"
        );
        for (i, s) in ORDER.iter().enumerate() {
            p.on_started(*s, 100 + i as u32, t);
        }
    }

    /// Every stage beats every 20 ms from `from` to `to`; returns the events.
    fn beat_all(p: &mut Policy, from: u64, to: u64, skip: Option<StageId>) -> Vec<Event> {
        beat_all_deciding(p, from, to, skip).0
    }

    /// As [`beat_all`], also returning the decisions.
    fn beat_all_deciding(
        p: &mut Policy,
        from: u64,
        to: u64,
        skip: Option<StageId>,
    ) -> (Vec<Event>, Vec<Decision>) {
        let (mut d, mut e) = (Vec::new(), Vec::new());
        let mut t = from;
        while t <= to {
            for (i, s) in ORDER.iter().enumerate() {
                if Some(*s) != skip {
                    p.on_heartbeat(*s, 100 + i as u32, t / (20 * MS), t, 0, t, &mut e);
                }
            }
            p.tick(t, &mut d, &mut e);
            t += 20 * MS;
        }
        (e, d)
    }

    #[test]
    fn the_override_is_lifted_only_after_every_stage_held_healthy() {
        let mut p = policy();
        start_all(&mut p, 0);
        assert!(p.is_forced());
        let events = beat_all(&mut p, 100 * MS, 1_080 * MS, None);
        assert!(p.is_forced(), "healthy since 100 ms: not yet held for 1 s");
        assert_eq!(
            events
                .iter()
                .filter(|e| matches!(e, Event::Healthy { .. }))
                .count(),
            5
        );
        let events = beat_all(&mut p, 1_100 * MS, 1_200 * MS, None);
        assert!(!p.is_forced());
        assert!(events.contains(&Event::OverrideLifted {
            forced_ns: 1_100 * MS
        }));
        let o = p.override_at(1_200 * MS);
        assert_eq!((o.force_fdcm, o.cause, o.stage), (0, 0, 0));
    }

    #[test]
    fn a_stage_that_refuses_its_config_is_not_restarted_and_stops_the_pipeline() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 100 * MS, 1_200 * MS, None);
        let mut events = Vec::new();
        p.on_exited(
            StageId::Camera,
            ExitKind::Code(EXIT_BAD_CONFIG),
            1_300 * MS,
            &mut events,
        );
        assert!(
            events.contains(&Event::ConfigRefused {
                stage: StageId::Camera
            }),
            "{events:?}"
        );
        assert!(p.is_forced(), "FDCM first");
        assert_eq!(p.config_refused(), Some(StageId::Camera));
        // No restart, however long one waits; any other crash code still backs off.
        let (mut d, mut e) = (Vec::new(), Vec::new());
        p.tick(60 * S, &mut d, &mut e);
        assert!(!d.contains(&Decision::Start(StageId::Camera)), "{d:?}");
        let mut q = policy();
        start_all(&mut q, 0);
        let mut events = Vec::new();
        q.on_exited(StageId::Camera, ExitKind::Code(1), 1_300 * MS, &mut events);
        assert_eq!(q.config_refused(), None);
        assert!(
            events.iter().any(|e| matches!(
                e,
                Event::BackingOff {
                    stage: StageId::Camera,
                    ..
                }
            )),
            "{events:?}"
        );
    }

    #[test]
    fn the_next_due_time_is_the_first_deadline_to_run_out() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        // Every stage beat at 2 s with a 200 ms deadline: due just after 2.2 s, and a tick
        // then finds the silent detector late.
        let due = p.next_due_ns(2 * S + 10 * MS).expect("something is due");
        assert_eq!(due, 2 * S + 200 * MS + 1);
        let (mut d, mut e) = (Vec::new(), Vec::new());
        p.tick(due, &mut d, &mut e);
        assert!(
            e.iter().any(|e| matches!(e, Event::MissedDeadline { .. })),
            "{e:?}"
        );
        // Late stages are next due at the restart limit.
        let after = p.next_due_ns(due).expect("the restart limit");
        assert!(
            after > due && after <= 2 * S + limits().restart_after_ns + 1,
            "{after}"
        );
    }

    #[test]
    fn a_missed_deadline_raises_at_once_and_recovery_holds() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        assert!(!p.is_forced());
        // The detector stops beating at 2 s; the 2.22 s tick finds it 220 ms silent.
        let events = beat_all(
            &mut p,
            2 * S + 20 * MS,
            2 * S + 220 * MS,
            Some(StageId::Detector),
        );
        assert!(
            events.contains(&Event::MissedDeadline {
                stage: StageId::Detector,
                silent_ns: 220 * MS
            }),
            "{events:?}"
        );
        assert!(p.is_forced());
        let o = p.override_at(2 * S + 220 * MS);
        assert_eq!(
            (o.force_fdcm, o.stage, o.cause),
            (
                1,
                StageId::Detector as u32,
                OverrideCause::MissedDeadline as u32
            )
        );
        assert_eq!(o.since_ns, 2 * S + 220 * MS);
        assert_eq!(p.state(StageId::Detector), Some(StageState::Late));
        // Back after 500 ms of silence (a SIGSTOP shorter than restart_after): not restarted,
        // FDCM held a further hold time.
        let events = beat_all(&mut p, 2 * S + 500 * MS, 3 * S + 480 * MS, None);
        assert!(events.iter().any(|e| matches!(
            e,
            Event::Healthy {
                stage: StageId::Detector,
                ..
            }
        )));
        assert!(!events.iter().any(|e| matches!(e, Event::Kill { .. })));
        assert!(p.is_forced());
        beat_all(&mut p, 3 * S + 500 * MS, 3 * S + 520 * MS, None);
        assert!(!p.is_forced());
        assert_eq!(p.restarts(StageId::Detector), 0);
        assert_eq!(p.status_at(4 * S)[3].deadline_misses, 1);
    }

    #[test]
    fn a_late_heartbeat_seen_only_after_it_arrived_is_still_a_miss() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        assert!(!p.is_forced());
        // The camera beat at 2.0 s, then not until 2.33 s; the watchdog's next round is at
        // 2.34 s (it was off the CPU), when the newest beat is 10 ms old.
        let mut e = Vec::new();
        p.on_heartbeat(
            StageId::Camera,
            104,
            101,
            2 * S + 330 * MS,
            0,
            2 * S + 340 * MS,
            &mut e,
        );
        assert!(
            e.contains(&Event::MissedDeadline {
                stage: StageId::Camera,
                silent_ns: 330 * MS
            }),
            "{e:?}"
        );
        assert!(p.is_forced());
        assert_eq!(p.status_at(2 * S + 340 * MS)[4].deadline_misses, 1);
        // Several beats seen as one after the watchdog's own stall: not the stage's fault.
        beat_all(&mut p, 2 * S + 360 * MS, 4 * S, None);
        let mut e = Vec::new();
        p.on_heartbeat(
            StageId::Detector,
            103,
            4 * S / (20 * MS) + 20,
            4 * S + 400 * MS,
            0,
            4 * S + 400 * MS,
            &mut e,
        );
        assert!(e.is_empty(), "{e:?}");
    }

    #[test]
    fn a_hung_stage_is_killed_and_restarted_after_its_back_off() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        let events = beat_all(
            &mut p,
            2 * S + 20 * MS,
            3 * S + 20 * MS,
            Some(StageId::Control),
        );
        assert!(
            events.contains(&Event::Kill {
                stage: StageId::Control,
                reason: KillReason::Hung,
                silent_ns: S + 20 * MS
            }),
            "{events:?}"
        );
        // The launcher killed and reaped it.
        let mut e = Vec::new();
        p.on_exited(
            StageId::Control,
            ExitKind::Signal(9),
            3 * S + 20 * MS,
            &mut e,
        );
        assert!(e.contains(&Event::BackingOff {
            stage: StageId::Control,
            delay_ns: 250 * MS
        }));
        let (mut d, mut e) = (Vec::new(), Vec::new());
        p.tick(3 * S + 200 * MS, &mut d, &mut e);
        assert!(d.is_empty(), "still backing off");
        p.tick(3 * S + 280 * MS, &mut d, &mut e);
        assert_eq!(d, vec![Decision::Start(StageId::Control)]);
        p.on_started(StageId::Control, 999, 3 * S + 280 * MS);
        assert_eq!(p.restarts(StageId::Control), 1);
        // A leftover heartbeat of the old process changes nothing.
        p.on_heartbeat(
            StageId::Control,
            102,
            1,
            3 * S + 300 * MS,
            0,
            3 * S + 300 * MS,
            &mut e,
        );
        assert_eq!(p.state(StageId::Control), Some(StageState::Starting));
        p.on_heartbeat(
            StageId::Control,
            999,
            1,
            3 * S + 400 * MS,
            0,
            3 * S + 400 * MS,
            &mut e,
        );
        assert_eq!(p.state(StageId::Control), Some(StageState::Healthy));
        assert!(p.is_forced());
    }

    #[test]
    fn a_crash_loop_backs_off_exponentially_to_the_cap_and_holds_fdcm() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        let mut t = 2 * S;
        let mut delays = Vec::new();
        for _ in 0..6 {
            let mut e = Vec::new();
            p.on_exited(StageId::Camera, ExitKind::Code(1), t, &mut e);
            let Some(Event::BackingOff { delay_ns, .. }) = e
                .iter()
                .find(|e| matches!(e, Event::BackingOff { .. }))
                .copied()
            else {
                panic!("{e:?}")
            };
            delays.push(delay_ns / MS);
            let (_, mut d) =
                beat_all_deciding(&mut p, t + 20 * MS, t + delay_ns - 1, Some(StageId::Camera));
            assert!(d.is_empty(), "nothing starts during the back-off: {d:?}");
            t += delay_ns;
            p.tick(t, &mut d, &mut Vec::new());
            assert_eq!(
                d,
                vec![Decision::Start(StageId::Camera)],
                "only the crashing stage starts, once its back-off is over"
            );
            p.on_started(StageId::Camera, 500, t);
            assert!(p.is_forced());
        }
        assert_eq!(delays, vec![250, 500, 1000, 2000, 2000, 2000]);
        assert_eq!(p.restarts(StageId::Camera), 6);
        for s in &ORDER[..4] {
            assert_eq!(p.restarts(*s), 0);
        }
    }

    #[test]
    fn backoff_resets_after_a_healthy_hold() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, S, None);
        let mut e = Vec::new();
        p.on_exited(StageId::Camera, ExitKind::Code(1), S, &mut e);
        p.on_started(StageId::Camera, 104, S + 250 * MS);
        p.on_exited(StageId::Camera, ExitKind::Code(1), S + 260 * MS, &mut e);
        assert!(e.contains(&Event::BackingOff {
            stage: StageId::Camera,
            delay_ns: 500 * MS
        }));
        p.on_started(StageId::Camera, 104, S + 760 * MS);
        beat_all(&mut p, S + 780 * MS, 3 * S, None);
        let mut e = Vec::new();
        p.on_exited(StageId::Camera, ExitKind::Signal(9), 3 * S, &mut e);
        assert!(
            e.contains(&Event::BackingOff {
                stage: StageId::Camera,
                delay_ns: 250 * MS
            }),
            "{e:?}"
        );
    }

    #[test]
    fn success_means_finished_and_fdcm_stays() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        let mut e = Vec::new();
        p.on_exited(StageId::Camera, ExitKind::Success, 2 * S, &mut e);
        assert!(e.contains(&Event::Finished {
            stage: StageId::Camera
        }));
        let events = beat_all(&mut p, 2 * S, 10 * S, Some(StageId::Camera));
        assert!(p.is_forced());
        assert!(
            !events
                .iter()
                .any(|e| matches!(e, Event::OverrideLifted { .. }))
        );
        let (_, d) = beat_all_deciding(&mut p, 10 * S, 11 * S, Some(StageId::Camera));
        assert!(d.is_empty(), "a finished stage is not restarted");
        assert_eq!(p.override_at(11 * S).cause, OverrideCause::Exited as u32);
    }

    #[test]
    fn a_stage_that_never_beats_is_killed_at_the_startup_timeout() {
        let mut p = policy();
        start_all(&mut p, 0);
        let events = beat_all(&mut p, 0, 10 * S + 20 * MS, Some(StageId::Detector));
        assert!(events.iter().any(|e| matches!(
            e,
            Event::Kill {
                stage: StageId::Detector,
                reason: KillReason::StartupTimeout,
                ..
            }
        )));
        assert!(p.is_forced());
    }

    #[test]
    fn the_watchdog_running_late_holds_fdcm_a_hold_time() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        assert!(!p.is_forced());
        let mut e = Vec::new();
        p.on_own_gap(600 * MS, 200 * MS, 2 * S + 600 * MS, &mut e);
        assert!(e.contains(&Event::WatchdogLate { gap_ns: 600 * MS }));
        assert_eq!(p.override_at(0).stage, StageId::Watchdog as u32);
        beat_all(&mut p, 2 * S + 600 * MS, 3 * S + 580 * MS, None);
        assert!(p.is_forced());
        beat_all(&mut p, 3 * S + 600 * MS, 3 * S + 620 * MS, None);
        assert!(!p.is_forced());
        // A gap within the deadline is not a fault.
        let mut e = Vec::new();
        p.on_own_gap(150 * MS, 200 * MS, 4 * S, &mut e);
        assert!(e.is_empty());
    }

    #[test]
    fn shutdown_forces_fdcm_and_exits_are_expected() {
        let mut p = policy();
        start_all(&mut p, 0);
        beat_all(&mut p, 0, 2 * S, None);
        let mut e = Vec::new();
        p.begin_shutdown(2 * S, &mut e);
        assert_eq!(
            p.override_at(2 * S).cause,
            OverrideCause::ShuttingDown as u32
        );
        let mut e = Vec::new();
        p.on_exited(StageId::Control, ExitKind::Success, 2 * S, &mut e);
        assert!(e.is_empty(), "{e:?}");
        let (mut d, mut e) = (Vec::new(), Vec::new());
        p.tick(5 * S, &mut d, &mut e);
        assert!(d.is_empty() && e.is_empty());
    }
}
