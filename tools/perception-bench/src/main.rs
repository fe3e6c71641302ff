//! `perception-bench`: where the perception half's time goes.
//!
//! ```text
//! perception-bench detect [--frames 300]          detection time per frame, three resolutions
//! perception-bench track [--frames 150]           tracking a moving marker in clutter, three
//!                                                 resolutions, beside OpenCV's plain loop
//! perception-bench webcam [--frames N] [--seed S]
//!                                                 tracking on the realistic webcam model by
//!                                                 hand-speed band, beside OpenCV's plain loop
//!                                                 and the ideal sharp camera
//! perception-bench hop [--instance workcell] [--duration 20]
//!                                                 frame hop camera -> detector, on a running
//!                                                 pipeline (services/start.sh --sim)
//! ```
//!
//! `detect` renders the simulated workcell's hand marker (webcam-like blur and noise, and a
//! cluttered variant) with the camera stage's renderer and times the detector's whole
//! observation step (OpenCV detection, corner refinement, IPPE, continuity) per frame, for each
//! corner refinement, every frame searched whole. `track` pre-renders a marker moving smoothly
//! through a cluttered scene (40 dark and bright rectangles, noise σ 4) and times the
//! pipeline's observer as it runs (tracking in a region, the whole frame every
//! `detector.whole_frame_period` frames; the two reported apart) and, on the same frames in the
//! same run, OpenCV's plain loop (`detectMarkers` on the whole frame, `solvePnP` IPPE_SQUARE on
//! the hand's corners), with both errors against the rendered truth. `hop` reads the hand observations' stamps: the hop is the time from the
//! camera publishing a frame to the detector taking it from shared memory, the detection time
//! from taking it to publishing the observation. `webcam` is described in [`webcam`].

mod webcam;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use clap::{Parser, Subcommand};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use nalgebra::Translation3;
use opencv::core::{CV_8UC1, Mat, Scalar};

use glide_detector::observe::HandObserver;
use glide_detector::{CornerRefinement, DetectorConfig};
use glide_runtime::stage::{Ipc, SUBSCRIBER_BUFFER, open_pubsub, quiet_iceoryx2_logs};
use glide_runtime::{Fatal, exit_on_error};
use glide_sim_workcell::render::{MarkerInView, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_vision::CameraIntrinsics;
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig};
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use ipc_types::{HandObservation, PixelFormat, ServiceNames};

#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Detection time per frame at 640x480, 1280x720 and 1920x1080.
    Detect {
        /// Frames per case.
        #[arg(long, default_value_t = 300)]
        frames: u32,
    },
    /// Tracking a moving marker in clutter, beside OpenCV's plain loop on the same frames.
    Track {
        /// Frames per resolution (pre-rendered).
        #[arg(long, default_value_t = 150)]
        frames: u32,
    },
    /// Tracking on the realistic webcam model (motion blur, rolling shutter, lens distortion)
    /// by hand-speed band, beside OpenCV's plain loop and the ideal sharp camera.
    Webcam {
        /// Frames (30 Hz, rendered and tracked one by one).
        #[arg(long, default_value_t = 900)]
        frames: u32,
        /// Seed of the hand's motion and the renderers' clutter and noise.
        #[arg(long, default_value_t = 27)]
        seed: u64,
        /// The realistic camera's intrinsics (1280x720, with distortion).
        #[arg(long, default_value_os_t = webcam::default_intrinsics())]
        intrinsics: PathBuf,
        /// Also fit the safety campaign's sensor model to our tracker's frames (found, error
        /// and reported deviation by the hand's speed; glide_safety_campaign::sensor) and write
        /// it here (JSON, for `glide-safety-campaign --sensor-model`).
        #[arg(long)]
        sensor_model: Option<PathBuf>,
    },
    /// Frame hop camera -> detector and detection time on a running pipeline.
    Hop {
        /// The pipeline's instance name.
        #[arg(long, default_value = "workcell")]
        instance: String,
        /// Seconds to listen.
        #[arg(long, default_value_t = 20.0)]
        duration: f64,
    },
}

