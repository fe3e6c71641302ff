//! `glide-record`: attaches read-only to a running pipeline and records every service into an
//! MCAP file until SIGINT/SIGTERM or `--duration`; then adds the journal (`--journal`) and
//! prints what it recorded, what it lost and what it cost. See the crate docs of `glide_record`.
//!
//!   target/release/glide-record --instance cell-2 --out run.mcap --duration 20

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use glide_record::format::Stamped;
use glide_record::record::Recorder;
use glide_record::Topic;
use glide_runtime::stage::{RECORDER_BUFFER, open_pubsub, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, Ipc, exit_on_error};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{GroundTruth, HandObservation, Heartbeat, Override, PipelineStatus, RobotCommand, RobotLink, RobotState, SafetyState, ServiceNames, WearableCommand, WearableState};

/// Records a running ArUcoGlide pipeline into an MCAP file.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    pipeline: glide_runtime::AttachArgs,
    /// The recording to write (replaced if it exists).
    #[arg(long)]
    out: PathBuf,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// The run's journal (journal.jsonl), added as log messages when the recording ends.
    #[arg(long)]
    journal: Option<PathBuf>,
    /// A run id to keep in the recording's metadata.
    #[arg(long)]
    run_id: Option<String>,
    /// Camera frames: only "none" so far (the services' values are recorded in any case).
    #[arg(long, default_value = "none")]
    frames: String,
}

fn main() -> ExitCode {
    exit_on_error("glide-record", run(Args::parse()))
}

/// A subscriber on one service, draining into the recorder.
trait Tap {
    fn drain(&self, recorder: &mut Recorder<BufWriter<File>>) -> Result<(), Fatal>;
}

struct Sub<T: Stamped + 'static> {
    topic: Topic,
    subscriber: Subscriber<Ipc, T, ()>,
}

impl<T: Stamped + 'static> Tap for Sub<T> {
    fn drain(&self, recorder: &mut Recorder<BufWriter<File>>) -> Result<(), Fatal> {
        while let Ok(Some(sample)) = self.subscriber.receive() {
            recorder.write(self.topic, sample.payload()).map_err(|e| Fatal::runtime(e.to_string()))?;
        }
        Ok(())
    }
}

fn tap<T: Stamped + 'static>(node: &Node<Ipc>, names: &ServiceNames, topic: Topic) -> Result<Box<dyn Tap>, Fatal> {
    let name = topic.service(names);
    let service = open_pubsub::<T>(node, &name)?;
    let subscriber = service
        .subscriber_builder()
        .buffer_size(RECORDER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {name}: {e:?}")))?;
    Ok(Box::new(Sub { topic, subscriber }))
}

/// This process's CPU time so far, seconds.
fn cpu_s() -> f64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) } != 0 {
        return f64::NAN;
    }
    let t = |tv: libc::timeval| tv.tv_sec as f64 + tv.tv_usec as f64 * 1e-6;
    t(usage.ru_utime) + t(usage.ru_stime)
}

fn run(args: Args) -> Result<(), Fatal> {
    if args.frames != "none" {
        return Err(Fatal::bad_input(format!("--frames {}: only \"none\" is supported so far", args.frames)));
    }
    glide_runtime::check_duration(args.duration)?;
    let instance = args.pipeline.instance()?;
    let names = ServiceNames::new(&instance).map_err(Fatal::bad_input)?;
    let file = File::create(&args.out).map_err(|e| Fatal::bad_input(format!("{}: {e}", args.out.display())))?;
    let mut extra = vec![("started_unix_s", format!("{:.3}", std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())))];
    if let Some(id) = &args.run_id {
        extra.push(("run_id", id.clone()));
    }
    let mut recorder = Recorder::new(BufWriter::new(file), &instance, &extra).map_err(|e| Fatal::runtime(format!("{}: {e}", args.out.display())))?;
    match std::fs::read_to_string(&args.pipeline.config) {
        Ok(text) => recorder.attach_config(&text, ipc_types::monotonic_now_ns()).map_err(|e| Fatal::runtime(format!("{}: {e}", args.out.display())))?,
        Err(e) => eprintln!("glide-record: {}: {e}; recorded without the workcell file", args.pipeline.config.display()),
    }

    quiet_iceoryx2_logs();
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let mut taps = Vec::new();
    for topic in Topic::all() {
        taps.push(match topic {
            Topic::GroundTruth => tap::<GroundTruth>(&node, &names, topic)?,
            Topic::Hand => tap::<HandObservation>(&node, &names, topic)?,
            Topic::Safety => tap::<SafetyState>(&node, &names, topic)?,
            Topic::RobotCommand => tap::<RobotCommand>(&node, &names, topic)?,
            Topic::RobotState => tap::<RobotState>(&node, &names, topic)?,
            Topic::RobotLink => tap::<RobotLink>(&node, &names, topic)?,
            Topic::WearableCommand => tap::<WearableCommand>(&node, &names, topic)?,
            Topic::WearableState => tap::<WearableState>(&node, &names, topic)?,
            Topic::Override => tap::<Override>(&node, &names, topic)?,
            Topic::Status => tap::<PipelineStatus>(&node, &names, topic)?,
            Topic::Health(_) => tap::<Heartbeat>(&node, &names, topic)?,
        });
    }
    println!("glide-record: recording instance {instance} into {}", args.out.display());
    let started = Instant::now();
    let cpu_before = cpu_s();
    // Every 2 ms: a 500 Hz service puts one sample in a queue of RECORDER_BUFFER between two
    // drains, so only a recorder held up for a tenth of a second loses any.
    loop {
        for t in &taps {
            t.drain(&mut recorder)?;
        }
        if args.duration.is_some_and(|d| started.elapsed().as_secs_f64() >= d) {
            break;
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(2)) {
            break;
        }
    }
    for t in &taps {
        t.drain(&mut recorder)?;
    }
    let wall_s = started.elapsed().as_secs_f64();
    let cpu = cpu_s() - cpu_before;
    if let Some(path) = &args.journal {
        match File::open(path) {
            Ok(f) => {
                for line in BufReader::new(f).lines() {
                    let line = line.map_err(|e| Fatal::runtime(format!("{}: {e}", path.display())))?;
                    recorder.write_journal_line(&line).map_err(|e| Fatal::runtime(e.to_string()))?;
                }
            }
            Err(e) => eprintln!("glide-record: journal {}: {e}; recorded without it", path.display()),
        }
    }
    let counts = recorder.finish().map_err(|e| Fatal::runtime(format!("{}: {e}", args.out.display())))?;
    let (messages, lost): (u64, u64) = counts.values().fold((0, 0), |(m, l), c| (m + c.messages, l + c.lost));
    println!(
        "glide-record: {messages} messages on {} channels in {wall_s:.1} s, {lost} lost; CPU {:.1} % of one core ({cpu:.2} s)",
        counts.len(),
        100.0 * cpu / wall_s.max(1e-9)
    );
    for (topic, c) in &counts {
        println!("  {topic}: {} messages{}", c.messages, if c.lost > 0 { format!(", {} lost", c.lost) } else { String::new() });
    }
    Ok(())
}
