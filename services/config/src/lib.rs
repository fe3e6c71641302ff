//! The workcell configuration: one TOML file (`config/workcell.toml`) read by every stage and
//! tool. It is parsed strictly (unknown keys are errors, so a typo cannot silently fall back to
//! a default) and validated before any stage touches shared memory or hardware; every error
//! names the file, the field and what was expected.
//!
//! Relative paths in the file are relative to the folder the file is in.
//!
//! This crate is only the config: each section is owned, deserialised and validated by the
//! crate whose code uses it (`[camera]` by `glide-camera`, `[safety]` by `glide-supervisor`,
//! a stage's heartbeat timing by `glide-runtime`, ...); [`WorkcellConfig`] composes them and
//! checks only what spans sections. [`CommonArgs`] and [`AttachArgs`] are how a binary finds
//! the file.

use std::path::{Path, PathBuf};

use glide_camera::params::{CameraConfig, SourceKind};
use glide_camera::source::SourceSetup;
use glide_detector::DetectorConfig;
use glide_device_io::params::{RobotConfig, WearableConfig, WearableDriverKind};
use glide_runtime::{Fatal, journal};
use glide_vision::markers::{CalibrationConfig, MarkersConfig};

pub use glide_runtime::stage::StageTiming;
use serde::Deserialize;

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema.
    #[error("config file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message (it names the key and the line).
        message: String,
    },
    /// A field has a value that cannot be safe or cannot work.
    #[error("config file {path}: field `{field}` is {found}; expected {expected}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The dotted field name.
        field: String,
        /// The value found.
        found: String,
        /// What the field must be.
        expected: String,
    },
}

/// `[stages.<name>]` of a stage the watchdog launches: its heartbeat timing and its binary.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    /// The stage sends a heartbeat at least this often, seconds.
    pub heartbeat_period_s: f64,
    /// A stage silent for longer than this has missed its deadline, seconds.
    pub deadline_s: f64,
    /// The stage's program: a bare name is looked up in the watchdog's binary folder (its own
    /// folder unless `--bin-dir`); a path with a `/` is used as given (relative to this file).
    pub binary: PathBuf,
    /// Extra arguments after the ones the watchdog always passes (`--config`, `--instance`,
    /// `--journal`).
    #[serde(default)]
    pub args: Vec<String>,
    /// Real-time priority (SCHED_FIFO, 1–99) the watchdog gives the stage at launch; 0 (the
    /// default): the normal scheduler. Where the OS refuses it (no CAP_SYS_NICE or
    /// RLIMIT_RTPRIO), the stage runs on the normal scheduler and the watchdog says so.
    #[serde(default)]
    pub realtime_priority: u8,
}

impl StageConfig {
    /// The heartbeat timing alone.
    pub fn timing(&self) -> StageTiming {
        StageTiming {
            heartbeat_period_s: self.heartbeat_period_s,
            deadline_s: self.deadline_s,
        }
    }
}

/// `[stages]`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StagesConfig {
    /// The camera stage.
    pub camera: StageConfig,
    /// The detector stage.
    pub detector: StageConfig,
    /// The safety supervisor.
    pub supervisor: StageConfig,
    /// The controller.
    pub control: StageConfig,
    /// Device I/O.
    pub device_io: StageConfig,
    /// The watchdog's own heartbeat (device-io watches it through the override's freshness).
    pub watchdog: StageTiming,
}

impl StagesConfig {
    /// The stages the watchdog launches, in start order: consumers first, so each is
    /// listening when its input starts (device-io first: it holds the arm in FDCM until the
    /// watchdog releases it).
    pub fn launch_order(&self) -> [(ipc_types::StageId, &StageConfig); 5] {
        use ipc_types::StageId;
        [
            (StageId::DeviceIo, &self.device_io),
            (StageId::Supervisor, &self.supervisor),
            (StageId::Control, &self.control),
            (StageId::Detector, &self.detector),
            (StageId::Camera, &self.camera),
        ]
    }

    /// The config of `stage` (`None` for the watchdog, which nobody launches).
    pub fn get(&self, stage: ipc_types::StageId) -> Option<&StageConfig> {
        self.launch_order()
            .into_iter()
            .find(|(id, _)| *id == stage)
            .map(|(_, c)| c)
    }
}