fn main() -> ExitCode {
    exit_on_error("perception-bench", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Fatal> {
    match args.command {
        Command::Detect { frames } => detect(frames),
        Command::Track { frames } => track(frames),
        Command::Webcam {
            frames,
            seed,
            intrinsics,
            sensor_model,
        } => webcam::run(frames, seed, &intrinsics, sensor_model.as_deref()),
        Command::Hop { instance, duration } => hop(&instance, duration),
    }
}

fn histogram() -> Result<Histogram<u64>, Fatal> {
    Histogram::<u64>::new_with_bounds(1, 60_000_000_000, 3)
        .map_err(|e| Fatal::runtime(format!("histogram: {e}")))
}

fn ms(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1e6
}

fn detect(frames: u32) -> Result<(), Fatal> {
    let cv = |e: opencv::Error| Fatal::runtime(format!("OpenCV: {e}"));
    println!(
        "detection time per frame (HandObserver::observe: detect + refine + IPPE + continuity), {frames} frames a case"
    );
    println!(
        "{:<11} {:<10} {:<11} {:>8} {:>8} {:>8} {:>7}",
        "resolution", "scene", "corners", "p50 ms", "p99 ms", "max ms", "found"
    );
    // The C930e's ~82° horizontal field of view at each resolution.
    for (w, h, f) in [
        (640u32, 480u32, 365.0),
        (1280, 720, 730.0),
        (1920, 1080, 1095.0),
    ] {
        let k = CameraIntrinsics::pinhole(w, h, f);
        for (scene, effects) in [
            (
                "webcam",
                ImageEffects {
                    background_gray: 150,
                    noise_sigma: 2.0,
                    blur_sigma_px: 0.6,
                    clutter_rectangles: 0,
                },
            ),
            (
                "cluttered",
                ImageEffects {
                    background_gray: 150,
                    noise_sigma: 8.0,
                    blur_sigma_px: 0.6,
                    clutter_rectangles: 40,
                },
            ),
        ] {
            let mut renderer = Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 3)
                .map_err(Fatal::runtime)?;
            // Render once, time many: the renderer's cost is not the detector's.
            let mut images = Vec::new();
            for i in 0..30 {
                let t = i as f64 / 30.0;
                let pose = Pose::from_parts(
                    Translation3::new(-0.3 + 0.6 * t, -0.1 + 0.2 * t, 1.0 + 0.3 * t),
                    marker_rotation_from_inclinations(0.349, 0.698 - 0.2 * t, 0.3),
                );
                let mut m =
                    Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC1, Scalar::all(0.0))
                        .map_err(cv)?;
                renderer
                    .render(
                        &[MarkerInView {
                            id: 7,
                            side_m: 0.08,
                            marker_in_cam: pose,
                            occluded: false,
                        }],
                        &mut m,
                        PixelFormat::Gray8,
                    )
                    .map_err(Fatal::runtime)?;
                images.push(m);
            }
            for refinement in [
                CornerRefinement::EdgeLines,
                CornerRefinement::Subpix,
                CornerRefinement::None,
            ] {
                // Every frame searched whole: the detection's own cost (`track` times tracking).
                let config = DetectorConfig {
                    corner_refinement: refinement,
                    whole_frame_period: 1,
                    ..DetectorConfig::default()
                };
                let hand = HandMarkerConfig {
                    id: 7,
                    side_m: 0.08,
                    hand_offset_marker_m: [0.0; 3],
                };
                let mut observer = HandObserver::new(
                    ArucoDictionary::DICT_4X4_50,
                    &hand,
                    &config,
                    &k,
                    Pose::identity(),
                )
                .map_err(Fatal::runtime)?;
                let mut hist = histogram()?;
                let mut found = 0;
                for i in 0..frames as usize {
                    let start = Instant::now();
                    let obs = observer
                        .observe_and_sweep(&images[i % images.len()], i as u64 * 33_333_333)
                        .map_err(Fatal::runtime)?;
                    let _ = hist.record(start.elapsed().as_nanos() as u64);
                    found += usize::from(obs.visible != 0);
                }
                println!(
                    "{:<11} {:<10} {:<11} {:>8.2} {:>8.2} {:>8.2} {:>6.1}%",
                    format!("{w}x{h}"),
                    scene,
                    format!("{refinement:?}"),
                    ms(&hist, 0.5),
                    ms(&hist, 0.99),
                    hist.max() as f64 / 1e6,
                    100.0 * found as f64 / frames as f64
                );
            }
        }
    }
    Ok(())
}

