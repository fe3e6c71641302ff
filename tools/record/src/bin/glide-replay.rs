//! `glide-replay FILE --instance NAME`: plays a recording's hand observations, wearable and
//! robot states and the watchdog's override back into a fresh instance at the recorded pace (or
//! `--speed`), every time in them moved to now, so the supervisor and control run again on what
//! the recorded workcell saw, without a robot. See the crate docs of `glide_record`.
//!
//!   target/release/glide-replay runs/r1/run.mcap --instance replay-1

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::Parser;
use glide_record::Topic;
use glide_record::format::{Stamped, decode};
use glide_record::replay::{Clock, REPLAYED, Recording, Retime};
use glide_runtime::stage::{create_sole_publisher, open_pubsub, open_wakeup_service, publish, publisher_nodes, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, Ipc, exit_on_error};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::{HandObservation, Override, RobotState, ServiceNames, WearableState, monotonic_now_ns};

/// Plays a recording's inputs back into a fresh ArUcoGlide instance.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// The recording (from glide-record or start.sh --record).
    file: PathBuf,
    /// The instance to play into (a fresh one: nothing else may publish its inputs).
    #[arg(long)]
    instance: String,
    /// Playback speed: 1 the recorded pace, 2 twice as fast.
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Robot states from the recording ("recording"); "sim" is not supported yet.
    #[arg(long, default_value = "recording")]
    robot: String,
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

fn out<T: Stamped + Retime + 'static>(node: &Node<Ipc>, names: &ServiceNames, topic: Topic) -> Result<Box<dyn Out>, Fatal> {
    let name = topic.service(names);
    let service = open_pubsub::<T>(node, &name)?;
    let publisher = create_sole_publisher(node, &name, || publisher_nodes(&service), || service.publisher_builder().create())?;
    let wake_name = names.wakeup(&name);
    let wakeup = open_wakeup_service(node, &wake_name)?.notifier_builder().create().map_err(|e| Fatal::runtime(format!("create notifier on {wake_name}: {e:?}")))?;
    Ok(Box::new(Pub { topic, publisher, wakeup }))
}

fn run(args: Args) -> Result<(), Fatal> {
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 100.0) {
        return Err(Fatal::bad_input(format!("--speed {}: expected a number above 0, at most 100", args.speed)));
    }
    if args.robot != "recording" {
        return Err(Fatal::bad_input(format!("--robot {}: only \"recording\" is supported so far", args.robot)));
    }
    let bytes = std::fs::read(&args.file).map_err(|e| Fatal::bad_input(format!("{}: {e}", args.file.display())))?;
    let recording = Recording::read(&bytes).map_err(|e| Fatal::bad_input(format!("{}: {e}", args.file.display())))?;
    let names = ServiceNames::new(&args.instance).map_err(Fatal::bad_input)?;
    quiet_iceoryx2_logs();
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let mut outs = std::collections::HashMap::new();
    for topic in REPLAYED {
        let o = match topic {
            Topic::Hand => out::<HandObservation>(&node, &names, topic)?,
            Topic::WearableState => out::<WearableState>(&node, &names, topic)?,
            Topic::RobotState => out::<RobotState>(&node, &names, topic)?,
            Topic::Override => out::<Override>(&node, &names, topic)?,
            other => return Err(Fatal::runtime(format!("{other:?} is not replayable"))),
        };
        outs.insert(topic, o);
    }
    let played: Vec<_> = recording.messages.iter().filter(|m| outs.contains_key(&m.topic)).collect();
    let Some(first) = played.first() else {
        return Err(Fatal::bad_input(format!("{}: none of the replayed services ({}) in it", args.file.display(), REPLAYED.map(|t| t.name()).join(", "))));
    };
    // A short lead, so the consumers' subscribers are connected before the first value.
    let clock = Clock { from_ns: first.log_time_ns, to_ns: monotonic_now_ns() + 200_000_000, speed: args.speed };
    let last_ns = played.last().map_or(first.log_time_ns, |m| m.log_time_ns);
    println!(
        "glide-replay: {} messages over {:.1} s of {} into instance {} at {}x",
        played.len(),
        (last_ns - first.log_time_ns) as f64 * 1e-9,
        args.file.display(),
        args.instance,
        args.speed
    );
    // For whoever compares the replay's records with the recorded run's.
    println!("glide-replay: clock: recorded {} ns is replayed at {} ns", clock.from_ns, clock.to_ns);
    let (mut sent, mut dropped) = (0u64, 0u64);
    for m in &played {
        let due = clock.map(m.log_time_ns);
        loop {
            let now = monotonic_now_ns();
            if now >= due {
                break;
            }
            if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_nanos((due - now).min(5_000_000))) {
                println!("glide-replay: interrupted after {sent} messages");
                return Ok(());
            }
        }
        if outs[&m.topic].publish(&m.bytes, &clock)? {
            sent += 1;
        } else {
            dropped += 1;
        }
    }
    println!("glide-replay: {sent} messages played, {dropped} not sent");
    Ok(())
}
