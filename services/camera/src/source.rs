//! The camera's sources behind one interface ([`FrameSource`]): a V4L2 webcam, a video file or
//! image folder. Each writes a frame into the Mat it is given — a view over the loaned
//! shared-memory sample — in place wherever OpenCV allows it. The simulated workcell is a
//! `FrameSource` too, in `glide-sim-workcell` (`tools/sim/workcell`), apart from what runs on
//! a real workcell, plugged in as the [`Simulator`] of [`Source`] (the camera stage opens it
//! when `camera.source = "sim"`).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use opencv::core::{Mat, ToOutputArray};
use opencv::prelude::*;
use opencv::{imgproc, videoio};

use glide_separation::{ArmBody, PersonParams};
use glide_vision::markers::MarkersConfig;

use crate::params::{CameraConfig, Pace, SourceKind};
use glide_vision::frames::{FrameReadError, FrameReader};
use glide_vision::{CameraIntrinsics, IntrinsicsError};
use ipc_types::{GroundTruth, PixelFormat};

/// What a source is opened from: the parts of the workcell config it reads.
#[derive(Debug, Clone, Copy)]
pub struct SourceSetup<'a> {
    /// `[camera]`.
    pub camera: &'a CameraConfig,
    /// `[markers]`: what the simulated workcell draws.
    pub markers: &'a MarkersConfig,
    /// `[separation.person]`: the body the simulated workcell's ground truth carries.
    pub person: PersonParams,
    /// `[robot]` and `[separation.arm]`: the arm a simulated wearer sees and keeps away from.
    pub arm: ArmBody,
    /// The workcell file (named in errors).
    pub config_path: &'a Path,
}

/// A source that cannot open or deliver.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The camera intrinsics cannot be used.
    #[error(transparent)]
    Intrinsics(#[from] IntrinsicsError),
    /// The simulated workcell cannot load its scenario or render (its own error, from
    /// `glide-sim-workcell`).
    #[error(transparent)]
    Simulated(Box<dyn std::error::Error + Send + Sync>),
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
    #[error(
        "camera device '{device}' delivers {got_w}x{got_h} but the config asks for {want_w}x{want_h} (fields `camera.width_px`, `camera.height_px`)"
    )]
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
    /// The webcam did not take a control the config locks (exposure, focus).
    #[error(
        "camera device '{device}': {property} was set to {asked} (field `camera.device.{field}`) but the camera reports {got}; the camera must hold it, since a drifting {what} changes the detector's image (check the range with `glide-camera --list-devices` and `v4l2-ctl -d {device} -l`)"
    )]
    DeviceControl {
        /// The configured device.
        device: String,
        /// The OpenCV property, e.g. `CAP_PROP_AUTO_EXPOSURE`.
        property: &'static str,
        /// The config field behind it.
        field: &'static str,
        /// What it locks, for the message.
        what: &'static str,
        /// The value set.
        asked: String,
        /// What the camera reports back.
        got: String,
    },
    /// The webcam runs slower than the configured rate.
    #[error(
        "camera device '{device}' runs at {got} but `camera.fps_hz` is {want_hz} Hz and the stage deadlines are derived from it (more than 10 % slower is refused); pick a mode `glide-camera --list-devices` lists for this size and format, or lower `camera.fps_hz`: {mode}"
    )]
    DeviceRate {
        /// The configured device.
        device: String,
        /// The rate the camera reports, as text (it may report none).
        got: String,
        /// The configured rate.
        want_hz: f64,
        /// The mode line (what was asked, what it gives).
        mode: String,
    },
    /// The webcam stopped delivering.
    #[error("camera device '{0}' stopped delivering frames (unplugged or failed)")]
    DeviceLost(String),
    /// A video file or image folder cannot be read.
    #[error(transparent)]
    File(#[from] FrameReadError),
    /// A file frame has another size than configured.
    #[error(
        "{path}: frame {index} is {got_w}x{got_h} but the config asks for {want_w}x{want_h} (fields `camera.width_px`, `camera.height_px`)"
    )]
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
    /// OpenCV failed.
    #[error("OpenCV: {0}")]
    OpenCv(#[from] opencv::Error),
}

