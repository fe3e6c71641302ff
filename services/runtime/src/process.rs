//! The few process operations the pipeline's supervisors share (the watchdog over its stages,
//! `glide-launch` over the watchdog, the simulators and the recorder, `glide-replay` over its
//! robot): a SCHED_FIFO priority, a child that dies with its parent, a signal to a pid, whether
//! a pid still lives, and [`Supervised`]: a child with its log that dies with its parent and is
//! stopped by SIGTERM, then SIGKILL after a grace period.

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// Puts process `pid` on SCHED_FIFO at `priority`. Fails without root, CAP_SYS_NICE or an
/// RLIMIT_RTPRIO of at least `priority`; the process then stays on the normal scheduler.
pub fn set_realtime_priority(pid: u32, priority: u8) -> std::io::Result<()> {
    let pid = libc::pid_t::try_from(pid)
        .map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
    set_fifo(pid, priority, 0)
}

/// Puts the calling process on SCHED_FIFO at `priority`; the processes it starts begin on the
/// normal scheduler (SCHED_RESET_ON_FORK) and get their own priority from
/// [`set_realtime_priority`].
pub fn set_own_realtime_priority(priority: u8) -> std::io::Result<()> {
    set_fifo(0, priority, libc::SCHED_RESET_ON_FORK)
}

fn set_fifo(pid: libc::pid_t, priority: u8, flags: libc::c_int) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: i32::from(priority),
    };
    // SAFETY: `param` is a valid sched_param for the call; a wrong pid only fails (ESRCH).
    if unsafe { libc::sched_setscheduler(pid, libc::SCHED_FIFO | flags, &param) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Makes the child `command` starts receive `signal` when the thread that starts it ends
/// (`PR_SET_PDEATHSIG`): a supervisor killed outright leaves no child behind. Start it from the
/// thread that lives as long as the supervisor (its main thread).
pub fn die_with_parent(command: &mut Command, signal: libc::c_int) -> &mut Command {
    let parent = std::process::id();
    // SAFETY: prctl and getppid in the forked child before exec: async-signal-safe calls that
    // touch no memory of ours.
    unsafe {
        command.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, signal as libc::c_ulong, 0, 0, 0);
            // The parent may have died between the fork and the prctl: then no signal comes, so
            // the child does not start at all (a raised signal could meet a handler the parent
            // installed, which the child keeps until exec).
            if u32::try_from(libc::getppid()).ok() != Some(parent) {
                return Err(std::io::Error::other("its parent ended before it started"));
            }
            Ok(())
        })
    }
}

/// Sends `sig` to `pid` (nothing for pid 0 or one out of range: never a process group).
pub fn signal(pid: u32, sig: libc::c_int) {
    let Ok(pid) = libc::pid_t::try_from(pid) else {
        return;
    };
    if pid > 0 {
        // SAFETY: kill(2) with a positive pid; no memory is involved.
        unsafe {
            libc::kill(pid, sig);
        }
    }
}

/// True while `pid` exists and is not a zombie.
pub fn is_alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name: "pid (comm) S ...".
        Ok(stat) => stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

/// Whether `path` is a file we may execute.
pub fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// The folder of the running binary (where the pipeline's other binaries are by default).
pub fn own_folder() -> Option<PathBuf> {
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
}

/// The binary `pid` runs (a binary rebuilt while it runs still counts as itself).
pub fn exe_of(pid: u32) -> Option<std::path::PathBuf> {
    let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok()?;
    Some(exe.to_string_lossy().trim_end_matches(" (deleted)").into())
}

/// A child that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    /// Its log could not be opened.
    #[error("{path}: {source}")]
    Log {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The OS refused to start it.
    #[error("cannot start {program}: {source}")]
    Spawn {
        program: PathBuf,
        source: std::io::Error,
    },
}

