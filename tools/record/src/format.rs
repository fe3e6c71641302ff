//! What a recording holds, defined once for the recorder and the player.
//!
//! One MCAP channel per pipeline service. A message is the service's `#[repr(C)]` value byte
//! for byte (message encoding [`RAW_ENCODING`]; every recorded type is `bytemuck::Pod`, so it
//! has no padding and any bytes of its size are a value): exact, NaN included, and as cheap to
//! write as a copy. The channel's schema is named by the type's contract name (its iceoryx2 type
//! name, e.g. `glide::RobotState/v2`), so a recording from another contract version is told
//! apart by name, and its size is checked too. The log time of a message is its publish time
//! (`stamp.publish_ns`, `CLOCK_MONOTONIC`), the publish time in the MCAP header the same.
//! The journal's events are messages on [`JOURNAL_TOPIC`] (JSON, one event each, schema
//! [`JOURNAL_SCHEMA`]), logged at their own `t_ns`.

use iceoryx2::prelude::ZeroCopySend;
use ipc_types::{
    GroundTruth, HandObservation, Heartbeat, Override, PipelineStatus, RobotCommand, RobotLink,
    RobotState, SafetyState, ServiceNames, StageId, Stamp, WearableCommand, WearableState,
};

/// The message encoding of every service channel: the value's bytes, as in shared memory.
pub const RAW_ENCODING: &str = "glide-repr-c";
/// The schema encoding of those channels (the schema data says which type and layout).
pub const SCHEMA_ENCODING: &str = "glide-repr-c";
/// The journal's channel.
pub const JOURNAL_TOPIC: &str = "/journal";
/// The journal's schema name; its messages are JSON objects.
pub const JOURNAL_SCHEMA: &str = "glide::JournalEvent";
/// The journal's JSON schema: the fields every entry has (`glide_runtime::journal::Entry`) and
/// the event names (`glide_runtime::journal::Event`, read from the enum, not written again).
pub fn journal_schema_data() -> String {
    serde_json::json!({
        "type": "object",
        "properties": {
            "t_ns": {"type": "integer"},
            "unix_ns": {"type": "integer"},
            "stage": {"type": "string"},
            "event": {"type": "string", "enum": glide_runtime::journal::Event::names()},
            "instance": {"type": "string"},
            "run_id": {"type": "string"},
        },
        "required": ["t_ns", "stage", "event"],
    })
    .to_string()
}
/// MCAP metadata record of the recording: instance, contract version, recorder version.
pub const METADATA_NAME: &str = "glide-recording";
/// The metadata key of a split recording's part number (from 1; absent in a recording of one
/// file).
pub const PART_KEY: &str = "part";
/// The attachment holding the workcell file the pipeline ran with (its thresholds and bands,
/// for whoever reads the recording later: `glide-report --plots`).
pub const CONFIG_ATTACHMENT: &str = "workcell.toml";

/// What is wrong with a file that should be a recording.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    /// Not an MCAP file, or a truncated or damaged one.
    #[error("not a readable MCAP file: {0}")]
    NotMcap(String),
    /// A channel of ours whose schema is another contract's type.
    #[error(
        "channel {topic}: schema {found:?}, this build's contract has {expected:?} (a recording from another contract version)"
    )]
    OtherContract {
        topic: String,
        found: String,
        expected: &'static str,
    },
    /// A message whose size is not its type's.
    #[error("channel {topic}: a message of {found} bytes, {expected} expected")]
    WrongSize {
        topic: String,
        found: usize,
        expected: usize,
    },
    /// A channel of ours in another encoding.
    #[error("channel {topic}: message encoding {found:?}, {RAW_ENCODING:?} expected")]
    WrongEncoding { topic: String, found: String },
    /// Nothing of ours in it.
    #[error("no channel of the pipeline's services in it")]
    Empty,
}

/// A recorded service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    GroundTruth,
    Hand,
    Safety,
    RobotCommand,
    RobotState,
    RobotLink,
    WearableCommand,
    WearableState,
    Override,
    Status,
    Health(StageId),
}

/// The contract name of `T` (its iceoryx2 type name).
fn contract_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: reading the name has no precondition; `unsafe` in iceoryx2's trait is the
    // implementer's promise about the layout, which `ipc-types` makes for every message.
    unsafe { <T as ZeroCopySend>::type_name() }
}

impl Topic {
    /// Every recorded service, in pipeline order.
    pub fn all() -> Vec<Topic> {
        let mut all = vec![
            Topic::GroundTruth,
            Topic::Hand,
            Topic::Safety,
            Topic::RobotCommand,
            Topic::RobotState,
            Topic::RobotLink,
            Topic::WearableCommand,
            Topic::WearableState,
            Topic::Override,
            Topic::Status,
        ];
        all.extend(StageId::ALL.into_iter().map(Topic::Health));
        all
    }

    /// The channel's topic in the recording (no instance name in it).
    pub fn name(self) -> String {
        match self {
            Topic::GroundTruth => "/ground_truth".into(),
            Topic::Hand => "/hand".into(),
            Topic::Safety => "/safety".into(),
            Topic::RobotCommand => "/robot_cmd".into(),
            Topic::RobotState => "/robot_state".into(),
            Topic::RobotLink => "/robot_link".into(),
            Topic::WearableCommand => "/wearable_cmd".into(),
            Topic::WearableState => "/wearable_state".into(),
            Topic::Override => "/override".into(),
            Topic::Status => "/status".into(),
            Topic::Health(stage) => format!("/health/{}", stage.as_str()),
        }
    }

