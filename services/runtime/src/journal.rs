//! The run journal: one JSON line per safety-relevant event (mode changes, FDCM entry and exit
//! and why, overrides, stage starts and stops), stamped with `CLOCK_MONOTONIC`. Each stage
//! appends to a file of its own; `services/start.sh` merges them in time order into the run's
//! `journal.jsonl`.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use serde_json::{Map, Value};

/// The journal cannot be opened.
#[derive(Debug, thiserror::Error)]
#[error("cannot open journal {path}: {source}")]
pub struct JournalError {
    /// The file.
    pub path: PathBuf,
    /// What the OS said.
    pub source: std::io::Error,
}

/// A stage's journal (or none).
pub struct Journal {
    out: Option<BufWriter<File>>,
    stage: &'static str,
}

impl Journal {
    /// Appends to `path`, or journals nothing when `None`.
    pub fn open(path: Option<&Path>, stage: &'static str) -> Result<Self, JournalError> {
        let out = match path {
            None => None,
            Some(p) => Some(BufWriter::new(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|source| JournalError { path: p.to_owned(), source })?,
            )),
        };
        Ok(Self { out, stage })
    }

    /// Records `event` with `fields`, flushed at once (a crash must not lose it).
    pub fn event(&mut self, event: &str, fields: &[(&str, Value)]) {
        let Some(out) = self.out.as_mut() else { return };
        let mut line = Map::new();
        line.insert("t_ns".into(), Value::from(ipc_types::monotonic_now_ns()));
        line.insert("stage".into(), Value::from(self.stage));
        line.insert("event".into(), Value::from(event));
        for (k, v) in fields {
            line.insert((*k).to_owned(), v.clone());
        }
        // A journal that cannot be written must not stop a safety stage.
        let _ = writeln!(out, "{}", Value::Object(line)).and_then(|()| out.flush());
    }
}