/// `[record]`: what `glide-record` keeps free on its recording's file system.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordConfig {
    /// The recording stops, its file finished and complete, before the free space of its file
    /// system falls under this, MB (10^6 bytes); the room left is for the run's safety record
    /// (the stages' journals, `journal.jsonl`, `summary.json`, the logs).
    #[serde(default = "RecordConfig::default_min_free_mb")]
    pub min_free_mb: f64,
}

impl RecordConfig {
    /// 64 MB: a run's journals grow by about 1 KB a second across the stages (about 4 MB an
    /// hour, twice that with the merged `journal.jsonl`), the logs by less, and the recording
    /// writes a chunk of up to 1 MB at a time between two checks of the free space
    /// (`glide-record` checks every half second; at 13 MB a minute, 0.1 MB a check): room for
    /// hours of the record after the recording stops, on any disk a workcell PC has.
    fn default_min_free_mb() -> f64 {
        64.0
    }

    /// The bytes to keep free.
    pub fn min_free_bytes(&self) -> u64 {
        (self.min_free_mb * 1e6) as u64
    }
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            min_free_mb: Self::default_min_free_mb(),
        }
    }
}

/// The whole workcell file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkcellConfig {
    /// Root of every service name; two pipelines with different instances never meet.
    pub instance: String,
    /// `[camera]`.
    pub camera: CameraConfig,
    /// `[markers]`.
    pub markers: MarkersConfig,
    /// `[calibration]`.
    pub calibration: CalibrationConfig,
    /// `[detector]`.
    #[serde(default)]
    pub detector: DetectorConfig,
    /// `[stages]`.
    pub stages: StagesConfig,
    /// `[watchdog]` (owned by `glide-watchdog`).
    pub watchdog: glide_watchdog::params::WatchdogConfig,
    /// `[robot]`.
    pub robot: RobotConfig,
    /// `[wearable]`.
    pub wearable: WearableConfig,
    /// `[safety]`: the paper's thresholds and the trust limits (owned by `glide-supervisor`).
    pub safety: glide_supervisor::SafetyParams,
    /// `[orientation]`: the wearable's marker-orientation controller (owned by
    /// `glide-supervisor`).
    pub orientation: glide_supervisor::OrientationParams,
    /// `[control]`: the APF controller and its task (owned by `glide-control`).
    pub control: glide_control::ControlParams,
    /// `[separation]`: the bodies and speed and separation monitoring (owned by
    /// `glide-separation`).
    pub separation: glide_separation::SeparationParams,
    /// `[record]`: the recorder's floor of free disk space.
    #[serde(default)]
    pub record: RecordConfig,
    /// The file this was read from (set by [`WorkcellConfig::load`]).
    #[serde(skip)]
    pub source_path: PathBuf,
}

