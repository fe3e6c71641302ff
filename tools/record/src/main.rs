//! `glide-record`: attaches read-only to a running pipeline and records every service, with the
//! view of it (scene, frames, plots), into an MCAP file (`--out`) and/or serves them live over
//! Foxglove's WebSocket protocol (`--live-port`), until SIGINT/SIGTERM or `--duration`; then adds
//! the journal (`--journal`) and prints what it recorded, what it lost and what it cost. It
//! guards the disk: under `[record] min_free_mb` of free space it does not start recording, or
//! stops, its file finished and complete, says so and journals it (`--events`); the pipeline
//! never notices. See the crate docs of `glide_record`.
//!
//!   target/release/glide-record --instance cell-2 --out run.mcap --duration 20
//!   target/release/glide-record --instance cell-2 --live-port 8765
//!   target/release/glide-record recover run.mcap   (a file whose recorder was killed)

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::Parser;
use glide_config::WorkcellConfig;
use glide_record::Topic;
use glide_record::format::Stamped;
use glide_record::frames::{Annotator, FrameCopy, FrameSelection, FrameWorker};
use glide_record::live::Live;
use glide_record::parts::SplitPolicy;
use glide_record::record::{Recorder, Splitting};
use glide_record::view::{View, Workcell};
use glide_runtime::stage::{
    RECORDER_BUFFER, SUBSCRIBER_BUFFER, open_frames_service, open_pubsub, quiet_iceoryx2_logs,
};
use glide_runtime::{Fatal, Ipc, exit_on_error};
use iceoryx2::node::NodeWaitFailure;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    GroundTruth, HandObservation, Heartbeat, Override, PipelineStatus, RobotCommand, RobotLink,
    RobotState, SafetyState, ServiceNames, WearableCommand, WearableState,
};

/// Records a running ArUcoGlide pipeline into an MCAP file.
#[derive(Parser)]
#[command(
    version,
    about,
    args_conflicts_with_subcommands = true,
    subcommand_negates_reqs = true
)]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    pipeline: glide_config::AttachArgs,
    /// The recording to write (replaced if it exists).
    #[arg(long, required_unless_present = "live_port")]
    out: Option<PathBuf>,
    /// Serve the channels live on 127.0.0.1:PORT (Foxglove WebSocket protocol, read-only).
    #[arg(long)]
    live_port: Option<u16>,
    /// Stop after this many seconds (default: until SIGINT or SIGTERM).
    #[arg(long)]
    duration: Option<f64>,
    /// The run's journal (journal.jsonl), added as log messages when the recording ends.
    #[arg(long)]
    journal: Option<PathBuf>,
    /// The run folder whose stage journals the live view shows as they are written.
    #[arg(long)]
    journal_dir: Option<PathBuf>,
    /// A run id to keep in the recording's metadata.
    #[arg(long)]
    run_id: Option<String>,
    /// The recorder's own journal (its `recording_stopped` event), e.g.
    /// RUN_DIR/record.journal.jsonl.
    #[arg(long)]
    events: Option<PathBuf>,
    /// Split the recording into parts of at most this many MB (10^6 bytes), each a complete
    /// file: --out run.mcap writes run-001.mcap, run-002.mcap, ... (at least 4).
    #[arg(long, allow_negative_numbers = true)]
    split_mb: Option<f64>,
    /// Split the recording into parts of at most this many seconds each (at least 1).
    #[arg(long, allow_negative_numbers = true)]
    split_s: Option<f64>,
    /// Camera frames: none, all or every:N (JPEG, the detected marker drawn, on /view/camera).
    #[arg(long, default_value = "none")]
    frames: FrameSelection,
}

