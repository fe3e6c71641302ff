//! Writing a recording: [`Recorder`] takes the values read off the services and the journal's
//! lines and writes them as [`crate::format`] says. No IPC here: `glide-record` reads the
//! services, tests feed it values.

use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};

use mcap::records::MessageHeader;

use crate::format::{
    CONFIG_ATTACHMENT, JOURNAL_SCHEMA, JOURNAL_TOPIC, METADATA_NAME, RAW_ENCODING, SCHEMA_ENCODING,
    Stamped, Topic, journal_schema_data,
};

/// Why a recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP writer failed (the disk full, the file gone): what it said, with its cause.
    #[error("writing the recording: {0}")]
    Write(String),
}

impl From<mcap::McapError> for RecordError {
    fn from(e: mcap::McapError) -> Self {
        // The writer's own words hide the OS's ("No space left on device"); say both.
        let mut why = e.to_string();
        let mut source = std::error::Error::source(&e);
        while let Some(s) = source {
            why.push_str(&format!(": {s}"));
            source = s.source();
        }
        RecordError::Write(why)
    }
}

/// What was recorded on one channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChannelCount {
    /// Messages written.
    pub messages: u64,
    /// Messages the publisher sent that never reached the recorder (gaps in `stamp.seq`; a
    /// restarted publisher starting again at 1 is no gap).
    pub lost: u64,
    last_seq: Option<u64>,
}

impl ChannelCount {
    fn count(&mut self, seq: u64) {
        self.messages += 1;
        if let Some(last) = self.last_seq
            && seq > last + 1
        {
            self.lost += seq - last - 1;
        }
        self.last_seq = Some(seq);
    }
}

