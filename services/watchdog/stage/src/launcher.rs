//! Starting, watching and killing the stage processes. Each stage runs in a process group of
//! its own (Ctrl-C on the terminal reaches only `start.sh` and the watchdog, which then stop the
//! stages in order), writes its output to `<run-dir>/<stage>.log`, and leaves its pid in
//! `<run-dir>/pids/<stage>.pid` so a restarted watchdog adopts the stages still running and
//! `start.sh` can stop them if the watchdog itself is gone.

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glide_config::WorkcellConfig;
use glide_runtime::process::{exe_of, is_alive, is_executable, set_realtime_priority, signal};
use ipc_types::StageId;

use glide_watchdog::policy::ExitKind;

/// A stage that cannot be launched.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The binary is not there.
    #[error(
        "stage {stage}: binary {path} does not exist (stages.{field}.binary; build with `cargo build --release`, or pass --bin-dir)"
    )]
    Missing {
        stage: StageId,
        field: String,
        path: PathBuf,
    },
    /// The binary is there but cannot be run.
    #[error("stage {stage}: {path} is not an executable file (stages.{field}.binary)")]
    NotExecutable {
        stage: StageId,
        field: String,
        path: PathBuf,
    },
    /// The OS refused to start it.
    #[error("stage {stage}: cannot start {path}: {source}")]
    Spawn {
        stage: StageId,
        path: PathBuf,
        source: std::io::Error,
    },
    /// The previous process of the stage is still there (it did not die of SIGKILL in time).
    #[error("stage {stage}: its previous process has not ended yet; not starting a second one")]
    StillRunning { stage: StageId },
    /// The run folder cannot hold the logs and pid files.
    #[error("run folder {path}: {source}")]
    RunDir {
        path: PathBuf,
        source: std::io::Error,
    },
}

/// A stage's program and its arguments.
#[derive(Debug, Clone)]
pub struct StageProgram {
    /// Which stage.
    pub id: StageId,
    /// The binary, checked to exist and be executable.
    pub path: PathBuf,
    /// Every argument.
    pub args: Vec<OsString>,
    /// SCHED_FIFO priority to give it (0: the normal scheduler).
    pub realtime_priority: u8,
}

/// Resolves every stage's binary (bare names in `bin_dir`) and arguments, checking all of them
/// before anything starts: a missing or non-executable binary is reported with its path and
/// nothing is launched.
pub fn resolve_programs(
    config: &WorkcellConfig,
    bin_dir: &Path,
    run_dir: &Path,
    scenario: Option<&str>,
    device_io_args: &[OsString],
) -> Result<Vec<StageProgram>, LaunchError> {
    let mut programs = Vec::new();
    for (id, stage) in config.stages.launch_order() {
        let field = id.as_str().replace('-', "_");
        let path = if stage.binary.components().count() > 1 {
            stage.binary.clone()
        } else {
            bin_dir.join(&stage.binary)
        };
        if !path.exists() {
            return Err(LaunchError::Missing {
                stage: id,
                field,
                path,
            });
        }
        if !is_executable(&path) {
            return Err(LaunchError::NotExecutable {
                stage: id,
                field,
                path,
            });
        }
        let mut args: Vec<OsString> = vec![
            "--config".into(),
            config.source_path.clone().into(),
            "--instance".into(),
            config.instance.clone().into(),
        ];
        args.push("--journal".into());
        args.push(run_dir.join(format!("{id}.journal.jsonl")).into());
        if let (StageId::Camera, Some(s)) = (id, scenario) {
            args.push("--scenario".into());
            args.push(s.into());
        }
        if id == StageId::DeviceIo {
            args.extend(device_io_args.iter().cloned());
        }
        args.extend(stage.args.iter().map(OsString::from));
        programs.push(StageProgram {
            id,
            path,
            args,
            realtime_priority: stage.realtime_priority,
        });
    }
    Ok(programs)
}

enum Process {
    /// Started by this watchdog: it can reap it and read its exit status.
    Child(Child),
    /// Started by an earlier watchdog of this run: watched through /proc, never reaped.
    Adopted(u32),
}

impl Process {
    fn pid(&self) -> u32 {
        match self {
            Process::Child(c) => c.id(),
            Process::Adopted(pid) => *pid,
        }
    }
}