#[derive(clap::Subcommand)]
enum Command {
    /// Finishes a recording whose recorder was killed (SIGKILL, a power loss) up to its last
    /// whole chunk, into a new file (the original is left as it is).
    Recover {
        /// The recording.
        file: PathBuf,
        /// The finished file to write (default: beside it, `<name>-recovered.mcap`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let mut args = Args::parse();
    match args.command.take() {
        Some(Command::Recover { file, out }) => exit_on_error("glide-record", recover(&file, out)),
        None => exit_on_error("glide-record", run(args)),
    }
}

/// `glide-record recover FILE [--out OUT]`.
fn recover(file: &std::path::Path, out: Option<PathBuf>) -> Result<(), Fatal> {
    use glide_record::recover;
    let bytes =
        std::fs::read(file).map_err(|e| Fatal::bad_input(format!("{}: {e}", file.display())))?;
    if recover::is_finished(&bytes) {
        glide_runtime::say!(
            "glide-record: {} is finished: nothing to recover (it opens as it is)",
            file.display()
        );
        return Ok(());
    }
    let out = out.unwrap_or_else(|| recover::recovered_name(file));
    if out == file {
        return Err(Fatal::bad_input(format!(
            "--out {}: the recovered file must not replace the recording",
            out.display()
        )));
    }
    let target =
        File::create(&out).map_err(|e| Fatal::bad_input(format!("{}: {e}", out.display())))?;
    let got = recover::recover(&bytes, BufWriter::new(target))
        .map_err(|e| Fatal::bad_input(format!("{}: {e}", file.display())))?;
    glide_runtime::say!(
        "glide-record: {} recovered into {}: {} messages on {} channels, {} attachments, {} metadata; read up to {}",
        file.display(),
        out.display(),
        got.messages,
        got.channels,
        got.attachments,
        got.metadata,
        got.cut.map_or("its end".to_owned(), |why| format!(
            "its first record not whole ({why})"
        ))
    );
    Ok(())
}

/// Where what is read goes: the recording, the live view, and the view drawn for both.
struct Outputs {
    recorder: Option<Recorder<BufWriter<File>>>,
    live: Option<Live>,
    view: Option<View>,
    /// The frame encoder, when frames are recorded.
    frames: Option<FrameWorker>,
    /// Frames encoded, and frames that could not be.
    frames_written: u64,
    frame_errors: u64,
    /// Why the recording ended early (the disk under its floor, a write that failed): the
    /// recorder stops writing, says so, and the live view (if any) goes on; the pipeline never
    /// notices.
    record_failed: Option<String>,
    /// Whether the recording that ended early was finished (complete and indexed).
    stopped_complete: bool,
    /// The recorder's own journal.
    events: glide_runtime::journal::Journal,
}

impl Outputs {
    fn record_failed(&mut self, e: glide_record::record::RecordError) {
        self.stop_recording(e.to_string(), None);
    }

    /// Ends the recording early: finished so it stays complete and indexed (when the disk still
    /// takes its last bytes), said on stdout and in the recorder's journal.
    fn stop_recording(&mut self, why: String, free_mb: Option<f64>) {
        let Some(recorder) = self.recorder.take() else {
            return;
        };
        let finished = recorder.finish();
        self.stopped_complete = finished.is_ok();
        let how = match &finished {
            Ok(_) => "the recording ends here, its file complete".to_owned(),
            Err(e) => format!("the recording ends here, its file not finished ({e})"),
        };
        glide_runtime::say!("glide-record: {why}; {how}; the pipeline runs on, unaffected");
        self.events
            .event(&glide_runtime::journal::Event::RecordingStopped {
                why: why.clone(),
                free_mb,
            });
        self.record_failed = Some(why);
    }

    fn write<T: Stamped>(&mut self, topic: Topic, value: &T) {
        if let Some(Err(e)) = self.recorder.as_mut().map(|r| r.write(topic, value)) {
            self.record_failed(e);
        }
        let t_ns = value.stamp().publish_ns;
        let bytes = bytemuck::bytes_of(value);
        if let (Topic::Hand, Some(worker)) = (topic, self.frames.as_mut())
            && let Ok(hand) = glide_record::format::decode::<HandObservation>(topic, bytes)
        {
            worker.hand(&hand);
        }
        if let Some(live) = &self.live {
            live.service(topic, bytes, t_ns);
        }
        let wanted = self.recorder.is_some() || self.live.as_ref().is_some_and(Live::wants_view);
        let Some(view) = self.view.as_mut().filter(|_| wanted) else {
            return;
        };
        for message in view.observe(topic, bytes, t_ns) {
            self.write_view(&message, t_ns);
        }
    }

