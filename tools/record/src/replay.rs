//! Reading a recording back, and moving its times to a new clock so its inputs can be
//! published again (`glide-replay`). No IPC here.

use std::collections::BTreeMap;

use ipc_types::{HandObservation, Override, RobotState, Stamp, WearableState};

use crate::format::{
    CONFIG_ATTACHMENT, FormatError, JOURNAL_TOPIC, METADATA_NAME, PART_KEY, RAW_ENCODING, Topic,
};

/// A file of a recording that cannot be read, named.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {why}")]
pub struct FileError {
    /// The file.
    pub file: String,
    /// What is wrong with it.
    pub why: String,
}

/// One recorded service message.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// Its service.
    pub topic: Topic,
    /// Its publish time in the recorded run, ns.
    pub log_time_ns: u64,
    /// The value's bytes (size checked against the topic's type).
    pub bytes: Vec<u8>,
}

/// A recording read into memory.
#[derive(Debug, Default)]
pub struct Recording {
    /// The service messages in log-time order.
    pub messages: Vec<Recorded>,
    /// The journal's entries in time order (a line that is no entry is left out).
    pub journal: Vec<glide_runtime::journal::Entry>,
    /// The recording's metadata (instance, contract version, run id, ...).
    pub metadata: BTreeMap<String, String>,
    /// The workcell file the pipeline ran with, when the recorder had it.
    pub config: Option<String>,
}

impl Recording {
    /// Reads and checks a whole recording: an MCAP file with a summary (a recording cut short
    /// has none), whose channels of ours carry this build's contract types.
    pub fn read(bytes: &[u8]) -> Result<Self, FormatError> {
        let recording = Self::read_file(bytes)?;
        if recording.messages.is_empty() {
            return Err(FormatError::Empty);
        }
        Ok(recording)
    }

    /// The recording `path` names, whole or split ([`crate::parts::recording_files`]): each
    /// file read and checked as [`Recording::read`] does, the parts of one run numbered 1, 2,
    /// ... in order, their messages and journals merged in time order, the metadata and
    /// workcell file the first part's (less its part number). Also the files read.
    pub fn open(path: &std::path::Path) -> Result<(Self, Vec<std::path::PathBuf>), FileError> {
        let files = crate::parts::recording_files(path);
        let mut whole: Option<Recording> = None;
        for (i, file) in files.iter().enumerate() {
            let fail = |why: String| FileError {
                file: file.display().to_string(),
                why,
            };
            let bytes = std::fs::read(file).map_err(|e| fail(e.to_string()))?;
            let mut part = Self::read_file(&bytes).map_err(|e| fail(e.to_string()))?;
            let number = part.metadata.remove(PART_KEY);
            if files.len() > 1 {
                let expected = (i + 1).to_string();
                match number {
                    Some(n) if n == expected => {}
                    Some(n) => {
                        return Err(fail(format!(
                            "part {n} where part {expected} was expected (part {expected} is missing)"
                        )));
                    }
                    None => return Err(fail("not a part of a split recording".into())),
                }
            }
            let Some(first) = whole.as_mut() else {
                whole = Some(part);
                continue;
            };
            for key in ["instance", "run_id"] {
                if part.metadata.get(key) != first.metadata.get(key) {
                    return Err(fail(format!(
                        "{key} {:?}, the first part's is {:?}: a part of another run",
                        part.metadata.get(key),
                        first.metadata.get(key)
                    )));
                }
            }
            first.messages.append(&mut part.messages);
            first.journal.append(&mut part.journal);
        }
        let mut recording = whole.unwrap_or_default();
        if recording.messages.is_empty() {
            return Err(FileError {
                file: path.display().to_string(),
                why: FormatError::Empty.to_string(),
            });
        }
        recording.messages.sort_by_key(|m| m.log_time_ns);
        recording.journal.sort_by_key(|e| e.t_ns);
        Ok((recording, files))
    }

    /// One file, perhaps one part of a split recording (with no message of a service then).
    fn read_file(bytes: &[u8]) -> Result<Self, FormatError> {
        let not_mcap = |e: mcap::McapError| FormatError::NotMcap(e.to_string());
        let summary = mcap::Summary::read(bytes)
            .map_err(not_mcap)?
            .ok_or_else(|| {
                FormatError::NotMcap(
                    "it is not finished (its recorder was killed, or the power failed, before it wrote the summary section); recover what it holds with `glide-record recover FILE`".into(),
                )
            })?;
        for channel in summary.channels.values() {
            let Some(topic) = Topic::from_name(&channel.topic) else {
                continue;
            };
            let found = channel
                .schema
                .as_ref()
                .map_or_else(String::new, |s| s.name.clone());
            if found != topic.schema_name() {
                return Err(FormatError::OtherContract {
                    topic: channel.topic.clone(),
                    found,
                    expected: topic.schema_name(),
                });
            }
            if channel.message_encoding != RAW_ENCODING {
                return Err(FormatError::WrongEncoding {
                    topic: channel.topic.clone(),
                    found: channel.message_encoding.clone(),
                });
            }
        }
        let mut recording = Recording::default();
        for index in summary
            .metadata_indexes
            .iter()
            .filter(|m| m.name == METADATA_NAME)
        {
            recording.metadata.extend(
                mcap::read::metadata(bytes, index)
                    .map_err(not_mcap)?
                    .metadata,
            );
        }
        for index in summary
            .attachment_indexes
            .iter()
            .filter(|a| a.name == CONFIG_ATTACHMENT)
        {
            let attachment = mcap::read::attachment(bytes, index).map_err(not_mcap)?;
            recording.config = Some(String::from_utf8_lossy(&attachment.data).into_owned());
        }
        for message in mcap::MessageStream::new(bytes).map_err(not_mcap)? {
            let message = message.map_err(not_mcap)?;
            if message.channel.topic == JOURNAL_TOPIC {
                if let Some(entry) = std::str::from_utf8(&message.data)
                    .ok()
                    .and_then(|line| glide_runtime::journal::Entry::parse(line).ok())
                {
                    recording.journal.push(entry);
                }
                continue;
            }
            let Some(topic) = Topic::from_name(&message.channel.topic) else {
                continue;
            };
            if message.data.len() != topic.size() {
                return Err(FormatError::WrongSize {
                    topic: topic.name(),
                    found: message.data.len(),
                    expected: topic.size(),
                });
            }
            recording.messages.push(Recorded {
                topic,
                log_time_ns: message.log_time,
                bytes: message.data.into_owned(),
            });
        }
        recording.messages.sort_by_key(|m| m.log_time_ns);
        recording.journal.sort_by_key(|e| e.t_ns);
        Ok(recording)
    }

