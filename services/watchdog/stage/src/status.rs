//! The health view: reads the watchdog's [`PipelineStatus`] of a running pipeline and prints
//! each stage's state, pid, restarts, heartbeat age and deadline misses, and beside it what the
//! robot side really does: the robot link (robot states arriving, their rate, the arm's mode),
//! the wearable link, the safety mode and the FDCM reasons in force, and whether each stage (the
//! watchdog too) writes its journal, from its heartbeats. "Robot may move" is said only when the
//! override is released, both links are up and no FDCM reason holds.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use glide_runtime::stage::{SUBSCRIBER_BUFFER, open_pubsub, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, Ipc};
use iceoryx2::prelude::*;
use ipc_types::{
    Heartbeat, OverrideCause, PipelineStatus, RobotLink, RobotMode, RobotState, SafetyMode,
    SafetyState, ServiceNames, StageId, StageState, WearableState, fdcm_reason, monotonic_now_ns,
};

/// How long the view listens to the robot side (robot states at 125–500 Hz, safety states with
/// them, wearable states at 50 Hz): long enough for a rate, short enough to answer at once.
pub const LINK_WINDOW: Duration = Duration::from_millis(500);

/// What the robot side and the stages published while the view listened.
#[derive(Debug, Clone, Copy, Default)]
pub struct Links {
    /// Each stage's newest heartbeat (in [`StageId::ALL`]'s order), for its journal's health.
    pub beats: [Option<Heartbeat>; StageId::ALL.len()],
    /// The newest robot state (device-io publishes one per controller cycle while the link is
    /// up, none while it is down).
    pub robot: Option<RobotState>,
    /// Robot states received in the window.
    pub robot_states: u64,
    /// The newest wearable state.
    pub wearable: Option<WearableState>,
    /// The newest safety state.
    pub safety: Option<SafetyState>,
    /// The newest robot link report of device-io (published while the link is down too).
    pub link: Option<RobotLink>,
    /// How long the view listened, seconds.
    pub window_s: f64,
}

/// Waits up to `wait` for the status of `instance`'s watchdog.
pub fn fetch(instance: &str, wait: Duration) -> Result<PipelineStatus, Fatal> {
    quiet_iceoryx2_logs();
    let names = ServiceNames::new(instance).map_err(Fatal::bad_input)?;
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let service = open_pubsub::<PipelineStatus>(&node, &names.status())?;
    let subscriber = service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.status())))?;
    let until = Instant::now() + wait;
    loop {
        if let Ok(Some(sample)) = subscriber.receive() {
            let mut newest = *sample.payload();
            while let Ok(Some(s)) = subscriber.receive() {
                newest = *s.payload();
            }
            return Ok(newest);
        }
        if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) =
            node.wait(Duration::from_millis(10))
        {
            return Err(Fatal::runtime(
                "interrupted while waiting for the watchdog's status",
            ));
        }
        if Instant::now() >= until {
            return Err(Fatal::runtime(format!(
                "no watchdog of instance '{instance}' is running: nothing on {} within {:.1} s (start it with services/start.sh, or name the instance with --instance)",
                names.status(),
                wait.as_secs_f64()
            )));
        }
    }
}

