//! `glide-record recover FILE`: what a recording whose writer died (SIGKILL, a power loss)
//! holds, as a finished file. Such a file has no summary section and ends inside a record; it
//! is read from its start record by record (chunks decompressed) until the first record that
//! is not whole, and every schema, channel, message, attachment and metadata read is written
//! again, with the same ids, into a new file that is finished and indexed. What the last,
//! unfinished chunk held is lost: at the recorder's chunk size, the last second or so.

use std::io::{Seek, Write};

use mcap::read::{ChunkFlattener, Options};
use mcap::records::Record;

/// A recording that cannot be recovered.
#[derive(Debug, thiserror::Error)]
pub enum RecoverError {
    /// Not an MCAP file at all (no magic at its start).
    #[error("not an MCAP file: {0}")]
    NotMcap(String),
    /// The new file could not be written.
    #[error("writing the recovered file: {0}")]
    Write(#[from] mcap::McapError),
}

/// What a recovery kept.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Recovered {
    /// Messages written into the new file.
    pub messages: u64,
    /// Channels and schemas.
    pub channels: usize,
    pub schemas: usize,
    /// Attachments and metadata records.
    pub attachments: usize,
    pub metadata: usize,
    /// Why reading stopped before the file's end (None: it was whole).
    pub cut: Option<String>,
}

/// Whether `bytes` is a finished MCAP file (its footer and end magic in place).
pub fn is_finished(bytes: &[u8]) -> bool {
    mcap::read::footer(bytes).is_ok()
}

/// Reads `bytes` (an MCAP file, finished or not) as far as it is whole and writes what it
/// holds, finished, into `out`.
pub fn recover<W: Write + Seek>(bytes: &[u8], out: W) -> Result<Recovered, RecoverError> {
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecoverError::NotMcap(
            "it does not start with the MCAP magic".into(),
        ));
    }
    let records = ChunkFlattener::new_with_options(bytes, Options::IgnoreEndMagic.into())
        .map_err(|e| RecoverError::NotMcap(e.to_string()))?;
    let mut writer = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .create(out)?;
    let mut got = Recovered::default();
    for record in records {
        let record = match record {
            Ok(r) => r,
            Err(e) => {
                got.cut = Some(e.to_string());
                break;
            }
        };
        match record {
            Record::Schema { header, data } => {
                writer.add_schema_with_id(header.id, &header.name, &header.encoding, &data)?;
                got.schemas += 1;
            }
            Record::Channel(c) => {
                writer.add_channel_with_id(
                    c.id,
                    c.schema_id,
                    &c.topic,
                    &c.message_encoding,
                    &c.metadata,
                )?;
                got.channels += 1;
            }
            Record::Message { header, data } => {
                writer.write_to_known_channel(&header, &data)?;
                got.messages += 1;
            }
            Record::Attachment { header, data, .. } => {
                writer.attach(&mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data,
                })?;
                got.attachments += 1;
            }
            Record::Metadata(m) => {
                writer.write_metadata(&m)?;
                got.metadata += 1;
            }
            // The indexes and statistics are written anew; the end records end the data.
            Record::DataEnd(_) | Record::Footer(_) => break,
            _ => {}
        }
    }
    writer.finish()?;
    Ok(got)
}

/// The recovered file's default name beside `file`: `run.mcap` → `run-recovered.mcap`.
pub fn recovered_name(file: &std::path::Path) -> std::path::PathBuf {
    let stem = file
        .file_stem()
        .map_or_else(|| "recording".into(), |s| s.to_string_lossy().into_owned());
    file.with_file_name(format!("{stem}-recovered.mcap"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Topic;
    use crate::record::Recorder;
    use ipc_types::{RobotState, Stamp};

    /// A finished recording of `n` robot states and the config attached.
    fn recording(n: u64) -> Vec<u8> {
        let mut out = std::io::Cursor::new(Vec::new());
        let mut r = Recorder::new(&mut out, "t", &[]).expect("recorder");
        r.attach_config("instance = \"t\"\n", 1).expect("attach");
        for seq in 1..=n {
            let state = RobotState {
                stamp: Stamp {
                    seq,
                    publish_ns: seq * 2_000_000,
                    ..Stamp::default()
                },
                ..RobotState::default()
            };
            r.write(Topic::RobotState, &state).expect("write");
        }
        r.finish().expect("finish");
        out.into_inner()
    }

    fn messages_of(bytes: &[u8]) -> usize {
        let stream = mcap::MessageStream::new(bytes).expect("a readable file");
        let mut n = 0;
        for m in stream {
            m.expect("a message");
            n += 1;
        }
        n
    }

    #[test]
    fn a_cut_recording_is_recovered_up_to_its_last_whole_chunk() {
        let whole = recording(60_000);
        assert!(is_finished(&whole));
        let all = messages_of(&whole);
        // Cut where a killed writer leaves it: a third, two thirds, inside the summary.
        for cut in [whole.len() / 3, 2 * whole.len() / 3, whole.len() - 20] {
            let part = &whole[..cut];
            assert!(!is_finished(part), "cut at {cut}");
            let mut out = std::io::Cursor::new(Vec::new());
            let got = recover(part, &mut out).expect("recover");
            let recovered = out.into_inner();
            assert!(is_finished(&recovered), "cut at {cut}");
            assert_eq!(messages_of(&recovered) as u64, got.messages);
            assert!(got.messages > 0 && got.messages as usize <= all, "{got:?}");
            assert_eq!((got.attachments, got.metadata), (1, 1), "{got:?}");
            // Our own reader takes it as a recording of ours, config and all.
            let read = crate::replay::Recording::read(&recovered).expect("a recording of ours");
            assert_eq!(read.messages.len() as u64, got.messages);
            assert!(read.config.is_some() && read.metadata.contains_key("instance"));
        }
        // A whole file comes through whole.
        let mut out = std::io::Cursor::new(Vec::new());
        let got = recover(&whole, &mut out).expect("recover");
        assert_eq!((got.messages as usize, got.cut), (all, None));
    }

    #[test]
    fn what_is_no_mcap_file_is_refused() {
        let mut out = std::io::Cursor::new(Vec::new());
        assert!(matches!(
            recover(b"not an mcap file", &mut out),
            Err(RecoverError::NotMcap(_))
        ));
        assert_eq!(
            recovered_name(std::path::Path::new("/r/run.mcap")),
            std::path::Path::new("/r/run-recovered.mcap")
        );
    }
}
