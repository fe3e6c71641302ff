//! A marker turning slowly through the fronto-parallel view, where a single square marker's
//! two pose solutions are nearly indistinguishable. Frames are rendered by the simulated
//! camera and observed by the real detector (OpenCV detection, edge-line corners, IPPE,
//! continuity).
//!
//! - At the workcell's working distance (8 cm marker at 1.2 m, 49 px) the inclinations must
//!   change smoothly, stay near the truth, and never switch between the two solutions.
//! - On a small, noisy marker (6 cm at 1.7 m, 26 px, noise σ 3) the orientation is only known
//!   to a few degrees near that view and the solutions can trade places; then every switch
//!   between them must be flagged (no silent flip), and the estimate still stays near the truth.

use glide_detector::DetectorConfig;
use glide_detector::observe::HandObserver;
use glide_sim_workcell::render::{MarkerInView, Renderer};
use glide_sim_workcell::scenario::ImageEffects;
use glide_vision::CameraIntrinsics;
use glide_vision::markers::{ArucoDictionary, HandMarkerConfig};
use glide_vision::pose::{Pose, marker_rotation_from_inclinations};
use ipc_types::{HandObservation, PixelFormat};
use nalgebra::Translation3;
use opencv::core::{CV_8UC1, Mat, Scalar};

const FRAME_NS: u64 = 33_333_333;

struct Sweep {
    side_m: f64,
    distance_m: f64,
    noise_sigma: f64,
    blur_sigma_px: f64,
}

/// Sweeps the inclination about the camera y axis from −20° to +20° at 0.5° a frame (15°/s at
/// 30 Hz), 1° about x, straight down the optical axis. Returns (truth x, truth y, observation).
fn sweep(s: &Sweep) -> Vec<(f64, f64, HandObservation)> {
    let k = CameraIntrinsics::pinhole(1280, 720, 730.0);
    let hand = HandMarkerConfig {
        id: 7,
        side_m: s.side_m,
        hand_offset_marker_m: [0.0; 3],
    };
    let effects = ImageEffects {
        background_gray: 150,
        noise_sigma: s.noise_sigma,
        blur_sigma_px: s.blur_sigma_px,
        clutter_rectangles: 0,
    };
    let mut renderer =
        Renderer::new(&k, ArucoDictionary::DICT_4X4_50, &[7], &effects, 5).expect("renderer");
    let mut observer = HandObserver::new(
        ArucoDictionary::DICT_4X4_50,
        &hand,
        &DetectorConfig::default(),
        &k,
        Pose::identity(),
    )
    .expect("observer");
    let mut frame =
        Mat::new_rows_cols_with_default(720, 1280, CV_8UC1, Scalar::all(0.0)).expect("mat");
    (0..81)
        .map(|i| {
            let truth_y = (-20.0 + 0.5 * i as f64).to_radians();
            let truth_x = 1f64.to_radians();
            let pose = Pose::from_parts(
                Translation3::new(0.0, 0.0, s.distance_m),
                marker_rotation_from_inclinations(truth_x, truth_y, 0.4),
            );
            renderer
                .render(
                    &[MarkerInView {
                        id: 7,
                        side_m: s.side_m,
                        marker_in_cam: pose,
                        occluded: false,
                    }],
                    &mut frame,
                    PixelFormat::Gray8,
                )
                .expect("render");
            let obs = observer
                .observe_and_sweep(&frame, i as u64 * FRAME_NS)
                .expect("observe");
            assert!(obs.is_usable(), "frame {i}: marker not usable: {obs:?}");
            (truth_x, truth_y, obs)
        })
        .collect()
}

fn deg(r: f64) -> f64 {
    r.to_degrees()
}

#[test]
fn inclinations_turn_smoothly_through_the_fronto_parallel_view() {
    let frames = sweep(&Sweep {
        side_m: 0.08,
        distance_m: 1.2,
        noise_sigma: 2.0,
        blur_sigma_px: 0.6,
    });
    let mut max_ratio: f64 = 0.0;
    for (i, w) in frames.windows(2).enumerate() {
        let ((_, _, a), (tx, ty, b)) = (&w[0], &w[1]);
        max_ratio = max_ratio.max(b.ambiguity_ratio);
        assert_eq!(
            b.orientation_jump,
            0,
            "frame {}: orientation jump at θy {:.1}°",
            i + 1,
            deg(*ty)
        );
        assert!(
            (b.inclination_y_rad - ty).abs() < 3f64.to_radians(),
            "frame {}: θy {:.2}° vs truth {:.2}°",
            i + 1,
            deg(b.inclination_y_rad),
            deg(*ty)
        );
        assert!(
            (b.inclination_x_rad - tx).abs() < 3f64.to_radians(),
            "frame {}: θx {:.2}° vs truth {:.2}°",
            i + 1,
            deg(b.inclination_x_rad),
            deg(*tx)
        );
        let (dx, dy) = (
            b.inclination_x_rad - a.inclination_x_rad,
            b.inclination_y_rad - a.inclination_y_rad,
        );
        assert!(
            dx.abs() < 2f64.to_radians() && dy.abs() < 2f64.to_radians(),
            "frame {}: stepped by ({:.2}°, {:.2}°)",
            i + 1,
            deg(dx),
            deg(dy)
        );
    }
    // The sweep does pass where the two solutions come closest.
    assert!(
        max_ratio > 0.2,
        "largest ambiguity ratio only {max_ratio:.2}"
    );
}

#[test]
fn on_a_small_noisy_marker_every_switch_between_the_solutions_is_flagged() {
    let frames = sweep(&Sweep {
        side_m: 0.06,
        distance_m: 1.7,
        noise_sigma: 3.0,
        blur_sigma_px: 0.8,
    });
    let mut ambiguous = 0;
    let mut flagged = 0;
    for (i, w) in frames.windows(2).enumerate() {
        let ((_, _, a), (tx, ty, b)) = (&w[0], &w[1]);
        ambiguous += usize::from(b.ambiguous != 0);
        flagged += usize::from(b.orientation_jump != 0);
        // Either near the truth, or flagged: noise can make the wrong solution explain the
        // corners better, and that must never pass as a trustworthy orientation.
        let error = (b.inclination_x_rad - tx).hypot(b.inclination_y_rad - ty);
        if error > 8f64.to_radians() {
            assert_eq!(
                b.orientation_jump,
                1,
                "frame {}: {:.1}° off the truth without a flag",
                i + 1,
                deg(error)
            );
            assert!(
                b.confidence < 0.3,
                "frame {}: confidence {:.2} while {:.1}° off",
                i + 1,
                b.confidence,
                deg(error)
            );
        }
        // A step much larger than the truth's 0.5° and the frame-to-frame noise is a switch
        // between the solutions: it must carry the flag, and a low confidence.
        let step = (b.inclination_x_rad - a.inclination_x_rad)
            .hypot(b.inclination_y_rad - a.inclination_y_rad);
        if step > 6f64.to_radians() {
            assert_eq!(
                b.orientation_jump,
                1,
                "frame {}: silent flip of {:.1}°",
                i + 1,
                deg(step)
            );
            assert!(
                b.confidence < 0.3,
                "frame {}: confidence {:.2} after a flip",
                i + 1,
                b.confidence
            );
        }
    }
    assert!(
        ambiguous >= 3,
        "only {ambiguous} ambiguous frames: the sweep does not exercise the ambiguity"
    );
    assert!(
        flagged <= 12,
        "{flagged} of {} frames flagged as jumps",
        frames.len()
    );
}
