//! `latency-probe`: attaches to a running pipeline by its instance name, read-only (its
//! subscribers never block a publisher: every service overwrites the oldest sample), and
//! reports where the time goes. See the crate docs of `latency_probe`.
//!
//!   target/release/latency-probe                       the shipped config's instance, until Ctrl-C
//!   target/release/latency-probe --instance cell-2 --duration 30 --json

use std::io::{IsTerminal, Write};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use glide_runtime::stage::{open_pubsub, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, Ipc, exit_on_error};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    HandObservation, Heartbeat, RobotCommand, RobotState, SafetyState, ServiceNames, StageId,
    Stamp, monotonic_now_ns,
};
use latency_probe::{AllocationReport, Probe, Seen, Tap};

/// Where every microsecond of a running ArUcoGlide pipeline goes.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    pipeline: glide_config::AttachArgs,
    /// Stop after this many seconds (default: until Ctrl-C).
    #[arg(long)]
    duration: Option<f64>,
    /// Print one JSON object with every figure at the end (no live table).
    #[arg(long)]
    json: bool,
    /// How long to wait for a pipeline at start, seconds.
    #[arg(long, default_value_t = 3.0)]
    wait_s: f64,
}

fn main() -> ExitCode {
    exit_on_error("latency-probe", run(Args::parse()))
}

fn seen(s: &Stamp) -> Seen {
    Seen {
        seq: s.seq,
        origin_seq: s.origin_seq,
        origin_capture_ns: s.origin_capture_ns,
        input_received_ns: s.input_received_ns,
        input_publish_ns: s.input_publish_ns,
        publish_ns: s.publish_ns,
        left_ns: 0,
    }
}