impl WorkcellConfig {
    /// The shipped workcell file, `config/workcell.toml` of this source tree: what the unit
    /// tests and the in-tree tools read ("tests read the shipped file").
    pub fn shipped_path() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/workcell.toml")
    }

    /// What the camera's source is opened from (`glide_camera::source::Source::open`).
    pub fn camera_source_setup(&self) -> SourceSetup<'_> {
        SourceSetup {
            camera: &self.camera,
            markers: &self.markers,
            person: self.separation.person,
            arm: self.arm_body(),
            config_path: &self.source_path,
        }
    }

    /// Reads, parses and validates `path`; relative paths inside become relative to its folder.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates `text` as if read from `path`.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let mut config: WorkcellConfig = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        config.source_path = path.to_owned();
        let dir = path.parent().unwrap_or_else(|| Path::new("."));
        config.resolve_paths(dir);
        config.validate()?;
        Ok(config)
    }

    fn resolve_paths(&mut self, dir: &Path) {
        let fix = |p: &mut PathBuf| {
            if p.is_relative() {
                *p = dir.join(&*p);
            }
        };
        self.camera.resolve_paths(dir);
        fix(&mut self.calibration.extrinsics_file);
        for stage in [
            &mut self.stages.camera,
            &mut self.stages.detector,
            &mut self.stages.supervisor,
            &mut self.stages.control,
            &mut self.stages.device_io,
        ] {
            if stage.binary.components().count() > 1 {
                fix(&mut stage.binary);
            }
        }
    }

    fn invalid(&self, field: &str, found: impl ToString, expected: &str) -> ConfigError {
        ConfigError::Invalid {
            path: self.source_path.clone(),
            field: field.to_owned(),
            found: found.to_string(),
            expected: expected.to_owned(),
        }
    }

    /// A section owner's refusal, with this file's path.
    fn owned(&self, e: glide_separation::ParamError) -> ConfigError {
        ConfigError::Invalid {
            path: self.source_path.clone(),
            field: e.field,
            found: e.found,
            expected: e.expected,
        }
    }

    /// A time checked by the sections' own rule (`glide_separation::check_seconds`), for the
    /// rules that span sections; `field` is `section.name`.
    fn check_range(
        &self,
        field: &str,
        value: f64,
        min: f64,
        max: f64,
        min_meaning: &str,
    ) -> Result<(), ConfigError> {
        let (section, name) = field.split_once('.').unwrap_or(("", field));
        glide_separation::check_seconds(section, name, value, min, max, min_meaning)
            .map_err(|e| self.owned(e))
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if let Err(e) = ipc_types::validate_instance_name(&self.instance) {
            return Err(self.invalid("instance", format!("'{}'", self.instance), &e.to_string()));
        }
        // Each section by its owner's rules (the field, value and rule come from there).
        let owned = |e| self.owned(e);
        self.camera.validate().map_err(owned)?;
        self.markers.validate().map_err(owned)?;
        self.detector.validate().map_err(owned)?;
        // At least a megabyte for the record, at most 10 TB (a disk smaller than the floor is
        // refused by the launcher, which knows the run folder).
        let floor = self.record.min_free_mb;
        if !(floor.is_finite() && (1.0..=1e7).contains(&floor)) {
            return Err(self.invalid(
                "record.min_free_mb",
                floor,
                "MB of free disk space from 1 to 10,000,000 (0 would let the recording take the room the safety record needs)",
            ));
        }

        let st = &self.stages;
        let named = [
            ("camera", st.camera.timing()),
            ("detector", st.detector.timing()),
            ("supervisor", st.supervisor.timing()),
            ("control", st.control.timing()),
            ("device_io", st.device_io.timing()),
            ("watchdog", st.watchdog),
        ];
        for (name, timing) in named {
            self.check_range(
                &format!("stages.{name}.heartbeat_period_s"),
                timing.heartbeat_period_s,
                0.0005,
                5.0,
                "half a millisecond",
            )?;
            self.check_range(
                &format!("stages.{name}.deadline_s"),
                timing.deadline_s,
                0.001,
                10.0,
                "a millisecond",
            )?;
            if timing.deadline_s <= timing.heartbeat_period_s {
                return Err(self.invalid(
                    &format!("stages.{name}.deadline_s"),
                    timing.deadline_s,
                    &format!(
                        "more than stages.{name}.heartbeat_period_s ({})",
                        timing.heartbeat_period_s
                    ),
                ));
            }
        }
        for (id, stage) in st.launch_order() {
            let name = id.as_str().replace('-', "_");
            if stage.binary.as_os_str().is_empty() {
                return Err(self.invalid(
                    &format!("stages.{name}.binary"),
                    "\"\"",
                    "the stage's program, e.g. \"glide-camera\"",
                ));
            }
            if stage.realtime_priority > 99 {
                return Err(self.invalid(
                    &format!("stages.{name}.realtime_priority"),
                    stage.realtime_priority,
                    "0 (normal scheduling) or a SCHED_FIFO priority from 1 to 99",
                ));
            }
        }
        self.validate_watchdog()?;
        self.validate_robot_and_safety()?;
        let frame_period = 1.0 / self.camera.fps_hz;
        if self.stages.camera.deadline_s <= frame_period {
            return Err(self.invalid(
                "stages.camera.deadline_s",
                self.stages.camera.deadline_s,
                &format!("more than one frame period ({frame_period:.4} s at camera.fps_hz)"),
            ));
        }
        Ok(())
    }

    fn validate_watchdog(&self) -> Result<(), ConfigError> {
        let w = &self.watchdog;
        let longest_deadline = self
            .stages
            .launch_order()
            .iter()
            .map(|(_, s)| s.deadline_s)
            .fold(0.0, f64::max);
        self.check_range(
            "watchdog.hold_s",
            w.hold_s,
            longest_deadline,
            60.0,
            "the longest stage deadline",
        )?;
        if !(w.restart_after_s.is_finite()
            && w.restart_after_s > longest_deadline
            && w.restart_after_s <= 60.0)
        {
            return Err(self.invalid(
                "watchdog.restart_after_s",
                w.restart_after_s,
                &format!(
                    "more than the longest stage deadline ({longest_deadline} s), at most 60 s"
                ),
            ));
        }
        // The section's own rules (start-up, back-off, stop), then what spans sections.
        w.validate().map_err(|e| self.owned(e))?;
        // A brief lateness is released sooner than any other own reason, never later.
        if self.robot.stale_recovery_s > w.hold_s {
            return Err(self.invalid(
                "robot.stale_recovery_s",
                self.robot.stale_recovery_s,
                &format!("at most watchdog.hold_s ({} s)", w.hold_s),
            ));
        }
        // A watchdog gap longer than device-io's override deadline has already stopped the arm:
        // it must count as the watchdog's own fault, so the release waits a hold time.
        let own = self.stages.watchdog.deadline_s;
        if own > self.robot.override_deadline_s {
            return Err(self.invalid(
                "stages.watchdog.deadline_s",
                own,
                &format!(
                    "at most robot.override_deadline_s ({} s)",
                    self.robot.override_deadline_s
                ),
            ));
        }
        let half = self.robot.override_deadline_s / 2.0;
        if !(w.override_period_s.is_finite()
            && w.override_period_s >= 0.001
            && w.override_period_s <= half)
        {
            // One late override must not yet be a stale one.
            return Err(self.invalid(
                "watchdog.override_period_s",
                w.override_period_s,
                &format!("0.001 s to half of robot.override_deadline_s ({half} s)"),
            ));
        }
        let highest_stage = self
            .stages
            .launch_order()
            .iter()
            .map(|(_, s)| s.realtime_priority)
            .max()
            .unwrap_or(0);
        if w.realtime_priority > 99 || (highest_stage > 0 && w.realtime_priority <= highest_stage) {
            return Err(self.invalid(
                "watchdog.realtime_priority",
                w.realtime_priority,
                &format!("a SCHED_FIFO priority up to 99 above every stage's (the highest stages.*.realtime_priority is {highest_stage}), so a real-time stage cannot starve the watchdog"),
            ));
        }
        Ok(())
    }

    fn validate_robot_and_safety(&self) -> Result<(), ConfigError> {
        let r = &self.robot;
        let cycle = r.cycle_s();
        // Each section by its owner's rules, then what spans sections.
        let owned = |e| self.owned(e);
        r.validate().map_err(owned)?;
        self.wearable.validate().map_err(owned)?;
        let s = &self.safety;
        s.validate().map_err(owned)?;
        self.check_range(
            "safety.max_hand_age_s",
            s.max_hand_age_s,
            1.0 / self.camera.fps_hz,
            0.5,
            "one camera frame",
        )?;
        self.check_range(
            "safety.max_robot_state_age_s",
            s.max_robot_state_age_s,
            2.0 * cycle,
            0.1,
            "two controller cycles",
        )?;
        self.orientation.validate().map_err(owned)?;
        let c = &self.control;
        c.validate(s).map_err(owned)?;
        self.check_range(
            "control.max_safety_age_s",
            c.max_safety_age_s,
            2.0 * cycle,
            0.1,
            "two controller cycles",
        )?;
        if c.command_valid_s > r.command_deadline_s {
            return Err(self.invalid(
                "control.command_valid_s",
                c.command_valid_s,
                &format!(
                    "at most robot.command_deadline_s ({})",
                    r.command_deadline_s
                ),
            ));
        }
        self.validate_separation()
    }

    /// The arm's body model: the kinematics with the configured tool, the model's side
    /// offsets and `[separation.arm]`'s radii.
    pub fn arm_body(&self) -> glide_separation::ArmBody {
        let arm = self
            .robot
            .model
            .kinematics()
            .with_tcp_offset(&self.robot.tcp_offset);
        glide_separation::ArmBody::new(arm, self.robot.model.link_offsets(), self.separation.arm)
    }

    /// The separation monitor's model of this workcell: the arm's body, the person's, speed
    /// and separation monitoring, `d_ACT`, the camera's frame period, the controller's cycle
    /// and the robot program's stop deceleration.
    pub fn monitor_model(&self) -> glide_separation::MonitorModel {
        glide_separation::MonitorModel {
            arm: self.arm_body(),
            person: self.separation.person,
            ssm: self.separation.ssm,
            d_act_m: self.safety.d_act_m,
            frame_period_s: 1.0 / self.camera.fps_hz,
            cycle_s: 1.0 / self.robot.rate_hz,
            stop_decel_rad_s2: glide_rtde::program::STOP_DECEL_RAD_S2,
        }
    }

    /// `[separation]` by its own rules, then what spans sections: `d_ACT` must cover the
    /// protective distance of a still hand with the arm at `control.max_tcp_speed_m_s` and the
    /// reaction at its bound, or the paper's threshold would promise what the stopping model
    /// cannot keep.
    fn validate_separation(&self) -> Result<(), ConfigError> {
        self.separation
            .validate()
            .map_err(|e| ConfigError::Invalid {
                path: self.source_path.clone(),
                field: e.field,
                found: e.found,
                expected: e.expected,
            })?;
        let ssm = &self.separation.ssm;
        // A simulated webcam whose own latency leaves no room under the reaction bound would
        // hold the pipeline late (FDCM) for the whole run: say so at start instead.
        if let Some(webcam) = self
            .camera
            .sim
            .as_ref()
            .and_then(|s| s.webcam.as_ref())
            .filter(|_| self.camera.source == SourceKind::Sim)
            && webcam.latency_s >= ssm.max_reaction_s
        {
            return Err(self.invalid(
                "camera.sim.webcam.latency_s",
                webcam.latency_s,
                &format!(
                    "less than separation.ssm.max_reaction_s = {} s (the capture -> command latency the thresholds hold for; the camera's own latency is part of it)",
                    ssm.max_reaction_s
                ),
            ));
        }
        let still = glide_separation::ssm::still_hand_protective_distance(
            ssm,
            glide_rtde::program::STOP_DECEL_RAD_S2,
            1.0 / self.camera.fps_hz,
            1.0 / self.robot.rate_hz,
            self.control.max_tcp_speed_m_s,
        );
        if self.safety.d_act_m < still.s_p_m {
            return Err(self.invalid(
                "safety.d_act_m",
                self.safety.d_act_m,
                &format!(
                    "at least {:.3} m: the protective separation distance of a still hand with the arm at control.max_tcp_speed_m_s = {} m/s, the reaction at separation.ssm.max_reaction_s = {} s plus a frame and a cycle (S_r {:.3} + S_s {:.3} + C {:.3} + Z_r {:.3} m)",
                    still.s_p_m, self.control.max_tcp_speed_m_s, ssm.max_reaction_s, still.s_r_m, still.s_s_m, still.c_m, still.z_r_m
                ),
            ));
        }
        Ok(())
    }

    /// Applies command-line overrides: another instance name (tests run pipelines side by
    /// side), another scenario for the simulated workcell.
    pub fn apply_overrides(
        &mut self,
        instance: Option<&str>,
        scenario: Option<&str>,
    ) -> Result<(), ConfigError> {
        if let Some(instance) = instance {
            self.instance = instance.to_owned();
        }
        if let Some(scenario) = scenario {
            match self.camera.sim.as_mut() {
                Some(sim) => sim.scenario = scenario.to_owned(),
                None => {
                    return Err(self.invalid("camera.sim.scenario", format!("'{scenario}' given on the command line"), "a [camera.sim] section (--scenario only applies to the simulated workcell)"));
                }
            }
        }
        self.validate()
    }

    /// Every file the config names and the pipeline will open, checked before anything
    /// starts: the intrinsics, the extrinsics, the scenario (`source = "sim"`), the video or
    /// image folder (`source = "file"`); the wearable's port is
    /// [`WorkcellConfig::check_wearable_port`]. Each missing one is named with its field.
    pub fn check_files(&self) -> Result<(), ConfigError> {
        let missing = |field: &str, path: &Path, what: &str| -> Result<(), ConfigError> {
            if path.exists() {
                Ok(())
            } else {
                Err(self.invalid(
                    field,
                    format!("'{}'", path.display()),
                    &format!("{what} that exists (it does not)"),
                ))
            }
        };
        missing(
            "camera.intrinsics_file",
            &self.camera.intrinsics_file,
            "an intrinsics file",
        )?;
        missing(
            "calibration.extrinsics_file",
            &self.calibration.extrinsics_file,
            "an extrinsics file",
        )?;
        match self.camera.source {
            SourceKind::Sim => {
                if let Some(sim) = &self.camera.sim {
                    let path = sim.scenario_path();
                    if !path.is_file() {
                        return Err(self.invalid(
                            "camera.sim.scenario",
                            format!("'{}' ({})", sim.scenario, path.display()),
                            &format!("a scenario name in {} or a scenario file (that file does not exist)", sim.scenarios_dir.display()),
                        ));
                    }
                }
            }
            SourceKind::File => {
                if let Some(file) = &self.camera.file {
                    missing(
                        "camera.file.path",
                        &file.path,
                        "a video file or image folder",
                    )?;
                }
            }
            SourceKind::Device => {}
        }
        Ok(())
    }

    /// The serial port of a real wearable (`wearable.driver = "serial"`), which only device-io
    /// opens, checked before anything starts.
    pub fn check_wearable_port(&self) -> Result<(), ConfigError> {
        if self.wearable.driver == WearableDriverKind::Serial
            && !Path::new(&self.wearable.port).exists()
        {
            return Err(self.invalid("wearable.port", format!("'{}'", self.wearable.port), "a serial port that exists (it does not: is the wearable paired and bound, e.g. rfcomm bind?)"));
        }
        Ok(())
    }

    pub fn max_frame_bytes(&self) -> usize {
        self.camera.width_px as usize
            * self.camera.height_px as usize
            * self.camera.pixel_format.wire().bytes_per_pixel()
    }
}

