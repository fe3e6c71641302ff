//! A fast hand through the simulated webcam (20 ms exposure, rolling shutter, lens distortion):
//! the observer told the camera's exposure restores the region from the motion blur its track
//! predicts and keeps the marker where the blurred frame alone loses it, and no pose it trusts
//! is far from the truth.

use glide_camera::params::WebcamConfig;
use glide_detector::DetectorConfig;
use glide_detector::observe::HandObserver;
use glide_sim_workcell::render::{MarkerTrack, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_sim_workcell::webcam::{PoseTrack, WebcamModel};
use glide_vision::CameraIntrinsics;
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig};
use glide_vision::pose::{Pose, facing_camera};
use ipc_types::{PixelFormat, SearchKind};
use nalgebra::Vector3;
use opencv::core::{CV_8UC1, Mat, Scalar};

const HAND: HandMarkerConfig = HandMarkerConfig {
    id: 7,
    side_m: 0.08,
    hand_offset_marker_m: [0.0; 3],
};
const PERIOD_S: f64 = 1.0 / 30.0;
/// The supervisor's default `min_confidence`.
const MIN_CONFIDENCE: f64 = 0.1;

/// The marker's centre at `t_s`: 0.7 m from the camera, sweeping left to right and back with
/// a speed that rises to 1.2 m/s (a sinusoid of amplitude 0.19 m at 1 Hz, faded in over its
/// first half second), its face toward the camera (not turning).
fn centre_at(t_s: f64) -> Vector3<f64> {
    let fade = (t_s / 0.5).clamp(0.0, 1.0);
    let omega = std::f64::consts::TAU;
    Vector3::new(
        0.19 * fade * (omega * t_s).sin(),
        0.05 * fade * (0.5 * omega * t_s).sin(),
        0.7,
    )
}

fn pose_at(t_s: f64) -> Pose {
    let p = centre_at(t_s);
    Pose::from_parts(p.into(), facing_camera())
}

fn speed_at(t_s: f64) -> f64 {
    (centre_at(t_s + 1e-4) - centre_at(t_s - 1e-4)).norm() / 2e-4
}

struct Tally {
    fast_frames: u32,
    fast_found: u32,
    restored: u32,
    worst_trusted_error_m: f64,
    worst_error_in_stds: f64,
}

/// Renders 3 s through the webcam and observes every frame, told the exposure or not.
fn run(told_exposure: bool) -> Tally {
    let intrinsics_file = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../config/camera-sim-720p-c930e.yaml");
    let k = CameraIntrinsics::load_for(&intrinsics_file, 1280, 720).expect("intrinsics");
    let config = WebcamConfig::default();
    let model = WebcamModel::new(config, &k, &intrinsics_file).expect("webcam model");
    let effects = ImageEffects {
        background_gray: 150,
        noise_sigma: 4.0,
        blur_sigma_px: 0.6,
        clutter_rectangles: 20,
    };
    let mut renderer =
        Renderer::with_webcam(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 5, model)
            .expect("renderer");
    let observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &HAND,
        &DetectorConfig::default(),
        &k,
        Pose::identity(),
    )
    .expect("observer");
    let mut observer = if told_exposure {
        observer.with_exposure(config.exposure_s)
    } else {
        observer
    };
    let mut frame =
        Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0)).expect("mat");
    let mut tally = Tally {
        fast_frames: 0,
        fast_found: 0,
        restored: 0,
        worst_trusted_error_m: 0.0,
        worst_error_in_stds: 0.0,
    };
    for i in 0..90 {
        let t0_s = f64::from(i) * PERIOD_S;
        let knot_s = 0.0005;
        let span_s = config.readout_s + config.exposure_s;
        let start = t0_s - knot_s;
        let n = ((span_s + 2.0 * knot_s) / knot_s).ceil() as usize + 1;
        let marker = MarkerTrack {
            id: 7,
            side_m: 0.08,
            track: PoseTrack {
                t0_s: start,
                dt_s: knot_s,
                poses: (0..n).map(|k| pose_at(start + k as f64 * knot_s)).collect(),
            },
            occluded: false,
        };
        let drawn = renderer
            .render_webcam(
                std::slice::from_ref(&marker),
                t0_s,
                &mut frame,
                PixelFormat::Gray8,
            )
            .expect("render")[0];
        assert!(drawn.visible, "frame {i}: the marker leaves the image");
        let obs = observer
            .observe_and_sweep(&frame, (t0_s * 1e9) as u64)
            .expect("observe");
        let truth = centre_at(drawn.truth_s);
        let fast = speed_at(drawn.truth_s) >= 1.0;
        tally.fast_frames += u32::from(fast);
        if obs.visible == 0 {
            continue;
        }
        tally.fast_found += u32::from(fast);
        tally.restored += u32::from(obs.search == SearchKind::RestoredRegion as u8);
        let error_m = (Vector3::from(obs.marker_in_cam_m) - truth).norm();
        let s = obs.position_std_cam_m;
        let std_m = (s[0] * s[0] + s[1] * s[1] + s[2] * s[2]).sqrt();
        if obs.confidence >= MIN_CONFIDENCE {
            tally.worst_trusted_error_m = tally.worst_trusted_error_m.max(error_m);
            // 1 cm for what the std does not model (the truth instant is the centre row's).
            tally.worst_error_in_stds = tally
                .worst_error_in_stds
                .max((error_m - 0.01).max(0.0) / std_m);
        }
    }
    tally
}

#[test]
fn a_fast_marker_is_kept_through_its_motion_blur_and_no_trusted_pose_is_far_off() {
    let blurred = run(false);
    let restored = run(true);
    assert!(
        restored.fast_frames >= 20,
        "the motion has {} frames at 1 m/s or more",
        restored.fast_frames
    );
    let share = |t: &Tally| f64::from(t.fast_found) / f64::from(t.fast_frames);
    eprintln!(
        "at 1 m/s or more: {} frames, found {:.2} restored ({} restored regions), {:.2} as the frame is; worst trusted error {:.1} / {:.1} cm, {:.1} stds",
        restored.fast_frames,
        share(&restored),
        restored.restored,
        share(&blurred),
        100.0 * restored.worst_trusted_error_m,
        100.0 * blurred.worst_trusted_error_m,
        restored.worst_error_in_stds
    );
    // Measured: 0.8-0.9 restored against under 0.6 as the frame is.
    assert!(
        share(&restored) >= 0.75 && share(&restored) >= share(&blurred) + 0.15,
        "found at 1 m/s or more: {:.2} restored, {:.2} as the frame is",
        share(&restored),
        share(&blurred)
    );
    assert!(restored.restored > 0 && blurred.restored == 0);
    for t in [&blurred, &restored] {
        assert!(
            t.worst_trusted_error_m < 0.05,
            "a pose trusted (confidence >= {MIN_CONFIDENCE}) {:.1} cm off",
            100.0 * t.worst_trusted_error_m
        );
    }
    assert!(
        restored.worst_error_in_stds < 3.0,
        "a restored pose {:.1} of its standard deviations off",
        restored.worst_error_in_stds
    );
}
