//! glide-calibrate on the simulated workcell's renders, with the true camera pose known: the
//! measured `T_B^C` matches it, and a reference marker seen at a grazing angle is refused. The
//! real detector on real OpenCV renders; no IPC.

use glide_calibrate::{CalibrateError, calibrate};
use glide_config::WorkcellConfig;
use glide_vision::pose;

fn shipped() -> WorkcellConfig {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/workcell.toml");
    WorkcellConfig::load(&path).expect("the shipped config")
}

/// The shipped config with the simulated camera at `eye` looking at `target` (its up: base +z).
fn camera_at(eye: [f64; 3], target: [f64; 3]) -> WorkcellConfig {
    let mut config = shipped();
    let sim = config
        .camera
        .sim
        .as_mut()
        .expect("the shipped config simulates the camera");
    sim.camera_position_base_m = eye;
    sim.camera_look_at_base_m = target;
    config
}

#[test]
fn the_measured_camera_pose_matches_the_true_one() {
    // Not the shipped camera pose, so the stored extrinsics file cannot be what is found. Views
    // from above the table's far side, as the workcell's camera has. (Closer, more oblique views
    // are off by more than these bounds — 2.1 mm / 1.8 mrad from (1.5, -0.3, 0.9), 4.6 mm /
    // 2.8 mrad from (1.5, -0.3, 1.4) — with a spread ten times smaller: a bias of the corners on
    // those renders, not noise; open, see BENCHMARKS.md.)
    for (eye, target) in [
        ([1.3, 0.25, 1.1], [0.6, -0.2, 0.1]),
        ([1.6, 0.2, 1.2], [0.6, -0.1, 0.1]),
    ] {
        let config = camera_at(eye, target);
        let truth = pose::camera_looking_at(eye, target);
        let measured =
            calibrate(&config, 30).unwrap_or_else(|e| panic!("calibration from {eye:?}: {e}"));
        let c = &measured.camera_in_base;
        let position_error_m = (0..3)
            .map(|a| (c.position_m[a] - truth.translation.vector[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        let rotation = nalgebra::UnitQuaternion::from_scaled_axis(nalgebra::Vector3::from(
            c.rotation_rodrigues_rad,
        ));
        let rotation_error_rad = rotation.angle_to(&truth.rotation);
        println!(
            "calibration from {eye:?}: position {:.2} mm, rotation {:.3} mrad off the truth",
            position_error_m * 1e3,
            rotation_error_rad * 1e3
        );
        assert!(
            position_error_m < 0.002,
            "position {:.2} mm off",
            position_error_m * 1e3
        );
        assert!(
            rotation_error_rad < 0.001,
            "rotation {:.3} mrad off",
            rotation_error_rad * 1e3
        );
        let spread = measured.spread.expect("the spread is written");
        assert_eq!(spread.frames_used, 30);
    }
}

#[test]
fn a_reference_marker_seen_at_a_grazing_angle_is_refused() {
    // The camera a few centimetres above the table, looking along it at the marker (lying flat at
    // (0.8, -0.35, 0)): some 85° off the marker's normal.
    let config = camera_at([2.2, -0.35, 0.12], [0.8, -0.35, 0.0]);
    match calibrate(&config, 30) {
        Err(CalibrateError::TooFewFrames { .. } | CalibrateError::TooSpread { .. }) => {}
        Err(other) => panic!("refused for another reason: {other}"),
        Ok(e) => panic!("a grazing view was accepted: {:?}", e.spread),
    }
}

#[test]
fn no_frames_is_refused() {
    assert!(matches!(
        calibrate(&shipped(), 0),
        Err(CalibrateError::NoFrames)
    ));
}