    /// A view message, to the recording and the live view.
    fn write_view(&mut self, message: &glide_record::view::ViewMessage, t_ns: u64) {
        if let Some(Err(e)) = self.recorder.as_mut().map(|r| r.write_view(message, t_ns)) {
            self.record_failed(e);
        }
        if let Some(live) = &self.live {
            live.view(message, t_ns);
        }
    }

    /// Writes the frames encoded so far (all of them when `last`).
    fn write_frames(&mut self, last: bool) {
        let encoded = match (self.frames.take(), last) {
            (Some(worker), true) => worker.finish(),
            (Some(worker), false) => {
                let e = worker.encoded();
                self.frames = Some(worker);
                e
            }
            (None, _) => return,
        };
        for result in encoded {
            match result {
                Ok((t_ns, image)) => {
                    self.write_view(&glide_record::view::ViewMessage::Image(image), t_ns);
                    self.frames_written += 1;
                }
                Err(e) => {
                    if self.frame_errors == 0 {
                        glide_runtime::say_err!(
                            "glide-record: {e} (further frame errors are only counted)"
                        );
                    }
                    self.frame_errors += 1;
                }
            }
        }
    }
}

/// A subscriber on one service, draining into the outputs.
trait Tap {
    fn drain(&self, out: &mut Outputs);
}

struct Sub<T: Stamped + 'static> {
    topic: Topic,
    subscriber: Subscriber<Ipc, T, ()>,
}

impl<T: Stamped + 'static> Tap for Sub<T> {
    fn drain(&self, out: &mut Outputs) {
        while let Ok(Some(sample)) = self.subscriber.receive() {
            out.write(self.topic, sample.payload());
        }
    }
}

