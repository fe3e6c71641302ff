//! `glide-record` and `glide-replay`: a pipeline's services in an MCAP file, and back.
//!
//! - [`format`]: the recording's one definition: a channel per service (its topic, its schema
//!   named by the type's contract name), each message the service's fixed-layout value byte for
//!   byte, the log time its publish time; the journal's events as log messages.
//! - [`record`]: writes a recording from values read off the services.
//! - [`parts`]: a recording split into parts by size or duration, each a complete file, and
//!   the parts found again from the name the recording would have whole.
//! - [`disk`]: the recorder's guard of its file system's free space (`[record] min_free_mb`).
//! - [`recover`]: a recording whose writer was killed, finished up to its last whole chunk
//!   (`glide-record recover FILE`).
//! - [`view`]: the scene (Foxglove's 3D panel) and plottable numbers made from the services'
//!   values, in the recording and the live view alike.
//! - [`frames`]: camera frames as JPEGs with the detected marker drawn (`--frames`).
//! - [`journal_tail`]: the stages' journals followed as they are written (for the live view).
//! - [`live`]: serves the same channels over the Foxglove WebSocket protocol, read-only;
//!   [`live_client`] is a plain client of it.
//! - [`replay`]: reads one back (naming what is wrong with a file that is not one of ours) and
//!   moves its times to a new clock, so the inputs can be published again; [`robot_sim`] is
//!   the replay's simulated arm (`--robot sim`: the controller simulator and device-io).
//!
//! The binaries wire these to iceoryx2: `glide-record` attaches read-only like `latency-probe`
//! (its subscribers queue [`glide_runtime::stage::RECORDER_BUFFER`] samples and every service
//! overwrites the oldest, so a late recorder loses samples, counted, and never holds a
//! publisher up); `glide-replay` publishes the recorded inputs into a fresh instance.

pub mod disk;
pub mod format;
pub mod frames;
pub mod journal_tail;
pub mod live;
pub mod live_client;
pub mod parts;
pub mod record;
pub mod recover;
pub mod replay;
pub mod robot_sim;
pub mod view;

pub use format::{FormatError, Topic};

/// The recorder's own journal in a run folder (`glide-record --events`): its
/// `recording_stopped` event, merged by `glide-report` with the stages' journals.
pub const RECORDER_JOURNAL: &str = "record.journal.jsonl";
