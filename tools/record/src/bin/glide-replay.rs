//! `glide-replay FILE --instance NAME`: plays a recording's hand observations, wearable and
//! robot states and the watchdog's override back into a fresh instance at the recorded pace (or
//! `--speed`), every time in them moved to now, so the supervisor and control run again on what
//! the recorded workcell saw, without a robot. See the crate docs of `glide_record`.
//!
//! With `--robot sim`, the robot states come from the controller simulator instead: the
//! player starts `glide-ur-sim` and `glide-device-io --no-wearable` for the instance (see
//! `glide_record::robot_sim`), so the replayed commands move a simulated arm.
//!
//!   target/release/glide-replay runs/r1/run.mcap --instance replay-1
//!   target/release/glide-replay runs/r1/run.mcap --instance replay-1 --robot sim --config config/workcell.toml

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use glide_record::Topic;
use glide_record::format::{Stamped, decode};
use glide_record::replay::{Clock, REPLAYED, Recording, Retime};
use glide_record::robot_sim::{RobotSim, RobotSimError};
use glide_runtime::stage::{
    create_sole_publisher, open_pubsub, open_wakeup_service, publish, publisher_nodes,
    quiet_iceoryx2_logs,
};
use glide_runtime::{Fatal, Ipc, exit_on_error};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::{
    HandObservation, Override, RobotState, ServiceNames, WearableState, monotonic_now_ns,
};

/// Plays a recording's inputs back into a fresh ArUcoGlide instance.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// The recording (from glide-record or start.sh --record): a file, or the name a split
    /// recording would have whole (run.mcap for run-001.mcap, run-002.mcap, ...).
    file: PathBuf,
    /// The instance to play into (a fresh one: nothing else may publish its inputs).
    #[arg(long)]
    instance: String,
    /// Playback speed: 1 the recorded pace, 2 twice as fast.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Where the robot states come from: the recording, or the controller simulator driven by
    /// device-io for this instance (the replayed control's commands move it).
    #[arg(long, value_enum, default_value = "recording")]
    robot: RobotSource,
    /// The workcell file for `--robot sim` (the simulator's model, start pose, payload and TCP,
    /// and device-io's settings); usually the one the recorded run used.
    #[arg(long)]
    config: Option<PathBuf>,
    /// With `--robot sim`: where the simulator's and device-io's logs and device-io's journal
    /// go (default: glide-replay-<instance> in the system's temporary folder).
    #[arg(long)]
    log_dir: Option<PathBuf>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum RobotSource {
    /// The recorded robot states.
    Recording,
    /// The UR controller simulator behind device-io.
    Sim,
}

fn main() -> ExitCode {
    exit_on_error("glide-replay", run(Args::parse()))
}

/// One replayed service: publishes a recorded value with its times moved, and wakes the
/// consumers as the recorded producer did.
trait Out {
    fn publish(&self, bytes: &[u8], clock: &Clock) -> Result<bool, Fatal>;
}

struct Pub<T: Stamped + Retime + 'static> {
    topic: Topic,
    publisher: Publisher<Ipc, T, ()>,
    wakeup: Notifier<Ipc>,
}

impl<T: Stamped + Retime + 'static> Out for Pub<T> {
    fn publish(&self, bytes: &[u8], clock: &Clock) -> Result<bool, Fatal> {
        let mut value: T = decode(self.topic, bytes).map_err(Fatal::bad_input)?;
        value.retime(clock);
        let sent = publish(&self.publisher, value);
        let _ = self.wakeup.notify();
        Ok(sent)
    }
}

fn out<T: Stamped + Retime + 'static>(
    node: &Node<Ipc>,
    names: &ServiceNames,
    topic: Topic,
) -> Result<Box<dyn Out>, Fatal> {
    let name = topic.service(names);
    let service = open_pubsub::<T>(node, &name)?;
    let publisher = create_sole_publisher(
        node,
        &name,
        || publisher_nodes(&service),
        || service.publisher_builder().create(),
    )?;
    let wake_name = names.wakeup(&name);
    let wakeup = open_wakeup_service(node, &wake_name)?
        .notifier_builder()
        .create()
        .map_err(|e| Fatal::runtime(format!("create notifier on {wake_name}: {e:?}")))?;
    Ok(Box::new(Pub {
        topic,
        publisher,
        wakeup,
    }))
}

