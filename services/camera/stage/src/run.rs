//! The camera stage's loop: grab into a loaned sample, stamp, publish, wake the detector,
//! heartbeat. Paced by the webcam itself, or to `camera.fps_hz` for the simulated and file
//! sources.

use std::time::Duration;

use glide_camera::params::SourceKind;
use glide_config::WorkcellConfig;
use glide_runtime::journal::{Event, Journal, StartDetails};
use glide_runtime::stage::{open_frames_service, publish};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use glide_vision::mats;
use iceoryx2::prelude::AllocationStrategy;
use ipc_types::{
    FrameHeader, GroundTruth, RobotState, StageId, Stamp, WearableState, monotonic_now_ns,
};

use glide_camera::source::{FrameSource, Grab, Source, SourceError};
use glide_sim_workcell::WorkcellSource;

/// A simulated webcam's frame waiting for its latency: (publish at, the sample, seq, capture
/// stamp, truth), ns.
type PendingFrame = (
    u64,
    iceoryx2::sample_mut::SampleMut<glide_runtime::stage::Ipc, [u8], FrameHeader>,
    u64,
    u64,
    Option<GroundTruth>,
);

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct CameraSummary {
    /// Frames published.
    pub frames: u64,
    /// Frames that could not be published (no free sample, or OpenCV wrote elsewhere).
    pub dropped: u64,
    /// Seconds from the first to the last frame.
    pub elapsed_s: f64,
}

