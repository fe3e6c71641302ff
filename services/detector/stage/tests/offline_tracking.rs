//! Offline tracking on rendered images with known poses: 0.5–2 m, tilts up to 45°, the blur
//! and pixel noise of a real webcam, at 1280×720 (f = 730 px, 8 cm marker) and at 640×480
//! (f = 600 px) with a smaller (7 cm) marker: 29 and 21 pixels across at 2 m; and the small and
//! oblique case of issue 15: 640×480 (f = 487 px, the simulated camera's), a 5 cm marker at
//! 0.4–1.2 m (20 px across at the far end), views up to 60° off-axis, noise σ 3, also through
//! the simulated webcam's lens (issue 27: rendered distorted, undistorted by the detector). The images are
//! made by the simulated camera's renderer here, written as PNG files, and tracked by the real
//! `glide-detector track` binary.

use std::path::Path;
use std::process::Command;

use glide_camera::params::WebcamConfig;
use glide_sim_workcell::render::{MarkerInView, MarkerTrack, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_sim_workcell::webcam::{PoseTrack, WebcamModel};
use glide_vision::CameraIntrinsics;
use glide_vision::markers::ArucoDictionary;
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use ipc_types::PixelFormat;
use nalgebra::{Translation3, Vector3};
use opencv::core::{CV_8UC1, Mat, Scalar};

/// A small deterministic generator (the test must not depend on a seed from elsewhere).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

struct Truth {
    id: u32,
    position: Vector3<f64>,
}

/// What a set of renders spans.
struct SetSpec {
    /// Marker side, m.
    side_m: f64,
    /// Distance from the camera, m.
    z_m: (f64, f64),
    /// Largest angle between the marker's normal and the camera's axis, rad.
    max_tilt_rad: f64,
    /// Pixel noise, grey levels.
    noise_sigma: f64,
    /// Rendered through the simulated webcam and this lens (an intrinsics file with
    /// distortion; the marker still, so no motion blur) instead of the ideal pinhole.
    webcam_lens: Option<&'static str>,
}

/// Renders `count` frames into `dir` and returns the truth of each.
fn render_set(
    dir: &Path,
    k: &CameraIntrinsics,
    spec: &SetSpec,
    count: usize,
    seed: u64,
) -> Vec<Truth> {
    let side_m = spec.side_m;
    let ids = [3u32, 7, 11, 23];
    let mut rng = Lcg(seed);
    let mut truths = Vec::new();
    let mut frame = Mat::new_rows_cols_with_default(
        k.height_px as i32,
        k.width_px as i32,
        CV_8UC1,
        Scalar::all(0.0),
    )
    .expect("mat");
    for i in 0..count {
        let blur = rng.range(0.5, 1.0);
        let effects = ImageEffects {
            background_gray: 140,
            noise_sigma: spec.noise_sigma,
            blur_sigma_px: blur,
            clutter_rectangles: 0,
        };
        let mut renderer = match spec.webcam_lens {
            None => Renderer::new(
                k,
                ArucoDictionary::DICT_4X4_50,
                &ids,
                &effects,
                seed + i as u64,
            ),
            Some(lens) => Renderer::with_webcam(
                k,
                ArucoDictionary::DICT_4X4_50,
                &ids,
                &effects,
                seed + i as u64,
                WebcamModel::new(WebcamConfig::default(), k, &config_file(lens))
                    .expect("webcam model"),
            ),
        }
        .expect("renderer");
        let id = ids[i % ids.len()];
        // Distance, direction within the middle of the view, tilt.
        let z = rng.range(spec.z_m.0, spec.z_m.1);
        let margin = 2.2 * side_m;
        let half_w = (k.width_px as f64 / 2.0) * z / k.fx - margin;
        let half_h = (k.height_px as f64 / 2.0) * z / k.fy - margin;
        let x = rng.range(-0.8, 0.8) * half_w.max(0.0);
        let y = rng.range(-0.8, 0.8) * half_h.max(0.0);
        let tilt = rng.range(0.0, spec.max_tilt_rad);
        let heading = rng.range(0.0, std::f64::consts::TAU);
        let (ix, iy) = (
            (tilt * heading.sin()).clamp(-1.5, 1.5),
            (tilt * heading.cos()).clamp(-1.5, 1.5),
        );
        // ±3.14 rad, not π: the seeded poses the accuracy figures were measured on.
        #[allow(clippy::approx_constant)]
        let rotation = marker_rotation_from_inclinations(ix, iy, rng.range(-3.14, 3.14));
        let pose = Pose::from_parts(Translation3::new(x, y, z), rotation);
        if spec.webcam_lens.is_some() {
            let marker = MarkerTrack {
                id,
                side_m,
                track: PoseTrack::still(pose),
                occluded: false,
            };
            renderer
                .render_webcam(&[marker], 0.0, &mut frame, PixelFormat::Gray8)
                .expect("render");
        } else {
            renderer
                .render(
                    &[MarkerInView {
                        id,
                        side_m,
                        marker_in_cam: pose,
                        occluded: false,
                    }],
                    &mut frame,
                    PixelFormat::Gray8,
                )
                .expect("render");
        }
        opencv::imgcodecs::imwrite_def(dir.join(format!("frame_{i:04}.png")), &frame)
            .expect("write png");
        truths.push(Truth {
            id,
            position: Vector3::new(x, y, z),
        });
    }
    truths
}

/// Tracks `dir` with the real binary; returns (fraction found, p95 error m, p50 error m).
fn track(dir: &Path, k: &CameraIntrinsics, side_m: f64, truths: &[Truth]) -> (f64, f64, f64) {
    let calibration = dir.join("camera.yaml");
    std::fs::write(&calibration, k.to_opencv_yaml()).expect("write calibration");
    let output = dir.join("poses.jsonl");
    let status = Command::new(env!("CARGO_BIN_EXE_glide-detector"))
        .arg("track")
        .arg("--input")
        .arg(dir)
        .arg("--calibration")
        .arg(&calibration)
        .args([
            "--dictionary",
            "DICT_4X4_50",
            "--marker-length",
            &side_m.to_string(),
        ])
        .arg("--output")
        .arg(&output)
        .status()
        .expect("run glide-detector track");
    assert!(status.success(), "track failed: {status}");
    let text = std::fs::read_to_string(&output).expect("poses.jsonl");
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).expect("a JSON line"))
        .collect();
    assert_eq!(lines.len(), truths.len(), "one line per input frame");
    let mut errors = Vec::new();
    for (i, (line, truth)) in lines.iter().zip(truths).enumerate() {
        assert_eq!(
            line["frame"].as_u64(),
            Some(i as u64),
            "frames in input order"
        );
        let detections = line["detections"].as_array().expect("detections array");
        let Some(d) = detections
            .iter()
            .find(|d| d["id"].as_u64() == Some(truth.id as u64))
        else {
            continue;
        };
        let p: Vec<f64> = d["position_m"]
            .as_array()
            .expect("position")
            .iter()
            .map(|v| v.as_f64().expect("number"))
            .collect();
        assert_eq!(d["rotation_rodrigues"].as_array().map(Vec::len), Some(3));
        assert!(
            d["reprojection_error_px"]
                .as_f64()
                .is_some_and(|e| e >= 0.0)
        );
        errors.push((Vector3::new(p[0], p[1], p[2]) - truth.position).norm());
    }
    let found = errors.len() as f64 / truths.len() as f64;
    errors.sort_by(f64::total_cmp);
    let at =
        |q: f64| glide_report::stats::nearest_rank(&errors, q).expect("at least one detection");
    (found, at(0.95), at(0.5))
}

