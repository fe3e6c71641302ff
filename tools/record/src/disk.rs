//! The recorder's guard of the disk: the free space of the recording's file system, checked
//! before the recording starts and every [`CHECK_EVERY`] while it runs, against the floor
//! `[record] min_free_mb` keeps for the run's safety record. No IPC and no clock of its own:
//! the caller passes the time and a way to ask the file system, so tests give a fake answer.

use std::path::Path;
use std::time::{Duration, Instant};

/// How often a recording asks its file system for the free space.
pub const CHECK_EVERY: Duration = Duration::from_millis(500);

/// What a file system has, bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DiskSpace {
    /// Free to an unprivileged writer.
    pub free_bytes: u64,
    /// The file system's size.
    pub total_bytes: u64,
}

impl DiskSpace {
    /// The free space, MB (10^6 bytes).
    pub fn free_mb(&self) -> f64 {
        self.free_bytes as f64 / 1e6
    }
}

/// The space of the file system that holds `path` (a file or folder that exists).
pub fn disk_space(path: &Path) -> std::io::Result<DiskSpace> {
    use std::os::unix::ffi::OsStrExt;
    let c_path = std::ffi::CString::new(path.as_os_str().as_bytes())
        .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    // SAFETY: statvfs only writes the struct it is given, and the path is NUL-terminated.
    let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
    if unsafe { libc::statvfs(c_path.as_ptr(), &mut s) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    let block = s.f_frsize as u64;
    Ok(DiskSpace {
        free_bytes: (s.f_bavail as u64).saturating_mul(block),
        total_bytes: (s.f_blocks as u64).saturating_mul(block),
    })
}

/// The guard's verdict.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Not asked this time, or room enough.
    Record,
    /// Stop: the free space is under the floor (or cannot be known), said why.
    Stop {
        /// Why, as the console, the log and the journal say it (the caller says what follows).
        why: String,
        /// The free space, MB, when known.
        free_mb: Option<f64>,
    },
}

/// The floor and when it was last checked.
#[derive(Debug, Clone)]
pub struct DiskGuard {
    min_free_bytes: u64,
    last_check: Option<Instant>,
}

impl DiskGuard {
    /// A guard of `min_free_bytes` (`[record] min_free_mb`).
    pub fn new(min_free_bytes: u64) -> Self {
        Self {
            min_free_bytes,
            last_check: None,
        }
    }

    /// At `now`, every [`CHECK_EVERY`] (and on the first call), asks `space` and says whether
    /// the recording may go on. A file system that cannot answer stops it too: when in doubt,
    /// the record before the recording.
    pub fn check(
        &mut self,
        now: Instant,
        space: impl FnOnce() -> std::io::Result<DiskSpace>,
    ) -> Verdict {
        if self
            .last_check
            .is_some_and(|t| now.saturating_duration_since(t) < CHECK_EVERY)
        {
            return Verdict::Record;
        }
        self.last_check = Some(now);
        let floor_mb = self.min_free_bytes as f64 / 1e6;
        match space() {
            Ok(s) if s.free_bytes >= self.min_free_bytes => Verdict::Record,
            Ok(s) => Verdict::Stop {
                why: format!(
                    "the disk has {:.1} MB free, under [record] min_free_mb {floor_mb} (the room left is the run's journals')",
                    s.free_mb()
                ),
                free_mb: Some(s.free_mb()),
            },
            Err(e) => Verdict::Stop {
                why: format!("the disk's free space cannot be read ({e})"),
                free_mb: None,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn space(free_mb: u64) -> impl FnOnce() -> std::io::Result<DiskSpace> {
        move || {
            Ok(DiskSpace {
                free_bytes: free_mb * 1_000_000,
                total_bytes: 1_000_000_000,
            })
        }
    }

    #[test]
    fn the_guard_stops_the_recording_under_the_floor_and_asks_twice_a_second() {
        let mut guard = DiskGuard::new(64_000_000);
        let t0 = Instant::now();
        assert_eq!(guard.check(t0, space(500)), Verdict::Record);
        // Within the period the file system is not asked (the answer would stop it).
        assert_eq!(
            guard.check(t0 + Duration::from_millis(100), space(10)),
            Verdict::Record
        );
        match guard.check(t0 + CHECK_EVERY, space(63)) {
            Verdict::Stop { why, free_mb } => {
                assert_eq!(free_mb, Some(63.0));
                assert!(
                    why.contains("63.0 MB free, under [record] min_free_mb 64"),
                    "{why}"
                );
            }
            v => panic!("{v:?}"),
        }
        // Exactly at the floor is room enough.
        let mut guard = DiskGuard::new(64_000_000);
        assert_eq!(guard.check(t0, space(64)), Verdict::Record);
    }

    #[test]
    fn a_file_system_that_cannot_answer_stops_the_recording() {
        let mut guard = DiskGuard::new(1);
        let v = guard.check(Instant::now(), || {
            Err(std::io::Error::from(std::io::ErrorKind::PermissionDenied))
        });
        assert!(
            matches!(&v, Verdict::Stop { free_mb: None, why } if why.contains("cannot be read")),
            "{v:?}"
        );
    }

    #[test]
    fn the_space_of_a_real_folder_is_read() {
        let dir = tempfile::tempdir().expect("temp dir");
        let s = disk_space(dir.path()).expect("statvfs");
        assert!(s.total_bytes > 0 && s.free_bytes <= s.total_bytes, "{s:?}");
        assert!(disk_space(&dir.path().join("no such folder")).is_err());
    }
}