/// An MCAP recording being written.
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: HashMap<Topic, u16>,
    journal_channel: u16,
    view_channels: HashMap<&'static str, u16>,
    counts: BTreeMap<String, ChannelCount>,
    sequence: u32,
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording of the pipeline `instance` into `out`: a channel for every
    /// [`Topic`] and the journal, and the recording's metadata (`extra` added to it).
    pub fn new(out: W, instance: &str, extra: &[(&str, String)]) -> Result<Self, RecordError> {
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .create(out)?;
        let mut channels = HashMap::new();
        for topic in Topic::all() {
            let schema = writer.add_schema(
                topic.schema_name(),
                SCHEMA_ENCODING,
                topic.schema_data().as_bytes(),
            )?;
            let channel =
                writer.add_channel(schema, &topic.name(), RAW_ENCODING, &BTreeMap::new())?;
            channels.insert(topic, channel);
        }
        let journal_schema = writer.add_schema(
            JOURNAL_SCHEMA,
            "jsonschema",
            journal_schema_data().as_bytes(),
        )?;
        let journal_channel =
            writer.add_channel(journal_schema, JOURNAL_TOPIC, "json", &BTreeMap::new())?;
        let mut view_channels = HashMap::new();
        for c in crate::view::view_channels() {
            let schema = writer.add_schema(&c.schema.name, &c.schema.encoding, &c.schema.data)?;
            view_channels.insert(
                c.topic,
                writer.add_channel(schema, c.topic, c.message_encoding, &BTreeMap::new())?,
            );
        }
        let mut metadata = BTreeMap::from([
            ("instance".to_owned(), instance.to_owned()),
            (
                "contract_version".to_owned(),
                ipc_types::CONTRACT_VERSION.to_string(),
            ),
            (
                "recorder".to_owned(),
                format!("glide-record {}", env!("CARGO_PKG_VERSION")),
            ),
        ]);
        for (k, v) in extra {
            metadata.insert((*k).to_owned(), v.clone());
        }
        writer.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.to_owned(),
            metadata,
        })?;
        Ok(Self {
            writer,
            channels,
            journal_channel,
            view_channels,
            counts: BTreeMap::new(),
            sequence: 0,
        })
    }

    /// Attaches the text of the workcell file the pipeline runs with, at `t_ns`.
    pub fn attach_config(&mut self, toml_text: &str, t_ns: u64) -> Result<(), RecordError> {
        let attachment = mcap::Attachment {
            log_time: t_ns,
            create_time: t_ns,
            name: CONFIG_ATTACHMENT.to_owned(),
            media_type: "application/toml".to_owned(),
            data: std::borrow::Cow::Borrowed(toml_text.as_bytes()),
        };
        self.writer.attach(&attachment)?;
        Ok(())
    }

    /// Writes `value`, read off `topic`'s service, logged at its publish time.
    pub fn write<T: Stamped>(&mut self, topic: Topic, value: &T) -> Result<(), RecordError> {
        debug_assert_eq!(core::mem::size_of::<T>(), topic.size(), "{topic:?}");
        let stamp = *value.stamp();
        let channel_id = self.channels[&topic];
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: stamp.publish_ns,
            publish_time: stamp.publish_ns,
        };
        self.writer
            .write_to_known_channel(&header, bytemuck::bytes_of(value))?;
        self.counts
            .entry(topic.name())
            .or_default()
            .count(stamp.seq);
        Ok(())
    }

    /// Writes a message of the view (scene, frames, plots), logged at `t_ns`.
    pub fn write_view(
        &mut self,
        message: &crate::view::ViewMessage,
        t_ns: u64,
    ) -> Result<(), RecordError> {
        let Some(&channel_id) = self.view_channels.get(message.topic()) else {
            return Ok(());
        };
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer
            .write_to_known_channel(&header, &message.encode())?;
        self.counts
            .entry(message.topic().to_owned())
            .or_default()
            .messages += 1;
        Ok(())
    }

    /// Writes one journal line (a JSON object with `t_ns`), logged at its `t_ns`; a line that
    /// is not one is skipped and counted as lost.
    pub fn write_journal_line(&mut self, line: &str) -> Result<(), RecordError> {
        let t_ns = serde_json::from_str::<serde_json::Value>(line)
            .ok()
            .and_then(|v| v["t_ns"].as_u64());
        let count = self.counts.entry(JOURNAL_TOPIC.to_owned()).or_default();
        let Some(t_ns) = t_ns else {
            count.lost += 1;
            return Ok(());
        };
        count.messages += 1;
        self.sequence = self.sequence.wrapping_add(1);
        let header = MessageHeader {
            channel_id: self.journal_channel,
            sequence: self.sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        self.writer
            .write_to_known_channel(&header, line.trim_end().as_bytes())?;
        Ok(())
    }

    /// The counts so far, by topic.
    pub fn counts(&self) -> &BTreeMap<String, ChannelCount> {
        &self.counts
    }

    /// Writes the summary and index; the counts by topic.
    pub fn finish(mut self) -> Result<BTreeMap<String, ChannelCount>, RecordError> {
        self.writer.finish()?;
        Ok(self.counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::{RobotState, Stamp};

    #[test]
    fn counts_gaps_in_the_sequence_but_not_a_restart() {
        let mut c = ChannelCount::default();
        for seq in [1, 2, 3, 6, 7, 1, 2] {
            c.count(seq);
        }
        assert_eq!((c.messages, c.lost), (7, 2));
    }

    /// A disk with `room` bytes left.
    struct FillingDisk {
        bytes: Vec<u8>,
        room: usize,
        at: u64,
    }

    impl std::io::Write for FillingDisk {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            if self.bytes.len() + buf.len() > self.room {
                return Err(std::io::Error::from_raw_os_error(libc::ENOSPC));
            }
            self.bytes.extend_from_slice(buf);
            self.at += buf.len() as u64;
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl std::io::Seek for FillingDisk {
        fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
            if let std::io::SeekFrom::Start(p) = pos {
                self.at = p;
            }
            Ok(self.at)
        }
    }

    #[test]
    fn a_full_disk_is_an_error_not_a_panic_or_a_wait() {
        let mut r = Recorder::new(
            FillingDisk {
                bytes: Vec::new(),
                room: 64 * 1024,
                at: 0,
            },
            "test",
            &[],
        )
        .expect("room for the header");
        let mut failed = None;
        for seq in 1..=200_000u64 {
            let s = RobotState {
                stamp: Stamp {
                    seq,
                    publish_ns: seq * 2_000_000,
                    ..Stamp::default()
                },
                q_rad: [seq as f64; 6],
                ..RobotState::default()
            };
            if let Err(e) = r.write(Topic::RobotState, &s) {
                failed = Some((seq, e.to_string()));
                break;
            }
        }
        let (seq, why) = failed.expect("the disk filled");
        assert!(seq > 10, "failed only at {seq}");
        assert!(
            why.contains("writing the recording") && why.contains("No space left"),
            "{why}"
        );
    }

    #[test]
    fn writes_a_file_the_player_reads_back() {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut out, "test", &[("run_id", "r1".into())]).expect("recorder");
        for seq in 1..=3u64 {
            let s = RobotState {
                stamp: Stamp {
                    seq,
                    publish_ns: 1_000 * seq,
                    ..Stamp::default()
                },
                controller_time_s: seq as f64,
                ..RobotState::default()
            };
            r.write(Topic::RobotState, &s).expect("write");
        }
        r.write_journal_line(r#"{"t_ns":1500,"stage":"supervisor","event":"mode","mode":1}"#)
            .expect("journal");
        r.write_journal_line("not json").expect("journal");
        r.attach_config("[orientation]\nband_rad = 0.1\n", 1_600)
            .expect("attach");
        let counts = r.finish().expect("finish");
        assert_eq!(counts["/robot_state"].messages, 3);
        assert_eq!(
            (counts["/journal"].messages, counts["/journal"].lost),
            (1, 1)
        );
        let bytes = out.into_inner();
        let rec = crate::replay::Recording::read(&bytes).expect("reads");
        assert_eq!(rec.messages.len(), 3);
        assert_eq!(rec.journal.len(), 1);
        assert_eq!(rec.metadata.get("run_id").map(String::as_str), Some("r1"));
        assert_eq!(
            rec.config.as_deref(),
            Some("[orientation]\nband_rad = 0.1\n")
        );
        let back: RobotState =
            crate::format::decode(Topic::RobotState, &rec.messages[2].bytes).expect("decode");
        assert_eq!(back.controller_time_s, 3.0);
    }
}
