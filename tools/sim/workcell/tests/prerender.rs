//! `glide-camera --render-frames`'s frames, from the shipped workcell file: the right size, in
//! order, the way back as repeats, each frame's truth (the simulated webcam's too), and the
//! refusals.

use std::path::Path;

use glide_camera::params::WebcamConfig;
use glide_config::WorkcellConfig;
use glide_sim_workcell::prerender::{FrameTruth, PrerenderError, TRUTH_FILE, render_frames};
use glide_vision::frames::FrameReader;
use opencv::core::Mat;
use opencv::prelude::*;

fn shipped() -> WorkcellConfig {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/workcell.toml");
    WorkcellConfig::load(&path).expect("the shipped config loads")
}

#[test]
fn rendered_frames_play_back_in_order_at_the_configured_size() {
    let config = shipped();
    let dir = tempfile::tempdir().expect("tempdir");
    // Three frames there and back: 0 1 2 1.
    let paths =
        render_frames(&config.camera_source_setup(), dir.path(), 3, true).expect("rendered");
    assert_eq!(paths.len(), 4);
    let mut reader = FrameReader::open(dir.path()).expect("a folder of frames");
    let mut frames = Vec::new();
    for _ in 0..4 {
        let mut frame = Mat::default();
        assert!(reader.read(&mut frame).expect("read"));
        assert_eq!(
            (frame.cols() as u32, frame.rows() as u32),
            (config.camera.width_px, config.camera.height_px)
        );
        frames.push(frame);
    }
    assert!(
        !reader.read(&mut Mat::default()).expect("read"),
        "four frames, no more"
    );
    let same = |a: &Mat, b: &Mat| a.data_bytes().expect("bytes") == b.data_bytes().expect("bytes");
    assert!(same(&frames[1], &frames[3]), "the way back repeats frame 1");
    assert!(
        !same(&frames[0], &frames[2]),
        "the marker moves between frames 0 and 2"
    );
    // A second render into the same folder would mix two videos.
    assert!(matches!(
        render_frames(&config.camera_source_setup(), dir.path(), 1, false),
        Err(PrerenderError::NotEmpty(_))
    ));
    assert!(matches!(
        render_frames(
            &config.camera_source_setup(),
            &dir.path().join("new"),
            0,
            false
        ),
        Err(PrerenderError::NoFrames)
    ));
}

/// The truth file's lines.
fn truths(dir: &Path) -> Vec<FrameTruth> {
    std::fs::read_to_string(dir.join(TRUTH_FILE))
        .expect("the truth file")
        .lines()
        .map(|l| serde_json::from_str(l).expect("a truth line"))
        .collect()
}

#[test]
fn each_frame_has_its_truth_and_the_webcam_says_when_it_holds() {
    let config = shipped();
    let dir = tempfile::tempdir().expect("tempdir");
    let paths =
        render_frames(&config.camera_source_setup(), dir.path(), 3, true).expect("rendered");
    let ideal = truths(dir.path());
    assert_eq!(ideal.len(), paths.len());
    for (i, (t, p)) in ideal.iter().zip(&paths).enumerate() {
        assert_eq!(t.frame, i as u64);
        assert_eq!(
            Some(t.file.as_str()),
            p.file_name().and_then(|f| f.to_str())
        );
        assert!((t.capture_s - i as f64 / config.camera.fps_hz).abs() < 1e-12);
        assert_eq!(
            t.truth_after_capture_s, 0.0,
            "the ideal camera: one instant"
        );
        assert!(t.hand_marker_visible && t.position_m[2] > 0.3, "{t:?}");
    }
    assert_eq!(
        ideal[3].position_m, ideal[1].position_m,
        "the way back repeats frame 1's truth"
    );
    assert_ne!(ideal[2].position_m, ideal[0].position_m);

    // The same scenario through the simulated webcam: its truth holds within the frame's
    // exposure and readout, and the frames differ from the ideal camera's.
    let mut webcam = config.clone();
    webcam.camera.intrinsics_file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../config/camera-sim-720p-c930e.yaml");
    let model = WebcamConfig::default();
    if let Some(sim) = webcam.camera.sim.as_mut() {
        sim.webcam = Some(model);
    }
    let webcam_dir = tempfile::tempdir().expect("tempdir");
    render_frames(&webcam.camera_source_setup(), webcam_dir.path(), 3, false).expect("rendered");
    let blurred = truths(webcam_dir.path());
    assert_eq!(blurred.len(), 3);
    for t in &blurred {
        assert!(
            t.truth_after_capture_s > 0.5 * model.exposure_s
                && t.truth_after_capture_s < model.exposure_s + model.readout_s,
            "{t:?}"
        );
    }
}
