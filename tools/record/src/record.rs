//! Writing a recording: [`Recorder`] takes the values read off the services and the journal's
//! lines and writes them as [`crate::format`] says. No IPC here: `glide-record` reads the
//! services, tests feed it values.

use std::collections::{BTreeMap, HashMap};
use std::io::{Seek, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::MessageHeader;

use crate::format::{
    CONFIG_ATTACHMENT, JOURNAL_SCHEMA, JOURNAL_TOPIC, METADATA_NAME, PART_KEY, RAW_ENCODING,
    SCHEMA_ENCODING, Stamped, Topic, journal_schema_data,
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

/// A writer that counts the bytes its file holds (the MCAP writer seeks back only to patch
/// what it wrote, so the furthest position is the file's size), where the recorder reads it
/// (the MCAP writer keeps its writer to itself).
struct Counted<W> {
    inner: W,
    at: u64,
    size: Arc<AtomicU64>,
}

impl<W: Write> Write for Counted<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.at += n as u64;
        self.size.fetch_max(self.at, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counted<W> {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.at = self.inner.seek(pos)?;
        Ok(self.at)
    }
}

/// What every part of a recording begins with (channels, metadata, the workcell file).
struct Header {
    instance: String,
    extra: Vec<(String, String)>,
    config: Option<(String, u64)>,
}

/// The channels of one part's writer (the same ids in every part: added in one order).
struct Channels {
    services: HashMap<Topic, u16>,
    journal: u16,
    view: HashMap<&'static str, u16>,
}

/// Where the next parts of a split recording go.
pub struct Splitting<W> {
    /// When a part is full.
    pub policy: crate::parts::SplitPolicy,
    /// Opens part `n` (from 2; the recorder was given part 1).
    pub next: Box<dyn FnMut(u32) -> std::io::Result<W>>,
}

/// An MCAP recording being written, in one file or split into parts ([`crate::parts`]).
pub struct Recorder<W: Write + Seek> {
    writer: mcap::Writer<Counted<W>>,
    /// The bytes in the part's file so far.
    part_bytes: Arc<AtomicU64>,
    channels: Channels,
    header: Header,
    counts: BTreeMap<String, ChannelCount>,
    sequence: u32,
    split: Option<Splitting<W>>,
    /// The part being written (1 when not split) and the log time of its first message.
    part: u32,
    part_first_ns: Option<u64>,
}

/// One part's writer, its channels and the bytes in its file so far.
struct Part<W: Write + Seek> {
    writer: mcap::Writer<Counted<W>>,
    channels: Channels,
    bytes: Arc<AtomicU64>,
}

/// Starts part `part` in `out`: the channels, the metadata (`part` added when split) and the
/// workcell file.
fn open_part<W: Write + Seek>(
    out: W,
    header: &Header,
    part: Option<u32>,
) -> Result<Part<W>, RecordError> {
    let size = Arc::new(AtomicU64::new(0));
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .chunk_size(Some(crate::parts::CHUNK_BYTES))
        .profile("")
        .create(Counted {
            inner: out,
            at: 0,
            size: size.clone(),
        })?;
    let mut services = HashMap::new();
    for topic in Topic::all() {
        let schema = writer.add_schema(
            topic.schema_name(),
            SCHEMA_ENCODING,
            topic.schema_data().as_bytes(),
        )?;
        let channel = writer.add_channel(schema, &topic.name(), RAW_ENCODING, &BTreeMap::new())?;
        services.insert(topic, channel);
    }
    let journal_schema = writer.add_schema(
        JOURNAL_SCHEMA,
        "jsonschema",
        journal_schema_data().as_bytes(),
    )?;
    let journal = writer.add_channel(journal_schema, JOURNAL_TOPIC, "json", &BTreeMap::new())?;
    let mut view = HashMap::new();
    for c in crate::view::view_channels() {
        let schema = writer.add_schema(&c.schema.name, &c.schema.encoding, &c.schema.data)?;
        view.insert(
            c.topic,
            writer.add_channel(schema, c.topic, c.message_encoding, &BTreeMap::new())?,
        );
    }
    let mut metadata = BTreeMap::from([
        ("instance".to_owned(), header.instance.clone()),
        (
            "contract_version".to_owned(),
            ipc_types::CONTRACT_VERSION.to_string(),
        ),
        (
            "recorder".to_owned(),
            format!("glide-record {}", env!("CARGO_PKG_VERSION")),
        ),
    ]);
    for (k, v) in &header.extra {
        metadata.insert(k.clone(), v.clone());
    }
    if let Some(part) = part {
        metadata.insert(PART_KEY.to_owned(), part.to_string());
    }
    writer.write_metadata(&mcap::records::Metadata {
        name: METADATA_NAME.to_owned(),
        metadata,
    })?;
    if let Some((text, t_ns)) = &header.config {
        attach(&mut writer, text, *t_ns)?;
    }
    Ok(Part {
        writer,
        channels: Channels {
            services,
            journal,
            view,
        },
        bytes: size,
    })
}

fn attach<W: Write + Seek>(
    writer: &mut mcap::Writer<W>,
    toml_text: &str,
    t_ns: u64,
) -> Result<(), RecordError> {
    writer.attach(&mcap::Attachment {
        log_time: t_ns,
        create_time: t_ns,
        name: CONFIG_ATTACHMENT.to_owned(),
        media_type: "application/toml".to_owned(),
        data: std::borrow::Cow::Borrowed(toml_text.as_bytes()),
    })?;
    Ok(())
}

impl<W: Write + Seek> Recorder<W> {
    /// Starts a recording of the pipeline `instance` into `out`: a channel for every
    /// [`Topic`] and the journal, and the recording's metadata (`extra` added to it).
    pub fn new(out: W, instance: &str, extra: &[(&str, String)]) -> Result<Self, RecordError> {
        Self::start(out, instance, extra, None)
    }

    /// The same, split into parts as `split` says: `out` is part 1, its `next` opens the others.
    pub fn split(
        out: W,
        instance: &str,
        extra: &[(&str, String)],
        split: Splitting<W>,
    ) -> Result<Self, RecordError> {
        Self::start(out, instance, extra, Some(split))
    }

    fn start(
        out: W,
        instance: &str,
        extra: &[(&str, String)],
        split: Option<Splitting<W>>,
    ) -> Result<Self, RecordError> {
        let header = Header {
            instance: instance.to_owned(),
            extra: extra
                .iter()
                .map(|(k, v)| ((*k).to_owned(), v.clone()))
                .collect(),
            config: None,
        };
        let Part {
            writer,
            channels,
            bytes: part_bytes,
        } = open_part(out, &header, split.as_ref().map(|_| 1))?;
        Ok(Self {
            writer,
            part_bytes,
            channels,
            header,
            counts: BTreeMap::new(),
            sequence: 0,
            split,
            part: 1,
            part_first_ns: None,
        })
    }

    /// The part being written (1 for a recording not split).
    pub fn part(&self) -> u32 {
        self.part
    }

    /// Finishes the part being written and begins the next when the part is full (said by the
    /// split policy, after a message logged at `t_ns`).
    fn next_part_if_full(&mut self, t_ns: u64) -> Result<(), RecordError> {
        let first_ns = *self.part_first_ns.get_or_insert(t_ns);
        let Some(split) = self.split.as_mut() else {
            return Ok(());
        };
        let written = self.part_bytes.load(Ordering::Relaxed);
        if !split
            .policy
            .part_full(written, t_ns.saturating_sub(first_ns))
        {
            return Ok(());
        }
        let next = self.part + 1;
        let out = (split.next)(next)
            .map_err(|e| RecordError::Write(format!("opening part {next}: {e}")))?;
        let part = open_part(out, &self.header, Some(next))?;
        let mut full = std::mem::replace(&mut self.writer, part.writer);
        self.channels = part.channels;
        self.part_bytes = part.bytes;
        self.part = next;
        self.part_first_ns = None;
        full.finish()?;
        Ok(())
    }

    /// Attaches the text of the workcell file the pipeline runs with, at `t_ns` (to every part).
    pub fn attach_config(&mut self, toml_text: &str, t_ns: u64) -> Result<(), RecordError> {
        attach(&mut self.writer, toml_text, t_ns)?;
        self.header.config = Some((toml_text.to_owned(), t_ns));
        Ok(())
    }

    /// Writes `value`, read off `topic`'s service, logged at its publish time.
    pub fn write<T: Stamped>(&mut self, topic: Topic, value: &T) -> Result<(), RecordError> {
        debug_assert_eq!(core::mem::size_of::<T>(), topic.size(), "{topic:?}");
        let stamp = *value.stamp();
        let channel_id = self.channels.services[&topic];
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
        self.next_part_if_full(stamp.publish_ns)
    }

    /// Writes a message of the view (scene, frames, plots), logged at `t_ns`.
    pub fn write_view(
        &mut self,
        message: &crate::view::ViewMessage,
        t_ns: u64,
    ) -> Result<(), RecordError> {
        let Some(&channel_id) = self.channels.view.get(message.topic()) else {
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
        self.next_part_if_full(t_ns)
    }

    /// Writes one journal line (a JSON object with `t_ns`), logged at its `t_ns`, into the part
    /// being written (the journal is added at the end: the last part); a line that is not one
    /// is skipped and counted as lost.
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
            channel_id: self.channels.journal,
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

    /// `n` robot states every 2 ms, their joint angles hard to compress.
    fn record_robot_states(r: &mut Recorder<std::io::BufWriter<std::fs::File>>, n: u64) {
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        for seq in 1..=n {
            let mut q = [0.0; 6];
            for v in &mut q {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *v = x as f64 / u64::MAX as f64;
            }
            let s = RobotState {
                stamp: Stamp {
                    seq,
                    publish_ns: 1_000_000_000 + seq * 2_000_000,
                    ..Stamp::default()
                },
                q_rad: q,
                qd_rad_s: q,
                ..RobotState::default()
            };
            r.write(Topic::RobotState, &s).expect("write");
        }
    }

    fn split_recorder(
        dir: &std::path::Path,
        policy: crate::parts::SplitPolicy,
    ) -> Recorder<std::io::BufWriter<std::fs::File>> {
        let whole = dir.join("run.mcap");
        let open = move |n| {
            std::fs::File::create(crate::parts::part_path(&whole, n)).map(std::io::BufWriter::new)
        };
        let first = open(1).expect("part 1");
        let mut r = Recorder::split(
            first,
            "test",
            &[("run_id", "r1".into())],
            Splitting {
                policy,
                next: Box::new(open),
            },
        )
        .expect("recorder");
        r.attach_config("[record]\n", 1).expect("attach");
        r
    }

    #[test]
    fn a_split_recording_is_parts_under_the_size_each_complete_read_back_as_one() {
        let dir = tempfile::tempdir().expect("dir");
        let policy = crate::parts::SplitPolicy {
            max_bytes: Some(4_000_000),
            max_span_ns: None,
        };
        let mut r = split_recorder(dir.path(), policy);
        let n = 150_000;
        record_robot_states(&mut r, n);
        r.write_journal_line(r#"{"t_ns":1500,"stage":"supervisor","event":"mode","mode":1}"#)
            .expect("journal");
        let parts = r.part();
        let counts = r.finish().expect("finish");
        assert_eq!(counts["/robot_state"].messages, n);
        assert!(parts >= 3, "{parts} parts");
        let whole = dir.path().join("run.mcap");
        for p in 1..=parts {
            let file = crate::parts::part_path(&whole, p);
            let bytes = std::fs::read(&file).expect("part");
            assert!(
                bytes.len() <= 4_000_000,
                "{}: {} bytes",
                file.display(),
                bytes.len()
            );
            assert!(
                crate::recover::is_finished(&bytes),
                "{} not finished",
                file.display()
            );
            // Each part on its own: its number, the run's metadata and the workcell file.
            let part = crate::replay::Recording::read(&bytes).expect("a part reads alone");
            assert_eq!(part.metadata.get("part"), Some(&p.to_string()));
            assert_eq!(part.metadata.get("run_id").map(String::as_str), Some("r1"));
            assert_eq!(part.config.as_deref(), Some("[record]\n"));
        }
        let (rec, files) = crate::replay::Recording::open(&whole).expect("the parts as one");
        assert_eq!(files.len() as u32, parts);
        assert_eq!(rec.messages.len() as u64, n);
        assert_eq!(rec.journal.len(), 1, "the journal, in the last part");
        assert!(!rec.metadata.contains_key("part"));
        // Nothing lost or repeated between parts.
        for (i, m) in rec.messages.iter().enumerate() {
            let s: RobotState = crate::format::decode(Topic::RobotState, &m.bytes).expect("decode");
            assert_eq!(s.stamp.seq, i as u64 + 1);
        }
    }

    #[test]
    fn a_split_by_duration_and_a_missing_part_is_named() {
        let dir = tempfile::tempdir().expect("dir");
        let policy = crate::parts::SplitPolicy {
            max_bytes: None,
            max_span_ns: Some(1_000_000_000),
        };
        let mut r = split_recorder(dir.path(), policy);
        // 3.5 s of states at 500 Hz: parts of 1 s.
        record_robot_states(&mut r, 1_750);
        assert_eq!(r.part(), 4);
        r.finish().expect("finish");
        let whole = dir.path().join("run.mcap");
        let (rec, _) = crate::replay::Recording::open(&whole).expect("reads");
        assert_eq!(rec.messages.len(), 1_750);
        std::fs::remove_file(crate::parts::part_path(&whole, 2)).expect("rm");
        let e = crate::replay::Recording::open(&whole).expect_err("a part missing");
        assert!(
            e.to_string()
                .ends_with("run-003.mcap: part 3 where part 2 was expected (part 2 is missing)"),
            "{e}"
        );
    }
}
