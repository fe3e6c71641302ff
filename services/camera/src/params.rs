//! `[camera]`: the camera stage and its source (a webcam, a video file or folder, or the
//! simulated workcell). Owned here, validated here; the workcell config composes it and checks
//! only what spans sections (a frame period against the stage's deadline, the hand's age).

use std::path::{Path, PathBuf};

use serde::Deserialize;

use glide_separation::{ParamError, check_finite, check_seconds};

/// Where the camera stage gets its frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SourceKind {
    /// The simulated workcell, rendered with OpenCV.
    Sim,
    /// A V4L2 webcam through OpenCV's `VideoCapture`.
    Device,
    /// A video file or a folder of images.
    File,
}

/// Pixel layout the camera publishes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PixelFormatName {
    /// 8-bit gray: what detection needs, a third of the bytes.
    Gray8,
    /// 8-bit BGR, as webcams deliver it.
    Bgr8,
}

impl PixelFormatName {
    /// The wire format.
    pub fn wire(self) -> ipc_types::PixelFormat {
        match self {
            PixelFormatName::Gray8 => ipc_types::PixelFormat::Gray8,
            PixelFormatName::Bgr8 => ipc_types::PixelFormat::Bgr8,
        }
    }
}

/// How a file source is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pace {
    /// At `camera.fps_hz` (the file's own rate is not trusted: many files report 0 or 1000).
    Native,
    /// As fast as the consumer takes them.
    Fast,
}

/// `[camera]`: the camera stage and its source.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// `sim`, `device` or `file`.
    pub source: SourceKind,
    /// Image width, pixels.
    pub width_px: u32,
    /// Image height, pixels.
    pub height_px: u32,
    /// Frame rate, Hz.
    pub fps_hz: f64,
    /// `gray8` or `bgr8`.
    pub pixel_format: PixelFormatName,
    /// Camera intrinsics: an OpenCV calibration YAML or a ROS `camera_info` YAML.
    pub intrinsics_file: PathBuf,
    /// `[camera.device]`, for `source = "device"`.
    #[serde(default)]
    pub device: Option<DeviceSourceConfig>,
    /// `[camera.file]`, for `source = "file"`.
    #[serde(default)]
    pub file: Option<FileSourceConfig>,
    /// `[camera.sim]`, for `source = "sim"`.
    #[serde(default)]
    pub sim: Option<SimSourceConfig>,
}

/// `[camera.device]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceSourceConfig {
    /// A V4L2 index (`"0"`) or device path (`"/dev/video0"`).
    pub device: String,
    /// FourCC to request, e.g. `"MJPG"` (the C930e needs MJPEG for 1080p at 30 fps).
    #[serde(default)]
    pub fourcc: Option<String>,
    /// Manual exposure, in the V4L2 driver's units (`exposure_time_absolute`; UVC webcams: 100 µs
    /// steps, so 150 = 15 ms; keep it below one frame period or the camera slows down). When
    /// set, the camera stage turns auto exposure off, sets this and refuses to start unless
    /// the camera reads both back. Absent: the camera's auto exposure is left as it is.
    /// `v4l2-ctl -d /dev/video0 -l` lists the range.
    #[serde(default)]
    pub exposure: Option<f64>,
    /// Manual focus, in the driver's units (`focus_absolute`, e.g. 0 to 250 on a C930e).
    /// When set, autofocus is turned off and this is set and checked like `exposure`.
    /// Absent: autofocus is left as it is.
    #[serde(default)]
    pub focus: Option<f64>,
}

/// `[camera.file]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FileSourceConfig {
    /// A video file, or a folder of images taken in name order.
    pub path: PathBuf,
    /// `native` (at `fps_hz`) or `fast`.
    pub pace: Pace,
    /// Start again at the end instead of stopping.
    #[serde(default)]
    pub loop_playback: bool,
}

