//! Offline tracking: every marker of a dictionary in a video file or image folder, one JSON
//! line per input frame, in input order:
//!
//! ```json
//! {"frame": 0, "detections": [{"id": 7, "position_m": [x, y, z],
//!   "rotation_rodrigues": [rx, ry, rz], "reprojection_error_px": 0.12}]}
//! ```
//!
//! Positions and rotations are the marker's pose in the camera frame (OpenCV convention), by
//! the same detector, refinement and ambiguity handling the pipeline uses, and searched the
//! way the pipeline searches (`search`): each marker seen in the previous frame is looked for
//! in a region around its predicted position, and the whole frame is searched at full
//! resolution every `whole_frame_period` frames (to find markers that appear), in the first
//! frame, and in any frame where a tracked marker is missing from its region. Frames are
//! taken as 1/30 s apart for the prediction and the orientation continuity check.

use std::collections::HashMap;
use std::io::Write;
use std::path::{Path, PathBuf};

use opencv::core::Mat;
use opencv::imgproc;
use opencv::prelude::*;
use serde::Serialize;

use glide_vision::markers::ArucoDictionary;

use crate::params::{CornerRefinement, DetectorConfig};
use glide_vision::frames::{FrameReadError, FrameReader};
use glide_vision::pose;
use glide_vision::{CameraIntrinsics, IntrinsicsError};

use crate::ambiguity::OrientationTracker;
use crate::detect::{Area, DetectError, MAX_MARKERS, MarkerDetector};
use crate::search::{Plan, RegionTracker, SearchParams};

/// Nominal frame spacing for the continuity check, ns.
const FRAME_SPACING_NS: u64 = 33_333_333;

/// What to track.
#[derive(Debug, Clone)]
pub struct TrackOptions {
    /// Video file or image folder.
    pub input: PathBuf,
    /// Camera calibration YAML (OpenCV or ROS).
    pub calibration: PathBuf,
    /// The dictionary.
    pub dictionary: ArucoDictionary,
    /// Marker side, metres.
    pub marker_length_m: f64,
    /// Where the JSON lines go.
    pub output: PathBuf,
    /// Corner refinement.
    pub corner_refinement: CornerRefinement,
}