/// Listens to the robot side of `instance` for `window`.
pub fn fetch_links(instance: &str, window: Duration) -> Result<Links, Fatal> {
    let names = ServiceNames::new(instance).map_err(Fatal::bad_input)?;
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let robot_service = open_pubsub::<RobotState>(&node, &names.robot_state())?;
    let robot_sub = robot_service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.robot_state())))?;
    let wearable_service = open_pubsub::<WearableState>(&node, &names.wearable_state())?;
    let wearable_sub = wearable_service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.wearable_state())))?;
    let link_service = open_pubsub::<RobotLink>(&node, &names.robot_link())?;
    let link_sub = link_service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.robot_link())))?;
    let safety_service = open_pubsub::<SafetyState>(&node, &names.safety())?;
    let safety_sub = safety_service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.safety())))?;
    let mut beat_subs = Vec::new();
    for id in StageId::ALL {
        let name = names.health(id);
        let service = open_pubsub::<Heartbeat>(&node, &name)?;
        beat_subs.push(
            service
                .subscriber_builder()
                .buffer_size(SUBSCRIBER_BUFFER)
                .create()
                .map_err(|e| Fatal::runtime(format!("subscribe to {name}: {e:?}")))?,
        );
    }
    let mut links = Links::default();
    let start = Instant::now();
    while start.elapsed() < window {
        for (sub, beat) in beat_subs.iter().zip(links.beats.iter_mut()) {
            while let Ok(Some(sample)) = sub.receive() {
                *beat = Some(*sample.payload());
            }
        }
        while let Ok(Some(sample)) = robot_sub.receive() {
            links.robot = Some(*sample.payload());
            links.robot_states += 1;
        }
        while let Ok(Some(sample)) = wearable_sub.receive() {
            links.wearable = Some(*sample.payload());
        }
        while let Ok(Some(sample)) = safety_sub.receive() {
            links.safety = Some(*sample.payload());
        }
        while let Ok(Some(sample)) = link_sub.receive() {
            links.link = Some(*sample.payload());
        }
        if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) =
            node.wait(Duration::from_millis(2))
        {
            return Err(Fatal::runtime(
                "interrupted while listening to the robot side",
            ));
        }
    }
    links.window_s = start.elapsed().as_secs_f64();
    Ok(links)
}

/// What device-io says of the link: since when, the controller's version, its own findings.
fn link_detail(link: Option<&RobotLink>, now_ns: u64) -> String {
    let Some(l) = link else { return String::new() };
    let mut out = format!(
        " since {:.1} s ago",
        now_ns.saturating_sub(l.since_ns) as f64 / 1e9
    );
    if l.controller_version.iter().any(|v| *v != 0) {
        let v = l.controller_version;
        out.push_str(&format!(", controller {}.{}.{}.{}", v[0], v[1], v[2], v[3]));
    }
    if l.link_fault != 0 {
        out.push_str(&format!(
            ", held by device-io for {}",
            fdcm_reason::describe(l.link_fault)
        ));
    }
    out
}

/// The robot side as lines of the view, and what holds the robot (empty: nothing).
fn link_lines(links: &Links, now_ns: u64) -> (Vec<String>, Vec<String>) {
    let (mut lines, mut holds) = (Vec::new(), Vec::new());
    let detail = link_detail(links.link.as_ref(), now_ns);
    if let Some(l) = links.link.filter(|l| l.link_fault != 0 && l.connected != 0) {
        holds.push(format!(
            "device-io holds the robot link for {}",
            fdcm_reason::describe(l.link_fault)
        ));
    }
    match links.robot {
        Some(r) if links.robot_states > 0 => {
            let mode = RobotMode::from_u32(r.mode);
            lines.push(format!(
                "robot link:    up{detail}, {:.0} states/s, arm {}, controller time {:.1} s",
                links.robot_states as f64 / links.window_s.max(1e-3),
                mode.map_or_else(
                    || format!("mode {}", r.mode),
                    |m| format!("{m:?}").to_lowercase()
                ),
                r.controller_time_s
            ));
            if mode != Some(RobotMode::Running) {
                holds.push(format!(
                    "the arm is {}",
                    mode.map_or_else(
                        || "in an unknown mode".to_owned(),
                        |m| format!("{m:?}").to_lowercase()
                    )
                ));
            }
        }
        _ => {
            let why = if links.link.is_some_and(|l| l.connected == 0) {
                "device-io is reconnecting"
            } else {
                "the controller is gone or device-io is reconnecting"
            };
            lines.push(format!("robot link:    DOWN{detail}: no robot state from device-io within {:.1} s ({why}; see device-io.log)", links.window_s));
            holds.push("the robot link is down".to_owned());
        }
    }
    match links.wearable {
        Some(w) if w.link_up != 0 => lines.push(format!(
            "wearable link: up, servos {:.2} / {:.2} rad, firmware {:#x}",
            w.servo_angle_rad[0], w.servo_angle_rad[1], w.firmware_version
        )),
        Some(_) => {
            lines.push("wearable link: DOWN (device-io reports the link lost)".to_owned());
            holds.push("the wearable link is down".to_owned());
        }
        None => {
            lines.push(format!(
                "wearable link: unknown: no wearable state within {:.1} s",
                links.window_s
            ));
            holds.push("the wearable link is unknown".to_owned());
        }
    }
    match links.safety {
        Some(s) => {
            let mode = SafetyMode::from_u8(s.mode).map_or_else(
                || format!("mode {}", s.mode),
                |m| format!("mode {} ({m:?})", s.mode),
            );
            let separation = if s.separation_known != 0 {
                format!(
                    ", separation {:.3} m (threshold {:.3} m)",
                    s.d_ro_m, s.fdcm_threshold_m
                )
            } else {
                ", separation unknown".to_owned()
            };
            if s.fdcm != 0 {
                lines.push(format!(
                    "safety:        {mode}, FDCM for {}{separation}",
                    fdcm_reason::describe(s.fdcm_reason)
                ));
                holds.push(format!("FDCM for {}", fdcm_reason::describe(s.fdcm_reason)));
            } else {
                lines.push(format!("safety:        {mode}, no FDCM{separation}"));
            }
        }
        None => {
            lines.push(format!(
                "safety:        unknown: no safety state within {:.1} s",
                links.window_s
            ));
            holds.push("no safety state".to_owned());
        }
    }
    (lines, holds)
}

