//! Extrinsic calibration of the workcell camera (the paper's eq. (1)):
//! `T_B^C = T_B^M (T_C^M)^-1`, with `T_B^M` the reference marker's known pose on the table
//! (`[markers.reference]` in the config) and `T_C^M` its pose as the camera sees it, averaged
//! over N frames. The spread over the frames is written beside the result so a reader can
//! judge it.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use opencv::core::{CV_8UC1, Mat, Scalar};

use glide_camera::source::{FrameSource, Grab, SourceError};
use glide_config::WorkcellConfig;
use glide_detector::ambiguity::OrientationTracker;
use glide_detector::detect::{DetectError, MarkerDetector};
use glide_runtime::progress::Progress;
use glide_sim_workcell::WorkcellSource;
use glide_vision::extrinsics::{CalibrationSpread, CameraInBase, Extrinsics};
use glide_vision::pose::{self, Pose};
use glide_vision::{CameraIntrinsics, IntrinsicsError};
use ipc_types::PixelFormat;

/// Calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The camera intrinsics cannot be used.
    #[error(transparent)]
    Intrinsics(#[from] IntrinsicsError),
    /// The camera source failed.
    #[error(transparent)]
    Source(#[from] SourceError),
    /// Detection failed.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
    /// Too few frames showed the reference marker.
    #[error(
        "the reference marker (id {id}, field `markers.reference.id`) was found in {seen} of {watched} frames; need at least {needed}. Is it in view, and is `markers.dictionary` right?"
    )]
    TooFewFrames {
        /// The marker id.
        id: u32,
        /// Frames with it.
        seen: u32,
        /// Frames watched.
        watched: u32,
        /// Frames needed.
        needed: u32,
    },
    /// `--frames` is zero.
    #[error("--frames is 0; expected at least 1 frame to watch")]
    NoFrames,
    /// The frames disagree too much for the result to be trusted (a reference marker seen at a
    /// grazing angle, too small, partly hidden, or a camera that moved while watched).
    #[error(
        "the reference marker's poses over {frames} frames spread {position_std_mm:.2} mm (position std, largest axis) and {rotation_rms_mrad:.2} mrad (rotation rms); at most {MAX_POSITION_STD_M_MM} mm and {MAX_ROTATION_RMS_MRAD} mrad are trusted. View the marker more squarely or from closer, keep it wholly in view, and the camera still"
    )]
    TooSpread {
        /// Frames used.
        frames: u32,
        /// Largest position standard deviation, mm.
        position_std_mm: f64,
        /// Rotation RMS, mrad.
        rotation_rms_mrad: f64,
    },
}

/// The largest position spread (standard deviation along any base axis) a calibration may
/// have, mm: beyond it the frames disagree by more than the hand tracking's own error.
pub const MAX_POSITION_STD_M_MM: f64 = 2.0;
/// The largest rotation spread (RMS over the frames), mrad: 2 mrad moves a hand 1.5 m from the
/// camera by 3 mm.
pub const MAX_ROTATION_RMS_MRAD: f64 = 2.0;

/// One frame's estimate.
#[derive(Debug, Clone, Copy)]
struct Sample {
    camera_in_base: Pose,
    error_px: f64,
}

/// Watches the configured camera source for `frames` frames and returns `T_B^C` with its
/// spread.
pub fn calibrate(config: &WorkcellConfig, frames: u32) -> Result<Extrinsics, CalibrateError> {
    calibrate_with_progress(config, frames, &Progress::hidden())
}