fn run(args: Args) -> Result<(), Fatal> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 100.0) {
        return Err(Fatal::bad_input(format!(
            "--speed {}: expected a number above 0, at most 100",
            args.speed
        )));
    }
    if args.robot == RobotSource::Sim && args.config.is_none() {
        return Err(Fatal::bad_input(
            "--robot sim needs --config FILE (the workcell file the simulated arm and device-io run with)",
        ));
    }
    if args.robot == RobotSource::Recording && (args.config.is_some() || args.log_dir.is_some()) {
        return Err(Fatal::bad_input(
            "--config and --log-dir are for --robot sim only",
        ));
    }
    let (recording, files) =
        Recording::open(&args.file).map_err(|e| Fatal::bad_input(e.to_string()))?;
    if files.len() > 1 {
        glide_runtime::say!(
            "glide-replay: {} is split: {} parts, {} to {}",
            args.file.display(),
            files.len(),
            files[0].display(),
            files[files.len() - 1].display()
        );
    }
    let names = ServiceNames::new(&args.instance).map_err(Fatal::bad_input)?;
    quiet_iceoryx2_logs();
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let mut outs = std::collections::HashMap::new();
    // With the simulated arm, device-io publishes the robot states.
    let replayed = REPLAYED
        .into_iter()
        .filter(|t| args.robot == RobotSource::Recording || *t != Topic::RobotState);
    for topic in replayed {
        let o = match topic {
            Topic::Hand => out::<HandObservation>(&node, &names, topic)?,
            Topic::WearableState => out::<WearableState>(&node, &names, topic)?,
            Topic::RobotState => out::<RobotState>(&node, &names, topic)?,
            Topic::Override => out::<Override>(&node, &names, topic)?,
            other => return Err(Fatal::runtime(format!("{other:?} is not replayable"))),
        };
        outs.insert(topic, o);
    }
    let played: Vec<_> = recording
        .messages
        .iter()
        .filter(|m| outs.contains_key(&m.topic))
        .collect();
    let Some(first) = played.first() else {
        return Err(Fatal::bad_input(format!(
            "{}: none of the replayed services ({}) in it",
            args.file.display(),
            REPLAYED.map(|t| t.name()).join(", ")
        )));
    };
    let mut robot_sim = match (&args.robot, &args.config) {
        (RobotSource::Sim, Some(config)) => Some(start_robot_sim(&args, config, &node, &names)?),
        _ => None,
    };
    // A short lead, so the consumers' subscribers are connected before the first value.
    let clock = Clock {
        from_ns: first.log_time_ns,
        to_ns: monotonic_now_ns() + 200_000_000,
        speed: args.speed,
    };
    let last_ns = played.last().map_or(first.log_time_ns, |m| m.log_time_ns);
    glide_runtime::say!(
        "glide-replay: {} messages over {:.1} s of {} into instance {} at {}x",
        played.len(),
        (last_ns - first.log_time_ns) as f64 * 1e-9,
        args.file.display(),
        args.instance,
        args.speed
    );
    // For whoever compares the replay's records with the recorded run's.
    glide_runtime::say!(
        "glide-replay: clock: recorded {} ns is replayed at {} ns",
        clock.from_ns,
        clock.to_ns
    );
    let (mut sent, mut dropped) = (0u64, 0u64);
    for m in &played {
        let due = clock.map(m.log_time_ns);
        loop {
            let now = monotonic_now_ns();
            if now >= due {
                break;
            }
            if let Err(NodeWaitFailure::TerminationRequest) =
                node.wait(Duration::from_nanos((due - now).min(5_000_000)))
            {
                glide_runtime::say!("glide-replay: interrupted after {sent} messages");
                return stop_robot_sim(robot_sim);
            }
        }
        if let Some(ended) = robot_sim.as_mut().and_then(|s| s.ended()) {
            return Err(Fatal::runtime(format!(
                "the simulated robot stopped during the replay: {ended}"
            )));
        }
        if outs[&m.topic].publish(&m.bytes, &clock)? {
            sent += 1;
        } else {
            dropped += 1;
        }
    }
    glide_runtime::say!("glide-replay: {sent} messages played, {dropped} not sent");
    stop_robot_sim(robot_sim)
}

/// Starts the controller simulator and device-io for the replay's instance and waits for
/// device-io's first robot state (the replayed consumers then have a robot from the start).
fn start_robot_sim(
    args: &Args,
    config: &std::path::Path,
    node: &Node<Ipc>,
    names: &ServiceNames,
) -> Result<RobotSim, Fatal> {
    let workcell =
        glide_config::WorkcellConfig::load(config).map_err(|e| Fatal::bad_input(e.to_string()))?;
    let bin_dir = glide_runtime::process::own_folder()
        .ok_or_else(|| Fatal::runtime("cannot find glide-replay's own folder"))?;
    let log_dir = args
        .log_dir
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("glide-replay-{}", args.instance)));
    let mut sim = RobotSim::start(
        &bin_dir,
        config,
        &args.instance,
        &log_dir,
        workcell.stages.device_io.realtime_priority,
    )
    .map_err(|e| match e {
        RobotSimError::Config(_) => Fatal::bad_input(e.to_string()),
        _ => Fatal::runtime(e.to_string()),
    })?;
    let state_name = names.robot_state();
    let subscriber = open_pubsub::<RobotState>(node, &state_name)?
        .subscriber_builder()
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {state_name}: {e:?}")))?;
    let until = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        if let Ok(Some(_)) = subscriber.receive() {
            break;
        }
        if let Some(ended) = sim.ended() {
            return Err(Fatal::runtime(format!(
                "the simulated robot did not come up: {ended}"
            )));
        }
        if std::time::Instant::now() > until {
            return Err(Fatal::runtime(format!(
                "no robot state from device-io within 20 s; see {}",
                log_dir.display()
            )));
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(10)) {
            return Err(Fatal::runtime(
                "interrupted before the simulated robot was up",
            ));
        }
    }
    glide_runtime::say!(
        "glide-replay: robot states from the controller simulator through device-io (logs and device-io's journal in {})",
        log_dir.display()
    );
    Ok(sim)
}

/// Stops the simulated robot, if any, device-io first.
fn stop_robot_sim(sim: Option<RobotSim>) -> Result<(), Fatal> {
    let Some(sim) = sim else { return Ok(()) };
    let unclean = sim.stop();
    if unclean.is_empty() {
        Ok(())
    } else {
        Err(Fatal::runtime(unclean.join("; ")))
    }
}
