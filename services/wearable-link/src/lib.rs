//! The ArUcoGlide wearable's serial link (Bluetooth SPP, `/dev/rfcommN`): the framed protocol
//! shared with the ESP32 firmware (`firmware/`), the PC side's link that device-io calls once
//! per robot cycle. The firmware's behaviour as a Rust twin (the simulated device) is the wearable
//! simulator's (`tools/sim/wearable`).

pub mod link;
pub mod protocol;

/// The message types the link speaks in, re-exported for callers and tools.
pub use ipc_types::{WearableCommand, WearableState};
pub use link::{LinkConfig, LinkCounters, LinkError, Port, WearableLink};
pub use protocol::{Decoder, Frame, Packet, ProtocolError};
