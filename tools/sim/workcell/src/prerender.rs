//! `glide-camera --render-frames DIR`: the simulated workcell's frames written to a folder of
//! images, to be played back by the `file` source. A benchmark then measures the pipeline on
//! the same frames without the renderer's own CPU (the cost a real webcam does not have), and a
//! video can be looked at frame by frame. Frame `i` is the scenario at `i / camera.fps_hz`, with
//! the wearable's servos centred (a video cannot close the orientation loop); no IPC.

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
    for index in 0..frames {
        // `Ended` cannot happen for the simulated workcell.
        if let Grab::Ended = source.grab(index, &mut frame, format)? {
            break;
        }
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
            written.push(to);
        }
    }
    Ok(written)
}