    /// The topic named `name`, if it is one of ours.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::all().into_iter().find(|t| t.name() == name)
    }

    /// The iceoryx2 service of this topic in the pipeline `names`.
    pub fn service(self, names: &ServiceNames) -> String {
        match self {
            Topic::GroundTruth => names.ground_truth(),
            Topic::Hand => names.hand(),
            Topic::Safety => names.safety(),
            Topic::RobotCommand => names.robot_cmd(),
            Topic::RobotState => names.robot_state(),
            Topic::RobotLink => names.robot_link(),
            Topic::WearableCommand => names.wearable_cmd(),
            Topic::WearableState => names.wearable_state(),
            Topic::Override => names.override_(),
            Topic::Status => names.status(),
            Topic::Health(stage) => names.health(stage),
        }
    }

    /// The contract name and the size of the topic's type.
    fn layout(self) -> (&'static str, usize) {
        fn of<T: ZeroCopySend>() -> (&'static str, usize) {
            (contract_name::<T>(), core::mem::size_of::<T>())
        }
        match self {
            Topic::GroundTruth => of::<GroundTruth>(),
            Topic::Hand => of::<HandObservation>(),
            Topic::Safety => of::<SafetyState>(),
            Topic::RobotCommand => of::<RobotCommand>(),
            Topic::RobotState => of::<RobotState>(),
            Topic::RobotLink => of::<RobotLink>(),
            Topic::WearableCommand => of::<WearableCommand>(),
            Topic::WearableState => of::<WearableState>(),
            Topic::Override => of::<Override>(),
            Topic::Status => of::<PipelineStatus>(),
            Topic::Health(_) => of::<Heartbeat>(),
        }
    }

    /// The contract name of the topic's type: the channel's schema name.
    pub fn schema_name(self) -> &'static str {
        self.layout().0
    }

    /// The size of the topic's type, bytes.
    pub fn size(self) -> usize {
        self.layout().1
    }

    /// The schema's data: what a reader needs to decode the bytes.
    pub fn schema_data(self) -> String {
        format!(
            "{}: {} bytes, the #[repr(C)] struct of that name in the ipc-types crate (contract version {}), little-endian, no padding",
            self.schema_name(),
            self.size(),
            ipc_types::CONTRACT_VERSION
        )
    }
}

/// Every recorded type starts with its [`Stamp`]; the log time is its `publish_ns`.
pub trait Stamped: bytemuck::Pod + ZeroCopySend + core::fmt::Debug {
    /// The message's stamp.
    fn stamp(&self) -> &Stamp;
}

macro_rules! stamped {
    ($($t:ty),*) => {
        $(impl Stamped for $t {
            fn stamp(&self) -> &Stamp {
                &self.stamp
            }
        })*
    };
}
stamped!(
    GroundTruth,
    HandObservation,
    SafetyState,
    RobotCommand,
    RobotState,
    RobotLink,
    WearableCommand,
    WearableState,
    Override,
    PipelineStatus,
    Heartbeat
);

/// Decodes a recorded message of `topic` as `T` (the caller picks `T` for the topic).
pub fn decode<T: Stamped>(topic: Topic, bytes: &[u8]) -> Result<T, FormatError> {
    bytemuck::try_pod_read_unaligned(bytes).map_err(|_| FormatError::WrongSize {
        topic: topic.name(),
        found: bytes.len(),
        expected: core::mem::size_of::<T>(),
    })
}

#[cfg(test)]
mod tests {

    /// The journal channel's schema names every event of the enum.
    #[test]
    fn the_journal_schema_is_the_enums() {
        let schema: serde_json::Value = serde_json::from_str(&journal_schema_data()).expect("JSON");
        let names: Vec<&str> = schema["properties"]["event"]["enum"]
            .as_array()
            .expect("enum")
            .iter()
            .map(|v| v.as_str().expect("name"))
            .collect();
        assert_eq!(names, glide_runtime::journal::Event::names());
        assert_eq!(
            schema["required"],
            serde_json::json!(["t_ns", "stage", "event"])
        );
    }

    use super::*;

    #[test]
    fn every_topic_has_a_unique_name_a_contract_schema_and_a_size() {
        let all = Topic::all();
        assert_eq!(all.len(), 10 + StageId::ALL.len());
        for t in &all {
            assert_eq!(Topic::from_name(&t.name()), Some(*t));
            assert!(
                t.schema_name().starts_with("glide::"),
                "{}",
                t.schema_name()
            );
            assert!(t.size() >= core::mem::size_of::<Stamp>());
            assert!(t.schema_data().contains(t.schema_name()));
        }
        assert_eq!(Topic::RobotState.schema_name(), "glide::RobotState/v2");
        assert_eq!(Topic::from_name("/nosuch"), None);
    }

    #[test]
    fn decoding_checks_the_size() {
        let state = RobotState {
            controller_time_s: 1.5,
            ..RobotState::default()
        };
        let bytes = bytemuck::bytes_of(&state);
        let back: RobotState = decode(Topic::RobotState, bytes).expect("decodes");
        assert_eq!(back, state);
        assert!(matches!(
            decode::<RobotState>(Topic::RobotState, &bytes[1..]),
            Err(FormatError::WrongSize { .. })
        ));
    }
}