fn subscriber<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<Ipc>,
    name: &str,
) -> Result<Subscriber<Ipc, T, ()>, Fatal> {
    let service = open_pubsub::<T>(node, name)?;
    service
        .subscriber_builder()
        .buffer_size(glide_runtime::stage::SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {name}: {e:?}")))
}

/// How long after the probe attaches its allocation window starts, ns.
const PROBE_SETTLE_NS: u64 = 500_000_000;

/// Heap allocations per second of each stage, from the counts in their heartbeats: all of
/// them, and those of the stage's own code (allocations minus iceoryx2 loans, each of which
/// iceoryx2 0.10 pays with one allocation).
struct Allocations {
    subs: Vec<(StageId, Subscriber<Ipc, Heartbeat, ()>)>,
    /// Heartbeats before this are not counted from: each publisher allocates once to connect
    /// to the probe's own new subscribers, which is the probe's doing, not the stage's.
    settled_ns: u64,
    first: Vec<Option<HeartbeatCounts>>,
    newest: Vec<Option<HeartbeatCounts>>,
}

#[derive(Clone, Copy)]
struct HeartbeatCounts {
    publish_ns: u64,
    allocations: u64,
    loans: u64,
    pid: u32,
}

/// One stage's allocations between two of its heartbeats.
struct AllocationRate {
    /// Per second, all of them.
    all: f64,
    /// Per second, the stage's own code's (without iceoryx2's one per loan).
    own: f64,
    /// The window: the two heartbeats' publication times, monotonic ns.
    from_ns: u64,
    to_ns: u64,
    /// The own allocations in the window.
    own_count: u64,
}

impl Allocations {
    fn poll(&mut self) {
        for (i, (_, sub)) in self.subs.iter().enumerate() {
            while let Ok(Some(h)) = sub.receive() {
                let h = h.payload();
                let entry = HeartbeatCounts {
                    publish_ns: h.stamp.publish_ns,
                    allocations: h.allocations,
                    loans: h.loans,
                    pid: h.pid,
                };
                if h.stamp.publish_ns < self.settled_ns {
                    continue;
                }
                // A restarted stage counts from zero: measure from its first heartbeat.
                if self.first[i].is_none_or(|f| f.pid != h.pid) {
                    self.first[i] = Some(entry);
                }
                self.newest[i] = Some(entry);
            }
        }
    }

    fn per_second(&self) -> Vec<(StageId, Option<AllocationRate>)> {
        self.subs
            .iter()
            .enumerate()
            .map(|(i, (id, _))| {
                let rate = match (self.first[i], self.newest[i]) {
                    (Some(a), Some(b)) if b.publish_ns > a.publish_ns => {
                        let s = (b.publish_ns - a.publish_ns) as f64 / 1e9;
                        let all = b.allocations.saturating_sub(a.allocations);
                        let own = all.saturating_sub(b.loans.saturating_sub(a.loans));
                        Some(AllocationRate {
                            all: all as f64 / s,
                            own: own as f64 / s,
                            from_ns: a.publish_ns,
                            to_ns: b.publish_ns,
                            own_count: own,
                        })
                    }
                    _ => None,
                };
                (*id, rate)
            })
            .collect()
    }
}

fn run(args: Args) -> Result<(), Fatal> {
    if !(args.wait_s.is_finite() && args.wait_s > 0.0 && args.wait_s <= 600.0) {
        return Err(Fatal::bad_input(format!(
            "--wait-s {}: expected 0 to 600 seconds",
            args.wait_s
        )));
    }
    glide_runtime::check_duration(args.duration)?;
    let instance = args.pipeline.instance()?;
    let names = ServiceNames::new(&instance).map_err(Fatal::bad_input)?;
    quiet_iceoryx2_logs();
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let hand = subscriber::<HandObservation>(&node, &names.hand())?;
    let safety = subscriber::<SafetyState>(&node, &names.safety())?;
    let command = subscriber::<RobotCommand>(&node, &names.robot_cmd())?;
    let state = subscriber::<RobotState>(&node, &names.robot_state())?;
    let mut allocations = Allocations {
        subs: Vec::new(),
        settled_ns: monotonic_now_ns() + PROBE_SETTLE_NS,
        first: vec![None; StageId::ALL.len()],
        newest: vec![None; StageId::ALL.len()],
    };
    for id in StageId::ALL {
        allocations
            .subs
            .push((id, subscriber::<Heartbeat>(&node, &names.health(id))?));
    }

    let mut probe = Probe::new();
    let poll = |probe: &mut Probe| {
        let now = monotonic_now_ns();
        while let Ok(Some(m)) = hand.receive() {
            probe.on_message(Tap::Hand, seen(&m.payload().stamp), now);
        }
        while let Ok(Some(m)) = safety.receive() {
            probe.on_message(Tap::Safety, seen(&m.payload().stamp), now);
        }
        while let Ok(Some(m)) = command.receive() {
            probe.on_message(Tap::Command, seen(&m.payload().stamp), now);
        }
        while let Ok(Some(m)) = state.receive() {
            let s = m.payload();
            probe.on_message(
                Tap::State,
                Seen {
                    left_ns: s.origin_command_sent_ns,
                    ..seen(&s.stamp)
                },
                now,
            );
        }
    };

    // Wait for the pipeline: device-io's robot state comes first and always.
    let waited = Instant::now();
    while probe.flows[Tap::State as usize].messages == 0 {
        poll(&mut probe);
        if waited.elapsed().as_secs_f64() > args.wait_s {
            return Err(Fatal::runtime(format!(
                "no pipeline of instance '{instance}' is running: nothing on {} within {:.1} s (start one with services/start.sh, or name it with --instance)",
                names.robot_state(),
                args.wait_s
            )));
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(1)) {
            return Err(Fatal::runtime("interrupted while waiting for the pipeline"));
        }
    }
    let live = !args.json && std::io::stdout().is_terminal();
    let started = Instant::now();
    let mut last_table = Instant::now();
    loop {
        poll(&mut probe);
        allocations.poll();
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            break;
        }
        if live && last_table.elapsed() >= Duration::from_secs(1) {
            last_table = Instant::now();
            let _ = write!(
                std::io::stdout(),
                "\x1b[2J\x1b[H{}",
                report(&instance, &probe, &allocations)
            );
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(1)) {
            break;
        }
    }
    let mut out = std::io::stdout();
    if args.json {
        let mut report = probe.report();
        report.instance = instance.clone();
        report.allocations_per_s = allocations
            .per_second()
            .into_iter()
            .map(|(id, r)| AllocationReport {
                stage: id.as_str().to_owned(),
                per_s: r.as_ref().map(|r| r.all),
                own_per_s: r.as_ref().map(|r| r.own),
                own_count: r.as_ref().map(|r| r.own_count),
                from_ns: r.as_ref().map(|r| r.from_ns),
                to_ns: r.as_ref().map(|r| r.to_ns),
            })
            .collect();
        match serde_json::to_string(&report) {
            Ok(json) => {
                let _ = writeln!(out, "{json}");
            }
            Err(e) => {
                return Err(Fatal::runtime(format!(
                    "the report does not serialise: {e}"
                )));
            }
        }
    } else {
        let _ = write!(out, "{}", report(&instance, &probe, &allocations));
    }
    Ok(())
}

fn report(instance: &str, probe: &Probe, allocations: &Allocations) -> String {
    let now = monotonic_now_ns();
    let mut out = format!(
        "latency-probe: instance {instance}, {:.1} s\n{}",
        probe.elapsed_s(),
        probe.table()
    );
    for t in Tap::ALL {
        let f = &probe.flows[t as usize];
        if now.saturating_sub(f.last_ns) > 1_000_000_000 {
            out.push_str(&format!(
                "waiting for {} ({}): nothing for {:.1} s\n",
                t.service(),
                t.stage(),
                now.saturating_sub(f.last_ns) as f64 / 1e9
            ));
        }
    }
    out.push_str("allocations/s (all / own code's, without iceoryx2's one per loan):");
    for (id, rate) in allocations.per_second() {
        match rate {
            Some(r) => out.push_str(&format!(" {id} {:.1} / {:.1}", r.all, r.own)),
            None => out.push_str(&format!(" {id} -")),
        }
    }
    out.push('\n');
    out
}
