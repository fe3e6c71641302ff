//! A recording split into parts (`glide-record --split-mb`/`--split-s`, `start.sh
//! --record-split-mb`/`--record-split-s`), as rosbag2's `--max-bag-size` splits a bag: when the
//! part being written reaches the size or the duration, it is finished (summary and index, so
//! it opens on its own) and the next one begins, with the same channels, metadata (its `part`
//! number added) and workcell file. `run.mcap` split is `run-001.mcap`, `run-002.mcap`, ...; the
//! journal goes into the last part. Readers find the parts from the name the recording would
//! have had whole ([`recording_files`]). No IPC here.

use std::path::{Path, PathBuf};

/// The smallest part, MB: a part closes early enough for its last chunk and summary to fit
/// ([`SplitPolicy::closes_at_bytes`]), which needs a few chunks of room.
pub const MIN_SPLIT_MB: f64 = 4.0;
/// The shortest part, s.
pub const MIN_SPLIT_S: f64 = 1.0;
/// The MCAP chunk a split recording writes, bytes (uncompressed; the writer's default, 1 MiB).
pub const CHUNK_BYTES: u64 = 1024 * 1024;
/// Room kept in a part for what is written after it is judged full: the chunk being filled
/// (compressed, at most its uncompressed size plus one message, a JPEG frame of up to 256 KB)
/// and the summary and index (a few KB).
const PART_MARGIN_BYTES: u64 = CHUNK_BYTES + 320 * 1024;

/// When a part is finished and the next begins.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SplitPolicy {
    /// A part's size at most, bytes.
    pub max_bytes: Option<u64>,
    /// A part's span of log time at most, ns.
    pub max_span_ns: Option<u64>,
}

/// A split size or duration that cannot work.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SplitError {
    /// Not a finite number at or over the smallest that works.
    #[error(
        "{flag} {value}: expected {what} of at least {min} (a part must hold its chunks and index)"
    )]
    TooSmall {
        /// The option, as given (`--split-mb`, `--record-split-mb`, ...).
        flag: String,
        /// The value given.
        value: f64,
        /// What it is.
        what: &'static str,
        /// The smallest that works.
        min: f64,
    },
    /// Larger than the file system the recording goes to.
    #[error("{flag} {value}: more than the whole file system of {dir} ({total_mb:.1} MB)")]
    OverDisk {
        /// The option.
        flag: String,
        /// The value given, MB.
        value: f64,
        /// The recording's folder.
        dir: String,
        /// Its file system's size, MB.
        total_mb: f64,
    },
}

impl SplitPolicy {
    /// The policy of a size (MB, 10^6 bytes) and a duration (s), either optional; `flags`
    /// names the two options in messages (the launcher's and the recorder's differ).
    pub fn new(
        split_mb: Option<f64>,
        split_s: Option<f64>,
        flags: (&str, &str),
    ) -> Result<Self, SplitError> {
        let check = |value: Option<f64>, flag: &str, what, min: f64| match value {
            Some(v) if !(v.is_finite() && v >= min) => Err(SplitError::TooSmall {
                flag: flag.to_owned(),
                value: v,
                what,
                min,
            }),
            _ => Ok(value),
        };
        let mb = check(split_mb, flags.0, "a size in MB", MIN_SPLIT_MB)?;
        let s = check(split_s, flags.1, "a duration in s", MIN_SPLIT_S)?;
        Ok(Self {
            max_bytes: mb.map(|mb| (mb * 1e6) as u64),
            max_span_ns: s.map(|s| (s * 1e9) as u64),
        })
    }

    /// Whether the recording is split at all.
    pub fn splits(&self) -> bool {
        self.max_bytes.is_some() || self.max_span_ns.is_some()
    }

    /// The limits as a part's description says them: "100 MB", "60 s", "100 MB and 60 s".
    pub fn limits(&self) -> String {
        let limits: Vec<String> = [
            self.max_bytes.map(|b| format!("{} MB", b as f64 / 1e6)),
            self.max_span_ns.map(|ns| format!("{} s", ns as f64 / 1e9)),
        ]
        .into_iter()
        .flatten()
        .collect();
        limits.join(" and ")
    }

    /// Refuses a size larger than the file system the recording goes to (`total_bytes`).
    pub fn check_disk(&self, flag: &str, dir: &Path, total_bytes: u64) -> Result<(), SplitError> {
        match self.max_bytes {
            Some(max) if max > total_bytes => Err(SplitError::OverDisk {
                flag: flag.to_owned(),
                value: max as f64 / 1e6,
                dir: dir.display().to_string(),
                total_mb: total_bytes as f64 / 1e6,
            }),
            _ => Ok(()),
        }
    }

    /// The bytes written at which a part is judged full: its size less the room its last chunk
    /// and summary take.
    pub fn closes_at_bytes(&self) -> Option<u64> {
        self.max_bytes
            .map(|max| max.saturating_sub(PART_MARGIN_BYTES))
    }

    /// Whether a part that has `written` bytes in its file and spans `span_ns` of log time is
    /// finished here.
    pub fn part_full(&self, written: u64, span_ns: u64) -> bool {
        self.closes_at_bytes().is_some_and(|at| written >= at)
            || self.max_span_ns.is_some_and(|max| span_ns >= max)
    }
}