/// Runs the camera stage until SIGINT/SIGTERM, the end of a file, or `max_frames`; journals
/// `stage_started` (with the source and, for a webcam, the mode it really gives) once the
/// source is open.
pub fn run(
    config: &WorkcellConfig,
    max_frames: Option<u64>,
    journal: &mut Journal,
) -> Result<CameraSummary, Fatal> {
    // The start checked the config (`--check-config`, exit code 2 for all of this), so a webcam
    // or a recording that cannot be opened now has gone away (unplugged, a folder moved): a
    // run-time failure, restarted with back-off until it is back. Anything else (a scenario,
    // the intrinsics, a webcam that opens but cannot hold the configured mode) is the config's
    // fault, and a restart cannot help.
    let mut source = WorkcellSource::open(&config.camera_source_setup()).map_err(|e| {
        match (&e, config.camera.source) {
            (SourceError::DeviceOpen { .. }, _) | (_, SourceKind::File) => Fatal::runtime(e),
            _ => Fatal::bad_input(e),
        }
    })?;
    if let Source::Device(d) = &source {
        glide_runtime::say!("glide-camera: {}", d.mode_line());
    }
    let mut stage = Stage::start(
        StageId::Camera,
        &config.instance,
        config.stages.camera.timing(),
    )?;
    let names = stage.names().clone();
    let format = config.camera.pixel_format.wire();
    let (width, height) = (config.camera.width_px, config.camera.height_px);
    let stride = width as usize * format.bytes_per_pixel();
    let frame_bytes = config.max_frame_bytes();

    // A simulated webcam's latency (`[camera.sim.webcam]`, sim source only), s. It holds each
    // frame that long: that many more loans at once.
    let webcam_latency_s = config
        .camera
        .sim
        .as_ref()
        .and_then(|s| s.webcam.as_ref())
        .filter(|_| source.is_sim())
        .map(|w| w.latency_s);
    let webcam_in_flight =
        webcam_latency_s.map_or(0, |l| (l * config.camera.fps_hz).ceil() as usize + 1);
    let frames_service = open_frames_service(stage.node(), &names.frames())?;
    let publisher = glide_runtime::stage::create_sole_publisher(
        stage.node(),
        &names.frames(),
        || glide_runtime::stage::publisher_nodes(&frames_service),
        || {
            frames_service
                .publisher_builder()
                .initial_max_slice_len(frame_bytes)
                .allocation_strategy(AllocationStrategy::Static)
                .max_loaned_samples(2 + webcam_in_flight)
                .create()
        },
    )?;
    let truth_publisher = stage.publisher::<GroundTruth>(&names.ground_truth())?;
    // The simulated wearable's servos turn the simulated marker: the orientation control loop
    // closes through the rendered image. A simulated wearer feels its motors and sees the arm.
    let (wearable_sub, robot_sub) = if source.is_sim() {
        (
            Some(stage.subscriber::<WearableState>(&names.wearable_state())?),
            Some(stage.subscriber::<RobotState>(&names.robot_state())?),
        )
    } else {
        (None, None)
    };
    let wakeup = stage.wakeup_notifier(&names.frames())?;

    glide_runtime::say!(
        "glide-camera: {} -> {} ({}x{} {:?}, {} Hz)",
        source.describe(),
        names.frames(),
        width,
        height,
        format,
        config.camera.fps_hz
    );

    journal.event(&Event::StageStarted(StartDetails::Camera {
        source: source.describe(),
    }));

    let period = Duration::from_secs_f64(1.0 / config.camera.fps_hz);
    // A simulated webcam (`[camera.sim.webcam]`): frame `index` starts its first row's exposure
    // at its due time, which is its capture stamp (uvcvideo's start-of-exposure stamp), and is
    // published `latency_s` later, as a real webcam's frame arrives. Frames wait in `pending`
    // meanwhile (the latency may exceed a frame period), so each is still rendered at its own
    // exposure, with the wearer's inputs as they were then.
    let webcam_latency_ns = webcam_latency_s.map(|l| (l * 1e9).round() as u64);
    let mut pending: std::collections::VecDeque<PendingFrame> = std::collections::VecDeque::new();
    let start_ns = monotonic_now_ns();
    let mut counters = HealthCounters::default();
    let mut index: u64 = 0;
    let mut last_ns = start_ns;

    // Stamps, sends and announces a frame (and its truth).
    macro_rules! send_frame {
        ($sample:expr, $seq:expr, $capture_ns:expr, $publish_ns:expr, $truth:expr) => {{
            let (mut sample, seq, capture_ns, publish_ns) =
                ($sample, $seq, $capture_ns, $publish_ns);
            *sample.user_header_mut() = FrameHeader {
                stamp: Stamp {
                    seq,
                    origin_seq: seq,
                    origin_capture_ns: capture_ns,
                    publish_ns,
                    ..Stamp::default()
                },
                width_px: width,
                height_px: height,
                row_stride_bytes: stride as u32,
                pixel_format: format as u32,
                payload_len_bytes: frame_bytes as u64,
            };
            if let Err(e) = sample.send() {
                counters.dropped += 1;
                glide_runtime::say_err!("glide-camera: sending frame {seq} failed: {e:?}");
            } else {
                counters.processed += 1;
                counters.succeeded += 1;
            }
            let truth: Option<GroundTruth> = $truth;
            if let Some(mut truth) = truth {
                truth.stamp = Stamp {
                    seq,
                    origin_seq: seq,
                    origin_capture_ns: capture_ns,
                    publish_ns: monotonic_now_ns(),
                    ..Stamp::default()
                };
                publish(&truth_publisher, truth);
            }
            let _ = wakeup.notify();
            stage.beat(counters);
            last_ns = capture_ns;
        }};
    }

    'frames: loop {
        // The simulated webcam's frames whose latency has passed, before the next exposure.
        while let Some(&(publish_at_ns, ..)) = pending.front() {
            let due_ns = start_ns + (index as f64 * period.as_nanos() as f64) as u64;
            let more = max_frames.is_none_or(|m| index < m);
            if more && publish_at_ns > due_ns {
                break;
            }
            let now = monotonic_now_ns();
            if publish_at_ns > now
                && stage.wait(Duration::from_nanos(publish_at_ns - now)) == Flow::Stop
            {
                break 'frames;
            }
            if let Some((_, sample, seq, capture_ns, truth)) = pending.pop_front() {
                send_frame!(sample, seq, capture_ns, monotonic_now_ns(), truth);
            }
        }
        if max_frames.is_some_and(|m| index >= m) {
            break;
        }
        if !source.self_paced() {
            let due_ns = start_ns + (index as f64 * period.as_nanos() as f64) as u64;
            let now = monotonic_now_ns();
            if due_ns > now && stage.wait(Duration::from_nanos(due_ns - now)) == Flow::Stop {
                break;
            }
        }
        if stage.poll_stop() == Flow::Stop {
            break;
        }

        if let Some(sub) = &wearable_sub {
            while let Ok(Some(w)) = sub.receive() {
                // A down link's state measures nothing: the simulated servos stay where they
                // were last seen.
                if w.payload().link_up != 0
                    && let Some(sim) = source.simulated_mut()
                {
                    sim.set_wearable_servos(w.payload().servo_angle_rad);
                    sim.set_wearable_motors(w.payload().motor_on.map(|m| m != 0));
                }
            }
        }
        if let Some(sub) = &robot_sub {
            let mut newest = None;
            while let Ok(Some(r)) = sub.receive() {
                newest = Some(r.payload().q_rad);
            }
            if let (Some(q), Some(sim)) = (newest, source.simulated_mut()) {
                sim.set_arm_joints(q);
            }
        }
        let mut sample = match publisher.loan_slice_uninit(frame_bytes) {
            Ok(s) => {
                glide_runtime::alloc_count::note_loan();
                s
            }
            Err(e) => {
                counters.dropped += 1;
                // No heartbeat: a camera that publishes nothing is not healthy.
                glide_runtime::say_err!(
                    "glide-camera: no free frame sample ({e:?}); frame {index} dropped"
                );
                index += 1;
                continue;
            }
        };
        let payload = sample.payload_mut();
        let data_ptr = payload.as_ptr().cast::<u8>();
        // The loan stays `MaybeUninit` until `assume_init` below: the view writes through a
        // raw pointer, and every byte of the frame is written by the source (the frame has no
        // row padding); a sample whose grab failed is dropped unsent.
        let grab = {
            let mut view = mats::view_uninit_mut(payload, width, height, format, stride)
                .map_err(Fatal::runtime)?;
            let grab = source.grab(index, &mut view, format);
            if grab.is_ok() && !mats::still_views(&view, data_ptr, width, height, format) {
                counters.dropped += 1;
                glide_runtime::say_err!(
                    "glide-camera: OpenCV reallocated the frame instead of writing into shared memory; frame {index} dropped"
                );
                index += 1;
                continue;
            }
            grab
        };
        let grab = match grab {
            Ok(g) => g,
            Err(e) => return Err(Fatal::runtime(e)),
        };
        let truth = match grab {
            Grab::Ended => {
                glide_runtime::say!("glide-camera: the input ended after {index} frames");
                break;
            }
            Grab::Frame(truth) => truth,
        };
        let seq = index + 1;
        // SAFETY: every byte was written by the source (see above).
        let sample = unsafe { sample.assume_init() };
        if let Some(latency_ns) = webcam_latency_ns {
            // Stamped with its first row's start of exposure, published when it would arrive.
            let capture_ns = start_ns + (index as f64 * period.as_nanos() as f64) as u64;
            pending.push_back((capture_ns + latency_ns, sample, seq, capture_ns, truth));
        } else {
            // The sensor's own stamp where the source has one (a V4L2 buffer timestamp), so the
            // frame's age includes the camera's latency; read time otherwise.
            let read_ns = monotonic_now_ns();
            let capture_ns = source.sensor_stamp_ns(read_ns).unwrap_or(read_ns);
            send_frame!(sample, seq, capture_ns, read_ns, truth);
        }
        index += 1;
    }
    Ok(CameraSummary {
        frames: counters.processed,
        dropped: counters.dropped,
        elapsed_s: last_ns.saturating_sub(start_ns) as f64 * 1e-9,
    })
}
