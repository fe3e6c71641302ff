//! `glide-camera --render-frames DIR`: the simulated workcell's frames written to a folder of
//! images, to be played back by the `file` source. A benchmark then measures the pipeline on
//! the same frames without the renderer's own CPU (the cost a real webcam does not have), and a
//! video can be looked at frame by frame. Frame `i` is the scenario at `i / camera.fps_hz`, with
//! the wearable's servos centred (a video cannot close the orientation loop); no IPC. With
//! `[camera.sim.webcam]` the frames are the simulated webcam's (motion blur, rolling shutter,
//! the lens).
//!
//! Beside the frames, [`TRUTH_FILE`] holds each frame's truth, one JSON line per frame in play
//! order (the way back's frames repeat theirs), the hand marker's pose in the camera frame
//! (OpenCV's convention, as `glide-detector track` writes its detections) at the instant the
//! truth holds:
//!
//! ```json
//! {"frame": 0, "file": "frame_000000.bmp", "capture_s": 0.0, "truth_after_capture_s": 0.021,
//!  "hand_marker_visible": true, "position_m": [x, y, z], "rotation_rodrigues": [rx, ry, rz],
//!  "hand_in_base_m": [x, y, z]}
//! ```
//!
//! `capture_s` is the frame's capture stamp (for the webcam its first row's start of exposure),
//! `truth_after_capture_s` how long after it the pose holds (0 for the ideal camera; for the
//! webcam the middle of the exposure of the marker's centre row).

use std::path::{Path, PathBuf};

use ipc_types::PixelFormat;
use opencv::core::{CV_8UC1, CV_8UC3, Mat, Scalar, Vector};
use opencv::imgcodecs;

use glide_camera::params::SourceKind;
use glide_camera::source::{FrameSource, Grab, Simulator, SourceError, SourceSetup};

use crate::source::SimSource;

/// Why frames could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum PrerenderError {
    /// Only the simulated workcell can be rendered.
    #[error(
        "--render-frames needs camera.source = \"sim\" in {0} (it renders the simulated workcell)"
    )]
    NotSim(PathBuf),
    /// A count of zero.
    #[error("--render-frames needs --frames N with N at least 1")]
    NoFrames,
    /// The folder exists and holds images already: playing it back would mix two videos.
    #[error("{0} already holds images; give an empty or new folder")]
    NotEmpty(PathBuf),
    /// The folder cannot be made or written.
    #[error("{path}: {source}")]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The source could not be opened or a frame not rendered.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// OpenCV could not write a frame.
    #[error("writing {path}: {detail}")]
    Write {
        /// The frame's file.
        path: PathBuf,
        /// OpenCV's error, or that it wrote nothing.
        detail: String,
    },
}

/// The truth file written beside the frames.
pub const TRUTH_FILE: &str = "truth.jsonl";

/// One line of [`TRUTH_FILE`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FrameTruth {
    /// Its place in play order, from 0.
    pub frame: u64,
    /// Its image's file name.
    pub file: String,
    /// Its capture stamp from the first frame's, seconds.
    pub capture_s: f64,
    /// The truth holds this long after the capture stamp, seconds.
    pub truth_after_capture_s: f64,
    /// The hand marker was drawn whole, in view, facing the camera and not occluded.
    pub hand_marker_visible: bool,
    /// The hand marker's origin in the camera frame, metres.
    pub position_m: [f64; 3],
    /// Rotation marker → camera, Rodrigues vector, radians.
    pub rotation_rodrigues: [f64; 3],
    /// The hand point in the robot base frame, metres.
    pub hand_in_base_m: [f64; 3],
}

/// The file name of frame `index` (name order is play order).
pub fn frame_name(index: u64) -> String {
    format!("frame_{index:06}.bmp")
}

