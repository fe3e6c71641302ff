//! The PC side of the ArUcoGlide wearable's serial link (Bluetooth SPP, `/dev/rfcommN`): the
//! framed protocol shared with the ESP32 firmware (`firmware/`) and a link that device-io can
//! call once per robot cycle.

pub mod link;
pub mod protocol;

pub use link::{LinkConfig, LinkCounters, LinkError, Port, WearableLink};
pub use protocol::{Decoder, Frame, Packet, ProtocolError};
/// The message types the link speaks in, re-exported for callers and tools.
pub use ipc_types::{WearableCommand, WearableState};