    /// The first service message's log time, ns.
    pub fn start_ns(&self) -> u64 {
        self.messages.first().map_or(0, |m| m.log_time_ns)
    }
}

/// Maps the recorded run's clock onto the replay's: a recorded time `t` (0 stays 0, "not
/// set") becomes `to + (t - from) / speed`, so ages and intervals are kept (scaled by `speed`).
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    /// The recorded time mapped to `to`, ns.
    pub from_ns: u64,
    /// The replay's time of `from`, ns.
    pub to_ns: u64,
    /// Playback speed (1: recorded pace).
    pub speed: f64,
}

impl Clock {
    /// The replay's time of recorded time `t_ns`.
    pub fn map(&self, t_ns: u64) -> u64 {
        if t_ns == 0 {
            return 0;
        }
        let dt = (t_ns as i128 - self.from_ns as i128) as f64 / self.speed;
        (self.to_ns as i128 + dt.round() as i128).max(1) as u64
    }

    fn stamp(&self, s: &mut Stamp) {
        s.origin_capture_ns = self.map(s.origin_capture_ns);
        s.input_publish_ns = self.map(s.input_publish_ns);
        s.input_received_ns = self.map(s.input_received_ns);
        s.publish_ns = self.map(s.publish_ns);
    }
}

/// A replayable input: its times moved to the replay's clock.
pub trait Retime {
    /// Moves every time of the message through `clock`.
    fn retime(&mut self, clock: &Clock);
}

impl Retime for HandObservation {
    fn retime(&mut self, clock: &Clock) {
        clock.stamp(&mut self.stamp);
    }
}

impl Retime for WearableState {
    fn retime(&mut self, clock: &Clock) {
        clock.stamp(&mut self.stamp);
    }
}

impl Retime for RobotState {
    fn retime(&mut self, clock: &Clock) {
        clock.stamp(&mut self.stamp);
        self.origin_command_sent_ns = clock.map(self.origin_command_sent_ns);
    }
}

impl Retime for Override {
    fn retime(&mut self, clock: &Clock) {
        clock.stamp(&mut self.stamp);
        self.since_ns = clock.map(self.since_ns);
    }
}

/// The topics `glide-replay` plays back: the pipeline's inputs from the camera side, the
/// wearable and the robot, and the watchdog's override (the supervisor's start-up FDCM ends
/// with it, as in the recorded run).
pub const REPLAYED: [Topic; 4] = [
    Topic::Hand,
    Topic::WearableState,
    Topic::RobotState,
    Topic::Override,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_keeps_intervals_and_zero() {
        let c = Clock {
            from_ns: 1_000,
            to_ns: 50_000,
            speed: 1.0,
        };
        assert_eq!(c.map(0), 0);
        assert_eq!(c.map(1_000), 50_000);
        assert_eq!(c.map(900), 49_900);
        let fast = Clock { speed: 2.0, ..c };
        assert_eq!(fast.map(3_000), 51_000);
        let mut s = RobotState {
            stamp: Stamp {
                seq: 4,
                origin_capture_ns: 800,
                publish_ns: 1_200,
                ..Stamp::default()
            },
            origin_command_sent_ns: 1_100,
            ..RobotState::default()
        };
        s.retime(&c);
        assert_eq!(
            (
                s.stamp.seq,
                s.stamp.origin_capture_ns,
                s.stamp.input_publish_ns,
                s.stamp.publish_ns,
                s.origin_command_sent_ns
            ),
            (4, 49_800, 0, 50_200, 50_100)
        );
    }

    #[test]
    fn what_is_not_a_recording_is_named() {
        assert!(matches!(
            Recording::read(b"hello"),
            Err(FormatError::NotMcap(_))
        ));
        let mut out = std::io::Cursor::new(Vec::new());
        let r = crate::record::Recorder::new(&mut out, "t", &[]).expect("recorder");
        r.finish().expect("finish");
        let bytes = out.into_inner();
        assert!(matches!(Recording::read(&bytes), Err(FormatError::Empty)));
        // Cut short: no summary.
        assert!(matches!(
            Recording::read(&bytes[..bytes.len() / 2]),
            Err(FormatError::NotMcap(_))
        ));
    }
}