/// A stage's journal as its newest heartbeat tells it: "ok", or what is held, failed and lost.
fn journal_cell(beat: Option<&Heartbeat>) -> String {
    let Some(b) = beat else {
        return "unknown".to_owned();
    };
    let lost = match b.journal_lost {
        0 => String::new(),
        n => format!(", {n} lost"),
    };
    match (b.journal_pending, b.journal_failed_writes) {
        (0, 0) => format!("ok{lost}"),
        (0, failed) => format!("ok ({failed} writes failed{lost})"),
        (held, failed) => format!("FAILING: {held} held, {failed} writes failed{lost}"),
    }
}

fn age(ns: u64) -> String {
    if ns == u64::MAX {
        "none yet".to_owned()
    } else if ns < 10_000_000_000 {
        format!("{:.0} ms", ns as f64 / 1e6)
    } else {
        format!("{:.0} s", ns as f64 / 1e9)
    }
}

/// The status as a table, ages taken at `now_ns`, with the robot side below it.
pub fn render(instance: &str, status: &PipelineStatus, links: &Links, now_ns: u64) -> String {
    let since_publish = now_ns.saturating_sub(status.stamp.publish_ns);
    let o = &status.override_;
    let verdict = if o.force_fdcm != 0 {
        let stage = StageId::from_u32(o.stage).map_or("pipeline", StageId::as_str);
        let cause = [
            OverrideCause::MissedDeadline,
            OverrideCause::Dead,
            OverrideCause::Exited,
            OverrideCause::Starting,
            OverrideCause::ShuttingDown,
        ]
        .into_iter()
        .find(|c| *c as u32 == o.cause)
        .map_or_else(|| format!("cause {}", o.cause), |c| format!("{c:?}"));
        format!(
            "FDCM forced ({stage}: {cause}) for {:.1} s",
            now_ns.saturating_sub(o.since_ns) as f64 / 1e9
        )
    } else {
        "released".to_owned()
    };
    let (link_lines, holds) = link_lines(links, now_ns);
    let verdict = if o.force_fdcm != 0 {
        verdict
    } else if holds.is_empty() {
        "released (robot may move)".to_owned()
    } else {
        format!("released, but the robot is held: {}", holds.join("; "))
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "instance {instance}: watchdog pid {}, override {verdict}",
        status.watchdog_pid
    );
    for line in link_lines {
        let _ = writeln!(out, "{line}");
    }
    let _ = writeln!(
        out,
        "{:<11} {:<12} {:>8} {:>9} {:>15} {:>16} {:>12}  journal",
        "stage", "state", "pid", "restarts", "heartbeat age", "deadline misses", "allocations"
    );
    let beat = |id: StageId| {
        StageId::ALL
            .iter()
            .position(|s| *s == id)
            .and_then(|i| links.beats[i].as_ref())
    };
    for s in &status.stages {
        let Some(id) = StageId::from_u32(s.stage) else {
            continue;
        };
        let state = StageState::from_u32(s.state).map_or("unknown", StageState::as_str);
        let state = if s.backoff_ns > 0 {
            format!("{state} {:.1}s", s.backoff_ns as f64 / 1e9)
        } else {
            state.to_owned()
        };
        let pid = if s.pid == 0 {
            "-".to_owned()
        } else {
            s.pid.to_string()
        };
        let heartbeat_age = if s.last_heartbeat_age_ns == u64::MAX {
            u64::MAX
        } else {
            s.last_heartbeat_age_ns + since_publish
        };
        let _ = writeln!(
            out,
            "{:<11} {:<12} {:>8} {:>9} {:>15} {:>16} {:>12}  {}",
            id.as_str(),
            state,
            pid,
            s.restarts,
            age(heartbeat_age),
            s.deadline_misses,
            s.allocations,
            journal_cell(beat(id))
        );
    }
    // The watchdog supervises, so it has no row: its own journal on a line.
    let _ = writeln!(
        out,
        "watchdog journal: {}",
        journal_cell(beat(StageId::Watchdog))
    );
    out
}