/// The running stage processes of one run.
pub struct Launcher {
    run_dir: PathBuf,
    processes: Vec<(StageId, Process)>,
    /// A pidfd per process where the kernel gives one (Linux 5.3 on): readable once the process
    /// has ended, so the watchdog wakes on an exit at once.
    exit_fds: Vec<(StageId, OwnedFd)>,
    notices: Vec<String>,
}

/// A pidfd for `pid` (`pidfd_open(2)`), `None` where the kernel has none.
fn pidfd(pid: u32) -> Option<OwnedFd> {
    let pid = libc::pid_t::try_from(pid).ok()?;
    // SAFETY: pidfd_open takes a pid and flags and returns a new descriptor or -1.
    let fd = unsafe { libc::syscall(libc::SYS_pidfd_open, pid, 0) };
    let fd = i32::try_from(fd).ok().filter(|fd| *fd >= 0)?;
    // SAFETY: `fd` was just returned by the kernel and is owned by nobody else.
    Some(unsafe { OwnedFd::from_raw_fd(fd) })
}

/// True while `pid` is a live (not zombie) process running `program` with exactly its
/// arguments (instance, this run's journal): a reused pid of anything else is never adopted.
fn runs_program(pid: u32, program: &StageProgram) -> bool {
    let Some(exe) = exe_of(pid) else { return false };
    let wanted = std::fs::canonicalize(&program.path).unwrap_or_else(|_| program.path.clone());
    let Ok(cmdline) = std::fs::read(format!("/proc/{pid}/cmdline")) else {
        return false;
    };
    let args: Vec<&[u8]> = cmdline
        .strip_suffix(&[0])
        .unwrap_or(&cmdline)
        .split(|b| *b == 0)
        .skip(1)
        .collect();
    let same_args = args.len() == program.args.len()
        && args
            .iter()
            .zip(&program.args)
            .all(|(a, b)| *a == b.as_encoded_bytes());
    exe == wanted && same_args && is_alive(pid)
}

impl Launcher {
    /// A launcher writing logs and pid files into `run_dir` (created if needed).
    pub fn new(run_dir: &Path) -> Result<Self, LaunchError> {
        let pids = run_dir.join("pids");
        std::fs::create_dir_all(&pids).map_err(|source| LaunchError::RunDir {
            path: pids.clone(),
            source,
        })?;
        Ok(Self {
            run_dir: run_dir.to_owned(),
            processes: Vec::new(),
            exit_fds: Vec::new(),
            notices: Vec::new(),
        })
    }

    fn pid_file(&self, stage: StageId) -> PathBuf {
        self.run_dir.join("pids").join(format!("{stage}.pid"))
    }

    fn take(&mut self, stage: StageId) -> Option<Process> {
        self.exit_fds.retain(|(s, _)| *s != stage);
        let i = self.processes.iter().position(|(s, _)| *s == stage)?;
        Some(self.processes.swap_remove(i).1)
    }

    fn track(&mut self, stage: StageId, process: Process) {
        if let Some(fd) = pidfd(process.pid()) {
            self.exit_fds.push((stage, fd));
        }
        self.processes.push((stage, process));
    }

    /// The pidfds of the running stages, into `out` (cleared first; no allocation once it has
    /// the capacity): each turns readable when its process ends.
    pub fn exit_fds_into(&self, out: &mut Vec<RawFd>) {
        out.clear();
        out.extend(self.exit_fds.iter().map(|(_, fd)| fd.as_raw_fd()));
    }

    /// The pid of `stage`'s process, if one runs.
    pub fn pid(&self, stage: StageId) -> Option<u32> {
        self.processes
            .iter()
            .find(|(s, _)| *s == stage)
            .map(|(_, p)| p.pid())
    }

    /// Adopts the process an earlier watchdog of this run started for `program`, when its pid
    /// file names a live process of that binary.
    pub fn adopt(&mut self, program: &StageProgram) -> Option<u32> {
        let text = std::fs::read_to_string(self.pid_file(program.id)).ok()?;
        let pid: u32 = text.trim().parse().ok()?;
        if !runs_program(pid, program) {
            return None;
        }
        self.track(program.id, Process::Adopted(pid));
        Some(pid)
    }

