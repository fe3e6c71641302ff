//! The detector stage's loop: woken by the camera's frame event (or its heartbeat interval),
//! it takes the newest frame in place from shared memory, observes the hand, publishes the
//! observation, and then runs the frame's sweep for other markers, if it has one. Older frames
//! still queued are skipped (counted as dropped): the newest frame is the one that matters for
//! safety.

use std::time::Duration;

use opencv::core::Mat;
use opencv::imgproc;

use glide_config::WorkcellConfig;
use glide_runtime::stage::{SUBSCRIBER_BUFFER, open_frames_service, publish};
use glide_runtime::{Fatal, Flow, HealthCounters, Stage};
use glide_vision::{CameraIntrinsics, Extrinsics, mats};
use ipc_types::{
    HandObservation, ObservationStatus, PixelFormat, StageId, Stamp, monotonic_now_ns,
};

use glide_detector::observe::HandObserver;
use ipc_types::CameraCheck;

/// What a finished run did.
#[derive(Debug, Clone, Copy, Default)]
pub struct DetectorSummary {
    /// Frames observed.
    pub frames: u64,
    /// Frames in which the hand marker was visible.
    pub visible: u64,
    /// Frames skipped (a newer one was waiting) or rejected (bad header).
    pub dropped: u64,
    /// Frames whose header disagreed with their payload.
    pub rejected: u64,
    /// How the frames were searched.
    pub search: glide_detector::observe::SearchCounts,
}

/// The hand observer of this config: the intrinsics and the extrinsics loaded, the detector
/// built. What the stage loads before it starts (and what `--check-config` checks).
pub fn observer(config: &WorkcellConfig) -> Result<HandObserver, Fatal> {
    let intrinsics = CameraIntrinsics::load_for(
        &config.camera.intrinsics_file,
        config.camera.width_px,
        config.camera.height_px,
    )
    .map_err(Fatal::bad_input)?;
    let extrinsics =
        Extrinsics::load(&config.calibration.extrinsics_file).map_err(Fatal::bad_input)?;
    let observer = HandObserver::new(
        config.markers.dictionary,
        &config.markers.hand,
        &config.detector,
        &intrinsics,
        extrinsics.camera_in_base(),
    )
    .map_err(Fatal::runtime)?
    .with_camera_check(&config.markers.reference);
    // A fast hand's motion blur is restored when the camera's exposure is known.
    Ok(match config.camera.exposure_s() {
        Some(exposure_s) => observer.with_exposure(exposure_s),
        None => observer,
    })
}