/// The moving marker of `track` at frame `i`: across the view and back at up to 0.6 m/s, its
/// face turning, from 0.9 to 1.3 m.
fn moving_marker(i: u32) -> Pose {
    let t = f64::from(i) / 30.0;
    let phase = t * std::f64::consts::TAU / 5.0;
    Pose::from_parts(
        Translation3::new(
            0.45 * phase.sin(),
            0.12 * (2.0 * phase).sin(),
            1.1 + 0.2 * phase.cos(),
        ),
        marker_rotation_from_inclinations(
            0.35 + 0.1 * phase.sin(),
            0.5 + 0.15 * phase.cos(),
            0.2 * phase.sin(),
        ),
    )
}

fn track(frames: u32) -> Result<(), Fatal> {
    use opencv::core::{Point2d, Point3d, Vector};
    use opencv::prelude::*;
    use opencv::{aruco, calib3d};
    let cv = |e: opencv::Error| Fatal::runtime(format!("OpenCV: {e}"));
    let config = DetectorConfig::default();
    println!(
        "tracking a moving 8 cm marker in clutter (40 dark and bright rectangles, noise 4, blur 0.6), {frames} pre-rendered frames a resolution; \
         ours: the pipeline's observer (edge lines, a whole-frame search every {} frames); plain: OpenCV detectMarkers + solvePnP IPPE_SQUARE",
        config.whole_frame_period
    );
    println!(
        "region: frames searched in the predicted region only; +sweep: frames that also sweep half of the frame at half resolution, the observation's time; sweep after: that sweep, which the detector runs once the observation is published; whole: at full resolution (the first frame); ours s: everything, sweeps included"
    );
    println!(
        "{:<10} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>7} {:>6} {:>7} {:>7} {:>8} {:>9} {:>7} {:>7} {:>8} {:>8}",
        "resolution",
        "region",
        "p50 ms",
        "p99 ms",
        "+sweep",
        "p50 ms",
        "p99 ms",
        "after50",
        "after99",
        "whole",
        "max ms",
        "ours s",
        "plain s",
        "plain/our",
        "found",
        "plain",
        "p95 cm",
        "plain cm"
    );
    let hand = HandMarkerConfig {
        id: 7,
        side_m: 0.08,
        hand_offset_marker_m: [0.0; 3],
    };
    for (w, h, f) in [
        (640u32, 480u32, 365.0),
        (1280, 720, 730.0),
        (1920, 1080, 1095.0),
    ] {
        let k = CameraIntrinsics::pinhole(w, h, f);
        let effects = ImageEffects {
            background_gray: 150,
            noise_sigma: 4.0,
            blur_sigma_px: 0.6,
            clutter_rectangles: 40,
        };
        let mut renderer = Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 3)
            .map_err(Fatal::runtime)?;
        let mut images = Vec::with_capacity(frames as usize);
        for i in 0..frames {
            let mut m =
                Mat::new_rows_cols_with_default(h as i32, w as i32, CV_8UC1, Scalar::all(0.0))
                    .map_err(cv)?;
            renderer
                .render(
                    &[MarkerInView {
                        id: 7,
                        side_m: 0.08,
                        marker_in_cam: moving_marker(i),
                        occluded: false,
                    }],
                    &mut m,
                    PixelFormat::Gray8,
                )
                .map_err(Fatal::runtime)?;
            images.push(m);
        }
        let error_cm = |p: [f64; 3], i: u32| {
            let truth = moving_marker(i).translation.vector;
            ((p[0] - truth[0]).powi(2) + (p[1] - truth[1]).powi(2) + (p[2] - truth[2]).powi(2))
                .sqrt()
                * 100.0
        };
        // Ours, as the pipeline runs it.
        let mut observer = HandObserver::new(
            ArucoDictionary::DICT_4X4_50,
            &hand,
            &config,
            &k,
            Pose::identity(),
        )
        .map_err(Fatal::runtime)?;
        let (mut region, mut sweep, mut swept_after, mut whole) =
            (histogram()?, histogram()?, histogram()?, histogram()?);
        let (mut ours_ns, mut found, mut errors) = (0u64, 0u32, Vec::new());
        for (i, image) in images.iter().enumerate() {
            // The observation's time (what the pipeline waits for), then the frame's sweep for
            // other markers, which the detector runs after publishing.
            let start = Instant::now();
            let obs = observer
                .observe(image, i as u64 * 33_333_333)
                .map_err(Fatal::runtime)?;
            let took = start.elapsed().as_nanos() as u64;
            observer.sweep_pending(image);
            let with_sweep = start.elapsed().as_nanos() as u64;
            ours_ns += with_sweep;
            let _ = match ipc_types::SearchKind::from_u8(obs.search) {
                Some(ipc_types::SearchKind::Region) => region.record(took.max(1)),
                Some(ipc_types::SearchKind::RegionAndSweep) => sweep
                    .record(took.max(1))
                    .and_then(|()| swept_after.record((with_sweep - took).max(1))),
                _ => whole.record(took.max(1)),
            };
            if obs.visible != 0 {
                found += 1;
                errors.push(error_cm(obs.marker_in_cam_m, i as u32));
            }
        }
        // OpenCV's plain loop on the same frames.
        let dictionary =
            glide_vision::mats::dictionary(ArucoDictionary::DICT_4X4_50).map_err(cv)?;
        let parameters = aruco::DetectorParameters::create().map_err(cv)?;
        let camera_matrix = Mat::from_slice_2d(&[
            [f, 0.0, f64::from(w) / 2.0],
            [0.0, f, f64::from(h) / 2.0],
            [0.0, 0.0, 1.0],
        ])
        .map_err(cv)?;
        let distortion = Mat::from_slice(&[0.0f64; 5])
            .map_err(cv)?
            .try_clone()
            .map_err(cv)?;
        let half = 0.04;
        let object: Vector<Point3d> = [(-half, half), (half, half), (half, -half), (-half, -half)]
            .iter()
            .map(|(x, y)| Point3d::new(*x, *y, 0.0))
            .collect();
        let (mut corners, mut ids, mut rejected) = (
            Vector::<Vector<opencv::core::Point2f>>::new(),
            Vector::<i32>::new(),
            Vector::<Vector<opencv::core::Point2f>>::new(),
        );
        let (mut plain_ns, mut plain_found, mut plain_errors) = (0u64, 0u32, Vec::new());
        for (i, image) in images.iter().enumerate() {
            let start = Instant::now();
            aruco::detect_markers(
                image,
                &dictionary,
                &mut corners,
                &mut ids,
                &parameters,
                &mut rejected,
            )
            .map_err(cv)?;
            let mut position = None;
            for (j, id) in ids.iter().enumerate() {
                if id != 7 {
                    continue;
                }
                let c = corners.get(j).map_err(cv)?;
                let points: Vector<Point2d> = c
                    .iter()
                    .map(|p| Point2d::new(f64::from(p.x), f64::from(p.y)))
                    .collect();
                let (mut rvec, mut tvec) = (Mat::default(), Mat::default());
                if calib3d::solve_pnp(
                    &object,
                    &points,
                    &camera_matrix,
                    &distortion,
                    &mut rvec,
                    &mut tvec,
                    false,
                    calib3d::SOLVEPNP_IPPE_SQUARE,
                )
                .map_err(cv)?
                {
                    position = Some([
                        *tvec.at::<f64>(0).map_err(cv)?,
                        *tvec.at::<f64>(1).map_err(cv)?,
                        *tvec.at::<f64>(2).map_err(cv)?,
                    ]);
                }
                break;
            }
            plain_ns += start.elapsed().as_nanos() as u64;
            if let Some(p) = position {
                plain_found += 1;
                plain_errors.push(error_cm(p, i as u32));
            }
        }
        let p95 = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            glide_report::stats::nearest_rank(v, 0.95).unwrap_or(f64::NAN)
        };
        println!(
            "{:<10} {:>7} {:>7.2} {:>7.2} {:>7} {:>7.2} {:>7.2} {:>7.2} {:>7.2} {:>6} {:>7.2} {:>7.2} {:>8.2} {:>9.2} {:>6.1}% {:>6.1}% {:>8.2} {:>8.2}",
            format!("{w}x{h}"),
            region.len(),
            ms(&region, 0.5),
            ms(&region, 0.99),
            sweep.len(),
            ms(&sweep, 0.5),
            ms(&sweep, 0.99),
            ms(&swept_after, 0.5),
            ms(&swept_after, 0.99),
            whole.len(),
            whole.max() as f64 / 1e6,
            ours_ns as f64 * 1e-9,
            plain_ns as f64 * 1e-9,
            plain_ns as f64 / ours_ns.max(1) as f64,
            100.0 * f64::from(found) / f64::from(frames),
            100.0 * f64::from(plain_found) / f64::from(frames),
            p95(&mut errors),
            p95(&mut plain_errors)
        );
    }
    Ok(())
}

