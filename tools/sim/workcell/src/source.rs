//! The simulated camera behind the camera's own interface (`glide_camera::source::FrameSource`),
//! and the source a workcell file names: the simulated workcell or one of the camera's real
//! sources.

use std::path::PathBuf;

use glide_camera::params::SourceKind;
use glide_camera::source::{FrameSource, Grab, Source, SourceError, SourceSetup};
use glide_vision::{CameraIntrinsics, pose};
use ipc_types::PixelFormat;
use opencv::core::ToOutputArray;
use opencv::prelude::MatTraitConst;

use crate::scenario::Scenario;
use crate::sim::SimWorkcell;

/// A scenario or render failure, as the camera's error.
fn simulated(e: impl std::error::Error + Send + Sync + 'static) -> SourceError {
    SourceError::Simulated(Box::new(e))
}

/// The simulated workcell, at scenario time `index / fps`.
pub struct SimSource {
    workcell: SimWorkcell,
    fps_hz: f64,
    scenario_path: PathBuf,
}

impl SimSource {
    /// Opens the scenario and builds the renderer from the config.
    pub fn open(setup: &SourceSetup) -> Result<Self, SourceError> {
        let sim = setup.camera.sim.as_ref().ok_or_else(|| SourceError::MissingSection(setup.config_path.to_owned()))?;
        let intrinsics = CameraIntrinsics::load_for(&setup.camera.intrinsics_file, setup.camera.width_px, setup.camera.height_px)?;
        let scenario_path = sim.scenario_path();
        let scenario = Scenario::load(&scenario_path).map_err(simulated)?;
        let camera_in_base = pose::camera_looking_at(sim.camera_position_base_m, sim.camera_look_at_base_m);
        let workcell = SimWorkcell::new(&intrinsics, camera_in_base, setup.markers, scenario, setup.person, sim.seed).map_err(simulated)?;
        Ok(Self { workcell, fps_hz: setup.camera.fps_hz, scenario_path })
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
        Ok(Grab::Frame(Some(self.workcell.render_at(t_s, out, format).map_err(simulated)?)))
    }
    fn self_paced(&self) -> bool {
        false
    }
    fn describe(&self) -> String {
        format!("simulated workcell, scenario {}", self.scenario_path.display())
    }
}

impl SimSource {
    /// Tells the simulated marker where the wearable's servos are: the orientation control
    /// loop closes through the rendered image.
    pub fn set_wearable_servos(&mut self, servo_rad: [f64; 2]) {
        self.workcell.set_servo_angles(servo_rad);
    }
}

/// The source `camera.source` names: the simulated workcell, or a webcam or file of the
/// camera's own.
pub enum WorkcellSource {
    /// The simulated workcell.
    Simulated(SimSource),
    /// A webcam or a file.
    Camera(Source),
}

impl WorkcellSource {
    /// Opens the source `setup.camera` names.
    pub fn open(setup: &SourceSetup) -> Result<Self, SourceError> {
        Ok(match setup.camera.source {
            SourceKind::Sim => WorkcellSource::Simulated(SimSource::open(setup)?),
            SourceKind::Device | SourceKind::File => WorkcellSource::Camera(Source::open(setup)?),
        })
    }

    /// What the camera loads before it starts, for `--check-config`: the simulated workcell
    /// (intrinsics and scenario) as it would be opened, else the camera's own check.
    pub fn check(setup: &SourceSetup) -> Result<(), SourceError> {
        match setup.camera.source {
            SourceKind::Sim => SimSource::open(setup).map(drop),
            SourceKind::Device | SourceKind::File => glide_camera::source::check(setup),
        }
    }

    /// Tells the simulated workcell where the wearable's servos are (no effect on a camera or
    /// a file).
    pub fn set_wearable_servos(&mut self, servo_rad: [f64; 2]) {
        if let WorkcellSource::Simulated(s) = self {
            s.set_wearable_servos(servo_rad);
        }
    }

    /// True for the simulated workcell.
    pub fn is_sim(&self) -> bool {
        matches!(self, WorkcellSource::Simulated(_))
    }
}

impl FrameSource for WorkcellSource {
    fn grab(&mut self, index: u64, out: &mut (impl ToOutputArray + MatTraitConst), format: PixelFormat) -> Result<Grab, SourceError> {
        match self {
            WorkcellSource::Simulated(s) => s.grab(index, out, format),
            WorkcellSource::Camera(s) => s.grab(index, out, format),
        }
    }
    fn self_paced(&self) -> bool {
        match self {
            WorkcellSource::Simulated(s) => s.self_paced(),
            WorkcellSource::Camera(s) => s.self_paced(),
        }
    }
    fn describe(&self) -> String {
        match self {
            WorkcellSource::Simulated(s) => s.describe(),
            WorkcellSource::Camera(s) => s.describe(),
        }
    }
    fn sensor_stamp_ns(&mut self, now_ns: u64) -> Option<u64> {
        match self {
            WorkcellSource::Simulated(s) => s.sensor_stamp_ns(now_ns),
            WorkcellSource::Camera(s) => s.sensor_stamp_ns(now_ns),
        }
    }
}
