//! The camera's three sources behind one interface: the simulated workcell, a V4L2 webcam, a
//! video file or image folder. Each writes a frame into the Mat it is given — a view over the
//! loaned shared-memory sample — in place wherever OpenCV allows it.

use std::path::PathBuf;

use opencv::core::{Mat, ToOutputArray};
use opencv::prelude::*;
use opencv::{imgproc, videoio};

use glide_runtime::config::{Pace, SourceKind, WorkcellConfig};
use glide_vision::frames::{FrameReadError, FrameReader};
use glide_vision::{CameraIntrinsics, IntrinsicsError, pose};
use ipc_types::{GroundTruth, PixelFormat};

use crate::render::RenderError;
use crate::scenario::{Scenario, ScenarioError};
use crate::sim::SimWorkcell;

/// A source that cannot open or deliver.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The camera intrinsics cannot be used.
    #[error(transparent)]
    Intrinsics(#[from] IntrinsicsError),
    /// The scenario cannot be used.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The config lacks the section the chosen source needs (already refused by validation;
    /// kept so no path can panic).
    #[error("config file {0}: missing the section of the chosen camera source")]
    MissingSection(PathBuf),
    /// The webcam cannot be opened.
    #[error("camera device '{device}' (field `camera.device.device`) cannot be opened: {why}")]
    DeviceOpen {
        /// The configured device.
        device: String,
        /// Why.
        why: String,
    },
    /// The webcam does not deliver the configured size.
    #[error("camera device '{device}' delivers {got_w}x{got_h} but the config asks for {want_w}x{want_h} (fields `camera.width_px`, `camera.height_px`)")]
    DeviceSize {
        /// The configured device.
        device: String,
        /// Delivered width.
        got_w: u32,
        /// Delivered height.
        got_h: u32,
        /// Configured width.
        want_w: u32,
        /// Configured height.
        want_h: u32,
    },
    /// The webcam stopped delivering.
    #[error("camera device '{0}' stopped delivering frames (unplugged or failed)")]
    DeviceLost(String),
    /// A video file or image folder cannot be read.
    #[error(transparent)]
    File(#[from] FrameReadError),
    /// A file frame has another size than configured.
    #[error("{path}: frame {index} is {got_w}x{got_h} but the config asks for {want_w}x{want_h} (fields `camera.width_px`, `camera.height_px`)")]
    FileSize {
        /// The input.
        path: PathBuf,
        /// Frame index.
        index: u64,
        /// Its width.
        got_w: u32,
        /// Its height.
        got_h: u32,
        /// Configured width.
        want_w: u32,
        /// Configured height.
        want_h: u32,
    },
    /// Rendering failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// What a grab gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Grab {
    /// A frame, with its ground truth when the source knows it.
    Frame(Option<GroundTruth>),
    /// The input is finished (a file without looping).
    Ended,
}

/// A source of frames.
pub trait FrameSource {
    /// Writes frame number `index` (from 0) into `out`, a Mat of the configured size and
    /// format.
    fn grab(
        &mut self,
        index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError>;

    /// True when the source itself paces frames (a webcam's `read` blocks until the next
    /// one); otherwise the stage sleeps to the configured rate.
    fn self_paced(&self) -> bool;

    /// One line saying what this source is.
    fn describe(&self) -> String;
}

/// The configured source.
pub enum Source {
    /// The simulated workcell.
    Sim(SimSource),
    /// A webcam.
    Device(DeviceSource),
    /// A file or folder.
    File(FileSource),
}

impl Source {
    /// Opens the source `config.camera` names.
    pub fn open(config: &WorkcellConfig) -> Result<Self, SourceError> {
        Ok(match config.camera.source {
            SourceKind::Sim => Source::Sim(SimSource::open(config)?),
            SourceKind::Device => Source::Device(DeviceSource::open(config)?),
            SourceKind::File => Source::File(FileSource::open(config)?),
        })
    }
}

impl Source {
    /// Tells the simulated workcell where the wearable's servos are (no effect on a camera
    /// or a file).
    pub fn set_wearable_servos(&mut self, servo_rad: [f64; 2]) {
        if let Source::Sim(s) = self {
            s.workcell.set_servo_angles(servo_rad);
        }
    }

    /// True for the simulated workcell.
    pub fn is_sim(&self) -> bool {
        matches!(self, Source::Sim(_))
    }
}

impl FrameSource for Source {
    fn grab(
        &mut self,
        index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError> {
        match self {
            Source::Sim(s) => s.grab(index, out, format),
            Source::Device(s) => s.grab(index, out, format),
            Source::File(s) => s.grab(index, out, format),
        }
    }
    fn self_paced(&self) -> bool {
        match self {
            Source::Sim(s) => s.self_paced(),
            Source::Device(s) => s.self_paced(),
            Source::File(s) => s.self_paced(),
        }
    }
    fn describe(&self) -> String {
        match self {
            Source::Sim(s) => s.describe(),
            Source::Device(s) => s.describe(),
            Source::File(s) => s.describe(),
        }
    }
}

/// The simulated workcell, at scenario time `index / fps`.
pub struct SimSource {
    workcell: SimWorkcell,
    fps_hz: f64,
    scenario_path: PathBuf,
}

impl SimSource {
    /// Opens the scenario and builds the renderer from the config.
    pub fn open(config: &WorkcellConfig) -> Result<Self, SourceError> {
        let sim = config.camera.sim.as_ref().ok_or_else(|| SourceError::MissingSection(config.source_path.clone()))?;
        let intrinsics = CameraIntrinsics::load_for(&config.camera.intrinsics_file, config.camera.width_px, config.camera.height_px)?;
        let scenario_path = Scenario::resolve(&sim.scenario, &sim.scenarios_dir);
        let scenario = Scenario::load(&scenario_path)?;
        let camera_in_base = pose::camera_looking_at(sim.camera_position_base_m, sim.camera_look_at_base_m);
        let workcell = SimWorkcell::new(&intrinsics, camera_in_base, &config.markers, scenario, sim.seed)?;
        Ok(Self { workcell, fps_hz: config.camera.fps_hz, scenario_path })
    }
}

impl FrameSource for SimSource {
    fn grab(
        &mut self,
        index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError> {
        let t_s = index as f64 / self.fps_hz;
        Ok(Grab::Frame(Some(self.workcell.render_at(t_s, out, format)?)))
    }
    fn self_paced(&self) -> bool {
        false
    }
    fn describe(&self) -> String {
        format!("simulated workcell, scenario {}", self.scenario_path.display())
    }
}

/// Converts a BGR frame into `out` (grey, or a copy when `out` is BGR).
fn bgr_into(bgr: &Mat, out: &mut (impl ToOutputArray + MatTraitConst), format: PixelFormat) -> Result<(), SourceError> {
    match format {
        PixelFormat::Gray8 => imgproc::cvt_color(bgr, out, imgproc::COLOR_BGR2GRAY, 0)?,
        PixelFormat::Bgr8 => bgr.copy_to(out)?,
    }
    Ok(())
}

/// A V4L2 webcam.
pub struct DeviceSource {
    capture: videoio::VideoCapture,
    device: String,
    bgr: Mat,
}

impl DeviceSource {
    /// Opens and configures the webcam; refuses one that does not deliver the configured size.
    pub fn open(config: &WorkcellConfig) -> Result<Self, SourceError> {
        let dev = config.camera.device.as_ref().ok_or_else(|| SourceError::MissingSection(config.source_path.clone()))?;
        let device = dev.device.clone();
        let open_err = |why: String| SourceError::DeviceOpen { device: device.clone(), why };
        let mut capture = match device.parse::<i32>() {
            Ok(index) => videoio::VideoCapture::new(index, videoio::CAP_V4L2),
            Err(_) => videoio::VideoCapture::from_file(&device, videoio::CAP_V4L2),
        }
        .map_err(|e| open_err(e.to_string()))?;
        if !capture.is_opened().unwrap_or(false) {
            return Err(open_err("no such V4L2 device, or it is busy".into()));
        }
        if let Some(fourcc) = &dev.fourcc {
            let c: Vec<char> = fourcc.chars().collect();
            let code = videoio::VideoWriter::fourcc(c[0], c[1], c[2], c[3])?;
            capture.set(videoio::CAP_PROP_FOURCC, code as f64)?;
        }
        capture.set(videoio::CAP_PROP_FRAME_WIDTH, config.camera.width_px as f64)?;
        capture.set(videoio::CAP_PROP_FRAME_HEIGHT, config.camera.height_px as f64)?;
        capture.set(videoio::CAP_PROP_FPS, config.camera.fps_hz)?;
        let got_w = capture.get(videoio::CAP_PROP_FRAME_WIDTH)? as u32;
        let got_h = capture.get(videoio::CAP_PROP_FRAME_HEIGHT)? as u32;
        if (got_w, got_h) != (config.camera.width_px, config.camera.height_px) {
            return Err(SourceError::DeviceSize { device, got_w, got_h, want_w: config.camera.width_px, want_h: config.camera.height_px });
        }
        Ok(Self { capture, device, bgr: Mat::default() })
    }
}

impl FrameSource for DeviceSource {
    fn grab(
        &mut self,
        _index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError> {
        // Every backend decodes to BGR: a BGR output is decoded into in place; a grey one
        // needs the conversion.
        let ok = match format {
            PixelFormat::Bgr8 => self.capture.read(out)?,
            PixelFormat::Gray8 => {
                let ok = self.capture.read(&mut self.bgr)?;
                if ok {
                    bgr_into(&self.bgr, out, format)?;
                }
                ok
            }
        };
        if !ok {
            return Err(SourceError::DeviceLost(self.device.clone()));
        }
        Ok(Grab::Frame(None))
    }
    fn self_paced(&self) -> bool {
        true
    }
    fn describe(&self) -> String {
        format!("V4L2 camera {}", self.device)
    }
}

/// A video file or a folder of images.
pub struct FileSource {
    reader: FrameReader,
    pace: Pace,
    loop_playback: bool,
    width_px: u32,
    height_px: u32,
    bgr: Mat,
}

impl FileSource {
    /// Opens the file or folder.
    pub fn open(config: &WorkcellConfig) -> Result<Self, SourceError> {
        let file = config.camera.file.as_ref().ok_or_else(|| SourceError::MissingSection(config.source_path.clone()))?;
        Ok(Self {
            reader: FrameReader::open(&file.path)?,
            pace: file.pace,
            loop_playback: file.loop_playback,
            width_px: config.camera.width_px,
            height_px: config.camera.height_px,
            bgr: Mat::default(),
        })
    }
}

impl FrameSource for FileSource {
    fn grab(
        &mut self,
        index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError> {
        let mut got = self.reader.read(&mut self.bgr)?;
        if !got && self.loop_playback && self.reader.frames_read() > 0 {
            self.reader.rewind()?;
            got = self.reader.read(&mut self.bgr)?;
        }
        if !got {
            return Ok(Grab::Ended);
        }
        let (w, h) = (self.bgr.cols() as u32, self.bgr.rows() as u32);
        if (w, h) != (self.width_px, self.height_px) {
            return Err(SourceError::FileSize {
                path: self.reader.path().to_owned(),
                index,
                got_w: w,
                got_h: h,
                want_w: self.width_px,
                want_h: self.height_px,
            });
        }
        bgr_into(&self.bgr, out, format)?;
        Ok(Grab::Frame(None))
    }
    fn self_paced(&self) -> bool {
        self.pace == Pace::Fast
    }
    fn describe(&self) -> String {
        format!("file {}", self.reader.path().display())
    }
}