    /// Starts `program` with its output appended to `<run-dir>/<stage>.log`. Refused while an
    /// earlier process of the stage has not been reaped (one process per stage, always).
    pub fn start(&mut self, program: &StageProgram) -> Result<u32, LaunchError> {
        if self.pid(program.id).is_some() && self.poll_exit(program.id).is_none() {
            return Err(LaunchError::StillRunning { stage: program.id });
        }
        let log_path = self.run_dir.join(format!("{}.log", program.id));
        let open_log = || -> Result<File, LaunchError> {
            OpenOptions::new()
                .create(true)
                .append(true)
                .open(&log_path)
                .map_err(|source| LaunchError::RunDir {
                    path: log_path.clone(),
                    source,
                })
        };
        let (out, err) = (open_log()?, open_log()?);
        let child = Command::new(&program.path)
            .args(&program.args)
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .process_group(0)
            .spawn()
            .map_err(|source| LaunchError::Spawn {
                stage: program.id,
                path: program.path.clone(),
                source,
            })?;
        let pid = child.id();
        let pid_file = self.pid_file(program.id);
        if let Err(source) = std::fs::write(&pid_file, format!("{pid}\n")) {
            // Untracked it must not run: start.sh could never stop it.
            let mut child = child;
            let _ = child.kill();
            let _ = child.wait();
            return Err(LaunchError::RunDir {
                path: pid_file,
                source,
            });
        }
        self.track(program.id, Process::Child(child));
        if program.realtime_priority > 0
            && let Err(e) = set_realtime_priority(pid, program.realtime_priority)
        {
            self.notices.push(format!(
                    "{}: real-time priority {} refused ({e}); it runs on the normal scheduler (needs root, CAP_SYS_NICE or an RLIMIT_RTPRIO of at least the priority)",
                    program.id, program.realtime_priority
                ));
        }
        Ok(pid)
    }

    /// What the launcher noticed since the last call (a refused real-time priority).
    pub fn take_notices(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notices)
    }

    /// How `stage`'s process ended, once it has (reaped and forgotten then).
    pub fn poll_exit(&mut self, stage: StageId) -> Option<ExitKind> {
        let (_, process) = self.processes.iter_mut().find(|(s, _)| *s == stage)?;
        let ended = match process {
            Process::Child(child) => match child.try_wait() {
                Ok(Some(status)) => Some(ExitKind::from(status)),
                Ok(None) => None,
                Err(_) => Some(ExitKind::Unknown),
            },
            Process::Adopted(pid) => (!is_alive(*pid)).then_some(ExitKind::Unknown),
        };
        if ended.is_some() {
            self.take(stage);
            let _ = std::fs::remove_file(self.pid_file(stage));
        }
        ended
    }

    /// Asks `stage` to stop (SIGTERM; SIGCONT too, so a stopped stage can act on it).
    pub fn terminate(&self, stage: StageId) {
        if let Some(pid) = self.pid(stage) {
            signal(pid, libc::SIGTERM);
            signal(pid, libc::SIGCONT);
        }
    }

    /// Waits up to `timeout` for `stage` to end; `None` if it still runs.
    pub fn wait_exit(&mut self, stage: StageId, timeout: Duration) -> Option<ExitKind> {
        let until = Instant::now() + timeout;
        loop {
            if self.pid(stage).is_none() {
                return Some(ExitKind::Unknown);
            }
            if let Some(how) = self.poll_exit(stage) {
                return Some(how);
            }
            if Instant::now() >= until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    /// Kills `stage` (SIGKILL, which also ends a stopped process) and waits up to a second for
    /// it to be gone; one that takes longer stays tracked (and is reaped later), so no second
    /// process of the stage starts meanwhile.
    pub fn kill(&mut self, stage: StageId) -> Option<ExitKind> {
        let pid = self.pid(stage)?;
        signal(pid, libc::SIGKILL);
        self.wait_exit(stage, Duration::from_secs(1))
    }

    /// Stops `stage`: SIGTERM, then SIGKILL after `timeout`. Returns how it ended and whether
    /// it had to be killed.
    pub fn stop(&mut self, stage: StageId, timeout: Duration) -> (Option<ExitKind>, bool) {
        self.terminate(stage);
        match self.wait_exit(stage, timeout) {
            Some(how) => (Some(how), false),
            None => (self.kill(stage), true),
        }
    }
}
