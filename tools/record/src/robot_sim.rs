//! The robot of a replay with `--robot sim`: the UR controller simulator (`glide-ur-sim`, started
//! as the workcell file's arm, `glide_ur_sim::in_process::command_line`, as `start.sh --sim`
//! starts it) and `glide-device-io --no-wearable` driving it over RTDE for the
//! replay's instance. The replayed supervisor's and control's commands then move a simulated arm
//! whose states they see, instead of the recorded arm's states (which answered other commands).
//! The wearable's states still come from the recording, so device-io opens no wearable.
//!
//! Both are child processes that die with the player (`PR_SET_PDEATHSIG`) and are stopped by
//! it in the pipeline's order (device-io first, the controller last). No IPC here.

use std::ffi::OsString;
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use glide_runtime::process::{Output, Supervised};

/// The simulators' SCHED_FIFO priority, as `start.sh --sim` gives them (the watchdog's).
pub use glide_watchdog::SIMULATOR_REALTIME_PRIORITY;

/// Why the simulated robot could not be started.
#[derive(Debug, thiserror::Error)]
pub enum RobotSimError {
    /// A binary it needs is not beside glide-replay.
    #[error("{0} is missing (build with cargo build --release)")]
    Missing(PathBuf),
    /// A file or process could not be made.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The OS's words.
        source: std::io::Error,
    },
    /// A child could not be started.
    #[error(transparent)]
    Start(#[from] glide_runtime::process::ChildError),
    /// The workcell file cannot be used.
    #[error("the workcell file: {0}")]
    Config(String),
    /// A child ended or did not come up in time.
    #[error("{0}")]
    NotUp(String),
}

/// One child process with its log.
struct Proc {
    name: &'static str,
    child: Supervised,
    log: PathBuf,
    /// It has no SIGTERM handler of its own (the controller simulator): ending by it is clean.
    ends_by_sigterm: bool,
}

impl Proc {
    fn spawn(
        name: &'static str,
        program: &Path,
        args: &[OsString],
        log: PathBuf,
        realtime_priority: u8,
        ends_by_sigterm: bool,
    ) -> Result<Self, RobotSimError> {
        if !program.is_file() {
            return Err(RobotSimError::Missing(program.to_path_buf()));
        }
        // A refused priority: the normal scheduler (the replay's timing is then the machine's).
        let child = Supervised::start(program, args, Output::Log(&log), &[], realtime_priority)?;
        Ok(Self {
            name,
            child,
            log,
            ends_by_sigterm,
        })
    }

    fn exited(&mut self) -> Option<ExitStatus> {
        self.child.exited()
    }

    fn log_tail(&self) -> String {
        Supervised::tail_of(&self.log, 5)
    }

    /// SIGTERM, then SIGKILL after `grace`; its exit status if it stopped by itself.
    fn stop(&mut self, grace: Duration) -> Option<ExitStatus> {
        match self.child.stop(grace) {
            (status, false) => status,
            (_, true) => None,
        }
    }
}

/// The running controller simulator and device-io of a replay.
pub struct RobotSim {
    /// device-io first, the controller second (the stopping order).
    procs: Vec<Proc>,
    /// Where their logs and device-io's journal are.
    pub log_dir: PathBuf,
}

impl RobotSim {
    /// Starts the controller simulator for `config` (unless the file drives the arm in-process,
    /// inside device-io) and device-io for `instance` in front of it, logs and device-io's journal
    /// into `log_dir`. `bin_dir` holds the binaries (glide-replay's own folder).
    pub fn start(
        bin_dir: &Path,
        config: &Path,
        instance: &str,
        log_dir: &Path,
        device_io_priority: u8,
    ) -> Result<Self, RobotSimError> {
        std::fs::create_dir_all(log_dir).map_err(|source| RobotSimError::Io {
            what: format!("create {}", log_dir.display()),
            source,
        })?;
        let mut workcell = glide_config::WorkcellConfig::load(config)
            .map_err(|e| RobotSimError::Config(e.to_string()))?;
        workcell
            .apply_overrides(Some(instance), None)
            .map_err(|e| RobotSimError::Config(e.to_string()))?;
        // The controller simulator only when the file drives the arm over RTDE (otherwise
        // device-io steps the arm in-process), started as the file's arm.
        let ur_args: Vec<OsString> = match workcell.robot.driver {
            glide_device_io::params::RobotDriverKind::Rtde => {
                glide_ur_sim::in_process::command_line(&workcell.robot.arm_setup())
                    .into_iter()
                    .map(OsString::from)
                    .collect()
            }
            glide_device_io::params::RobotDriverKind::InProcess => Vec::new(),
        };
        let mut sim = Self {
            procs: Vec::new(),
            log_dir: log_dir.to_path_buf(),
        };
        let mut device_io_args: Vec<OsString> = vec![
            "--config".into(),
            config.into(),
            "--instance".into(),
            instance.into(),
            "--journal".into(),
            log_dir.join("device-io.jsonl").into(),
            "--no-wearable".into(),
        ];
        if !ur_args.is_empty() {
            let ports = log_dir.join("ur-sim.ports");
            let _ = std::fs::remove_file(&ports);
            let mut args = ur_args;
            args.extend(
                [
                    "--rtde-port",
                    "0",
                    "--script-port",
                    "0",
                    "--dashboard-port",
                    "0",
                    "--ports-file",
                ]
                .map(OsString::from),
            );
            args.push(ports.clone().into());
            let mut ur = Proc::spawn(
                "glide-ur-sim",
                &bin_dir.join("glide-ur-sim"),
                &args,
                log_dir.join("ur-sim.log"),
                SIMULATOR_REALTIME_PRIORITY,
                true,
            )?;
            if !ur
                .child
                .wait_for_file(&ports, Duration::from_secs(10), &|| false)
            {
                let tail = ur.log_tail();
                ur.stop(Duration::from_secs(1));
                return Err(RobotSimError::NotUp(format!(
                    "the UR controller simulator did not come up: {tail}"
                )));
            }
            device_io_args.extend(["--ur-ports-file".into(), ports.into()]);
            sim.procs.push(ur);
        }
        let device_io = Proc::spawn(
            "glide-device-io",
            &bin_dir.join("glide-device-io"),
            &device_io_args,
            log_dir.join("device-io.log"),
            device_io_priority,
            false,
        )?;
        sim.procs.insert(0, device_io);
        Ok(sim)
    }

    /// The first child that has ended, with its status and the end of its log.
    pub fn ended(&mut self) -> Option<String> {
        self.procs.iter_mut().find_map(|p| {
            p.exited()
                .map(|status| format!("{} ended ({status}): {}", p.name, p.log_tail()))
        })
    }

    /// Stops device-io, then the controller; names any that did not stop cleanly.
    pub fn stop(mut self) -> Vec<String> {
        let mut unclean = Vec::new();
        for p in &mut self.procs {
            match p.stop(Duration::from_secs(5)) {
                Some(status)
                    if status.success()
                        || (p.ends_by_sigterm && status.signal() == Some(libc::SIGTERM)) => {}
                Some(status) => {
                    unclean.push(format!("{} ended with {status}: {}", p.name, p.log_tail()))
                }
                None => unclean.push(format!("{} did not stop within 5 s (killed)", p.name)),
            }
        }
        self.procs.clear();
        unclean
    }
}

impl Drop for RobotSim {
    fn drop(&mut self) {
        for p in &mut self.procs {
            p.stop(Duration::from_secs(2));
        }
    }
}