/// What a grab gave.
// Returned once per frame on the camera's hot loop: boxing the ground truth would allocate
// per frame, so the variants keep their sizes.
#[allow(clippy::large_enum_variant)]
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

    /// When the sensor delivered the frame just grabbed, `CLOCK_MONOTONIC` ns, if the source
    /// knows (a V4L2 camera's buffer timestamp); `None`: the caller stamps it at read time.
    /// `now_ns` is the read time, to judge the source's stamp by.
    fn sensor_stamp_ns(&mut self, _now_ns: u64) -> Option<u64> {
        None
    }
}

/// Longest a driver's buffer timestamp may lie before the read, ns: an older one is not on
/// `CLOCK_MONOTONIC` (or the frame sat in a queue, which the read time then bounds better).
const MAX_SENSOR_AGE_NS: u64 = 1_000_000_000;

/// The buffer timestamp OpenCV's V4L2 backend reports (`CAP_PROP_POS_MSEC`: the driver's
/// `v4l2_buffer.timestamp` in ms, `CLOCK_MONOTONIC` for uvcvideo and most drivers) as ns,
/// if it is plausible against the read time `now_ns`: positive, finite, not after the read and
/// at most [`MAX_SENSOR_AGE_NS`] before it. Otherwise `None` (a driver stamping with another
/// clock, or none).
pub fn sensor_stamp_from_msec(pos_msec: f64, now_ns: u64) -> Option<u64> {
    if !(pos_msec.is_finite() && pos_msec > 0.0) {
        return None;
    }
    let ns = pos_msec * 1e6;
    if ns >= u64::MAX as f64 {
        return None;
    }
    let ns = ns.round() as u64;
    (ns <= now_ns && now_ns - ns <= MAX_SENSOR_AGE_NS).then_some(ns)
}

/// A source the camera opens for `camera.source = "sim"` without knowing what it is: the
/// simulated workcell (`glide_sim_workcell::SimSource`), kept apart from what runs on a real
/// workcell.
pub trait Simulator: FrameSource + Sized {
    /// Opens it from the config's parts.
    fn open(setup: &SourceSetup) -> Result<Self, SourceError>;
}

/// The configured source: a webcam, a file or folder, or the simulator `S`.
pub enum Source<S> {
    /// A webcam.
    Device(DeviceSource),
    /// A file or folder.
    File(FileSource),
    /// The simulated workcell.
    Simulated(S),
}

impl<S: Simulator> Source<S> {
    /// Opens the source `config.camera` names.
    pub fn open(setup: &SourceSetup) -> Result<Self, SourceError> {
        Ok(match setup.camera.source {
            SourceKind::Device => Source::Device(DeviceSource::open(setup)?),
            SourceKind::File => Source::File(FileSource::open(setup)?),
            SourceKind::Sim => Source::Simulated(S::open(setup)?),
        })
    }

    /// What the camera loads before it starts, for `--check-config`: the simulated workcell or
    /// the file source as it would be opened; for a webcam the intrinsics and that the device
    /// exists (it is not opened: its mode, rate and controls are checked when the stage opens
    /// it, and a check must not change the camera's settings).
    pub fn check(setup: &SourceSetup) -> Result<(), SourceError> {
        match setup.camera.source {
            SourceKind::Sim => S::open(setup).map(drop),
            SourceKind::File => FileSource::open(setup).map(drop),
            SourceKind::Device => {
                CameraIntrinsics::load_for(
                    &setup.camera.intrinsics_file,
                    setup.camera.width_px,
                    setup.camera.height_px,
                )?;
                let dev = setup
                    .camera
                    .device
                    .as_ref()
                    .ok_or_else(|| SourceError::MissingSection(setup.config_path.to_owned()))?;
                // An index is the V4L2 node of that number, as VideoCapture opens it.
                let path = dev.device.parse::<u32>().map_or_else(
                    |_| PathBuf::from(&dev.device),
                    |index| PathBuf::from(format!("/dev/video{index}")),
                );
                if path.exists() {
                    Ok(())
                } else {
                    Err(SourceError::DeviceOpen {
                        device: dev.device.clone(),
                        why: format!(
                            "{} does not exist (glide-camera --list-devices lists the cameras)",
                            path.display()
                        ),
                    })
                }
            }
        }
    }
}

