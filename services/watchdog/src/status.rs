//! The health view: reads the watchdog's [`PipelineStatus`] of a running pipeline and prints
//! each stage's state, pid, restarts, heartbeat age and deadline misses.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use glide_runtime::stage::{open_pubsub, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, Ipc};
use iceoryx2::prelude::*;
use ipc_types::{OverrideCause, PipelineStatus, ServiceNames, StageId, StageState, monotonic_now_ns};

/// Waits up to `wait` for the status of `instance`'s watchdog.
pub fn fetch(instance: &str, wait: Duration) -> Result<PipelineStatus, Fatal> {
    quiet_iceoryx2_logs();
    let names = ServiceNames::new(instance).map_err(Fatal::bad_input)?;
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let service = open_pubsub::<PipelineStatus>(&node, &names.status())?;
    let subscriber = service.subscriber_builder().create().map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.status())))?;
    let until = Instant::now() + wait;
    loop {
        if let Ok(Some(sample)) = subscriber.receive() {
            let mut newest = *sample.payload();
            while let Ok(Some(s)) = subscriber.receive() {
                newest = *s.payload();
            }
            return Ok(newest);
        }
        if let Err(iceoryx2::node::NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(10)) {
            return Err(Fatal::runtime("interrupted while waiting for the watchdog's status"));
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

fn age(ns: u64) -> String {
    if ns == u64::MAX {
        "none yet".to_owned()
    } else if ns < 10_000_000_000 {
        format!("{:.0} ms", ns as f64 / 1e6)
    } else {
        format!("{:.0} s", ns as f64 / 1e9)
    }
}

/// The status as a table, ages taken at `now_ns`.
pub fn render(instance: &str, status: &PipelineStatus, now_ns: u64) -> String {
    let since_publish = now_ns.saturating_sub(status.stamp.publish_ns);
    let o = &status.override_;
    let verdict = if o.force_fdcm != 0 {
        let stage = StageId::from_u32(o.stage).map_or("pipeline", StageId::as_str);
        let cause = [OverrideCause::MissedDeadline, OverrideCause::Dead, OverrideCause::Exited, OverrideCause::Starting, OverrideCause::ShuttingDown]
            .into_iter()
            .find(|c| *c as u32 == o.cause)
            .map_or_else(|| format!("cause {}", o.cause), |c| format!("{c:?}"));
        format!("FDCM forced ({stage}: {cause}) for {:.1} s", now_ns.saturating_sub(o.since_ns) as f64 / 1e9)
    } else {
        "released (robot may move)".to_owned()
    };
    let mut out = String::new();
    let _ = writeln!(out, "instance {instance}: watchdog pid {}, override {verdict}", status.watchdog_pid);
    let _ = writeln!(out, "{:<11} {:<12} {:>8} {:>9} {:>15} {:>16} {:>12}", "stage", "state", "pid", "restarts", "heartbeat age", "deadline misses", "allocations");
    for s in &status.stages {
        let Some(id) = StageId::from_u32(s.stage) else { continue };
        let state = StageState::from_u32(s.state).map_or("unknown", StageState::as_str);
        let state = if s.backoff_ns > 0 { format!("{state} {:.1}s", s.backoff_ns as f64 / 1e9) } else { state.to_owned() };
        let pid = if s.pid == 0 { "-".to_owned() } else { s.pid.to_string() };
        let heartbeat_age = if s.last_heartbeat_age_ns == u64::MAX { u64::MAX } else { s.last_heartbeat_age_ns + since_publish };
        let _ = writeln!(out, "{:<11} {:<12} {:>8} {:>9} {:>15} {:>16} {:>12}", id.as_str(), state, pid, s.restarts, age(heartbeat_age), s.deadline_misses, s.allocations);
    }
    out
}

/// Prints the status of `instance` once.
pub fn print(instance: &str, wait: Duration) -> Result<(), Fatal> {
    use std::io::Write;
    let status = fetch(instance, wait)?;
    // A closed pipe (`| head`) is not an error of ours.
    let _ = write!(std::io::stdout(), "{}", render(instance, &status, monotonic_now_ns()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{Override, StageStatus};

    #[test]
    fn the_table_names_every_stage_and_the_override() {
        let mut status = PipelineStatus { watchdog_pid: 42, ..PipelineStatus::default() };
        status.stamp.publish_ns = 10_000_000_000;
        status.override_ = Override { force_fdcm: 1, stage: StageId::Detector as u32, cause: OverrideCause::Exited as u32, since_ns: 8_000_000_000, ..Override::default() };
        status.stages[0] = StageStatus { stage: StageId::DeviceIo as u32, state: StageState::Healthy as u32, pid: 7, restarts: 0, deadline_misses: 0, last_heartbeat_age_ns: 5_000_000, backoff_ns: 0, allocations: 3 };
        status.stages[1] = StageStatus { stage: StageId::Detector as u32, state: StageState::BackingOff as u32, pid: 0, restarts: 2, deadline_misses: 1, last_heartbeat_age_ns: u64::MAX, backoff_ns: 500_000_000, allocations: 0 };
        let text = render("cell", &status, 10_010_000_000);
        assert!(text.contains("watchdog pid 42"), "{text}");
        assert!(text.contains("FDCM forced (detector: Exited) for 2.0 s"), "{text}");
        let device = text.lines().find(|l| l.starts_with("device-io")).expect("device-io row");
        assert!(device.contains("healthy") && device.contains("15 ms"), "{device}");
        let detector = text.lines().find(|l| l.starts_with("detector")).expect("detector row");
        assert!(detector.contains("backing-off 0.5s") && detector.contains("none yet") && detector.contains(" 2 "), "{detector}");
    }
}