/// The webcam-like sets: 0.5–2 m, tilts up to 45°, noise σ 2.
fn webcam(side_m: f64) -> SetSpec {
    SetSpec {
        side_m,
        z_m: (0.5, 2.0),
        max_tilt_rad: 45f64.to_radians(),
        noise_sigma: 2.0,
        webcam_lens: None,
    }
}

/// A file of the repository's `config/`.
fn config_file(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../config")
        .join(name)
}

/// Renders `count` frames of `spec`, tracks them, and checks the share found and the p95
/// position error.
fn check(
    name: &str,
    k: CameraIntrinsics,
    spec: SetSpec,
    count: usize,
    seed: u64,
    min_found: f64,
    max_p95_m: f64,
) {
    let dir = tempfile::tempdir().expect("tempdir");
    let truths = render_set(dir.path(), &k, &spec, count, seed);
    let (found, p95, p50) = track(dir.path(), &k, spec.side_m, &truths);
    println!(
        "{name}: found {:.1}%, error p50 {:.2} mm, p95 {:.2} mm",
        found * 100.0,
        p50 * 1e3,
        p95 * 1e3
    );
    assert!(
        found >= min_found,
        "{name}: marker found in {:.1}% of frames (at least {:.0}% expected)",
        found * 100.0,
        min_found * 100.0
    );
    assert!(
        p95 <= max_p95_m,
        "{name}: position error p95 {:.2} cm (at most {:.2} cm expected)",
        p95 * 100.0,
        max_p95_m * 100.0
    );
}

#[test]
fn tracks_1280x720_within_a_centimetre() {
    check(
        "1280x720, 8 cm",
        CameraIntrinsics::pinhole(1280, 720, 730.0),
        webcam(0.08),
        160,
        11,
        0.95,
        0.01,
    );
}

