//! Offline tracking on rendered images with known poses: 0.5–2 m, tilts up to 45°, the blur
//! and pixel noise of a real webcam, at 1280×720 (f = 730 px, 8 cm marker) and at 640×480
//! (f = 600 px) with a smaller (7 cm) marker: 29 and 21 pixels across at 2 m. The images are made by the simulated camera's renderer here, written as
//! PNG files, and tracked by the real `glide-detector track` binary.

use std::path::Path;
use std::process::Command;

use glide_camera::render::{MarkerInView, Renderer};
use glide_camera::scenario::ImageEffects;
use glide_runtime::config::ArucoDictionary;
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use glide_vision::CameraIntrinsics;
use ipc_types::PixelFormat;
use nalgebra::{Translation3, Vector3};
use opencv::core::{CV_8UC1, Mat, Scalar};

/// A small deterministic generator (the test must not depend on a seed from elsewhere).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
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

/// Renders `count` frames into `dir` and returns the truth of each.
fn render_set(dir: &Path, k: &CameraIntrinsics, side_m: f64, count: usize, seed: u64) -> Vec<Truth> {
    let ids = [3u32, 7, 11, 23];
    let mut rng = Lcg(seed);
    let mut truths = Vec::new();
    let mut frame = Mat::new_rows_cols_with_default(k.height_px as i32, k.width_px as i32, CV_8UC1, Scalar::all(0.0)).expect("mat");
    for i in 0..count {
        let blur = rng.range(0.5, 1.0);
        let effects = ImageEffects { background_gray: 140, noise_sigma: 2.0, blur_sigma_px: blur, clutter_rectangles: 0 };
        let mut renderer = Renderer::new(k, ArucoDictionary::DICT_4X4_50, &ids, &effects, seed + i as u64).expect("renderer");
        let id = ids[i % ids.len()];
        // Distance 0.5–2 m, direction within the middle of the view, tilt up to 45°.
        let z = rng.range(0.5, 2.0);
        let margin = 2.2 * side_m;
        let half_w = (k.width_px as f64 / 2.0) * z / k.fx - margin;
        let half_h = (k.height_px as f64 / 2.0) * z / k.fy - margin;
        let x = rng.range(-0.8, 0.8) * half_w.max(0.0);
        let y = rng.range(-0.8, 0.8) * half_h.max(0.0);
        let tilt = rng.range(0.0, 45f64.to_radians());
        let heading = rng.range(0.0, std::f64::consts::TAU);
        let (ix, iy) = ((tilt * heading.sin()).clamp(-1.5, 1.5), (tilt * heading.cos()).clamp(-1.5, 1.5));
        let rotation = marker_rotation_from_inclinations(ix, iy, rng.range(-3.14, 3.14));
        let pose = Pose::from_parts(Translation3::new(x, y, z), rotation);
        renderer
            .render(&[MarkerInView { id, side_m, marker_in_cam: pose, occluded: false }], &mut frame, PixelFormat::Gray8)
            .expect("render");
        opencv::imgcodecs::imwrite_def(&dir.join(format!("frame_{i:04}.png")), &frame).expect("write png");
        truths.push(Truth { id, position: Vector3::new(x, y, z) });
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
        .args(["--dictionary", "DICT_4X4_50", "--marker-length", &side_m.to_string()])
        .arg("--output")
        .arg(&output)
        .status()
        .expect("run glide-detector track");
    assert!(status.success(), "track failed: {status}");
    let text = std::fs::read_to_string(&output).expect("poses.jsonl");
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).expect("a JSON line")).collect();
    assert_eq!(lines.len(), truths.len(), "one line per input frame");
    let mut errors = Vec::new();
    for (i, (line, truth)) in lines.iter().zip(truths).enumerate() {
        assert_eq!(line["frame"].as_u64(), Some(i as u64), "frames in input order");
        let detections = line["detections"].as_array().expect("detections array");
        let Some(d) = detections.iter().find(|d| d["id"].as_u64() == Some(truth.id as u64)) else { continue };
        let p: Vec<f64> = d["position_m"].as_array().expect("position").iter().map(|v| v.as_f64().expect("number")).collect();
        assert_eq!(d["rotation_rodrigues"].as_array().map(Vec::len), Some(3));
        assert!(d["reprojection_error_px"].as_f64().is_some_and(|e| e >= 0.0));
        errors.push((Vector3::new(p[0], p[1], p[2]) - truth.position).norm());
    }
    let found = errors.len() as f64 / truths.len() as f64;
    errors.sort_by(f64::total_cmp);
    let at = |q: f64| errors[((errors.len() - 1) as f64 * q).round() as usize];
    (found, at(0.95), at(0.5))
}

fn check(name: &str, k: CameraIntrinsics, side_m: f64, seed: u64) {
    let dir = tempfile::tempdir().expect("tempdir");
    let truths = render_set(dir.path(), &k, side_m, 160, seed);
    let (found, p95, p50) = track(dir.path(), &k, side_m, &truths);
    println!("{name}: found {:.1}%, error p50 {:.2} mm, p95 {:.2} mm", found * 100.0, p50 * 1e3, p95 * 1e3);
    assert!(found >= 0.95, "{name}: marker found in {:.1}% of frames", found * 100.0);
    assert!(p95 < 0.01, "{name}: position error p95 {:.2} cm", p95 * 100.0);
}

#[test]
fn tracks_1280x720_within_a_centimetre() {
    check("1280x720, 8 cm", CameraIntrinsics::pinhole(1280, 720, 730.0), 0.08, 11);
}

#[test]
fn tracks_640x480_with_a_smaller_marker_within_a_centimetre() {
    check("640x480, 7 cm", CameraIntrinsics::pinhole(640, 480, 600.0), 0.07, 23);
}
