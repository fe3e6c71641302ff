//! The simulated workcell's hardware (`--sim`): the UR controller simulator (RTDE, program
//! upload) and the wearable on a pseudo-terminal, each only when the config drives that device
//! through its real driver. They stand where the robot and the wearable stand: outside the
//! pipeline, started before it and stopped after it (the robot is in FDCM by then).
//!
//! They run at [`SIMULATOR_REALTIME_PRIORITY`] (its documentation says why); where SCHED_FIFO
//! is refused (no root, CAP_SYS_NICE or RLIMIT_RTPRIO), on the normal scheduler, said once.

use glide_runtime::{say, say_err};
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::time::Duration;

use glide_config::WorkcellConfig;
use glide_device_io::params::{RobotDriverKind, WearableDriverKind};
use glide_ur_sim::in_process::command_line;
use glide_watchdog::SIMULATOR_REALTIME_PRIORITY;

use glide_runtime::process::{ChildError, Output, Supervised};

/// How long a simulator has to come up (its ports file or its pty link).
const COME_UP: Duration = Duration::from_secs(10);

/// A simulator that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// Its binary is not built.
    #[error("{0} is missing (build with cargo build --release)")]
    Missing(PathBuf),
    /// It did not come up.
    #[error("the {what} did not come up; see {}", log.display())]
    NotUp { what: &'static str, log: PathBuf },
    /// It could not be started.
    #[error(transparent)]
    Child(#[from] ChildError),
}

/// The controller simulator's arguments for `config`'s arm, `None` when device-io drives the
/// arm in-process (no controller to simulate).
pub fn ur_sim_args(config: &WorkcellConfig) -> Option<Vec<String>> {
    let r = &config.robot;
    (r.driver == RobotDriverKind::Rtde).then(|| command_line(&r.arm_setup()))
}

/// The wearable simulator's arguments for `config`, its pty link at `link`; `None` when
/// device-io runs the wearable in-process.
pub fn wearable_sim_args(config: &WorkcellConfig, link: &Path) -> Option<Vec<OsString>> {
    (config.wearable.driver == WearableDriverKind::Serial).then(|| {
        vec![
            "--firmware-version".into(),
            config.wearable.firmware_version.to_string().into(),
            "--link".into(),
            link.into(),
        ]
    })
}

/// The running simulators.
pub struct Simulators {
    procs: Vec<(&'static str, Supervised)>,
    pid_dir: PathBuf,
    /// What the watchdog passes on to device-io to reach them.
    pub watchdog_args: Vec<OsString>,
}

impl Simulators {
    /// None yet: simulators go into `<run_dir>/pids/`.
    pub fn none(run_dir: &Path) -> Self {
        Self {
            procs: Vec::new(),
            pid_dir: run_dir.join("pids"),
            watchdog_args: Vec::new(),
        }
    }

    /// Starts the simulators `config` needs from `bin_dir`, their logs and files in `run_dir`;
    /// `extra_ur_args` go to the controller simulator (tests: e.g. `--stream-divisor 10`).
    /// Gives up waiting when `stopping()` turns true. On an error the ones started are stopped.
    pub fn start(
        config: &WorkcellConfig,
        bin_dir: &Path,
        run_dir: &Path,
        extra_ur_args: &[String],
        stopping: &dyn Fn() -> bool,
    ) -> Result<Self, SimError> {
        let mut sims = Self::none(run_dir);
        if let Err(e) = sims.start_each(config, bin_dir, run_dir, extra_ur_args, stopping) {
            sims.stop();
            return Err(e);
        }
        Ok(sims)
    }

    fn start_each(
        &mut self,
        config: &WorkcellConfig,
        bin_dir: &Path,
        run_dir: &Path,
        extra_ur_args: &[String],
        stopping: &dyn Fn() -> bool,
    ) -> Result<(), SimError> {
        if let Some(args) = ur_sim_args(config) {
            let ports = run_dir.join("ur-sim.ports");
            let _ = std::fs::remove_file(&ports);
            let mut args: Vec<OsString> = args
                .into_iter()
                .chain(extra_ur_args.iter().cloned())
                .map(OsString::from)
                .collect();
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
            let log = run_dir.join("ur-sim.log");
            self.spawn(
                "ur-sim",
                "UR controller simulator",
                &bin_dir.join("glide-ur-sim"),
                &args,
                &log,
                &ports,
                stopping,
            )?;
            self.watchdog_args
                .extend(["--ur-ports-file".into(), ports.clone().into()]);
            let listed = std::fs::read_to_string(&ports)
                .unwrap_or_default()
                .split_whitespace()
                .collect::<Vec<_>>()
                .join(" ");
            say!(
                "start.sh: UR controller simulator on {listed} (log {})",
                log.display()
            );
        }
        let link = run_dir.join("wearable.tty");
        if let Some(args) = wearable_sim_args(config, &link) {
            let log = run_dir.join("wearable-sim.log");
            self.spawn(
                "wearable-sim",
                "wearable simulator",
                &bin_dir.join("glide-wearable-sim"),
                &args,
                &log,
                &link,
                stopping,
            )?;
            self.watchdog_args
                .extend(["--wearable-port".into(), link.clone().into()]);
            say!(
                "start.sh: wearable simulator on {} (log {})",
                link.display(),
                log.display()
            );
        }
        Ok(())
    }

    /// Starts one simulator and waits for it to make `up_file`.
    #[allow(clippy::too_many_arguments)]
    fn spawn(
        &mut self,
        name: &'static str,
        what: &'static str,
        program: &Path,
        args: &[OsString],
        log: &Path,
        up_file: &Path,
        stopping: &dyn Fn() -> bool,
    ) -> Result<(), SimError> {
        if !program.is_file() {
            return Err(SimError::Missing(program.to_owned()));
        }
        let mut proc = Supervised::start(
            program,
            args,
            Output::Log(log),
            &[],
            SIMULATOR_REALTIME_PRIORITY,
        )?;
        if !proc.realtime() && self.procs.is_empty() {
            say_err!(
                "start.sh: SCHED_FIFO refused; the simulators run on the normal scheduler (a busy machine can starve them)"
            );
        }
        let _ = std::fs::create_dir_all(&self.pid_dir);
        let _ = std::fs::write(
            self.pid_dir.join(format!("{name}.pid")),
            format!("{}\n", proc.pid()),
        );
        let up = proc.wait_for_file(up_file, COME_UP, stopping);
        self.procs.push((name, proc));
        if up {
            Ok(())
        } else {
            Err(SimError::NotUp {
                what,
                log: log.to_owned(),
            })
        }
    }

    /// Stops every simulator (SIGTERM, SIGKILL after 5 s) and removes their pid files.
    pub fn stop(&mut self) {
        for (_, p) in &mut self.procs {
            p.signal(libc::SIGTERM);
        }
        for (name, mut p) in self.procs.drain(..) {
            p.stop(Duration::from_secs(5));
            let _ = std::fs::remove_file(self.pid_dir.join(format!("{name}.pid")));
        }
    }
}

impl Drop for Simulators {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped() -> WorkcellConfig {
        WorkcellConfig::load(
            &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/workcell.toml"),
        )
        .expect("shipped config")
    }

    #[test]
    fn the_shipped_config_simulates_both_devices_and_an_in_process_one_neither() {
        let mut config = shipped();
        let ur = ur_sim_args(&config).expect("the shipped config drives the arm over RTDE");
        assert_eq!(
            ur[..2],
            ["--model".to_owned(), config.robot.model.as_str().to_owned()]
        );
        let link = Path::new("/tmp/x.tty");
        let wearable = wearable_sim_args(&config, link)
            .expect("the shipped config drives the wearable over serial");
        assert!(wearable.windows(2).any(|w| w[0] == "--firmware-version"
            && w[1] == config.wearable.firmware_version.to_string().as_str()));
        assert!(
            wearable
                .windows(2)
                .any(|w| w[0] == "--link" && w[1] == link.as_os_str())
        );
        config.robot.driver = RobotDriverKind::InProcess;
        config.wearable.driver = WearableDriverKind::InProcess;
        assert_eq!(ur_sim_args(&config), None);
        assert_eq!(wearable_sim_args(&config, link), None);
    }
}