impl From<ConfigError> for Fatal {
    fn from(e: ConfigError) -> Self {
        Fatal::bad_input(e)
    }
}

/// How a tool names the running pipeline it attaches to (`latency-probe`, `glide-record`), to
/// `#[command(flatten)]` into its arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct AttachArgs {
    /// The pipeline's instance name (default: the instance of --config).
    #[arg(long)]
    pub instance: Option<String>,
    /// The workcell file naming the instance.
    #[arg(long, default_value = "config/workcell.toml")]
    pub config: std::path::PathBuf,
}

impl AttachArgs {
    /// `--instance` when given, else the one the workcell file names.
    pub fn instance(&self) -> Result<String, Fatal> {
        match &self.instance {
            Some(i) => Ok(i.clone()),
            None => Ok(WorkcellConfig::load(&self.config)
                .map_err(|e| {
                    Fatal::bad_input(format!("{e} (or name the pipeline with --instance)"))
                })?
                .instance),
        }
    }
}

/// The command-line arguments every stage and tool shares, to `#[command(flatten)]` into its
/// own.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// The workcell configuration file.
    #[arg(long, default_value = "config/workcell.toml")]
    pub config: std::path::PathBuf,
    /// Run under another instance name than the config's (service names are rooted at it).
    #[arg(long)]
    pub instance: Option<String>,
    /// Append the stage's safety-relevant events to this JSON-lines journal.
    #[arg(long)]
    pub journal: Option<std::path::PathBuf>,
    /// Check the config this stage would run with (the file, every file it names, and what
    /// the stage loads before it starts), say so and exit: 0 when it would start, 2 when not.
    /// Nothing is opened in shared memory and no hardware is touched.
    #[arg(long)]
    pub check_config: bool,
}