/// Tracking failed.
#[derive(Debug, thiserror::Error)]
pub enum TrackError {
    /// `--marker-length` is not a positive length.
    #[error("--marker-length is {0}; expected a side length in metres greater than 0")]
    MarkerLength(f64),
    /// The calibration cannot be used.
    #[error(transparent)]
    Calibration(#[from] IntrinsicsError),
    /// The input cannot be read.
    #[error(transparent)]
    Input(#[from] FrameReadError),
    /// A frame's size differs from the calibration's.
    #[error("{input}: frame {frame} is {w}x{h} but the calibration {calibration} is for {cw}x{ch}")]
    Size {
        /// The input.
        input: PathBuf,
        /// Frame index.
        frame: u64,
        /// Frame width.
        w: i32,
        /// Frame height.
        h: i32,
        /// The calibration.
        calibration: PathBuf,
        /// Calibrated width.
        cw: u32,
        /// Calibrated height.
        ch: u32,
    },
    /// The output cannot be written.
    #[error("cannot write {path}: {source}")]
    Output {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// Detection failed.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

#[derive(Serialize)]
struct Detection {
    id: u32,
    position_m: [f64; 3],
    rotation_rodrigues: [f64; 3],
    reprojection_error_px: f64,
}

#[derive(Serialize)]
struct FrameLine {
    frame: u64,
    detections: Vec<Detection>,
}

/// Frames read and markers found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackSummary {
    /// Frames read.
    pub frames: u64,
    /// Frames with at least one marker.
    pub frames_with_markers: u64,
    /// Frames searched whole (the rest only in the tracked markers' regions).
    pub frames_searched_whole: u64,
}

/// Tracks `options.input` into `options.output`.
pub fn track(options: &TrackOptions) -> Result<TrackSummary, TrackError> {
    if !(options.marker_length_m.is_finite() && options.marker_length_m > 0.0) {
        return Err(TrackError::MarkerLength(options.marker_length_m));
    }
    let intrinsics = CameraIntrinsics::load(&options.calibration)?;
    let mut reader = FrameReader::open(&options.input)?;
    let output_err = |source| TrackError::Output {
        path: options.output.clone(),
        source,
    };
    let file = std::fs::File::create(&options.output).map_err(output_err)?;
    let mut out = std::io::BufWriter::new(file);

    let config = DetectorConfig {
        corner_refinement: options.corner_refinement,
        ..DetectorConfig::default()
    };
    let mut detector =
        MarkerDetector::new(options.dictionary, options.corner_refinement, &intrinsics)?;
    let mut trackers: HashMap<u32, OrientationTracker> = HashMap::new();
    let params = SearchParams {
        whole_frame_period: config.whole_frame_period,
        margin_sides: config.search_margin_sides,
        max_hand_speed_m_s: config.max_hand_speed_m_s,
    };
    // The markers seen in the last frame, each with its search region's planner (in id order).
    let mut regions: Vec<(u32, RegionTracker)> = Vec::new();
    let mut since_whole: u32 = 0;
    let mut found = Vec::with_capacity(MAX_MARKERS);
    let mut detections = Vec::with_capacity(MAX_MARKERS);
    let (mut frame, mut gray) = (Mat::default(), Mat::default());
    let mut summary = TrackSummary::default();
    while reader.read(&mut frame)? {
        let index = summary.frames;
        if (frame.cols(), frame.rows()) != (intrinsics.width_px as i32, intrinsics.height_px as i32)
        {
            return Err(TrackError::Size {
                input: options.input.clone(),
                frame: index,
                w: frame.cols(),
                h: frame.rows(),
                calibration: options.calibration.clone(),
                cw: intrinsics.width_px,
                ch: intrinsics.height_px,
            });
        }
        imgproc::cvt_color(&frame, &mut gray, imgproc::COLOR_BGR2GRAY, 0)?;
        let t_ns = index * FRAME_SPACING_NS;
        let side_of = |_| Some(options.marker_length_m);
        // Each tracked marker in its region; the whole frame when one is missing there, when
        // there is no track, and every `whole_frame_period` frames.
        let mut whole = regions.is_empty() || since_whole + 1 >= config.whole_frame_period.max(1);
        detections.clear();
        for (id, planner) in regions.iter_mut() {
            if whole {
                break;
            }
            let Plan::Region { region, .. } = planner.plan(
                t_ns,
                intrinsics.width_px,
                intrinsics.height_px,
                intrinsics.fx,
            ) else {
                whole = true;
                break;
            };
            match detector.detect(&gray, Area::Region(region), side_of, &mut found) {
                Ok(()) => match found.iter().find(|d| d.id == *id) {
                    Some(d) => detections.push(*d),
                    None => whole = true,
                },
                Err(_) => whole = true,
            }
        }
        if whole {
            detector.detect(&gray, Area::Whole, side_of, &mut detections)?;
            summary.frames_searched_whole += 1;
            since_whole = 0;
        } else {
            since_whole += 1;
        }
        // The markers seen (once each, first detection of an id) are tracked on.
        let mut seen: Vec<(u32, RegionTracker)> = Vec::with_capacity(detections.len());
        let mut line = FrameLine {
            frame: index,
            detections: Vec::new(),
        };
        for d in &detections {
            let tracker = trackers
                .entry(d.id)
                .or_insert_with(|| OrientationTracker::new(&config));
            let Some(sel) = tracker.select(d.candidates(), t_ns, d.size_px) else {
                continue;
            };
            let c = d.candidates[sel.chosen];
            if !seen.iter().any(|(id, _)| *id == d.id) {
                let mut planner = regions
                    .iter()
                    .position(|(id, _)| *id == d.id)
                    .map_or_else(|| RegionTracker::new(params), |k| regions.swap_remove(k).1);
                planner.seen(t_ns, &d.corners_px, c.translation.z);
                seen.push((d.id, planner));
            }
            line.detections.push(Detection {
                id: d.id,
                position_m: c.translation.into(),
                rotation_rodrigues: pose::rodrigues(&c.rotation),
                reprojection_error_px: sel.error_px,
            });
        }
        seen.sort_by_key(|(id, _)| *id);
        regions = seen;
        line.detections.sort_by_key(|d| d.id);
        if !line.detections.is_empty() {
            summary.frames_with_markers += 1;
        }
        let json =
            serde_json::to_string(&line).map_err(|e| output_err(std::io::Error::other(e)))?;
        writeln!(out, "{json}").map_err(output_err)?;
        summary.frames += 1;
    }
    out.flush().map_err(output_err)?;
    Ok(summary)
}

/// Parses a dictionary name for the command line, listing the valid ones on error.
pub fn parse_dictionary(name: &str) -> Result<ArucoDictionary, String> {
    ArucoDictionary::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = ArucoDictionary::ALL.iter().map(|d| d.name()).collect();
        format!(
            "unknown dictionary '{name}'; expected one of {}",
            names.join(", ")
        )
    })
}

/// Checks that a path given for output can be created.
pub fn check_output(path: &Path) -> Result<(), TrackError> {
    match path.parent() {
        Some(dir) if !dir.as_os_str().is_empty() && !dir.is_dir() => Err(TrackError::Output {
            path: path.to_owned(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "its folder does not exist"),
        }),
        _ => Ok(()),
    }
}
