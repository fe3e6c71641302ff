//! Waiting for wake-up events, and for other descriptors (a driver's socket, a child process's
//! pidfd), without allocating:
//! `ppoll(2)` on the listeners' own descriptors. iceoryx2 0.10's `WaitSet` allocates twice on
//! every wake (`tests/iceoryx2_allocations.rs` measures it), which a 500 Hz loop cannot
//! afford; the listeners themselves (`try_wait`) and `ppoll` allocate nothing.

use std::os::fd::RawFd;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;

use crate::stage::{Ipc, StageError};

/// Listeners one wait can watch.
pub const MAX_LISTENERS: usize = 8;
/// Other descriptors one wait can watch.
pub const MAX_FDS: usize = 8;

/// What ended a wait. All zero: the timeout passed, or a signal interrupted it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Woken {
    /// Bit `i` set: listener `i` had notifications (now drained).
    pub listeners: u32,
    /// Bit `i` set: descriptor `i` is readable (or in error or hung up: its next read says
    /// which).
    pub fds: u32,
}

impl Woken {
    /// True when listener `index` had notifications.
    pub fn by_listener(&self, index: usize) -> bool {
        index < 32 && self.listeners & (1 << index) != 0
    }

    /// True when descriptor `index` is readable.
    pub fn by_fd(&self, index: usize) -> bool {
        index < 32 && self.fds & (1 << index) != 0
    }
}

/// Blocks until a listener has a notification, one of `fds` turns readable, `timeout` passes
/// or a signal arrives; drains the listeners that fired, so the next wait blocks again.
pub fn wait(
    listeners: &[&Listener<Ipc>],
    fds: &[RawFd],
    timeout: Duration,
) -> Result<Woken, StageError> {
    if listeners.len() > MAX_LISTENERS || fds.len() > MAX_FDS {
        return Err(StageError::Ipc {
            what: "wait for wake-up events".into(),
            detail: format!(
                "{} listeners and {} descriptors, at most {MAX_LISTENERS} and {MAX_FDS}",
                listeners.len(),
                fds.len()
            ),
        });
    }
    let mut polled = [libc::pollfd {
        fd: -1,
        events: 0,
        revents: 0,
    }; MAX_LISTENERS + MAX_FDS];
    for (slot, listener) in polled.iter_mut().zip(listeners) {
        // SAFETY: the descriptor is only read for this call, while `listener` (borrowed for
        // its whole duration) keeps it open.
        slot.fd = unsafe { listener.file_descriptor().native_handle() };
        slot.events = libc::POLLIN;
    }
    for (slot, fd) in polled.iter_mut().skip(listeners.len()).zip(fds) {
        slot.fd = *fd;
        slot.events = libc::POLLIN;
    }
    let count = listeners.len() + fds.len();
    let timeout = libc::timespec {
        tv_sec: libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `polled` holds `count` initialised entries; the timeout and (null) signal mask are
    // valid for the call.
    let n = unsafe {
        libc::ppoll(
            polled.as_mut_ptr(),
            count as libc::nfds_t,
            &timeout,
            std::ptr::null(),
        )
    };
    let mut woken = Woken::default();
    if n < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(woken);
        }
        return Err(StageError::Ipc {
            what: "wait for wake-up events (ppoll)".into(),
            detail: e.to_string(),
        });
    }
    for (i, (slot, listener)) in polled.iter().zip(listeners).enumerate() {
        if slot.revents & libc::POLLNVAL != 0 {
            return Err(StageError::Ipc {
                what: format!("wait on wake-up listener {i}"),
                detail: "its descriptor is not open (POLLNVAL)".into(),
            });
        }
        if slot.revents != 0 {
            let _ = listener.try_wait(|_| {});
            woken.listeners |= 1 << i;
        }
    }
    for (i, slot) in polled
        .iter()
        .skip(listeners.len())
        .take(fds.len())
        .enumerate()
    {
        if slot.revents & libc::POLLNVAL != 0 {
            return Err(StageError::Ipc {
                what: format!("wait on descriptor {}", slot.fd),
                detail: "it is not open (POLLNVAL)".into(),
            });
        }
        if slot.revents != 0 {
            woken.fds |= 1 << i;
        }
    }
    Ok(woken)
}