/// `[camera.sim]`: the simulated workcell.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimSourceConfig {
    /// Scenario name (a file `<name>.toml` in `scenarios_dir`) or a path to a scenario file.
    pub scenario: String,
    /// Where scenario files live.
    pub scenarios_dir: PathBuf,
    /// The simulated camera's true position, base frame, metres.
    pub camera_position_base_m: [f64; 3],
    /// The point the simulated camera looks at, base frame, metres (its up is base +z).
    pub camera_look_at_base_m: [f64; 3],
    /// Seed of the pixel noise.
    pub seed: u64,
    /// `[camera.sim.webcam]`: the simulated camera as a real webcam (exposure with motion blur,
    /// rolling shutter, lens distortion from the intrinsics file, gain noise, latency). Absent:
    /// the ideal camera (one instant a frame, a distortion-free pinhole, stamped at read time).
    #[serde(default)]
    pub webcam: Option<WebcamConfig>,
}

/// `[camera.sim.webcam]`: the simulated webcam's timing and gain, from a C930e-class USB
/// webcam at 1280×720 / 30 Hz indoors (each default says where it comes from). The lens'
/// distortion is the intrinsics file's (`distortion_coefficients`), so the detector's
/// undistortion runs on the same model the frames were rendered with.
///
/// The frame's instants (scenario time `t0 = index / fps_hz`): row `v` of `H` integrates light
/// over `[t0 + v·readout_s/H, t0 + v·readout_s/H + exposure_s]`; the frame's capture stamp is
/// `t0`, the start of exposure of its first row (what uvcvideo puts in the V4L2 buffer:
/// `V4L2_BUF_FLAG_TSTAMP_SRC_SOE`, Linux commit c767492a58fd, "uvcvideo: Tell the user space
/// we're using start-of-exposure timestamps"); the frame is published at `t0 + latency_s`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WebcamConfig {
    /// Exposure of each row, seconds. Default 0.020: UVC exposure runs in 100 µs steps up to a
    /// frame period (33 ms at 30 Hz); an indoor workcell under office light is lit well enough
    /// for about 10–33 ms (issue 27's range) — 20 ms is an assumption in the middle of it.
    #[serde(default = "default_exposure_s")]
    pub exposure_s: f64,
    /// Time from the first row's start of exposure to the last row's, seconds. Default 0.025:
    /// a rolling-shutter CMOS webcam reads its rows over most of the frame period (assumed for
    /// a C930e at 720p / 30 Hz; no published measurement of this camera was found).
    #[serde(default = "default_readout_s")]
    pub readout_s: f64,
    /// From the first row's start of exposure to the frame's arrival in the camera stage,
    /// seconds: at least `exposure_s + readout_s` (the last row ends its exposure then).
    /// Default 0.060: 45 ms of exposure and readout, plus about 15 ms for MJPEG encoding, USB
    /// transfer and decoding (an assumption, not a measurement of a C930e).
    #[serde(default = "default_latency_s")]
    pub latency_s: f64,
    /// The exposure at which the scenario's `noise_sigma` holds, seconds; a shorter exposure
    /// takes more analogue gain to keep the image as bright, and the noise grows by
    /// `sqrt(noise_reference_exposure_s / exposure_s)` (shot noise with a constant mean level).
    /// Default 0.033: the scenarios' noise was set for a webcam at full-period exposure.
    #[serde(default = "default_noise_reference_exposure_s")]
    pub noise_reference_exposure_s: f64,
    /// Most sub-exposure instants a row's motion blur is integrated from (about one per pixel
    /// of smear, 1 for a still marker). Default 32.
    #[serde(default = "default_max_subsamples")]
    pub max_subsamples: u32,
}

fn default_exposure_s() -> f64 {
    0.020
}
fn default_readout_s() -> f64 {
    0.025
}
fn default_latency_s() -> f64 {
    0.060
}
fn default_noise_reference_exposure_s() -> f64 {
    0.033
}
fn default_max_subsamples() -> u32 {
    32
}

impl Default for WebcamConfig {
    fn default() -> Self {
        Self {
            exposure_s: default_exposure_s(),
            readout_s: default_readout_s(),
            latency_s: default_latency_s(),
            noise_reference_exposure_s: default_noise_reference_exposure_s(),
            max_subsamples: default_max_subsamples(),
        }
    }
}

/// Most latency a simulated webcam may have, seconds (a camera slower than this is broken).
const MAX_WEBCAM_LATENCY_S: f64 = 1.0;