fn hop(instance: &str, duration: f64) -> Result<(), Fatal> {
    let names = ServiceNames::new(instance).map_err(Fatal::bad_input)?;
    quiet_iceoryx2_logs();
    let node = glide_runtime::stage::node_builder()
        .signal_handling_mode(SignalHandlingMode::HandleTerminationRequests)
        .create::<Ipc>()
        .map_err(|e| Fatal::runtime(format!("create node: {e:?}")))?;
    let subscriber = open_pubsub::<HandObservation>(&node, &names.hand())?
        .subscriber_builder()
        .buffer_size(SUBSCRIBER_BUFFER)
        .create()
        .map_err(|e| Fatal::runtime(format!("subscribe to {}: {e:?}", names.hand())))?;
    let (mut hop, mut detection, mut capture_to_hand) = (histogram()?, histogram()?, histogram()?);
    let start = Instant::now();
    let mut last_seq = 0;
    let mut gaps = 0u64;
    while start.elapsed() < Duration::from_secs_f64(duration) {
        while let Ok(Some(sample)) = subscriber.receive() {
            let s = sample.payload().stamp;
            if last_seq != 0 && s.seq > last_seq + 1 {
                gaps += s.seq - last_seq - 1;
            }
            last_seq = s.seq;
            if s.input_publish_ns > 0
                && s.input_received_ns >= s.input_publish_ns
                && s.publish_ns >= s.input_received_ns
            {
                let _ = hop.record((s.input_received_ns - s.input_publish_ns).max(1));
                let _ = detection.record((s.publish_ns - s.input_received_ns).max(1));
                let _ = capture_to_hand.record((s.publish_ns - s.origin_capture_ns).max(1));
            }
        }
        if node.wait(Duration::from_millis(2)).is_err() {
            break;
        }
    }
    if hop.is_empty() {
        return Err(Fatal::runtime(format!(
            "no hand observations on {} in {duration} s: is a pipeline with instance '{instance}' running (services/start.sh --sim)?",
            names.hand()
        )));
    }
    println!(
        "{} observations on {} in {duration} s ({gaps} lost to this reader)",
        hop.len(),
        names.hand()
    );
    println!(
        "{:<34} {:>9} {:>9} {:>9} {:>9}",
        "", "p50 ms", "p90 ms", "p99 ms", "max ms"
    );
    for (label, h) in [
        ("frame hop camera -> detector", &hop),
        ("detection (take frame -> publish)", &detection),
        ("capture -> hand published", &capture_to_hand),
    ] {
        println!(
            "{label:<34} {:>9.3} {:>9.3} {:>9.3} {:>9.3}",
            ms(h, 0.5),
            ms(h, 0.9),
            ms(h, 0.99),
            h.max() as f64 / 1e6
        );
    }
    Ok(())
}
