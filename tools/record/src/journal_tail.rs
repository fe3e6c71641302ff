//! The run's journal as it is written: the stages' `<stage>.journal.jsonl` files in the run
//! folder, followed like `tail -f`, so the live view shows each event as it happens (the
//! recording gets the merged journal when the run ends, complete and in time order).

use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Follows every `*.journal.jsonl` file of a folder.
#[derive(Debug)]
pub struct JournalTail {
    dir: PathBuf,
    /// Per file: how far it was read, and a line not yet complete.
    files: BTreeMap<PathBuf, (u64, String)>,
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
            let (offset, partial) = self.files.entry(path.clone()).or_default();
            let Ok(mut file) = std::fs::File::open(&path) else {
                continue;
            };
            let Ok(len) = file.metadata().map(|m| m.len()) else {
                continue;
            };
            if len < *offset {
                // Truncated or replaced: start again.
                (*offset, *partial) = (0, String::new());
            }
            if len == *offset || file.seek(SeekFrom::Start(*offset)).is_err() {
                continue;
            }
            let mut new = Vec::new();
            let Ok(read) = file.take(len - *offset).read_to_end(&mut new) else {
                continue;
            };
            *offset += read as u64;
            partial.push_str(&String::from_utf8_lossy(&new));
            while let Some(end) = partial.find('\n') {
                let line: String = partial.drain(..=end).collect();
                if !line.trim().is_empty() {
                    lines.push(line.trim_end().to_owned());
                }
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