/// Renders frames `0..frames` of the configured scenario into `dir` (created if missing) as
/// uncompressed BMP in the config's pixel format, and returns their paths in play order. With
/// `there_and_back`, frames `frames-2` down to `1` follow as hard links (no copies), so a
/// looped playback moves the marker back and forth without a jump at the loop.
pub fn render_frames(
    setup: &SourceSetup,
    dir: &Path,
    frames: u64,
    there_and_back: bool,
) -> Result<Vec<PathBuf>, PrerenderError> {
    if setup.camera.source != SourceKind::Sim {
        return Err(PrerenderError::NotSim(setup.config_path.to_owned()));
    }
    if frames == 0 {
        return Err(PrerenderError::NoFrames);
    }
    std::fs::create_dir_all(dir).map_err(|source| PrerenderError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let holds_images = std::fs::read_dir(dir)
        .map_err(|source| PrerenderError::Io {
            path: dir.to_owned(),
            source,
        })?
        .filter_map(|e| e.ok())
        .any(|e| {
            e.path()
                .extension()
                .is_some_and(|x| x == "bmp" || x == "png")
        });
    if holds_images {
        return Err(PrerenderError::NotEmpty(dir.to_owned()));
    }
    let mut source = SimSource::open(setup)?;
    let format = setup.camera.pixel_format.wire();
    // The renderer writes into a frame of the configured size, as into shared memory.
    let kind = match format {
        PixelFormat::Gray8 => CV_8UC1,
        PixelFormat::Bgr8 => CV_8UC3,
    };
    let mut frame = Mat::new_rows_cols_with_default(
        setup.camera.height_px as i32,
        setup.camera.width_px as i32,
        kind,
        Scalar::all(0.0),
    )
    .map_err(|e| PrerenderError::Write {
        path: dir.to_owned(),
        detail: e.to_string(),
    })?;
    let mut written = Vec::with_capacity(frames as usize);
    let mut truths: Vec<FrameTruth> = Vec::with_capacity(frames as usize);
    for index in 0..frames {
        // `Ended` cannot happen for the simulated workcell, nor a frame without its truth.
        let truth = match source.grab(index, &mut frame, format)? {
            Grab::Ended => break,
            Grab::Frame(truth) => truth.unwrap_or_default(),
        };
        truths.push(FrameTruth {
            frame: index,
            file: frame_name(index),
            capture_s: index as f64 / setup.camera.fps_hz,
            truth_after_capture_s: truth.truth_after_capture_ns as f64 * 1e-9,
            hand_marker_visible: truth.hand_marker_visible != 0,
            position_m: truth.hand_marker_in_cam_m,
            rotation_rodrigues: truth.hand_marker_rotation_cam,
            hand_in_base_m: truth.hand_in_base_m,
        });
        let path = dir.join(frame_name(index));
        let ok = imgcodecs::imwrite(&path, &frame, &Vector::new()).map_err(|e| {
            PrerenderError::Write {
                path: path.clone(),
                detail: e.to_string(),
            }
        })?;
        if !ok {
            return Err(PrerenderError::Write {
                path,
                detail: "OpenCV wrote nothing".into(),
            });
        }
        written.push(path);
    }
    if there_and_back {
        let n = written.len() as u64;
        for k in 1..n.saturating_sub(1) {
            let (from, to) = (
                dir.join(frame_name(n - 1 - k)),
                dir.join(frame_name(n - 1 + k)),
            );
            std::fs::hard_link(&from, &to).map_err(|source| PrerenderError::Io {
                path: to.clone(),
                source,
            })?;
            // The frame repeats its truth, at its own place and time in play order.
            let index = n - 1 + k;
            let mut truth = truths[(n - 1 - k) as usize].clone();
            truth.frame = index;
            truth.file = frame_name(index);
            truth.capture_s = index as f64 / setup.camera.fps_hz;
            truths.push(truth);
            written.push(to);
        }
    }
    let truth_path = dir.join(TRUTH_FILE);
    let mut text = String::new();
    for t in &truths {
        // A struct of numbers, strings and booleans always serializes.
        text.push_str(&serde_json::to_string(t).unwrap_or_default());
        text.push('\n');
    }
    std::fs::write(&truth_path, text).map_err(|source| PrerenderError::Io {
        path: truth_path,
        source,
    })?;
    Ok(written)
}
