//! The run journal: one JSON line per safety-relevant event (mode changes, FDCM entry and exit
//! and why, overrides, stage starts and stops), stamped with `CLOCK_MONOTONIC` (`t_ns`, what
//! every deadline and message stamp uses) and, for a person correlating it with other records,
//! the wall clock (`unix_ns`), the pipeline's instance and the run's id (`run_id`, from
//! [`RUN_ID_ENV`], which `services/start.sh` sets to the run folder's name; absent without it).
//! Each stage appends to a file of its own; `services/start.sh` merges them in time order into
//! the run's `journal.jsonl`.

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

/// The environment variable naming the run a stage belongs to (every process of a run
/// inherits it from `services/start.sh`).
pub const RUN_ID_ENV: &str = "GLIDE_RUN_ID";

/// A stage's journal (or none).
pub struct Journal {
    out: Option<BufWriter<File>>,
    stage: &'static str,
    instance: String,
    run_id: Option<String>,
}

impl Journal {
    /// Appends to `path` the events of `stage` of the pipeline `instance`, or journals nothing
    /// when `None`.
    pub fn open(path: Option<&Path>, stage: &'static str, instance: &str) -> Result<Self, JournalError> {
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
        let run_id = std::env::var(RUN_ID_ENV).ok().filter(|id| !id.is_empty());
        Ok(Self { out, stage, instance: instance.to_owned(), run_id })
    }

    /// Records `event` with `fields`, flushed at once (a crash must not lose it).
    pub fn event(&mut self, event: &str, fields: &[(&str, Value)]) {
        let Some(out) = self.out.as_mut() else { return };
        let mut line = Map::new();
        line.insert("t_ns".into(), Value::from(ipc_types::monotonic_now_ns()));
        line.insert("stage".into(), Value::from(self.stage));
        line.insert("event".into(), Value::from(event));
        let unix_ns = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
        line.insert("unix_ns".into(), Value::from(unix_ns));
        line.insert("instance".into(), Value::from(self.instance.as_str()));
        if let Some(id) = &self.run_id {
            line.insert("run_id".into(), Value::from(id.as_str()));
        }
        for (k, v) in fields {
            line.insert((*k).to_owned(), v.clone());
        }
        // A journal that cannot be written must not stop a safety stage.
        let _ = writeln!(out, "{}", Value::Object(line)).and_then(|()| out.flush());
    }
}