/// Prints the status of `instance` once.
pub fn print(instance: &str, wait: Duration) -> Result<(), Fatal> {
    use std::io::Write;
    let status = fetch(instance, wait)?;
    // The heartbeat ages as of the status, not of the end of the robot side's window.
    let now_ns = monotonic_now_ns();
    let links = fetch_links(instance, LINK_WINDOW)?;
    // A closed pipe (`| head`) is not an error of ours.
    let _ = write!(
        std::io::stdout(),
        "{}",
        render(instance, &status, &links, now_ns)
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{Override, StageStatus};

    #[test]
    fn the_table_names_every_stage_and_the_override() {
        let mut status = PipelineStatus {
            watchdog_pid: 42,
            ..PipelineStatus::default()
        };
        status.stamp.publish_ns = 10_000_000_000;
        status.override_ = Override {
            force_fdcm: 1,
            stage: StageId::Detector as u32,
            cause: OverrideCause::Exited as u32,
            since_ns: 8_000_000_000,
            ..Override::default()
        };
        status.stages[0] = StageStatus {
            stage: StageId::DeviceIo as u32,
            state: StageState::Healthy as u32,
            pid: 7,
            restarts: 0,
            deadline_misses: 0,
            last_heartbeat_age_ns: 5_000_000,
            backoff_ns: 0,
            allocations: 3,
        };
        status.stages[1] = StageStatus {
            stage: StageId::Detector as u32,
            state: StageState::BackingOff as u32,
            pid: 0,
            restarts: 2,
            deadline_misses: 1,
            last_heartbeat_age_ns: u64::MAX,
            backoff_ns: 500_000_000,
            allocations: 0,
        };
        // device-io cannot write its journal; the watchdog's writes again, 10 events lost.
        let mut links = Links::default();
        let slot = |id: StageId| StageId::ALL.iter().position(|s| *s == id).expect("a stage");
        links.beats[slot(StageId::DeviceIo)] = Some(Heartbeat {
            journal_failed_writes: 3,
            journal_pending: 12,
            ..Heartbeat::default()
        });
        links.beats[slot(StageId::Watchdog)] = Some(Heartbeat {
            journal_failed_writes: 14,
            journal_lost: 10,
            ..Heartbeat::default()
        });
        let text = render("cell", &status, &links, 10_010_000_000);
        assert!(text.contains("watchdog pid 42"), "{text}");
        assert!(
            text.contains("watchdog journal: ok (14 writes failed, 10 lost)"),
            "{text}"
        );
        assert!(
            text.contains("FDCM forced (detector: Exited) for 2.0 s"),
            "{text}"
        );
        let device = text
            .lines()
            .find(|l| l.starts_with("device-io"))
            .expect("device-io row");
        assert!(
            device.contains("healthy")
                && device.contains("15 ms")
                && device.ends_with("FAILING: 12 held, 3 writes failed"),
            "{device}"
        );
        let detector = text
            .lines()
            .find(|l| l.starts_with("detector"))
            .expect("detector row");
        assert!(
            detector.contains("backing-off 0.5s")
                && detector.contains("none yet")
                && detector.contains(" 2 ")
                && detector.ends_with("unknown"),
            "{detector}"
        );
    }

    #[test]
    fn robot_may_move_only_with_both_links_up_and_no_fdcm_reason() {
        let status = PipelineStatus {
            watchdog_pid: 42,
            ..PipelineStatus::default()
        };
        let robot = RobotState {
            mode: RobotMode::Running as u32,
            controller_time_s: 12.0,
            ..RobotState::default()
        };
        let wearable = WearableState {
            link_up: 1,
            servo_angle_rad: [1.57, 1.57],
            ..WearableState::default()
        };
        let safety = SafetyState {
            mode: SafetyMode::Free as u8,
            separation_known: 1,
            d_ro_m: 0.5,
            fdcm_threshold_m: 0.1,
            ..SafetyState::default()
        };
        let up = Links {
            robot: Some(robot),
            robot_states: 250,
            wearable: Some(wearable),
            safety: Some(safety),
            window_s: 0.5,
            link: None,
            ..Links::default()
        };
        let text = render("cell", &status, &up, 0);
        assert!(
            text.contains("override released (robot may move)"),
            "{text}"
        );
        assert!(
            text.contains("robot link:    up, 500 states/s, arm running"),
            "{text}"
        );
        assert!(text.contains("wearable link: up"), "{text}");
        assert!(
            text.contains("safety:        mode 1 (Free), no FDCM, separation 0.500 m"),
            "{text}"
        );

        // With device-io's report: since when, the controller, and its own hold.
        let link = RobotLink {
            connected: 1,
            since_ns: 0,
            controller_version: [5, 12, 0, 1234],
            state_rate_hz: 500.0,
            ..RobotLink::default()
        };
        let reported = Links {
            link: Some(link),
            ..up
        };
        let text = render("cell", &status, &reported, 3_000_000_000);
        assert!(
            text.contains(
                "robot link:    up since 3.0 s ago, controller 5.12.0.1234, 500 states/s"
            ),
            "{text}"
        );
        assert!(text.contains("robot may move"), "{text}");
        let slow = Links {
            link: Some(RobotLink {
                link_fault: fdcm_reason::ROBOT_LINK_SLOW,
                ..link
            }),
            ..up
        };
        let text = render("cell", &status, &slow, 3_000_000_000);
        assert!(
            !text.contains("robot may move")
                && text.contains("held by device-io for ROBOT_LINK_SLOW"),
            "{text}"
        );

        // The controller gone: no robot state at all.
        let down = Links {
            robot: None,
            robot_states: 0,
            ..up
        };
        let text = render("cell", &status, &down, 0);
        assert!(!text.contains("robot may move"), "{text}");
        assert!(
            text.contains("robot link:    DOWN") && text.contains("held: the robot link is down"),
            "{text}"
        );

        // The wearable lost, and the supervisor's reasons named.
        let held = Links {
            wearable: Some(WearableState {
                link_up: 0,
                ..wearable
            }),
            safety: Some(SafetyState {
                fdcm: 1,
                fdcm_reason: fdcm_reason::HAND_TOO_CLOSE | fdcm_reason::RELEASE_PENDING,
                ..safety
            }),
            ..up
        };
        let text = render("cell", &status, &held, 0);
        assert!(!text.contains("robot may move"), "{text}");
        assert!(
            text.contains("wearable link: DOWN")
                && text.contains("FDCM for HAND_TOO_CLOSE|RELEASE_PENDING"),
            "{text}"
        );
    }
}