/// How a child's output is kept.
pub enum Output<'a> {
    /// Into this file (created anew).
    Log(&'a Path),
    /// Line by line to our standard output and appended to this file (the watchdog: the
    /// console shows its events).
    Console(&'a Path),
}

/// A running child.
pub struct Supervised {
    child: Child,
    /// The copier of a [`Output::Console`] child: says when it has seen the end of the output.
    copied: Option<mpsc::Receiver<()>>,
}

fn append(path: &Path) -> Result<File, ChildError> {
    OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|source| ChildError::Log {
            path: path.to_owned(),
            source,
        })
}

impl Supervised {
    /// Starts `program` with `args`, no standard input, its output as `output` says, `env` added
    /// to ours, in a process group of its own (the terminal's Ctrl-C and Ctrl-\ reach only the
    /// supervisor, which stops its children in order), at SCHED_FIFO `realtime_priority` from its
    /// first instruction where the machine allows it (0: the normal scheduler;
    /// [`Supervised::realtime`] says whether it was granted). Call it from the main thread: the
    /// child's death signal follows the thread that started it.
    pub fn start(
        program: &Path,
        args: &[OsString],
        output: Output<'_>,
        env: &[(&str, &str)],
        realtime_priority: u8,
    ) -> Result<Self, ChildError> {
        let mut command = Command::new(program);
        command
            .args(args)
            .stdin(Stdio::null())
            .envs(env.iter().copied())
            .process_group(0);
        die_with_parent(&mut command, libc::SIGTERM);
        if realtime_priority > 0 {
            // Before exec, so every thread the program makes inherits it; a refusal leaves the
            // normal scheduler, which `realtime()` reports.
            // SAFETY: sched_setscheduler in the forked child before exec, async-signal-safe,
            // on a sched_param of the closure's own.
            unsafe {
                command.pre_exec(move || {
                    let param = libc::sched_param {
                        sched_priority: i32::from(realtime_priority),
                    };
                    libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
                    Ok(())
                });
            }
        }
        let spawn_error = |source| ChildError::Spawn {
            program: program.to_owned(),
            source,
        };
        match output {
            Output::Log(path) => {
                let out = File::create(path).map_err(|source| ChildError::Log {
                    path: path.to_owned(),
                    source,
                })?;
                let err = out.try_clone().map_err(|source| ChildError::Log {
                    path: path.to_owned(),
                    source,
                })?;
                let child = command
                    .stdout(out)
                    .stderr(err)
                    .spawn()
                    .map_err(spawn_error)?;
                Ok(Self {
                    child,
                    copied: None,
                })
            }
            Output::Console(path) => {
                let mut log = append(path)?;
                let (reader, writer) = std::io::pipe().map_err(spawn_error)?;
                let writer_err = writer.try_clone().map_err(spawn_error)?;
                command.stdout(writer).stderr(writer_err);
                let child = command.spawn().map_err(spawn_error)?;
                // Our copies of the pipe's write end go with the command: the copier sees the
                // end of the output when the child (and anything it left holding it) is gone.
                drop(command);
                let (done, copied) = mpsc::channel();
                std::thread::spawn(move || {
                    let mut reader = BufReader::new(reader);
                    let mut line = Vec::new();
                    while reader.read_until(b'\n', &mut line).is_ok_and(|n| n > 0) {
                        let mut out = std::io::stdout().lock();
                        let _ = out.write_all(&line);
                        let _ = out.flush();
                        let _ = log.write_all(&line);
                        line.clear();
                    }
                    let _ = done.send(());
                });
                Ok(Self {
                    child,
                    copied: Some(copied),
                })
            }
        }
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether it runs on SCHED_FIFO (the priority asked of [`Supervised::start`] was granted).
    pub fn realtime(&self) -> bool {
        let Ok(pid) = libc::pid_t::try_from(self.pid()) else {
            return false;
        };
        // SAFETY: sched_getscheduler takes a pid and touches no memory.
        unsafe { libc::sched_getscheduler(pid) == libc::SCHED_FIFO }
    }

    /// Waits up to `timeout` for it to make `path` (a ports file, a pty link): false when it
    /// ended first, the time ran out, or `give_up()` turned true.
    pub fn wait_for_file(
        &mut self,
        path: &Path,
        timeout: Duration,
        give_up: &dyn Fn() -> bool,
    ) -> bool {
        let until = Instant::now() + timeout;
        while !path.exists() {
            if self.exited().is_some() || give_up() || Instant::now() > until {
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        true
    }

    /// The last `n` lines of `log` (its log), for a message about it.
    pub fn tail_of(log: &Path, n: usize) -> String {
        let text = std::fs::read_to_string(log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(n)..].join("\n")
    }

    /// How it ended, once it has.
    pub fn exited(&mut self) -> Option<ExitStatus> {
        self.child.try_wait().ok().flatten()
    }

    /// Sends it `sig` (until it has been reaped).
    pub fn signal(&mut self, sig: libc::c_int) {
        if self.exited().is_none() {
            signal(self.pid(), sig);
        }
    }

    /// Waits for it to end and its output to be copied (at most a second past its end: a
    /// process it left holding the output does not hold us up).
    pub fn wait(&mut self) -> Option<ExitStatus> {
        let status = self.child.wait().ok();
        if let Some(copied) = self.copied.take() {
            let _ = copied.recv_timeout(Duration::from_secs(1));
        }
        status
    }

    /// SIGTERM, then SIGKILL after `grace`; how it ended, and whether it had to be killed.
    pub fn stop(&mut self, grace: Duration) -> (Option<ExitStatus>, bool) {
        self.signal(libc::SIGTERM);
        let until = Instant::now() + grace;
        while Instant::now() < until {
            if self.exited().is_some() {
                return (self.wait(), false);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        (self.wait(), true)
    }
}

/// The last line of the file at `path` that `keep` accepts ("" when none, or no file).
pub fn last_line_of(path: &Path, keep: impl Fn(&str) -> bool) -> String {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter(|l| keep(l))
        .last()
        .unwrap_or_default()
        .to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_dies_with_its_parent_thread_and_is_seen_alive_until_then() {
        // The "parent" is a thread that starts a sleeping child and ends.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let child = die_with_parent(Command::new("sleep").arg("30"), libc::SIGTERM)
                .spawn()
                .expect("sleep");
            tx.send(child).expect("send");
        })
        .join()
        .expect("thread");
        let mut child = rx.recv().expect("child");
        let status = child.wait().expect("wait");
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(libc::SIGTERM));
        assert!(!is_alive(child.id()));
        assert!(is_alive(std::process::id()));
        assert_eq!(exe_of(std::process::id()), std::env::current_exe().ok());
    }
}

#[cfg(test)]
mod supervised_tests {
    use super::*;
    use std::ffi::OsString;
    use std::path::Path;
    use std::time::Duration;

    #[test]
    fn a_console_child_reaches_its_log_and_a_stubborn_one_is_killed() {
        let dir = tempfile::tempdir().expect("dir");
        let log = dir.path().join("out.log");
        let sh = Path::new("/bin/sh");
        let args = |script: &str| vec![OsString::from("-c"), OsString::from(script)];
        let mut p = Supervised::start(
            sh,
            &args("echo one; echo two >&2; exit 3"),
            Output::Console(&log),
            &[],
            0,
        )
        .expect("sh");
        assert_eq!(p.wait().and_then(|s| s.code()), Some(3));
        assert_eq!(std::fs::read_to_string(&log).expect("log"), "one\ntwo\n");
        let mut p = Supervised::start(
            sh,
            &args("echo \"$GLIDE_TEST\"; trap '' TERM; exec sleep 30"),
            Output::Log(&log),
            &[("GLIDE_TEST", "three")],
            0,
        )
        .expect("sh");
        std::thread::sleep(Duration::from_millis(200));
        let (status, killed) = p.stop(Duration::from_millis(300));
        assert!(killed, "{status:?}");
        assert_eq!(last_line_of(&log, |l| l.starts_with('t')), "three");
    }
}