/// As [`calibrate`], counting every frame watched into `progress` (its total: `frames`).
pub fn calibrate_with_progress(
    config: &WorkcellConfig,
    frames: u32,
    progress: &Progress,
) -> Result<Extrinsics, CalibrateError> {
    if frames == 0 {
        return Err(CalibrateError::NoFrames);
    }
    let intrinsics = CameraIntrinsics::load_for(
        &config.camera.intrinsics_file,
        config.camera.width_px,
        config.camera.height_px,
    )?;
    let mut source = WorkcellSource::open(&config.camera_source_setup())?;
    let reference = &config.markers.reference;
    let reference_in_base = pose::reference_marker_in_base(reference);
    let mut detector = MarkerDetector::new(
        config.markers.dictionary,
        config.detector.corner_refinement,
        &intrinsics,
    )?;
    let mut tracker = OrientationTracker::new(&config.detector);
    let mut gray = Mat::new_rows_cols_with_default(
        config.camera.height_px as i32,
        config.camera.width_px as i32,
        CV_8UC1,
        Scalar::all(0.0),
    )?;
    let mut detections = Vec::new();
    let mut samples = Vec::with_capacity(frames as usize);
    let mut watched = 0u32;
    for index in 0..frames as u64 {
        if let Grab::Ended = source.grab(index, &mut gray, PixelFormat::Gray8)? {
            break;
        }
        watched += 1;
        progress.set_message(format!("reference marker used in {} so far", samples.len()));
        progress.inc(1);
        detector.detect(
            &gray,
            glide_detector::detect::Area::Whole,
            |id| (id == reference.id).then_some(reference.side_m),
            &mut detections,
        )?;
        let Some(d) = detections.iter().find(|d| d.id == reference.id) else {
            continue;
        };
        let t_ns = index * (1e9 / config.camera.fps_hz) as u64;
        let Some(sel) = tracker.select(d.candidates(), t_ns, d.size_px) else {
            continue;
        };
        if sel.error_px > config.detector.max_reprojection_error_px {
            continue;
        }
        let c = d.candidates[sel.chosen];
        let reference_in_cam = Isometry3::from_parts(Translation3::from(c.translation), c.rotation);
        samples.push(Sample {
            camera_in_base: pose::camera_in_base(&reference_in_base, &reference_in_cam),
            error_px: sel.error_px,
        });
    }
    let needed = (watched / 2).max(1);
    if (samples.len() as u32) < needed {
        return Err(CalibrateError::TooFewFrames {
            id: reference.id,
            seen: samples.len() as u32,
            watched,
            needed,
        });
    }
    let extrinsics = average(&samples, watched);
    if let Some(spread) = &extrinsics.spread {
        let position_std_mm = spread.position_std_m.iter().fold(0.0f64, |a, v| a.max(*v)) * 1e3;
        let rotation_rms_mrad = spread.rotation_rms_rad * 1e3;
        if !(position_std_mm <= MAX_POSITION_STD_M_MM && rotation_rms_mrad <= MAX_ROTATION_RMS_MRAD)
        {
            return Err(CalibrateError::TooSpread {
                frames: spread.frames_used,
                position_std_mm,
                rotation_rms_mrad,
            });
        }
    }
    Ok(extrinsics)
}

/// Mean pose (positions averaged, quaternions averaged with their signs aligned — exact
/// enough for the small spread of a fixed camera) and the spread.
fn average(samples: &[Sample], watched: u32) -> Extrinsics {
    let n = samples.len() as f64;
    let mean_p = samples.iter().fold(Vector3::zeros(), |a, s| {
        a + s.camera_in_base.translation.vector
    }) / n;
    let first = samples[0].camera_in_base.rotation.into_inner();
    let sum = samples
        .iter()
        .fold(Quaternion::new(0.0, 0.0, 0.0, 0.0), |acc, s| {
            let q = s.camera_in_base.rotation.into_inner();
            if q.dot(&first) < 0.0 {
                acc - q
            } else {
                acc + q
            }
        });
    let mean_r = UnitQuaternion::from_quaternion(sum);
    let var = samples.iter().fold(Vector3::zeros(), |a, s| {
        let d = s.camera_in_base.translation.vector - mean_p;
        a + d.component_mul(&d)
    }) / n;
    let rotation_rms = (samples
        .iter()
        .map(|s| s.camera_in_base.rotation.angle_to(&mean_r).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    Extrinsics {
        camera_in_base: CameraInBase {
            position_m: mean_p.into(),
            rotation_rodrigues_rad: pose::rodrigues(&mean_r),
        },
        spread: Some(CalibrationSpread {
            frames_used: samples.len() as u32,
            frames_watched: watched,
            position_std_m: [var.x.sqrt(), var.y.sqrt(), var.z.sqrt()],
            rotation_rms_rad: rotation_rms,
            mean_reprojection_error_px: samples.iter().map(|s| s.error_px).sum::<f64>() / n,
        }),
    }
}