impl WebcamConfig {
    /// The section's rules for a camera at `fps_hz`: exposure and readout each within a frame
    /// period (a longer exposure would slow a real webcam down; a longer readout would overlap
    /// the next frame's), the latency not before the last row's exposure ends.
    pub fn validate(&self, fps_hz: f64) -> Result<(), ParamError> {
        const W: &str = "camera.sim.webcam";
        let period_s = 1.0 / fps_hz;
        if !(self.exposure_s.is_finite() && self.exposure_s > 0.0 && self.exposure_s <= period_s) {
            return Err(ParamError::new(
                W,
                "exposure_s",
                self.exposure_s,
                format!(
                    "more than 0 and at most one frame period ({period_s:.4} s at camera.fps_hz)"
                ),
            ));
        }
        if !(self.readout_s.is_finite() && self.readout_s >= 0.0 && self.readout_s <= period_s) {
            return Err(ParamError::new(
                W,
                "readout_s",
                self.readout_s,
                format!(
                    "0 (a global shutter) to one frame period ({period_s:.4} s at camera.fps_hz)"
                ),
            ));
        }
        let min_latency_s = self.exposure_s + self.readout_s;
        check_seconds(
            W,
            "latency_s",
            self.latency_s,
            min_latency_s,
            MAX_WEBCAM_LATENCY_S,
            "exposure_s + readout_s: the last row's exposure ends then",
        )?;
        if !(self.noise_reference_exposure_s.is_finite() && self.noise_reference_exposure_s > 0.0) {
            return Err(ParamError::new(
                W,
                "noise_reference_exposure_s",
                self.noise_reference_exposure_s,
                "a finite number of seconds greater than 0",
            ));
        }
        if !(1..=256).contains(&self.max_subsamples) {
            return Err(ParamError::new(
                W,
                "max_subsamples",
                self.max_subsamples,
                "1 to 256 sub-exposure instants",
            ));
        }
        Ok(())
    }

    /// The factor on the scenario's noise sigma: `sqrt(noise_reference_exposure_s / exposure_s)`.
    pub fn noise_gain(&self) -> f64 {
        (self.noise_reference_exposure_s / self.exposure_s).sqrt()
    }
}

impl SimSourceConfig {
    /// The scenario file: `<scenarios_dir>/<scenario>.toml` for a name, or `scenario` itself
    /// when it is a path (ends in `.toml` or has a folder).
    pub fn scenario_path(&self) -> PathBuf {
        let as_path = Path::new(&self.scenario);
        if as_path.extension().is_some_and(|e| e == "toml") || as_path.components().count() > 1 {
            as_path.to_owned()
        } else {
            self.scenarios_dir.join(format!("{}.toml", self.scenario))
        }
    }
}

const S: &str = "camera";

/// One step of the V4L2 `exposure_time_absolute` control, seconds (100 µs).
pub const V4L2_EXPOSURE_UNIT_S: f64 = 100e-6;

impl CameraConfig {
    /// How long each frame's rows are exposed, seconds, when the config says: the simulated
    /// webcam's `exposure_s`, or a device's manual `exposure` (in V4L2's 100 µs steps). `None`
    /// for the ideal simulated camera (an instant), a file and a device left on auto exposure.
    pub fn exposure_s(&self) -> Option<f64> {
        match self.source {
            SourceKind::Sim => self
                .sim
                .as_ref()
                .and_then(|s| s.webcam.as_ref())
                .map(|w| w.exposure_s),
            SourceKind::Device => self
                .device
                .as_ref()
                .and_then(|d| d.exposure)
                .map(|e| e * V4L2_EXPOSURE_UNIT_S),
            SourceKind::File => None,
        }
    }

