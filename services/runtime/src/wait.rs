//! Waiting for wake-up events, and at most one device descriptor, without allocating:
//! `ppoll(2)` on the listeners' own descriptors. iceoryx2 0.10's `WaitSet` allocates twice on
//! every wake (`tests/iceoryx2_allocations.rs` measures it), which a 500 Hz loop cannot
//! afford; the listeners themselves (`try_wait`) and `ppoll` allocate nothing.

use std::os::fd::RawFd;
use std::time::Duration;

use iceoryx2::port::listener::Listener;
use iceoryx2_bb_posix::file_descriptor::FileDescriptorBased;

use crate::stage::{Ipc, StageError};

/// Listeners one wait can watch (plus one device descriptor).
pub const MAX_LISTENERS: usize = 7;

/// What ended a wait. All false: the timeout passed, or a signal interrupted it.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Woken {
    /// Bit `i` set: listener `i` had notifications (now drained).
    pub listeners: u32,
    /// The device descriptor is readable (or in error: its next read says which).
    pub device: bool,
}

impl Woken {
    /// True when listener `index` had notifications.
    pub fn by_listener(&self, index: usize) -> bool {
        index < 32 && self.listeners & (1 << index) != 0
    }
}

/// Blocks until a listener has a notification, `device` turns readable, `timeout` passes or a
/// signal arrives; drains the listeners that fired, so the next wait blocks again.
pub fn wait(listeners: &[&Listener<Ipc>], device: Option<RawFd>, timeout: Duration) -> Result<Woken, StageError> {
    if listeners.len() > MAX_LISTENERS {
        return Err(StageError::Ipc { what: "wait for wake-up events".into(), detail: format!("{} listeners, at most {MAX_LISTENERS}", listeners.len()) });
    }
    let mut fds = [libc::pollfd { fd: -1, events: 0, revents: 0 }; MAX_LISTENERS + 1];
    for (slot, listener) in fds.iter_mut().zip(listeners) {
        // SAFETY: the descriptor is only read for this call, while `listener` (borrowed for
        // its whole duration) keeps it open.
        slot.fd = unsafe { listener.file_descriptor().native_handle() };
        slot.events = libc::POLLIN;
    }
    let count = listeners.len() + usize::from(device.is_some());
    if let (Some(fd), Some(slot)) = (device, fds.get_mut(listeners.len())) {
        slot.fd = fd;
        slot.events = libc::POLLIN;
    }
    let timeout = libc::timespec {
        tv_sec: libc::time_t::try_from(timeout.as_secs()).unwrap_or(libc::time_t::MAX),
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: `fds` holds `count` initialised entries; the timeout and (null) signal mask are
    // valid for the call.
    let n = unsafe { libc::ppoll(fds.as_mut_ptr(), count as libc::nfds_t, &timeout, std::ptr::null()) };
    let mut woken = Woken::default();
    if n < 0 {
        let e = std::io::Error::last_os_error();
        if e.kind() == std::io::ErrorKind::Interrupted {
            return Ok(woken);
        }
        return Err(StageError::Ipc { what: "wait for wake-up events (ppoll)".into(), detail: e.to_string() });
    }
    for (i, (slot, listener)) in fds.iter().zip(listeners).enumerate() {
        if slot.revents & libc::POLLNVAL != 0 {
            return Err(StageError::Ipc { what: format!("wait on wake-up listener {i}"), detail: "its descriptor is not open (POLLNVAL)".into() });
        }
        if slot.revents != 0 {
            let _ = listener.try_wait(|_| {});
            woken.listeners |= 1 << i;
        }
    }
    if let Some(slot) = fds.get(listeners.len()).filter(|_| device.is_some()) {
        if slot.revents & libc::POLLNVAL != 0 {
            return Err(StageError::Ipc { what: "wait on the device".into(), detail: "its descriptor is not open (POLLNVAL)".into() });
        }
        woken.device = slot.revents != 0;
    }
    Ok(woken)
}
