//! `glide-camera --render-frames`'s frames, from the shipped workcell file: the right size, in
//! order, the way back as repeats, and the refusals.

use std::path::Path;

use glide_config::WorkcellConfig;
use glide_sim_workcell::prerender::{PrerenderError, render_frames};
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