    /// The section's own rules: a frame size and rate a camera can have, and the section of the
    /// source chosen, present and sound.
    pub fn validate(&self) -> Result<(), ParamError> {
        for (field, value) in [("width_px", self.width_px), ("height_px", self.height_px)] {
            if !(16..=8192).contains(&value) {
                return Err(ParamError::new(S, field, value, "16 to 8192 pixels"));
            }
        }
        if !(self.fps_hz.is_finite() && self.fps_hz > 0.0 && self.fps_hz <= 240.0) {
            return Err(ParamError::new(
                S,
                "fps_hz",
                self.fps_hz,
                "more than 0 and at most 240 Hz",
            ));
        }
        match self.source {
            SourceKind::Sim => {
                let Some(sim) = &self.sim else {
                    return Err(ParamError::new(
                        S,
                        "sim",
                        "missing",
                        "a [camera.sim] section for source = \"sim\"",
                    ));
                };
                check_finite(S, "sim.camera_position_base_m", &sim.camera_position_base_m)?;
                check_finite(S, "sim.camera_look_at_base_m", &sim.camera_look_at_base_m)?;
                let d: f64 = (0..3)
                    .map(|i| (sim.camera_look_at_base_m[i] - sim.camera_position_base_m[i]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                if d < 0.05 {
                    return Err(ParamError::new(
                        S,
                        "sim.camera_look_at_base_m",
                        format!("{d:.3} m from the camera"),
                        "a point at least 0.05 m from camera_position_base_m",
                    ));
                }
                if sim.scenario.is_empty() {
                    return Err(ParamError::new(
                        S,
                        "sim.scenario",
                        "''",
                        "a scenario name or file",
                    ));
                }
                // A `[camera.sim.webcam]` under another source is ignored with the rest of
                // `[camera.sim]` (the shipped file keeps every source's section), so it is
                // checked only where it is used.
                if let Some(webcam) = &sim.webcam {
                    webcam.validate(self.fps_hz)?;
                }
            }
            SourceKind::Device => {
                let Some(dev) = &self.device else {
                    return Err(ParamError::new(
                        S,
                        "device",
                        "missing",
                        "a [camera.device] section for source = \"device\"",
                    ));
                };
                if let Some(f) = &dev.fourcc
                    && (f.len() != 4 || !f.is_ascii())
                {
                    return Err(ParamError::new(
                        S,
                        "device.fourcc",
                        format!("'{f}'"),
                        "four ASCII characters, e.g. \"MJPG\"",
                    ));
                }
                // V4L2 controls are 32-bit integers.
                for (field, value, min) in [
                    ("device.exposure", dev.exposure, 1.0),
                    ("device.focus", dev.focus, 0.0),
                ] {
                    if let Some(v) = value
                        && !(v.is_finite() && v.fract() == 0.0 && v >= min && v <= i32::MAX as f64)
                    {
                        return Err(ParamError::new(
                            S,
                            field,
                            v,
                            format!(
                                "a whole number of the driver's units, at least {min} (see `v4l2-ctl -l`)"
                            ),
                        ));
                    }
                }
            }
            SourceKind::File => {
                if self.file.is_none() {
                    return Err(ParamError::new(
                        S,
                        "file",
                        "missing",
                        "a [camera.file] section for source = \"file\"",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Makes the section's relative paths relative to `dir` (the workcell file's folder).
    pub fn resolve_paths(&mut self, dir: &Path) {
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        fix(&mut self.intrinsics_file);
        if let Some(file) = self.file.as_mut() {
            fix(&mut file.path);
        }
        if let Some(sim) = self.sim.as_mut() {
            fix(&mut sim.scenarios_dir);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_is_a_name_in_the_folder_or_a_path() {
        let mut sim = SimSourceConfig {
            scenario: "collaborative-task".into(),
            scenarios_dir: PathBuf::from("/x/scenarios"),
            camera_position_base_m: [0.0; 3],
            camera_look_at_base_m: [1.0; 3],
            seed: 0,
            webcam: None,
        };
        assert_eq!(
            sim.scenario_path(),
            PathBuf::from("/x/scenarios/collaborative-task.toml")
        );
        sim.scenario = "mine.toml".into();
        assert_eq!(sim.scenario_path(), PathBuf::from("mine.toml"));
        sim.scenario = "/tmp/a/b".into();
        assert_eq!(sim.scenario_path(), PathBuf::from("/tmp/a/b"));
    }

    #[test]
    fn each_rule_names_its_field() {
        let sim = SimSourceConfig {
            scenario: "s".into(),
            scenarios_dir: PathBuf::from("/x"),
            camera_position_base_m: [0.0; 3],
            camera_look_at_base_m: [1.0; 3],
            seed: 0,
            webcam: None,
        };
        let good = CameraConfig {
            source: SourceKind::Sim,
            width_px: 640,
            height_px: 480,
            fps_hz: 30.0,
            pixel_format: PixelFormatName::Gray8,
            intrinsics_file: PathBuf::from("k.yaml"),
            device: None,
            file: None,
            sim: Some(sim.clone()),
        };
        good.validate().expect("valid");
        let field = |c: CameraConfig| c.validate().expect_err("refused").field;
        assert_eq!(
            field(CameraConfig {
                width_px: 8,
                ..good.clone()
            }),
            "camera.width_px"
        );
        assert_eq!(
            field(CameraConfig {
                fps_hz: f64::NAN,
                ..good.clone()
            }),
            "camera.fps_hz"
        );
        assert_eq!(
            field(CameraConfig {
                sim: None,
                ..good.clone()
            }),
            "camera.sim"
        );
        let near = SimSourceConfig {
            camera_look_at_base_m: [0.01, 0.0, 0.0],
            ..sim.clone()
        };
        assert_eq!(
            field(CameraConfig {
                sim: Some(near),
                ..good.clone()
            }),
            "camera.sim.camera_look_at_base_m"
        );
        let webcam = DeviceSourceConfig {
            device: "0".into(),
            fourcc: Some("MJPEG".into()),
            exposure: None,
            focus: None,
        };
        assert_eq!(
            field(CameraConfig {
                source: SourceKind::Device,
                device: Some(webcam),
                ..good.clone()
            }),
            "camera.device.fourcc"
        );
        let webcam = DeviceSourceConfig {
            device: "0".into(),
            fourcc: None,
            exposure: Some(2.5),
            focus: None,
        };
        assert_eq!(
            field(CameraConfig {
                source: SourceKind::Device,
                device: Some(webcam),
                ..good.clone()
            }),
            "camera.device.exposure"
        );
        assert_eq!(
            field(CameraConfig {
                source: SourceKind::File,
                ..good.clone()
            }),
            "camera.file"
        );
        // The webcam model: each rule names its field.
        let with = |w: WebcamConfig| CameraConfig {
            sim: Some(SimSourceConfig {
                webcam: Some(w),
                ..sim.clone()
            }),
            ..good.clone()
        };
        with(WebcamConfig::default())
            .validate()
            .expect("defaults valid");
        let d = WebcamConfig::default();
        for (w, name) in [
            (
                WebcamConfig {
                    exposure_s: 0.040,
                    ..d
                },
                "camera.sim.webcam.exposure_s",
            ),
            (
                WebcamConfig {
                    exposure_s: 0.0,
                    ..d
                },
                "camera.sim.webcam.exposure_s",
            ),
            (
                WebcamConfig {
                    readout_s: 0.034,
                    ..d
                },
                "camera.sim.webcam.readout_s",
            ),
            (
                WebcamConfig {
                    latency_s: 0.030,
                    ..d
                },
                "camera.sim.webcam.latency_s",
            ),
            (
                WebcamConfig {
                    noise_reference_exposure_s: f64::NAN,
                    ..d
                },
                "camera.sim.webcam.noise_reference_exposure_s",
            ),
            (
                WebcamConfig {
                    max_subsamples: 0,
                    ..d
                },
                "camera.sim.webcam.max_subsamples",
            ),
        ] {
            assert_eq!(field(with(w)), name);
        }
        // Ignored, like the rest of [camera.sim], under another source.
        CameraConfig {
            source: SourceKind::File,
            file: Some(FileSourceConfig {
                path: PathBuf::from("v.mp4"),
                pace: Pace::Fast,
                loop_playback: false,
            }),
            ..with(WebcamConfig {
                exposure_s: 1.0,
                ..d
            })
        }
        .validate()
        .expect("webcam ignored for a file source");
    }

    #[test]
    fn a_webcam_section_parses_with_defaults_and_refuses_unknown_fields() {
        let w: WebcamConfig = toml::from_str("exposure_s = 0.015").expect("parses");
        assert_eq!(w.exposure_s, 0.015);
        assert_eq!(w.readout_s, WebcamConfig::default().readout_s);
        assert!(toml::from_str::<WebcamConfig>("exposure_ms = 15").is_err());
        assert!((WebcamConfig::default().noise_gain() - (0.033f64 / 0.020).sqrt()).abs() < 1e-12);
    }
}