impl<S> Source<S> {
    /// The simulated workcell, when that is the source.
    pub fn simulated_mut(&mut self) -> Option<&mut S> {
        match self {
            Source::Simulated(s) => Some(s),
            _ => None,
        }
    }

    /// True for the simulated workcell.
    pub fn is_sim(&self) -> bool {
        matches!(self, Source::Simulated(_))
    }
}

impl<S: FrameSource> FrameSource for Source<S> {
    fn grab(
        &mut self,
        index: u64,
        out: &mut (impl ToOutputArray + MatTraitConst),
        format: PixelFormat,
    ) -> Result<Grab, SourceError> {
        match self {
            Source::Device(s) => s.grab(index, out, format),
            Source::File(s) => s.grab(index, out, format),
            Source::Simulated(s) => s.grab(index, out, format),
        }
    }
    fn self_paced(&self) -> bool {
        match self {
            Source::Device(s) => s.self_paced(),
            Source::File(s) => s.self_paced(),
            Source::Simulated(s) => s.self_paced(),
        }
    }
    fn describe(&self) -> String {
        match self {
            Source::Device(s) => s.describe(),
            Source::File(s) => s.describe(),
            Source::Simulated(s) => s.describe(),
        }
    }
    fn sensor_stamp_ns(&mut self, now_ns: u64) -> Option<u64> {
        match self {
            Source::Device(s) => s.sensor_stamp_ns(now_ns),
            Source::File(s) => s.sensor_stamp_ns(now_ns),
            Source::Simulated(s) => s.sensor_stamp_ns(now_ns),
        }
    }
}

/// Converts a BGR frame into `out` (grey, or a copy when `out` is BGR).
fn bgr_into(
    bgr: &Mat,
    out: &mut (impl ToOutputArray + MatTraitConst),
    format: PixelFormat,
) -> Result<(), SourceError> {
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
    mode: String,
    bgr: Mat,
    /// Frames without a usable driver timestamp (stamped at read time instead).
    unstamped_frames: u64,
}

/// A FourCC text as OpenCV's code (`None` unless four characters).
fn fourcc_code(text: &str) -> Result<Option<i32>, SourceError> {
    let c: Vec<char> = text.chars().collect();
    match c.as_slice() {
        &[a, b, c, d] => Ok(Some(videoio::VideoWriter::fourcc(a, b, c, d)?)),
        _ => Ok(None),
    }
}

/// `CAP_PROP_FOURCC` read back (a code in a double) as its four characters.
fn fourcc_text(code: f64) -> String {
    if code.is_finite() && code > 0.0 && code <= u32::MAX as f64 {
        crate::v4l2::fourcc_to_string(code as u32)
    } else {
        "(no format reported)".into()
    }
}

/// A control read back from OpenCV, for a message (`-1` is OpenCV's "cannot read it").
fn control_text(v: f64) -> String {
    if v == -1.0 {
        "-1, OpenCV's answer for a control it cannot read (is it supported?)".into()
    } else {
        format!("{v}")
    }
}

/// The camera's mode line: `/dev/video0 gives 1280x720 MJPG at 30.0 Hz (asked 1280x720 MJPG at
/// 30 Hz)`.
pub fn mode_line(
    device: &str,
    got: (u32, u32, &str, f64),
    asked: (u32, u32, Option<&str>, f64),
) -> String {
    let (gw, gh, gf, ghz) = got;
    let (aw, ah, af, ahz) = asked;
    let rate = if ghz.is_finite() && ghz > 0.0 {
        format!("{ghz:.1} Hz")
    } else {
        "an unreported rate".into()
    };
    let af = af.unwrap_or("any format");
    format!("{device} gives {gw}x{gh} {gf} at {rate} (asked {aw}x{ah} {af} at {ahz} Hz)")
}

