//! The perception half on the real processes: `services/start.sh --sim` runs camera and
//! detector over real iceoryx2 shared memory with real OpenCV detection; the test reads the
//! hand observations and the simulated workcell's ground truth from shared memory.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use glide_harness::{
    Probe, Stage, bin, drain, quantile, serial, shm_files, unique_instance, workcell_config,
};
use glide_runtime::stage::open_frames_service;
use iceoryx2::prelude::AllocationStrategy;
use ipc_types::{
    FrameHeader, GroundTruth, HandObservation, ObservationStatus, PixelFormat, ServiceNames, Stamp,
};

/// The default scenario loops every 24 s: one whole pass, plus start-up.
const RUN_S: u64 = 26;

#[test]
fn start_sh_sim_tracks_the_hand_in_the_base_frame_within_a_centimetre() {
    let _serial = serial();
    let instance = unique_instance("e2e-sim");
    let names = ServiceNames::new(&instance).expect("instance");
    let run_dir = tempfile::tempdir().expect("run dir");
    let probe = Probe::new("e2e-perception");
    let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
    let truth_sub = probe.subscriber::<GroundTruth>(&names.ground_truth());

    let started = Instant::now();
    let mut child = glide_harness::start_sh(&instance, run_dir.path())
        .args(["--sim", "--duration", &RUN_S.to_string()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start.sh");
    let (mut hands, mut truths) = (Vec::new(), Vec::new());
    while child.try_wait().expect("poll start.sh").is_none() {
        drain(&hand_sub, &mut hands);
        drain(&truth_sub, &mut truths);
        std::thread::sleep(Duration::from_millis(5));
        assert!(
            started.elapsed() < Duration::from_secs(RUN_S + 60),
            "start.sh did not stop after --duration"
        );
    }
    drain(&hand_sub, &mut hands);
    drain(&truth_sub, &mut truths);
    let output = child.wait_with_output().expect("start.sh output");
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(0),
        "start.sh exit code\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    let elapsed = started.elapsed().as_secs_f64();
    assert!(
        elapsed >= RUN_S as f64 && elapsed < RUN_S as f64 + 20.0,
        "ran {elapsed:.1} s for --duration {RUN_S}"
    );

    // The summary reports the frames captured at the configured 30 Hz and the detections.
    let summary_number = |label: &str, suffix: &str| -> f64 {
        let line = stdout
            .lines()
            .find(|l| l.contains(label))
            .unwrap_or_else(|| panic!("no `{label}` line:\n{stdout}"));
        let after = &line[line.find(label).map_or(0, |i| i + label.len())..];
        let end = after
            .find(suffix)
            .unwrap_or_else(|| panic!("no `{suffix}` in `{line}`"));
        after[..end]
            .trim()
            .parse()
            .unwrap_or_else(|e| panic!("`{line}`: {e}"))
    };
    let frames = summary_number("camera:", "frames captured");
    let rate = summary_number("captured at", "Hz");
    let found = summary_number("marker found in", "(");
    let observed = summary_number("detector:", "frames observed");
    // The camera paces itself at the configured rate and never runs faster; how close to it a
    // loaded 2-core machine lets the renderer stay is a benchmark's figure, so the lower
    // bounds here only say that the pipeline ran for most of its time.
    assert!(
        rate > 15.0 && rate < 30.0 * 1.05,
        "camera rate {rate} Hz, 30 Hz configured\n{stdout}"
    );
    assert!(
        frames > 0.5 * 30.0 * RUN_S as f64,
        "{frames} frames in {RUN_S} s\n{stdout}"
    );
    assert!(
        observed > 0.9 * frames,
        "{observed} observed of {frames}\n{stdout}"
    );
    assert!(
        found > 0.97 * observed,
        "marker found in {found} of {observed}\n{stdout}"
    );

    // Through shared memory: every observation is stamped with its frame, and where the
    // renderer drew the marker whole the detector's hand position agrees with the truth.
    assert!(
        hands.len() as f64 > 0.8 * frames,
        "read {} observations of {frames} frames",
        hands.len()
    );
    let truth_by_seq: HashMap<u64, GroundTruth> =
        truths.iter().map(|t| (t.stamp.origin_seq, *t)).collect();
    let mut errors = Vec::new();
    let mut visible_truths = 0;
    let mut detected = 0;
    for hand in &hands {
        assert!(
            hand.stamp.origin_seq > 0 && hand.stamp.origin_capture_ns > 0,
            "unstamped observation {hand:?}"
        );
        assert!(
            hand.stamp.publish_ns >= hand.stamp.input_received_ns
                && hand.stamp.input_received_ns >= hand.stamp.input_publish_ns
        );
        let Some(truth) = truth_by_seq.get(&hand.stamp.origin_seq) else {
            continue;
        };
        if truth.hand_marker_visible == 0 {
            continue;
        }
        visible_truths += 1;
        if !hand.is_usable() {
            continue;
        }
        detected += 1;
        let e: f64 = (0..3)
            .map(|i| (hand.hand_in_base_m[i] - truth.hand_in_base_m[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        errors.push(e);
    }
    assert!(
        visible_truths > 200,
        "only {visible_truths} frames matched with their ground truth"
    );
    assert!(
        detected as f64 >= 0.97 * visible_truths as f64,
        "detected {detected} of {visible_truths}"
    );
    let p95 = quantile(&mut errors, 0.95);
    let p50 = quantile(&mut errors, 0.5);
    assert!(
        p95 < 0.01,
        "hand position error p95 {:.2} cm (p50 {:.2} cm) over {} frames",
        p95 * 100.0,
        p50 * 100.0,
        errors.len()
    );
    println!(
        "hand in base: p50 {:.2} mm, p95 {:.2} mm over {} frames",
        p50 * 1e3,
        p95 * 1e3,
        errors.len()
    );

    // The stages' logs are in the run folder.
    for stage in ["camera", "detector"] {
        let log = std::fs::read_to_string(run_dir.path().join(format!("{stage}.log")))
            .expect("stage log");
        assert!(
            log.contains("summary"),
            "{stage}.log has no summary:\n{log}"
        );
    }
}

/// A frame whose header disagrees with its payload is dropped and counted, and the detector
/// reports the marker as not visible for it; a good frame after it is processed as usual.
#[test]
fn detector_drops_a_frame_whose_header_disagrees_with_its_payload() {
    let _serial = serial();
    let instance = unique_instance("e2e-badframe");
    let names = ServiceNames::new(&instance).expect("instance");
    let shm_before = shm_files().len();
    {
        let probe = Probe::new("e2e-badframe");
        let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
        let frames = open_frames_service(&probe.node, &names.frames()).expect("frames service");
        let publisher = frames
            .publisher_builder()
            .initial_max_slice_len(64 * 64)
            .allocation_strategy(AllocationStrategy::Static)
            .create()
            .expect("frame publisher");
        let wakeup_service =
            glide_runtime::stage::open_wakeup_service(&probe.node, &names.wakeup(&names.frames()))
                .expect("wakeup");
        let wakeup = wakeup_service
            .notifier_builder()
            .create()
            .expect("notifier");

        let config = workcell_config();
        let mut detector = Stage::spawn(
            "detector",
            &bin("glide-detector"),
            &[
                "--config",
                config.to_str().expect("utf-8"),
                "--instance",
                &instance,
            ],
        );
        let send = |seq: u64, header_width: u32| {
            let sample = publisher.loan_slice_uninit(64 * 64).expect("loan");
            let mut sample = sample.write_from_fn(|_| 200u8);
            *sample.user_header_mut() = FrameHeader {
                stamp: Stamp {
                    seq,
                    origin_seq: seq,
                    origin_capture_ns: ipc_types::monotonic_now_ns(),
                    publish_ns: ipc_types::monotonic_now_ns(),
                    ..Stamp::default()
                },
                width_px: header_width,
                height_px: 64,
                row_stride_bytes: header_width,
                pixel_format: PixelFormat::Gray8 as u32,
                payload_len_bytes: 64 * 64,
            };
            sample.send().expect("send");
            wakeup.notify().expect("notify");
        };
        let mut seen: Vec<HandObservation> = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(20);
        // Send until the detector has answered both kinds of frame (it may still be starting).
        let mut seq = 0;
        while Instant::now() < deadline
            && !(seen
                .iter()
                .any(|h| h.status == ObservationStatus::FrameRejected as u32)
                && seen
                    .iter()
                    .any(|h| h.status == ObservationStatus::NotDetected as u32))
        {
            seq += 1;
            // Odd frames claim 1280 px rows of a 64x64 payload; even ones are honest.
            send(seq, if seq % 2 == 1 { 1280 } else { 64 });
            std::thread::sleep(Duration::from_millis(100));
            drain(&hand_sub, &mut seen);
            assert!(
                detector.is_running(),
                "the detector died on a malformed frame"
            );
        }
        for h in &seen {
            if h.stamp.origin_seq % 2 == 1 {
                assert_eq!(h.status, ObservationStatus::FrameRejected as u32, "{h:?}");
            } else {
                assert_eq!(h.status, ObservationStatus::NotDetected as u32, "{h:?}");
            }
            assert_eq!(h.visible, 0);
            assert!(!h.is_usable());
        }
        assert!(
            seen.iter()
                .any(|h| h.status == ObservationStatus::FrameRejected as u32),
            "no rejection seen in {seen:?}"
        );
        let (status, output) = detector.stop(Duration::from_secs(10));
        assert_eq!(
            status.and_then(|s| s.code()),
            Some(0),
            "detector exit\n{output}"
        );
        assert!(
            output.contains("dropped: header needs"),
            "the drop is reported:\n{output}"
        );
        let rejected: u64 = output
            .lines()
            .find_map(|l| l.split("rejected=").nth(1))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no summary:\n{output}"));
        assert!(rejected >= 1, "{output}");
    }
    // SIGTERM released the detector's shared memory, and the probe's went with it.
    assert_eq!(
        shm_files().len(),
        shm_before,
        "shared memory left behind: {:?}",
        shm_files()
    );
}

/// The `file` source through the real processes: a folder of images and a video file, each
/// played as fast as the detector takes them; the camera stops by itself at the end.
#[test]
fn file_source_plays_an_image_folder_and_a_video_to_the_end() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("tempdir");
    let images = dir.path().join("images");
    std::fs::create_dir(&images).expect("mkdir");
    let video = dir.path().join("clip.avi");
    let frames = 45;
    // The hand marker moving across a plain background, drawn with OpenCV.
    glide_harness::write_marker_frames(&images, &video, frames);

    for (what, path) in [("image folder", images.clone()), ("video", video.clone())] {
        let instance = unique_instance("e2e-file");
        let names = ServiceNames::new(&instance).expect("instance");
        let config = glide_harness::config_with(
            dir.path(),
            &[
                ("source = \"sim\"", "source = \"file\""),
                ("path = \"", &format!("path = \"{}\" #", path.display())),
                ("pace = \"native\"", "pace = \"fast\""),
            ],
        );
        let config = config.to_str().expect("utf-8").to_owned();
        let probe = Probe::new("e2e-file");
        let hand_sub = probe.subscriber::<HandObservation>(&names.hand());
        let mut detector = Stage::spawn(
            "detector",
            &bin("glide-detector"),
            &["--config", &config, "--instance", &instance],
        );
        std::thread::sleep(Duration::from_millis(500));
        let mut camera = Stage::spawn(
            "camera",
            &bin("glide-camera"),
            &["--config", &config, "--instance", &instance],
        );
        let mut seen = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(30);
        while camera.is_running() && Instant::now() < deadline {
            drain(&hand_sub, &mut seen);
            std::thread::sleep(Duration::from_millis(2));
        }
        let (status, camera_out) = camera.wait(Duration::from_secs(5));
        assert_eq!(
            status.and_then(|s| s.code()),
            Some(0),
            "{what}: the camera exits 0 at the end of its input\n{camera_out}"
        );
        assert!(
            camera_out.contains(&format!("the input ended after {frames} frames")),
            "{what}:\n{camera_out}"
        );
        std::thread::sleep(Duration::from_millis(300));
        drain(&hand_sub, &mut seen);
        let (status, detector_out) = detector.stop(Duration::from_secs(10));
        assert_eq!(
            status.and_then(|s| s.code()),
            Some(0),
            "{what}: detector\n{detector_out}"
        );
        // As fast as the detector takes them: some frames may be skipped for newer ones, but
        // most arrive, and the marker is found in them.
        assert!(
            seen.len() >= frames / 2,
            "{what}: {} observations of {frames} frames",
            seen.len()
        );
        let visible = seen.iter().filter(|h| h.is_usable()).count();
        let missed: Vec<(u64, u32, f64)> = seen
            .iter()
            .filter(|h| !h.is_usable())
            .map(|h| (h.stamp.origin_seq, h.status, h.reprojection_error_px))
            .collect();
        assert!(
            visible as f64 >= 0.95 * seen.len() as f64,
            "{what}: marker in {visible} of {} observations; missed (frame, status, error): {missed:?}",
            seen.len()
        );
    }
}