impl CommonArgs {
    /// Loads the config and applies `--instance`, plus a scenario override when given.
    pub fn load(&self, scenario: Option<&str>) -> Result<WorkcellConfig, ConfigError> {
        let mut config = WorkcellConfig::load(&self.config)?;
        config.apply_overrides(self.instance.as_deref(), scenario)?;
        Ok(config)
    }

    /// For `--check-config`: every file `config` names, then `stage_check` (what the stage
    /// loads before it starts, e.g. the camera's scenario); prints what passed.
    pub fn check(
        &self,
        program: &str,
        config: &WorkcellConfig,
        stage_check: impl FnOnce(&WorkcellConfig) -> Result<(), Fatal>,
    ) -> Result<(), Fatal> {
        config.check_files()?;
        stage_check(config)?;
        println!(
            "{program}: config {} checked: it would start",
            config.source_path.display()
        );
        Ok(())
    }

    /// Opens `--journal` for `stage` of the pipeline `config` runs (a journal that records
    /// nothing without it).
    pub fn open_journal(
        &self,
        stage: &'static str,
        config: &WorkcellConfig,
    ) -> Result<journal::Journal, Fatal> {
        journal::Journal::open(self.journal.as_deref(), stage, &config.instance)
            .map_err(Fatal::bad_input)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped workcell file parses and validates.
    #[test]
    fn shipped_config_is_valid() {
        let path = WorkcellConfig::shipped_path();
        let config = WorkcellConfig::load(&path).expect("config/workcell.toml is valid");
        assert_eq!(config.camera.source, SourceKind::Sim);
        assert!(
            config.camera.intrinsics_file.is_absolute()
                || config
                    .camera
                    .intrinsics_file
                    .starts_with(path.parent().unwrap_or(Path::new(".")))
        );
    }

    fn shipped_text() -> String {
        let path = WorkcellConfig::shipped_path();
        std::fs::read_to_string(path).expect("config/workcell.toml is readable")
    }

    fn parse_with(from: &str, to: &str) -> Result<WorkcellConfig, ConfigError> {
        let text = shipped_text();
        assert!(text.contains(from), "the shipped config has `{from}`");
        WorkcellConfig::parse(&text.replacen(from, to, 1), Path::new("/cfg/workcell.toml"))
    }

    fn expect_invalid(from: &str, to: &str, field: &str) {
        match parse_with(from, to) {
            Err(ConfigError::Invalid { field: f, path, .. }) => {
                assert_eq!(f, field);
                assert_eq!(path, Path::new("/cfg/workcell.toml"));
            }
            other => panic!("expected an invalid `{field}`, got {other:?}"),
        }
    }

    #[test]
    fn unsafe_or_broken_values_are_refused_with_their_field() {
        expect_invalid("side_m = 0.08", "side_m = 0.0", "markers.hand.side_m");
        expect_invalid("fps_hz = 30.0", "fps_hz = -1.0", "camera.fps_hz");
        expect_invalid("instance = \"workcell\"", "instance = \"a b\"", "instance");
        expect_invalid("id = 7", "id = 500", "markers.hand.id");
        // A tool in millimetres, or not a number: control would steer a point nowhere near it.
        let no_tool = "tcp_offset = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]";
        expect_invalid(
            no_tool,
            "tcp_offset = [0.0, 0.0, 150.0, 0.0, 0.0, 0.0]",
            "robot.tcp_offset",
        );
        expect_invalid(
            no_tool,
            "tcp_offset = [0.0, 0.0, nan, 0.0, 0.0, 0.0]",
            "robot.tcp_offset",
        );
        expect_invalid(
            no_tool,
            "tcp_offset = [0.0, 0.0, 0.15, 0.0, 0.0, 90.0]",
            "robot.tcp_offset",
        );
        let tool = parse_with(no_tool, "tcp_offset = [0.0, 0.0, 0.15, 0.0, 0.0, 1.57]")
            .expect("a gripper's TCP is valid");
        assert_eq!(tool.robot.tcp_offset, [0.0, 0.0, 0.15, 0.0, 0.0, 1.57]);
    }

    #[test]
    fn a_simulated_webcam_is_refused_where_its_timing_cannot_work() {
        let seed = "seed = 1\n";
        let webcam = |body: &str| format!("seed = 1\n[camera.sim.webcam]\n{body}\n");
        // Its own latency past the reaction bound: the pipeline would be late all run.
        expect_invalid(
            seed,
            &webcam("latency_s = 0.2"),
            "camera.sim.webcam.latency_s",
        );
        // An exposure longer than the frame period (33 ms at 30 Hz).
        expect_invalid(
            seed,
            &webcam("exposure_s = 0.05"),
            "camera.sim.webcam.exposure_s",
        );
        // The defaults are a camera that works.
        let ok = parse_with(seed, &webcam("")).expect("the webcam's defaults are valid");
        assert!(ok.camera.sim.and_then(|s| s.webcam).is_some());
    }

    #[test]
    fn watchdog_limits_that_cannot_work_are_refused() {
        // A stage killed before it can even be late, or released before a stall is over.
        expect_invalid(
            "restart_after_s = 1.0",
            "restart_after_s = 0.1",
            "watchdog.restart_after_s",
        );
        expect_invalid("hold_s = 1.0", "hold_s = 0.05", "watchdog.hold_s");
        let text = shipped_text()
            .replacen("hold_s = 1.0", "hold_s = 0.3", 1)
            .replacen("stale_recovery_s = 0.1", "stale_recovery_s = 0.5", 1);
        match WorkcellConfig::parse(&text, Path::new("/cfg/workcell.toml")) {
            Err(ConfigError::Invalid { field, .. }) => assert_eq!(field, "robot.stale_recovery_s"),
            other => panic!("a brief lateness held longer than the hold: {other:?}"),
        }
        // One late override must not already be a stale one at device-io.
        expect_invalid(
            "override_period_s = 0.02",
            "override_period_s = 0.08",
            "watchdog.override_period_s",
        );
        expect_invalid(
            "backoff_max_s = 8.0",
            "backoff_max_s = 0.1",
            "watchdog.backoff_max_s",
        );
        expect_invalid(
            "heartbeat_period_s = 0.02\ndeadline_s = 0.1\n",
            "heartbeat_period_s = 0.02\ndeadline_s = 0.15\n",
            "stages.watchdog.deadline_s",
        );
        // A deadline within the stage's own period would fire on every beat.
        expect_invalid(
            "deadline_s = 0.2\nbinary = \"glide-control\"",
            "deadline_s = 0.02\nbinary = \"glide-control\"",
            "stages.control.deadline_s",
        );
        expect_invalid(
            "binary = \"glide-camera\"",
            "binary = \"\"",
            "stages.camera.binary",
        );
        // No real-time stage may run at or above the watchdog that would stop it.
        expect_invalid(
            "realtime_priority = 30",
            "realtime_priority = 25",
            "watchdog.realtime_priority",
        );
        expect_invalid(
            "realtime_priority = 30",
            "realtime_priority = 0",
            "watchdog.realtime_priority",
        );
        expect_invalid(
            "binary = \"glide-control\"\nrealtime_priority = 20",
            "binary = \"glide-control\"\nrealtime_priority = 120",
            "stages.control.realtime_priority",
        );
    }

    #[test]
    fn unknown_keys_and_dictionaries_are_parse_errors() {
        let err = parse_with("fps_hz = 30.0", "fps_hz = 30.0\nfsp = 3").expect_err("typo refused");
        assert!(err.to_string().contains("fsp"), "{err}");
        let err = parse_with(
            "dictionary = \"DICT_4X4_50\"",
            "dictionary = \"DICT_9X9_1\"",
        )
        .expect_err("unknown dictionary refused");
        assert!(err.to_string().contains("DICT_9X9_1"), "{err}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let err =
            WorkcellConfig::load(Path::new("/nonexistent/workcell.toml")).expect_err("no file");
        assert!(
            err.to_string().contains("/nonexistent/workcell.toml"),
            "{err}"
        );
    }

    /// `[camera.device]` exposure and focus: optional, whole driver units.
    #[test]
    fn device_exposure_and_focus_are_optional_whole_numbers() {
        let device = |extra: &str| {
            let text = shipped_text()
                .replacen("source = \"sim\"", "source = \"device\"", 1)
                .replacen(
                    "\nfourcc = \"MJPG\"\n",
                    &format!("\nfourcc = \"MJPG\"\n{extra}\n"),
                    1,
                );
            WorkcellConfig::parse(&text, Path::new("/cfg/workcell.toml"))
        };
        let plain = device("").expect("a device config without exposure or focus parses");
        let dev = plain.camera.device.expect("[camera.device]");
        assert_eq!((dev.exposure, dev.focus), (None, None));
        let locked = device("exposure = 150\nfocus = 0").expect("whole exposure and focus parse");
        let dev = locked.camera.device.expect("[camera.device]");
        assert_eq!((dev.exposure, dev.focus), (Some(150.0), Some(0.0)));
        for (extra, field) in [
            ("exposure = 0", "camera.device.exposure"),
            ("exposure = 15.5", "camera.device.exposure"),
            ("focus = -5", "camera.device.focus"),
        ] {
            match device(extra) {
                Err(ConfigError::Invalid { field: f, .. }) => assert_eq!(f, field, "{extra}"),
                other => panic!("{extra}: expected an invalid {field}, got {other:?}"),
            }
        }
    }

    #[test]
    fn every_file_the_config_names_must_exist() {
        let mut shipped = match WorkcellConfig::load(&WorkcellConfig::shipped_path()) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        assert!(shipped.check_files().is_ok(), "{:?}", shipped.check_files());
        // The shipped file's Bluetooth port is on the workcell only; start.sh --sim replaces it
        // with the simulator's pty, as this does with a path that exists.
        let message = shipped
            .check_wearable_port()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            Path::new(&shipped.wearable.port).exists() || message.contains("wearable.port"),
            "{message}"
        );
        shipped.wearable.port = "/dev/null".into();
        assert!(shipped.check_wearable_port().is_ok());
        let mut nosuch = shipped.clone();
        if let Err(e) = nosuch.apply_overrides(None, Some("nosuch")) {
            panic!("{e}");
        }
        let message = nosuch
            .check_files()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            message.contains("camera.sim.scenario")
                && message.contains("nosuch.toml")
                && message.contains("does not exist"),
            "{message}"
        );
        let mut no_intrinsics = shipped;
        no_intrinsics.camera.intrinsics_file = PathBuf::from("/nonexistent/intrinsics.yaml");
        let message = no_intrinsics
            .check_files()
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default();
        assert!(
            message.contains("camera.intrinsics_file")
                && message.contains("/nonexistent/intrinsics.yaml"),
            "{message}"
        );
    }
}