fn tap<T: Stamped + 'static>(
    node: &Node<Ipc>,
    names: &ServiceNames,
    topic: Topic,
) -> Result<Box<dyn Tap>, Fatal> {
    let name = topic.service(names);
    let service = open_pubsub::<T>(node, &name)?;
    let subscriber = service
        .subscriber_builder()
        .buffer_size(RECORDER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {name}: {e:?}")))?;
    Ok(Box::new(Sub { topic, subscriber }))
}

/// The workcell's fixed parts as the view draws them; what cannot be read is left out, said.
fn workcell_view(
    config: &WorkcellConfig,
    intrinsics: Option<&glide_vision::CameraIntrinsics>,
) -> Workcell {
    let camera_in_base = glide_vision::Extrinsics::load(&config.calibration.extrinsics_file)
        .map(|e| e.camera_in_base())
        .inspect_err(|e| glide_runtime::say_err!("glide-record: {e}; the scene has no camera"))
        .ok();
    let frustum_half_at_1m = intrinsics.map(|i| {
        (
            i.width_px as f64 / 2.0 / i.fx,
            i.height_px as f64 / 2.0 / i.fy,
        )
    });
    let reference = &config.markers.reference;
    let reference_pose = glide_vision::pose::reference_marker_in_base(reference);
    Workcell {
        arm: config.arm_body(),
        camera_in_base,
        frustum_half_at_1m,
        reference_marker: Some((reference_pose, reference.side_m)),
        person_radii_m: (
            config.separation.person.forearm_radius_m,
            config.separation.person.hand_radius_m,
        ),
        d_at_m: config.safety.d_at_m,
        d_act_m: config.safety.d_act_m,
        inclination_target_rad: (
            config.orientation.target_x_rad,
            config.orientation.target_y_rad,
        ),
        inclination_band_rad: config.orientation.band_rad,
    }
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
    glide_runtime::check_duration(args.duration)?;
    let instance = args.pipeline.instance()?;
    let names = ServiceNames::new(&instance).map_err(Fatal::bad_input)?;
    let events = glide_runtime::journal::Journal::open(args.events.as_deref(), "record", &instance)
        .map_err(|e| Fatal::bad_input(e.to_string()))?;
    let mut out = Outputs {
        recorder: None,
        live: None,
        view: None,
        frames: None,
        frames_written: 0,
        frame_errors: 0,
        record_failed: None,
        stopped_complete: false,
        events,
    };
    let config = WorkcellConfig::load(&args.pipeline.config);
    let floor = config.as_ref().map(|c| c.record).unwrap_or_default();
    // The file system the recording goes to: its folder's (the file is created below).
    let record_dir = args.out.as_ref().map(|p| match p.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    });
    let split = SplitPolicy::new(args.split_mb, args.split_s, ("--split-mb", "--split-s"))
        .map_err(|e| Fatal::bad_input(e.to_string()))?;
    if split.splits() && args.out.is_none() {
        return Err(Fatal::bad_input(
            "--split-mb and --split-s split a recording: add --out FILE",
        ));
    }
    let mut guard = glide_record::disk::DiskGuard::new(floor.min_free_bytes());
    if let Some(dir) = &record_dir {
        let space = glide_record::disk::disk_space(dir)
            .map_err(|e| Fatal::bad_input(format!("{}: {e}", dir.display())))?;
        if floor.min_free_bytes() >= space.total_bytes {
            return Err(Fatal::bad_input(format!(
                "{}: [record] min_free_mb = {}: more than the whole file system of {} ({:.1} MB)",
                args.pipeline.config.display(),
                floor.min_free_mb,
                dir.display(),
                space.total_bytes as f64 / 1e6
            )));
        }
        split
            .check_disk("--split-mb", dir, space.total_bytes)
            .map_err(|e| Fatal::bad_input(e.to_string()))?;
    }
    // Read once, for the scene's frustum and the frames' marker outline.
    let intrinsics = config.as_ref().ok().map(|c| {
        glide_vision::CameraIntrinsics::load(&c.camera.intrinsics_file).map_err(|e| e.to_string())
    });
    match &config {
        Ok(config) => {
            out.view = Some(View::new(workcell_view(
                config,
                intrinsics.as_ref().and_then(|i| i.as_ref().ok()),
            )))
        }
        Err(e) => {
            glide_runtime::say_err!("glide-record: {e}; recording without the scene and plots")
        }
    }
    if let Some(Err(e)) = &intrinsics {
        glide_runtime::say_err!("glide-record: {e}; the scene has no camera frustum");
    }
    if args.frames != FrameSelection::None {
        let config = config.as_ref().map_err(|e| {
            Fatal::bad_input(format!(
                "--frames needs the workcell file (the camera's intrinsics, the marker's side): {e}"
            ))
        })?;
        let intrinsics = intrinsics
            .unwrap_or_else(|| Err("no workcell file".into()))
            .map_err(|e| Fatal::bad_input(format!("--frames: {e}")))?;
        let annotator = Annotator {
            intrinsics,
            marker_side_m: config.markers.hand.side_m,
        };
        out.frames = Some(
            FrameWorker::start(annotator)
                .map_err(|e| Fatal::runtime(format!("start the frame encoder: {e}")))?,
        );
    }
    let room = match &record_dir {
        Some(dir) => guard.check(Instant::now(), || glide_record::disk::disk_space(dir)),
        None => glide_record::disk::Verdict::Record,
    };
    if let glide_record::disk::Verdict::Stop { why, free_mb } = &room {
        // Not even started: the record keeps the room; the live view (if any) still runs.
        let why = format!("{why}; nothing is recorded");
        glide_runtime::say!("glide-record: {why}; the pipeline runs on, unaffected");
        out.events
            .event(&glide_runtime::journal::Event::RecordingStopped {
                why: why.clone(),
                free_mb: *free_mb,
            });
        out.record_failed = Some(why);
    }
    if let (Some(whole), glide_record::disk::Verdict::Record) = (&args.out, &room) {
        let path = &if split.splits() {
            glide_record::parts::part_path(whole, 1)
        } else {
            whole.clone()
        };
        let file =
            File::create(path).map_err(|e| Fatal::bad_input(format!("{}: {e}", path.display())))?;
        let mut extra = vec![(
            "started_unix_s",
            format!(
                "{:.3}",
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64())
            ),
        )];
        if let Some(id) = &args.run_id {
            extra.push(("run_id", id.clone()));
        }
        let first = BufWriter::new(file);
        let started = if split.splits() {
            let whole = whole.clone();
            let next = move |n| {
                let part = glide_record::parts::part_path(&whole, n);
                glide_runtime::say!("glide-record: part {n} into {}", part.display());
                File::create(&part)
                    .map(BufWriter::new)
                    .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", part.display())))
            };
            Recorder::split(
                first,
                &instance,
                &extra,
                Splitting {
                    policy: split,
                    next: Box::new(next),
                },
            )
        } else {
            Recorder::new(first, &instance, &extra)
        };
        let mut recorder =
            started.map_err(|e| Fatal::runtime(format!("{}: {e}", path.display())))?;
        match std::fs::read_to_string(&args.pipeline.config) {
            Ok(text) => recorder
                .attach_config(&text, ipc_types::monotonic_now_ns())
                .map_err(|e| Fatal::runtime(format!("{}: {e}", path.display())))?,
            Err(e) => glide_runtime::say_err!(
                "glide-record: {}: {e}; recorded without the workcell file",
                args.pipeline.config.display()
            ),
        }
        out.recorder = Some(recorder);
    }
    if let Some(port) = args.live_port {
        let live = Live::start(port, &instance).map_err(|e| Fatal::bad_input(e.to_string()))?;
        glide_runtime::say!(
            "glide-record: live view on ws://{}:{} (read-only; open it in Foxglove)",
            glide_record::live::HOST,
            live.port()
        );
        out.live = Some(live);
    }

    quiet_iceoryx2_logs();
    let node = glide_runtime::stage::node_builder()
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
    let frame_subscriber = match args.frames {
        FrameSelection::None => None,
        _ => {
            let name = names.frames();
            let service = open_frames_service(&node, &name)?;
            Some(
                service
                    .subscriber_builder()
                    .buffer_size(SUBSCRIBER_BUFFER)
                    .create()
                    .map_err(|e| Fatal::runtime(format!("subscribe to {name}: {e:?}")))?,
            )
        }
    };
    let take_frames = |out: &mut Outputs| {
        let (Some(subscriber), Some(worker)) = (&frame_subscriber, out.frames.as_mut()) else {
            return;
        };
        while let Ok(Some(sample)) = subscriber.receive() {
            let header = *sample.user_header();
            if args.frames.takes(header.stamp.seq) {
                worker.frame(FrameCopy {
                    header,
                    pixels: sample.payload().to_vec(),
                });
            }
        }
    };
    if let Some(path) = &args.out {
        if split.splits() {
            glide_runtime::say!(
                "glide-record: recording instance {instance} into {} (parts of at most {}: {}, ...)",
                path.display(),
                split.limits(),
                glide_record::parts::part_path(path, 1).display()
            );
        } else {
            glide_runtime::say!(
                "glide-record: recording instance {instance} into {}",
                path.display()
            );
        }
    }
    let mut journal_tail = match (&args.journal_dir, &out.live) {
        (Some(dir), Some(_)) => Some(glide_record::journal_tail::JournalTail::new(dir)),
        _ => None,
    };
    let mut last_tail = Instant::now();
    let started = Instant::now();
    let cpu_before = cpu_s();
    // Every 2 ms: a 500 Hz service puts one sample in a queue of RECORDER_BUFFER between two
    // drains, so only a recorder held up for a tenth of a second loses any.
    loop {
        take_frames(&mut out);
        for t in &taps {
            t.drain(&mut out);
        }
        out.write_frames(false);
        if let (Some(tail), Some(live)) = (journal_tail.as_mut(), out.live.as_ref())
            && last_tail.elapsed() >= Duration::from_millis(100)
        {
            last_tail = Instant::now();
            for line in tail.poll() {
                live.journal_line(&line);
            }
        }
        if args
            .duration
            .is_some_and(|d| started.elapsed().as_secs_f64() >= d)
        {
            break;
        }
        if let (Some(dir), true) = (&record_dir, out.recorder.is_some())
            && let glide_record::disk::Verdict::Stop { why, free_mb } =
                guard.check(Instant::now(), || glide_record::disk::disk_space(dir))
        {
            out.stop_recording(why, free_mb);
        }
        if out.recorder.is_none() && out.live.is_none() {
            break; // the recording ended and there is nothing else to do
        }
        if let Err(NodeWaitFailure::TerminationRequest) = node.wait(Duration::from_millis(2)) {
            break;
        }
    }
    for t in &taps {
        t.drain(&mut out);
    }
    let frames_dropped = out.frames.as_ref().map_or(0, |w| w.dropped);
    out.write_frames(true);
    if args.frames != FrameSelection::None {
        glide_runtime::say!(
            "glide-record: {} camera frames recorded, {frames_dropped} dropped (the encoder behind), {} not encodable",
            out.frames_written,
            out.frame_errors
        );
    }
    let wall_s = started.elapsed().as_secs_f64();
    let cpu = cpu_s() - cpu_before;
    if let Some(live) = out.live.take() {
        live.stop();
    }
    let cost = format!(
        "CPU {:.1} % of one core ({cpu:.2} s)",
        100.0 * cpu / wall_s.max(1e-9)
    );
    let Some(mut recorder) = out.recorder.take() else {
        return match out.record_failed {
            // Stopped by the guard with its file complete: what it was for, not a failure.
            Some(why) if out.stopped_complete || args.out.is_none() => {
                glide_runtime::say!("glide-record: the recording ended early ({why}); {cost}");
                Ok(())
            }
            Some(why) => Err(Fatal::runtime(format!("the recording ended early: {why}"))),
            None => {
                glide_runtime::say!("glide-record: live view served for {wall_s:.1} s; {cost}");
                Ok(())
            }
        };
    };
    let whole = args.out.as_deref().unwrap_or(std::path::Path::new("?"));
    let parts = split.splits().then(|| recorder.part());
    // The file being written: the journal goes into the last part.
    let path = &parts.map_or_else(
        || whole.to_owned(),
        |n| glide_record::parts::part_path(whole, n),
    );
    if let Some(journal) = &args.journal {
        match File::open(journal) {
            Ok(f) => {
                for line in BufReader::new(f).lines() {
                    let line =
                        line.map_err(|e| Fatal::runtime(format!("{}: {e}", journal.display())))?;
                    recorder
                        .write_journal_line(&line)
                        .map_err(|e| Fatal::runtime(format!("{}: {e}", path.display())))?;
                }
            }
            Err(e) => glide_runtime::say_err!(
                "glide-record: journal {}: {e}; recorded without it",
                journal.display()
            ),
        }
    }
    let counts = recorder
        .finish()
        .map_err(|e| Fatal::runtime(format!("{}: {e}", path.display())))?;
    let (messages, lost): (u64, u64) = counts
        .values()
        .fold((0, 0), |(m, l), c| (m + c.messages, l + c.lost));
    glide_runtime::say!(
        "glide-record: {messages} messages on {} channels in {wall_s:.1} s, {lost} lost{}; {cost}",
        counts.len(),
        match parts {
            None => String::new(),
            Some(1) => format!(", in one part ({})", path.display()),
            Some(n) => format!(
                ", in {n} parts ({} to {})",
                glide_record::parts::part_path(whole, 1).display(),
                path.display()
            ),
        }
    );
    for (topic, c) in &counts {
        glide_runtime::say!(
            "  {topic}: {} messages{}",
            c.messages,
            if c.lost > 0 {
                format!(", {} lost", c.lost)
            } else {
                String::new()
            }
        );
    }
    Ok(())
}
