//! A process the launcher starts: the watchdog, a simulator or the recorder. Each dies with the
//! launcher (`PR_SET_PDEATHSIG`), so a launcher killed outright leaves none behind, and each is
//! stopped by SIGTERM with a grace period before SIGKILL.

use std::ffi::OsString;
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use glide_runtime::process::{die_with_parent, set_realtime_priority, signal};

/// A child that could not be started.
#[derive(Debug, thiserror::Error)]
pub enum ChildError {
    /// Its log could not be opened.
    #[error("{path}: {source}")]
    Log { path: PathBuf, source: std::io::Error },
    /// The OS refused to start it.
    #[error("cannot start {program}: {source}")]
    Spawn { program: PathBuf, source: std::io::Error },
}

/// How a child's output is kept.
pub enum Output<'a> {
    /// Into this file (created, or appended to).
    Log(&'a Path),
    /// Line by line to our standard output and appended to this file (the watchdog: the
    /// console shows its events).
    Console(&'a Path),
}

/// A running child.
pub struct Proc {
    child: Child,
    /// The copier of a [`Output::Console`] child: says when it has seen the end of the output.
    copied: Option<mpsc::Receiver<()>>,
}

fn append(path: &Path) -> Result<File, ChildError> {
    OpenOptions::new().create(true).append(true).open(path).map_err(|source| ChildError::Log { path: path.to_owned(), source })
}

impl Proc {
    /// Starts `program` with `args`, no standard input, its output as `output` says, `env` added
    /// to ours. Call it from the main thread: the child's death signal follows the thread that
    /// started it.
    pub fn start(program: &Path, args: &[OsString], output: Output<'_>, env: &[(&str, &str)]) -> Result<Self, ChildError> {
        let mut command = Command::new(program);
        command.args(args).stdin(Stdio::null()).envs(env.iter().copied());
        die_with_parent(&mut command, libc::SIGTERM);
        let spawn_error = |source| ChildError::Spawn { program: program.to_owned(), source };
        match output {
            Output::Log(path) => {
                let out = append(path)?;
                let err = out.try_clone().map_err(|source| ChildError::Log { path: path.to_owned(), source })?;
                let child = command.stdout(out).stderr(err).spawn().map_err(spawn_error)?;
                Ok(Self { child, copied: None })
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
                Ok(Self { child, copied: Some(copied) })
            }
        }
    }

    /// Its pid.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Puts it on SCHED_FIFO at `priority`.
    pub fn set_realtime_priority(&self, priority: u8) -> std::io::Result<()> {
        set_realtime_priority(self.pid(), priority)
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
    std::fs::read_to_string(path).unwrap_or_default().lines().filter(|l| keep(l)).last().unwrap_or_default().to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_console_child_reaches_its_log_and_a_stubborn_one_is_killed() {
        let dir = tempfile::tempdir().expect("dir");
        let log = dir.path().join("out.log");
        let sh = Path::new("/bin/sh");
        let args = |script: &str| vec![OsString::from("-c"), OsString::from(script)];
        let mut p = Proc::start(sh, &args("echo one; echo two >&2; exit 3"), Output::Console(&log), &[]).expect("sh");
        assert_eq!(p.wait().and_then(|s| s.code()), Some(3));
        assert_eq!(std::fs::read_to_string(&log).expect("log"), "one\ntwo\n");
        let mut p = Proc::start(sh, &args("echo \"$GLIDE_TEST\"; trap '' TERM; exec sleep 30"), Output::Log(&log), &[("GLIDE_TEST", "three")]).expect("sh");
        std::thread::sleep(Duration::from_millis(200));
        let (status, killed) = p.stop(Duration::from_millis(300));
        assert!(killed, "{status:?}");
        assert_eq!(last_line_of(&log, |l| l.starts_with('t')), "three");
    }
}