/// True when a camera running at `got_hz` is fast enough for `want_hz` (at most 10 % slower).
pub fn rate_ok(got_hz: f64, want_hz: f64) -> bool {
    got_hz.is_finite() && got_hz >= 0.9 * want_hz
}

impl DeviceSource {
    /// Opens and configures the webcam; refuses one that does not deliver the configured size,
    /// that runs more than 10 % below the configured rate, or that does not hold the exposure
    /// and focus the config locks.
    pub fn open(setup: &SourceSetup) -> Result<Self, SourceError> {
        let dev = setup
            .camera
            .device
            .as_ref()
            .ok_or_else(|| SourceError::MissingSection(setup.config_path.to_owned()))?;
        let device = dev.device.clone();
        let open_err = |why: String| SourceError::DeviceOpen {
            device: device.clone(),
            why,
        };
        let mut capture = match device.parse::<i32>() {
            Ok(index) => videoio::VideoCapture::new(index, videoio::CAP_V4L2),
            Err(_) => videoio::VideoCapture::from_file(&device, videoio::CAP_V4L2),
        }
        .map_err(|e| open_err(e.to_string()))?;
        if !capture.is_opened().unwrap_or(false) {
            return Err(open_err("no such V4L2 device, or it is busy".into()));
        }
        if let Some(fourcc) = &dev.fourcc {
            let code = fourcc_code(fourcc)?.ok_or_else(|| {
                open_err(format!(
                    "`camera.device.fourcc` '{fourcc}' is not four characters"
                ))
            })?;
            capture.set(videoio::CAP_PROP_FOURCC, code as f64)?;
        }
        capture.set(videoio::CAP_PROP_FRAME_WIDTH, setup.camera.width_px as f64)?;
        capture.set(
            videoio::CAP_PROP_FRAME_HEIGHT,
            setup.camera.height_px as f64,
        )?;
        capture.set(videoio::CAP_PROP_FPS, setup.camera.fps_hz)?;
        let got_w = capture.get(videoio::CAP_PROP_FRAME_WIDTH)? as u32;
        let got_h = capture.get(videoio::CAP_PROP_FRAME_HEIGHT)? as u32;
        if (got_w, got_h) != (setup.camera.width_px, setup.camera.height_px) {
            return Err(SourceError::DeviceSize {
                device,
                got_w,
                got_h,
                want_w: setup.camera.width_px,
                want_h: setup.camera.height_px,
            });
        }
        // The controls after the format: OpenCV re-opens the device on a size or format change.
        lock_controls(&mut capture, &device, dev.exposure, dev.focus)?;

        let got_fourcc = fourcc_text(capture.get(videoio::CAP_PROP_FOURCC)?);
        let got_hz = capture.get(videoio::CAP_PROP_FPS)?;
        let mode = mode_line(
            &device,
            (got_w, got_h, &got_fourcc, got_hz),
            (
                setup.camera.width_px,
                setup.camera.height_px,
                dev.fourcc.as_deref(),
                setup.camera.fps_hz,
            ),
        );
        if !rate_ok(got_hz, setup.camera.fps_hz) {
            let got = if got_hz.is_finite() && got_hz > 0.0 {
                format!("{got_hz:.1} Hz")
            } else {
                "an unreported rate".into()
            };
            return Err(SourceError::DeviceRate {
                device,
                got,
                want_hz: setup.camera.fps_hz,
                mode,
            });
        }
        if let Some(want) = &dev.fourcc
            && !got_fourcc.eq_ignore_ascii_case(want)
        {
            // A log that cannot be written (its disk full) loses the line, not the camera.
            let _ = writeln!(
                std::io::stderr(),
                "glide-camera: WARNING: camera device '{device}' gives {got_fourcc}, not the {want} of `camera.device.fourcc`"
            );
        }
        Ok(Self {
            capture,
            device,
            mode,
            bgr: Mat::default(),
            unstamped_frames: 0,
        })
    }

    /// What the camera gives against what was asked (printed and journaled at start).
    pub fn mode_line(&self) -> &str {
        &self.mode
    }
}