/// Runs the detector stage until SIGINT/SIGTERM or `max_frames`.
pub fn run(config: &WorkcellConfig, max_frames: Option<u64>) -> Result<DetectorSummary, Fatal> {
    let mut observer = observer(config)?;

    let mut stage = Stage::start(
        StageId::Detector,
        &config.instance,
        config.stages.detector.timing(),
    )?;
    let names = stage.names().clone();
    let frames_service = open_frames_service(stage.node(), &names.frames())?;
    let subscriber = frames_service
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| {
            Fatal::runtime(format!(
                "create frame subscriber on {}: {e:?}",
                names.frames()
            ))
        })?;
    let hand_publisher = stage.publisher::<HandObservation>(&names.hand())?;
    let hand_wakeup = stage.wakeup_notifier(&names.hand())?;
    let frames_listener = stage.wakeup_listener(&names.frames())?;

    let beat_period = Duration::from_secs_f64(config.stages.detector.heartbeat_period_s);

    glide_runtime::say!(
        "glide-detector: {} -> {} (marker {} of {}, {} m, corners {:?})",
        names.frames(),
        names.hand(),
        config.markers.hand.id,
        config.markers.dictionary.name(),
        config.markers.hand.side_m,
        config.detector.corner_refinement
    );

    let mut summary = DetectorSummary::default();
    let mut counters = HealthCounters::default();
    let mut gray = Mat::default();
    let mut seq: u64 = 0;
    let mut logged_rejections = 0u32;
    let mut camera_check = CameraCheck::NotYetChecked as u8;
    while max_frames.is_none_or(|m| summary.frames < m) {
        if stage.wait_for_events(&[&frames_listener], beat_period)? == Flow::Stop {
            break;
        }

        // The newest frame; older ones queued behind it are skipped.
        let mut newest = None;
        loop {
            match subscriber.receive() {
                Ok(Some(sample)) => {
                    if newest.replace(sample).is_some() {
                        summary.dropped += 1;
                    }
                }
                Ok(None) => break,
                Err(e) => {
                    glide_runtime::say_err!("glide-detector: receiving a frame failed: {e:?}");
                    break;
                }
            }
        }
        if let Some(sample) = newest {
            let received_ns = monotonic_now_ns();
            stage.injected_delay();
            let header = *sample.user_header();
            let payload: &[u8] = sample.payload();
            let observation = match header.validate(payload.len()) {
                Err(e) => {
                    summary.rejected += 1;
                    summary.dropped += 1;
                    if logged_rejections < 5 {
                        logged_rejections += 1;
                        glide_runtime::say_err!(
                            "glide-detector: frame {} dropped: {e}",
                            header.stamp.seq
                        );
                    }
                    observer.not_visible(ObservationStatus::FrameRejected)
                }
                Ok(format) => {
                    let view = mats::view(
                        payload,
                        header.width_px,
                        header.height_px,
                        format,
                        header.row_stride_bytes as usize,
                    )
                    .map_err(Fatal::runtime)?;
                    let t_ns = header.stamp.origin_capture_ns;
                    let observed = match format {
                        PixelFormat::Gray8 => observer.observe(&view, t_ns),
                        PixelFormat::Bgr8 => {
                            imgproc::cvt_color(&view, &mut gray, imgproc::COLOR_BGR2GRAY, 0)
                                .map_err(glide_detector::detect::DetectError::from)
                                .and_then(|()| observer.observe(&gray, t_ns))
                        }
                    };
                    match observed {
                        Ok(o) => o,
                        Err(e) => {
                            glide_runtime::say_err!(
                                "glide-detector: frame {}: {e}",
                                header.stamp.seq
                            );
                            observer.not_visible(ObservationStatus::PoseRejected)
                        }
                    }
                }
            };
            seq += 1;
            let mut observation = observation;
            observation.stamp = Stamp {
                seq,
                origin_seq: header.stamp.origin_seq,
                origin_capture_ns: header.stamp.origin_capture_ns,
                input_publish_ns: header.stamp.publish_ns,
                input_received_ns: received_ns,
                publish_ns: monotonic_now_ns(),
            };
            if observation.camera_check != camera_check {
                camera_check = observation.camera_check;
                let shift_cm = observation.camera_shift_m * 100.0;
                match camera_check {
                    c if c == CameraCheck::Moved as u8 => glide_runtime::say_err!(
                        "glide-detector: THE CAMERA MOVED: the reference marker is {shift_cm:.1} cm from where the calibration puts it; no hand is trusted until the detector restarts with a calibration that agrees (glide-calibrate)"
                    ),
                    c if c == CameraCheck::AsCalibrated as u8 => glide_runtime::say!(
                        "glide-detector: camera as calibrated (reference marker {shift_cm:.1} cm from its calibrated place)"
                    ),
                    _ => {}
                }
            }
            publish(&hand_publisher, observation);
            let _ = hand_wakeup.notify();
            // The sweep for other markers, on the same frame, once the observation is out: it
            // does not delay the hand (what it finds applies from the next frame).
            if let Ok(format) = header.validate(payload.len()) {
                match format {
                    PixelFormat::Gray8 => {
                        if let Ok(view) = mats::view(
                            payload,
                            header.width_px,
                            header.height_px,
                            format,
                            header.row_stride_bytes as usize,
                        ) {
                            observer.sweep_pending(&view);
                        }
                    }
                    PixelFormat::Bgr8 => observer.sweep_pending(&gray),
                }
            }
            drop(sample);
            summary.frames += 1;
            counters.processed += 1;
            if observation.visible != 0 {
                summary.visible += 1;
                counters.succeeded += 1;
            }
            counters.dropped = summary.dropped;
            stage.beat(counters);
        } else {
            // No frame within the heartbeat period (or none waiting): still alive.
            stage.beat(counters);
        }
    }
    summary.search = observer.search_counts();
    Ok(summary)
}
