//! The run's journal as it is written: the stages' `<stage>.journal.jsonl` files in the run
//! folder, followed like `tail -f`, so the live view shows each event as it happens (the
//! recording gets the merged journal when the run ends, complete and in time order).

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// One file followed as it grows: only the bytes written since the last look are read, and a
/// line not yet complete (a write under way) is kept for the next look.
#[derive(Debug, Default)]
pub struct FileTail {
    offset: u64,
    partial: String,
}

/// What one look at a followed file found.
#[derive(Debug, Default, PartialEq)]
pub struct Tailed {
    /// The file is shorter than what was read of it (truncated or replaced): it was read again
    /// from its start, and `lines` are its lines from there.
    pub restarted: bool,
    /// The complete lines written since the last look, without their newlines.
    pub lines: Vec<String>,
}

impl FileTail {
    /// The complete lines `path` got since the last look, at most `max_bytes` of it read this
    /// time (the rest at the next look); `None` when it cannot be opened (not there yet).
    pub fn poll(&mut self, path: &Path, max_bytes: u64) -> Option<Tailed> {
        let mut file = std::fs::File::open(path).ok()?;
        let mut out = Tailed::default();
        let Ok(len) = file.metadata().map(|m| m.len()) else {
            return Some(out);
        };
        if len < self.offset {
            (self.offset, self.partial) = (0, String::new());
            out.restarted = true;
        }
        if len == self.offset || file.seek(SeekFrom::Start(self.offset)).is_err() {
            return Some(out);
        }
        let mut new = Vec::new();
        let Ok(read) = file
            .take((len - self.offset).min(max_bytes))
            .read_to_end(&mut new)
        else {
            return Some(out);
        };
        self.offset += read as u64;
        self.partial.push_str(&String::from_utf8_lossy(&new));
        while let Some(end) = self.partial.find('\n') {
            let line: String = self.partial.drain(..=end).collect();
            if !line.trim().is_empty() {
                out.lines.push(line.trim_end().to_owned());
            }
        }
        Some(out)
    }
}

/// Follows every `*.journal.jsonl` file of a folder.
#[derive(Debug)]
pub struct JournalTail {
    dir: PathBuf,
    /// Per file: how far it was read, and a line not yet complete.
    files: BTreeMap<PathBuf, FileTail>,
}

impl JournalTail {
    /// Follows the journals in `dir` (those there now and those that appear later).
    pub fn new(dir: &Path) -> Self {
        Self {
            dir: dir.to_owned(),
            files: BTreeMap::new(),
        }
    }

    /// The complete lines written since the last call, file by file.
    pub fn poll(&mut self) -> Vec<String> {
        let mut lines = Vec::new();
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return lines;
        };
        for path in entries.filter_map(|e| e.ok().map(|e| e.path())) {
            if !path
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(".journal.jsonl"))
            {
                continue;
            }
            let tail = self.files.entry(path.clone()).or_default();
            if let Some(tailed) = tail.poll(&path, u64::MAX) {
                lines.extend(tailed.lines);
            }
        }
        lines
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn follows_complete_lines_of_every_journal_as_they_are_written() {
        let dir = tempfile::tempdir().expect("dir");
        let mut tail = JournalTail::new(dir.path());
        assert!(tail.poll().is_empty());
        let mut supervisor =
            std::fs::File::create(dir.path().join("supervisor.journal.jsonl")).expect("file");
        std::fs::write(dir.path().join("camera.log"), "not a journal\n").expect("log");
        write!(supervisor, "{{\"t_ns\":1}}\n{{\"t_ns\":2").expect("write");
        assert_eq!(tail.poll(), vec![r#"{"t_ns":1}"#]);
        writeln!(supervisor, "}}").expect("write");
        std::fs::write(dir.path().join("control.journal.jsonl"), "{\"t_ns\":3}\n").expect("write");
        let mut got = tail.poll();
        got.sort();
        assert_eq!(got, vec![r#"{"t_ns":2}"#, r#"{"t_ns":3}"#]);
        assert!(tail.poll().is_empty());
    }
}