#[test]
fn tracks_640x480_with_a_smaller_marker_within_a_centimetre() {
    check(
        "640x480, 7 cm",
        CameraIntrinsics::pinhole(640, 480, 600.0),
        webcam(0.07),
        160,
        23,
        0.95,
        0.01,
    );
}

/// Issue 15's small and oblique target: p95 within 1.5 cm, found in at least 97 % of frames.
#[test]
fn tracks_a_small_oblique_marker_at_640x480_within_one_and_a_half_centimetres() {
    let spec = SetSpec {
        side_m: 0.05,
        z_m: (0.4, 1.2),
        max_tilt_rad: 60f64.to_radians(),
        noise_sigma: 3.0,
        webcam_lens: None,
    };
    check(
        "640x480, 5 cm, 60°",
        CameraIntrinsics::pinhole(640, 480, 730.0 * 480.0 / 720.0),
        spec,
        300,
        31,
        0.97,
        0.015,
    );
}

/// Issue 27's small and oblique case through the simulated webcam's lens (k1 0.1, k2 −0.1 at
/// 640×480): the frames rendered distorted, with the webcam's gain noise, and undistorted by
/// the detector.
#[test]
fn tracks_a_small_oblique_marker_through_the_webcams_lens() {
    let lens = "camera-sim-480p-c930e.yaml";
    let k = CameraIntrinsics::load_for(&config_file(lens), 640, 480).expect("intrinsics");
    assert!(k.distortion.iter().any(|d| *d != 0.0), "{lens} has a lens");
    let spec = SetSpec {
        side_m: 0.05,
        z_m: (0.4, 1.2),
        max_tilt_rad: 60f64.to_radians(),
        noise_sigma: 3.0,
        webcam_lens: Some(lens),
    };
    check(
        "640x480 webcam lens, 5 cm, 60°",
        k,
        spec,
        300,
        31,
        0.97,
        0.015,
    );
}

/// `track` tracks as the pipeline does: a marker moving smoothly is searched in its region
/// and the whole frame only every `whole_frame_period` (10) frames, with poses as good as a
/// whole-frame search gives.
#[test]
fn a_moving_marker_is_tracked_in_its_region_between_whole_frame_searches() {
    let dir = tempfile::tempdir().expect("tempdir");
    let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
    let side_m = 0.08;
    let effects = ImageEffects {
        background_gray: 140,
        noise_sigma: 2.0,
        blur_sigma_px: 0.7,
        clutter_rectangles: 20,
    };
    let mut renderer =
        Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 5).expect("renderer");
    let mut frame =
        Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0)).expect("mat");
    let frames = 60;
    let mut truths = Vec::new();
    for i in 0..frames {
        // Across the view at 0.45 m/s (15 mm a frame at 30 Hz), turning slowly.
        let t = i as f64 / 30.0;
        let position = Vector3::new(-0.3 + 0.45 * t, 0.05 * (2.0 * t).sin(), 1.0 + 0.1 * t);
        let rotation = marker_rotation_from_inclinations(0.3 * (1.5 * t).sin(), 0.2, 0.1 * t);
        let pose = Pose::from_parts(Translation3::from(position), rotation);
        renderer
            .render(
                &[MarkerInView {
                    id: 7,
                    side_m,
                    marker_in_cam: pose,
                    occluded: false,
                }],
                &mut frame,
                PixelFormat::Gray8,
            )
            .expect("render");
        opencv::imgcodecs::imwrite_def(dir.path().join(format!("frame_{i:04}.png")), &frame)
            .expect("write png");
        truths.push(Truth { id: 7, position });
    }
    let calibration = dir.path().join("camera.yaml");
    std::fs::write(&calibration, k.to_opencv_yaml()).expect("write calibration");
    let output = dir.path().join("poses.jsonl");
    let out = Command::new(env!("CARGO_BIN_EXE_glide-detector"))
        .arg("track")
        .arg("--input")
        .arg(dir.path())
        .arg("--calibration")
        .arg(&calibration)
        .args([
            "--dictionary",
            "DICT_4X4_50",
            "--marker-length",
            "0.08",
            "--output",
        ])
        .arg(&output)
        .output()
        .expect("run glide-detector track");
    assert!(
        out.status.success(),
        "track failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let whole: u64 = stdout
        .split("searched whole ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no whole-frame count in {stdout:?}"));
    assert_eq!(
        whole,
        frames as u64 / 10,
        "whole-frame searches on frames 0, 10, 20, ... only: {stdout}"
    );
    let (found, p95, _) = track(dir.path(), &k, side_m, &truths);
    assert_eq!(found, 1.0, "every frame");
    assert!(p95 < 0.005, "position error p95 {:.2} mm", p95 * 1e3);
}
