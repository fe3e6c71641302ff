//! The few process operations the pipeline's supervisors share (the watchdog over its stages,
//! `glide-launch` over the watchdog, the simulators and the recorder): a SCHED_FIFO priority,
//! a child that dies with its parent, a signal to a pid, whether a pid still lives.

use std::os::unix::process::CommandExt;
use std::process::Command;

/// Puts process `pid` on SCHED_FIFO at `priority`. Fails without root, CAP_SYS_NICE or an
/// RLIMIT_RTPRIO of at least `priority`; the process then stays on the normal scheduler.
pub fn set_realtime_priority(pid: u32, priority: u8) -> std::io::Result<()> {
    let pid = libc::pid_t::try_from(pid).map_err(|_| std::io::Error::from(std::io::ErrorKind::InvalidInput))?;
    set_fifo(pid, priority, 0)
}

/// Puts the calling process on SCHED_FIFO at `priority`; the processes it starts begin on the
/// normal scheduler (SCHED_RESET_ON_FORK) and get their own priority from
/// [`set_realtime_priority`].
pub fn set_own_realtime_priority(priority: u8) -> std::io::Result<()> {
    set_fifo(0, priority, libc::SCHED_RESET_ON_FORK)
}

fn set_fifo(pid: libc::pid_t, priority: u8, flags: libc::c_int) -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: i32::from(priority) };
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
    // SAFETY: prctl, getppid and raise in the forked child before exec: async-signal-safe
    // calls that touch no memory of ours.
    unsafe {
        command.pre_exec(move || {
            libc::prctl(libc::PR_SET_PDEATHSIG, signal as libc::c_ulong, 0, 0, 0);
            // The parent may have died between the fork and the prctl: then no signal comes.
            if u32::try_from(libc::getppid()).ok() != Some(parent) {
                libc::raise(signal);
            }
            Ok(())
        })
    }
}

/// Sends `sig` to `pid` (nothing for pid 0 or one out of range: never a process group).
pub fn signal(pid: u32, sig: libc::c_int) {
    let Ok(pid) = libc::pid_t::try_from(pid) else { return };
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
        Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

/// The binary `pid` runs (a binary rebuilt while it runs still counts as itself).
pub fn exe_of(pid: u32) -> Option<std::path::PathBuf> {
    let exe = std::fs::read_link(format!("/proc/{pid}/exe")).ok()?;
    Some(exe.to_string_lossy().trim_end_matches(" (deleted)").into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_child_dies_with_its_parent_thread_and_is_seen_alive_until_then() {
        // The "parent" is a thread that starts a sleeping child and ends.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let child = die_with_parent(Command::new("sleep").arg("30"), libc::SIGTERM).spawn().expect("sleep");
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