/// Part `n` (from 1) of the recording that whole would be `whole`: `run.mcap` → `run-001.mcap`.
pub fn part_path(whole: &Path, n: u32) -> PathBuf {
    let stem = whole
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    whole.with_file_name(format!("{stem}-{n:03}.mcap"))
}

/// The files of the recording `path` names: the file itself when it exists, otherwise its parts
/// (`run-001.mcap`, `run-002.mcap`, ... beside it) in the order of their numbers, otherwise
/// `path` alone (which the reader then says is missing). A missing part is for the reader to
/// name ([`crate::replay::Recording::read_parts`] checks the parts' numbers).
pub fn recording_files(path: &Path) -> Vec<PathBuf> {
    if path.exists() {
        return vec![path.to_owned()];
    }
    let stem = path
        .file_stem()
        .map_or_else(String::new, |s| s.to_string_lossy().into_owned());
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_owned(),
        _ => PathBuf::from("."),
    };
    let part_number = |name: &str| -> Option<u32> {
        let digits = name
            .strip_prefix(&stem)?
            .strip_prefix('-')?
            .strip_suffix(".mcap")?;
        (digits.len() >= 3 && digits.bytes().all(|b| b.is_ascii_digit()))
            .then(|| digits.parse().ok())
            .flatten()
    };
    let mut parts: Vec<(u32, PathBuf)> = std::fs::read_dir(&dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| Some((part_number(e.file_name().to_str()?)?, e.path())))
        .collect();
    parts.sort();
    if parts.is_empty() {
        vec![path.to_owned()]
    } else {
        parts.into_iter().map(|(_, p)| p).collect()
    }
}

/// Whether the recording `path` names is there, whole or in parts.
pub fn recording_exists(path: &Path) -> bool {
    recording_files(path).iter().all(|f| f.exists())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_durations_that_cannot_work_are_refused_by_name() {
        let flags = ("--record-split-mb", "--record-split-s");
        for (mb, s, named) in [
            (Some(0.0), None, "--record-split-mb 0"),
            (Some(-5.0), None, "--record-split-mb -5"),
            (Some(3.9), None, "--record-split-mb 3.9"),
            (Some(f64::NAN), None, "--record-split-mb NaN"),
            (None, Some(0.0), "--record-split-s 0"),
            (None, Some(-1.0), "--record-split-s -1"),
            (None, Some(f64::INFINITY), "--record-split-s inf"),
        ] {
            let e = SplitPolicy::new(mb, s, flags).expect_err(named);
            assert!(e.to_string().starts_with(named), "{e}");
        }
        let p = SplitPolicy::new(Some(100.0), Some(60.0), flags).expect("valid");
        assert_eq!(p.max_bytes, Some(100_000_000));
        assert_eq!(p.max_span_ns, Some(60_000_000_000));
        assert!(p.splits());
        assert_eq!(p.limits(), "100 MB and 60 s");
        assert!(!SplitPolicy::new(None, None, flags).expect("none").splits());
        let e = p
            .check_disk("--record-split-mb", Path::new("/runs"), 50_000_000)
            .expect_err("over the disk");
        assert_eq!(
            e.to_string(),
            "--record-split-mb 100: more than the whole file system of /runs (50.0 MB)"
        );
        assert!(
            p.check_disk("--record-split-mb", Path::new("/runs"), 1e9 as u64)
                .is_ok()
        );
    }

    #[test]
    fn a_part_is_full_with_room_left_for_its_last_chunk_and_index() {
        let p = SplitPolicy::new(Some(4.0), Some(10.0), ("a", "b")).expect("valid");
        let at = p.closes_at_bytes().expect("a size");
        assert!(at > 2_000_000 && at < 4_000_000 - CHUNK_BYTES, "{at}");
        assert!(!p.part_full(at - 1, 0));
        assert!(p.part_full(at, 0));
        assert!(p.part_full(0, 10_000_000_000));
        assert!(!p.part_full(0, 9_999_999_999));
    }

    #[test]
    fn parts_are_named_in_order_and_found_from_the_whole_name() {
        let dir = tempfile::tempdir().expect("dir");
        let whole = dir.path().join("run.mcap");
        assert_eq!(part_path(&whole, 1), dir.path().join("run-001.mcap"));
        assert_eq!(part_path(&whole, 12), dir.path().join("run-012.mcap"));
        assert_eq!(recording_files(&whole), vec![whole.clone()]);
        assert!(!recording_exists(&whole));
        for n in [1, 2, 4] {
            std::fs::write(part_path(&whole, n), b"").expect("part");
        }
        std::fs::write(dir.path().join("run-recovered.mcap"), b"").expect("other");
        std::fs::write(dir.path().join("run-01.mcap"), b"").expect("other");
        // In the order of their numbers, a gap left for the reader to name.
        assert_eq!(
            recording_files(&whole),
            vec![
                part_path(&whole, 1),
                part_path(&whole, 2),
                part_path(&whole, 4)
            ]
        );
        std::fs::write(&whole, b"").expect("whole");
        assert_eq!(recording_files(&whole), vec![whole]);
    }
}
