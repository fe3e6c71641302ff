//! A pseudo-terminal pair for the simulated wearable: the device runs on the master side, the
//! PC opens the slave (through a symlink) as if it were `/dev/rfcomm0`.

use std::ffi::CStr;
use std::fs::File;
use std::io;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::path::PathBuf;

/// An open pty pair.
pub struct Pty {
    /// The device's side, non-blocking.
    pub master: File,
    /// Held open so the pair lives while no PC has the slave open.
    pub slave: OwnedFd,
    /// The slave's device path, e.g. `/dev/pts/7`.
    pub slave_path: PathBuf,
}

fn check(r: libc::c_int, what: &str) -> io::Result<libc::c_int> {
    if r < 0 {
        let e = io::Error::last_os_error();
        Err(io::Error::new(e.kind(), format!("{what}: {e}")))
    } else {
        Ok(r)
    }
}

/// Opens a pty pair, puts the slave in raw mode and the master in non-blocking mode.
pub fn open() -> io::Result<Pty> {
    let mut master: libc::c_int = -1;
    let mut slave: libc::c_int = -1;
    // SAFETY: openpty writes two descriptors; name, termios and winsize are null (unused).
    check(
        unsafe {
            libc::openpty(
                &mut master,
                &mut slave,
                std::ptr::null_mut(),
                std::ptr::null(),
                std::ptr::null(),
            )
        },
        "openpty",
    )?;
    // SAFETY: both descriptors were just returned by openpty and are owned by nobody else.
    let (master, slave) = unsafe { (OwnedFd::from_raw_fd(master), OwnedFd::from_raw_fd(slave)) };

    let mut name = [0 as libc::c_char; 128];
    // SAFETY: the buffer and its length are valid; ttyname_r NUL-terminates on success.
    let r = unsafe { libc::ttyname_r(slave.as_raw_fd(), name.as_mut_ptr(), name.len()) };
    if r != 0 {
        return Err(io::Error::new(
            io::Error::from_raw_os_error(r).kind(),
            "ttyname_r on the pty slave",
        ));
    }
    // SAFETY: NUL-terminated by ttyname_r within the buffer.
    let slave_path = PathBuf::from(
        unsafe { CStr::from_ptr(name.as_ptr()) }
            .to_string_lossy()
            .into_owned(),
    );

    // SAFETY: termios is plain data; tcgetattr fills it for a valid descriptor.
    let mut tio: libc::termios = unsafe { std::mem::zeroed() };
    check(
        unsafe { libc::tcgetattr(slave.as_raw_fd(), &mut tio) },
        "tcgetattr",
    )?;
    // SAFETY: tio was filled by tcgetattr.
    unsafe { libc::cfmakeraw(&mut tio) };
    check(
        unsafe { libc::tcsetattr(slave.as_raw_fd(), libc::TCSANOW, &tio) },
        "tcsetattr",
    )?;

    // SAFETY: fcntl on a valid descriptor with integer arguments.
    let flags = check(
        unsafe { libc::fcntl(master.as_raw_fd(), libc::F_GETFL) },
        "fcntl F_GETFL",
    )?;
    check(
        unsafe { libc::fcntl(master.as_raw_fd(), libc::F_SETFL, flags | libc::O_NONBLOCK) },
        "fcntl F_SETFL",
    )?;

    Ok(Pty {
        master: File::from(master),
        slave,
        slave_path,
    })
}

/// Waits up to `timeout_ms` for `file` to become readable; true when it is.
pub fn wait_readable(file: &File, timeout_ms: i32) -> bool {
    let mut pfd = libc::pollfd {
        fd: file.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    // SAFETY: one valid pollfd.
    let r = unsafe { libc::poll(&mut pfd, 1, timeout_ms) };
    r > 0 && (pfd.revents & libc::POLLIN) != 0
}