/// Turns auto exposure / autofocus off and sets the manual values the config gives, then reads
/// everything back and refuses what the camera did not take.
///
/// What OpenCV 4.6's V4L2 backend does with these (`modules/videoio/src/cap_v4l.cpp`):
/// `CAP_PROP_AUTO_EXPOSURE` maps to `V4L2_CID_EXPOSURE_AUTO` (the `auto_exposure` menu, named
/// `exposure_auto` by kernels before 5.x:
/// 0 auto, 1 manual, 2 shutter priority, 3 aperture priority; UVC webcams offer 1 and 3),
/// `CAP_PROP_EXPOSURE` to `V4L2_CID_EXPOSURE_ABSOLUTE`, `CAP_PROP_AUTOFOCUS` to
/// `V4L2_CID_FOCUS_AUTO`, `CAP_PROP_FOCUS` to `V4L2_CID_FOCUS_ABSOLUTE`. `set` rounds the value
/// (`cvRound`) and passes it to `VIDIOC_S_CTRL` as it is, unless range normalisation is on
/// (environment `OPENCV_VIDEOIO_V4L_RANGE_NORMALIZED`, default false, or `CAP_PROP_MODE` != 0);
/// normalised, `AUTO_EXPOSURE` would be rescaled from `Range(0, 4)` (0.25 = manual) and the
/// values from `[0, 1)`. So `CAP_PROP_MODE` is set to 0 first, which makes the raw values hold
/// whatever the environment says. The backend ignores a driver's clamping (`set` still returns
/// true) and `get` answers -1 for a control it cannot read: hence the read-back.
fn lock_controls(
    capture: &mut videoio::VideoCapture,
    device: &str,
    exposure: Option<f64>,
    focus: Option<f64>,
) -> Result<(), SourceError> {
    if exposure.is_none() && focus.is_none() {
        return Ok(());
    }
    capture.set(videoio::CAP_PROP_MODE, 0.0)?;
    struct Lock {
        auto_prop: i32,
        auto_name: &'static str,
        manual: f64,
        value_prop: i32,
        value_name: &'static str,
        field: &'static str,
        what: &'static str,
    }
    const EXPOSURE: Lock = Lock {
        auto_prop: videoio::CAP_PROP_AUTO_EXPOSURE,
        auto_name: "CAP_PROP_AUTO_EXPOSURE (V4L2 auto_exposure, 1 = manual)",
        manual: 1.0,
        value_prop: videoio::CAP_PROP_EXPOSURE,
        value_name: "CAP_PROP_EXPOSURE (V4L2 exposure_time_absolute)",
        field: "exposure",
        what: "exposure",
    };
    const FOCUS: Lock = Lock {
        auto_prop: videoio::CAP_PROP_AUTOFOCUS,
        auto_name: "CAP_PROP_AUTOFOCUS (V4L2 focus_automatic_continuous, 0 = off)",
        manual: 0.0,
        value_prop: videoio::CAP_PROP_FOCUS,
        value_name: "CAP_PROP_FOCUS (V4L2 focus_absolute)",
        field: "focus",
        what: "focus",
    };
    let locks = [(EXPOSURE, exposure), (FOCUS, focus)]
        .into_iter()
        .filter_map(|(l, v)| Some((l, v?)));
    for (l, value) in locks {
        let value = value.round();
        // Auto off first: UVC refuses a manual value while its auto mode is on.
        let auto_set = capture.set(l.auto_prop, l.manual)?;
        let value_set = capture.set(l.value_prop, value)?;
        let err =
            |property: &'static str, asked: f64, got: f64, set: bool| SourceError::DeviceControl {
                device: device.to_owned(),
                property,
                field: l.field,
                what: l.what,
                asked: format!("{asked}"),
                got: format!(
                    "{}{}",
                    control_text(got),
                    if set {
                        ""
                    } else {
                        " (and OpenCV said setting it failed)"
                    }
                ),
            };
        let got_auto = capture.get(l.auto_prop)?;
        if got_auto != l.manual {
            return Err(err(l.auto_name, l.manual, got_auto, auto_set));
        }
        let got_value = capture.get(l.value_prop)?;
        if (got_value - value).abs() >= 0.5 {
            return Err(err(l.value_name, value, got_value, value_set));
        }
    }
    Ok(())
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
        format!("V4L2 camera {}", self.mode)
    }
    fn sensor_stamp_ns(&mut self, now_ns: u64) -> Option<u64> {
        let stamp = self
            .capture
            .get(videoio::CAP_PROP_POS_MSEC)
            .ok()
            .and_then(|ms| sensor_stamp_from_msec(ms, now_ns));
        if stamp.is_none() {
            self.unstamped_frames += 1;
            if self.unstamped_frames == 1 {
                let _ = writeln!(
                    std::io::stderr(),
                    "glide-camera: {}: no usable buffer timestamp from the driver (not CLOCK_MONOTONIC?); frames are stamped when read, so their age leaves out the camera's own latency",
                    self.device
                );
            }
        }
        stamp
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
    pub fn open(setup: &SourceSetup) -> Result<Self, SourceError> {
        let file = setup
            .camera
            .file
            .as_ref()
            .ok_or_else(|| SourceError::MissingSection(setup.config_path.to_owned()))?;
        Ok(Self {
            reader: FrameReader::open(&file.path)?,
            pace: file.pace,
            loop_playback: file.loop_playback,
            width_px: setup.camera.width_px,
            height_px: setup.camera.height_px,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_driver_timestamp_is_used_only_when_it_is_monotonic_and_recent() {
        let now_ns = 5_000_000_000_000; // 5000 s after boot
        // 40 ms before the read: the camera's own latency, kept.
        assert_eq!(
            sensor_stamp_from_msec(4_999_960.0, now_ns),
            Some(4_999_960_000_000)
        );
        // After the read, or more than a second before it, or a wall-clock time (ms since
        // 1970), or none: read time instead.
        assert_eq!(sensor_stamp_from_msec(5_000_001.0, now_ns), None);
        assert_eq!(sensor_stamp_from_msec(4_998_000.0, now_ns), None);
        assert_eq!(sensor_stamp_from_msec(1.797e12, now_ns), None);
        for bad in [0.0, -5.0, f64::NAN, f64::INFINITY, 1e300] {
            assert_eq!(sensor_stamp_from_msec(bad, now_ns), None, "{bad}");
        }
    }

    #[test]
    fn the_mode_line_says_what_the_camera_gives_and_what_was_asked() {
        assert_eq!(
            mode_line(
                "/dev/video0",
                (1280, 720, "MJPG", 30.0),
                (1280, 720, Some("MJPG"), 30.0)
            ),
            "/dev/video0 gives 1280x720 MJPG at 30.0 Hz (asked 1280x720 MJPG at 30 Hz)"
        );
        assert_eq!(
            mode_line("0", (640, 480, "YUYV", -1.0), (640, 480, None, 29.97)),
            "0 gives 640x480 YUYV at an unreported rate (asked 640x480 any format at 29.97 Hz)"
        );
    }

    #[test]
    fn a_camera_more_than_ten_percent_slow_is_refused() {
        assert!(rate_ok(30.0, 30.0));
        assert!(rate_ok(27.0, 30.0));
        assert!(!rate_ok(26.9, 30.0));
        assert!(!rate_ok(15.0, 30.0));
        assert!(!rate_ok(-1.0, 30.0));
        assert!(!rate_ok(f64::NAN, 30.0));
        assert!(!rate_ok(f64::INFINITY, 30.0));
    }

    #[test]
    fn fourcc_codes_read_back_as_text() {
        let mjpg = u32::from_le_bytes(*b"MJPG") as f64;
        assert_eq!(fourcc_text(mjpg), "MJPG");
        assert_eq!(fourcc_text(0.0), "(no format reported)");
        assert_eq!(fourcc_text(-1.0), "(no format reported)");
        assert!(matches!(fourcc_code("MJPG"), Ok(Some(c)) if c as u32 as f64 == mjpg));
        assert!(matches!(fourcc_code("MJP"), Ok(None)));
    }
}
