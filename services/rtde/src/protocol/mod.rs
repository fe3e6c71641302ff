//! The RTDE wire format (protocol version 2), both directions: packet framing, the typed
//! packets, the value types and their big-endian packing, and an incremental stream decoder.
//!
//! A packet is `u16 size` (including the 3-byte header), `u8 type`, payload, all big-endian.
//! The same request type byte means different payloads in the two directions (a client's `V`
//! carries the asked version, the controller's `V` whether it accepted), so the packets are
//! split into [`ToServer`] (client → controller) and [`ToClient`] (controller → client), and a
//! [`Decoder`] is built for one direction. Nothing here panics on any input: every malformed
//! packet is a [`ProtocolError`] saying what was expected and what was found.

use std::fmt;

/// Smallest packet: the header alone.
pub const HEADER_SIZE: usize = 3;
/// Largest packet this codec accepts or produces (the controller's own limit is of this order).
pub const MAX_PACKET_SIZE: usize = 4096;
/// The protocol version this crate speaks.
pub const PROTOCOL_VERSION: u16 = 2;

/// Packet type bytes.
pub mod packet_type {
    pub const REQUEST_PROTOCOL_VERSION: u8 = b'V';
    pub const GET_CONTROLLER_VERSION: u8 = b'v';
    pub const TEXT_MESSAGE: u8 = b'M';
    pub const DATA_PACKAGE: u8 = b'U';
    pub const SETUP_OUTPUTS: u8 = b'O';
    pub const SETUP_INPUTS: u8 = b'I';
    pub const START: u8 = b'S';
    pub const PAUSE: u8 = b'P';
}

/// Name of a packet type byte, for messages.
pub fn packet_type_name(type_byte: u8) -> &'static str {
    match type_byte {
        packet_type::REQUEST_PROTOCOL_VERSION => "REQUEST_PROTOCOL_VERSION (V)",
        packet_type::GET_CONTROLLER_VERSION => "GET_CONTROLLER_VERSION (v)",
        packet_type::TEXT_MESSAGE => "TEXT_MESSAGE (M)",
        packet_type::DATA_PACKAGE => "DATA_PACKAGE (U)",
        packet_type::SETUP_OUTPUTS => "SETUP_OUTPUTS (O)",
        packet_type::SETUP_INPUTS => "SETUP_INPUTS (I)",
        packet_type::START => "START (S)",
        packet_type::PAUSE => "PAUSE (P)",
        _ => "unknown",
    }
}

/// Everything that can be wrong with bytes on the wire.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    #[error("packet size {size} is below the {HEADER_SIZE}-byte header")]
    SizeTooSmall { size: u16 },
    #[error("packet size {size} exceeds the maximum of {max} bytes (oversized)")]
    Oversized { size: usize, max: usize },
    #[error("unknown packet type byte 0x{type_byte:02x}; expected one of V v M U O I S P")]
    UnknownPacketType { type_byte: u8 },
    #[error("{packet}: expected a payload of {expected} bytes, found {found}")]
    PayloadLength {
        packet: &'static str,
        expected: usize,
        found: usize,
    },
    #[error("{packet}: expected at least {expected} payload bytes, found {found}")]
    PayloadTooShort {
        packet: &'static str,
        expected: usize,
        found: usize,
    },
    #[error(
        "{what}: expected printable ASCII without commas, found byte 0x{byte:02x} at offset {offset}"
    )]
    NotAscii {
        what: &'static str,
        byte: u8,
        offset: usize,
    },
    #[error(
        "unknown RTDE type name {found:?}; expected one of BOOL UINT8 UINT32 UINT64 INT32 DOUBLE VECTOR3D VECTOR6D VECTOR6INT32 VECTOR6UINT32"
    )]
    UnknownTypeName { found: String },
    #[error(
        "data package for recipe {recipe_id}: expected {expected} payload bytes for its recipe, found {found}"
    )]
    DataLength {
        recipe_id: u8,
        expected: usize,
        found: usize,
    },
    #[error("data package: expected {expected} values for the recipe, found {found}")]
    ValueCount { expected: usize, found: usize },
    #[error("data package value {index}: expected type {expected}, found {found}")]
    ValueType {
        index: usize,
        expected: &'static str,
        found: &'static str,
    },
    #[error("{what}: {found} bytes do not fit in {max}")]
    TooLong {
        what: &'static str,
        found: usize,
        max: usize,
    },
    #[error("stream is unusable after an earlier framing error: {0}")]
    Poisoned(Box<ProtocolError>),
}

/// RTDE variable types.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VarType {
    Bool,
    Uint8,
    Uint32,
    Uint64,
    Int32,
    Double,
    Vector3d,
    Vector6d,
    Vector6Int32,
    Vector6Uint32,
}

impl VarType {
    pub const ALL: [VarType; 10] = [
        VarType::Bool,
        VarType::Uint8,
        VarType::Uint32,
        VarType::Uint64,
        VarType::Int32,
        VarType::Double,
        VarType::Vector3d,
        VarType::Vector6d,
        VarType::Vector6Int32,
        VarType::Vector6Uint32,
    ];

    /// The type from its wire name (`"DOUBLE"`, `"VECTOR6D"`, ...).
    pub fn parse(name: &str) -> Result<Self, ProtocolError> {
        VarType::ALL
            .iter()
            .copied()
            .find(|t| t.name() == name)
            .ok_or_else(|| ProtocolError::UnknownTypeName {
                found: name.to_string(),
            })
    }

    /// The wire name.
    pub fn name(self) -> &'static str {
        match self {
            VarType::Bool => "BOOL",
            VarType::Uint8 => "UINT8",
            VarType::Uint32 => "UINT32",
            VarType::Uint64 => "UINT64",
            VarType::Int32 => "INT32",
            VarType::Double => "DOUBLE",
            VarType::Vector3d => "VECTOR3D",
            VarType::Vector6d => "VECTOR6D",
            VarType::Vector6Int32 => "VECTOR6INT32",
            VarType::Vector6Uint32 => "VECTOR6UINT32",
        }
    }

    /// Packed size in bytes.
    pub fn size_bytes(self) -> usize {
        match self {
            VarType::Bool | VarType::Uint8 => 1,
            VarType::Uint32 | VarType::Int32 => 4,
            VarType::Uint64 | VarType::Double => 8,
            VarType::Vector3d => 24,
            VarType::Vector6d => 48,
            VarType::Vector6Int32 | VarType::Vector6Uint32 => 24,
        }
    }
}

impl fmt::Display for VarType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One RTDE value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Value {
    Bool(bool),
    Uint8(u8),
    Uint32(u32),
    Uint64(u64),
    Int32(i32),
    Double(f64),
    Vector3d([f64; 3]),
    Vector6d([f64; 6]),
    Vector6Int32([i32; 6]),
    Vector6Uint32([u32; 6]),
}

impl Value {
    pub fn var_type(&self) -> VarType {
        match self {
            Value::Bool(_) => VarType::Bool,
            Value::Uint8(_) => VarType::Uint8,
            Value::Uint32(_) => VarType::Uint32,
            Value::Uint64(_) => VarType::Uint64,
            Value::Int32(_) => VarType::Int32,
            Value::Double(_) => VarType::Double,
            Value::Vector3d(_) => VarType::Vector3d,
            Value::Vector6d(_) => VarType::Vector6d,
            Value::Vector6Int32(_) => VarType::Vector6Int32,
            Value::Vector6Uint32(_) => VarType::Vector6Uint32,
        }
    }

    /// The zero value of a type.
    pub fn zero(t: VarType) -> Value {
        match t {
            VarType::Bool => Value::Bool(false),
            VarType::Uint8 => Value::Uint8(0),
            VarType::Uint32 => Value::Uint32(0),
            VarType::Uint64 => Value::Uint64(0),
            VarType::Int32 => Value::Int32(0),
            VarType::Double => Value::Double(0.0),
            VarType::Vector3d => Value::Vector3d([0.0; 3]),
            VarType::Vector6d => Value::Vector6d([0.0; 6]),
            VarType::Vector6Int32 => Value::Vector6Int32([0; 6]),
            VarType::Vector6Uint32 => Value::Vector6Uint32([0; 6]),
        }
    }

    fn put(&self, out: &mut Vec<u8>) {
        match self {
            Value::Bool(b) => out.push(u8::from(*b)),
            Value::Uint8(v) => out.push(*v),
            Value::Uint32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Uint64(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Int32(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Double(v) => out.extend_from_slice(&v.to_be_bytes()),
            Value::Vector3d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6d(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Int32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            Value::Vector6Uint32(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
        }
    }
}

/// A field of a setup reply: the variable's type, or why the controller cannot give it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecipeField {
    Type(VarType),
    /// `NOT_FOUND`: the controller has no such variable.
    NotFound,
    /// `IN_USE`: an input already written by another client.
    InUse,
}

impl RecipeField {
    pub fn name(self) -> &'static str {
        match self {
            RecipeField::Type(t) => t.name(),
            RecipeField::NotFound => "NOT_FOUND",
            RecipeField::InUse => "IN_USE",
        }
    }

    pub fn parse(name: &str) -> Result<Self, ProtocolError> {
        match name {
            "NOT_FOUND" => Ok(RecipeField::NotFound),
            "IN_USE" => Ok(RecipeField::InUse),
            other => VarType::parse(other).map(RecipeField::Type),
        }
    }
}

/// Controller software version (`v` reply).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ControllerVersion {
    pub major: u32,
    pub minor: u32,
    pub bugfix: u32,
    pub build: u32,
}

impl fmt::Display for ControllerVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}.{}.{}.{}",
            self.major, self.minor, self.bugfix, self.build
        )
    }
}

/// Text message (`M`, protocol v2 layout, the same in both directions).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextMessage {
    /// 0 exception, 1 error, 2 warning, 3 info.
    pub level: u8,
    pub source: String,
    pub text: String,
}

impl TextMessage {
    pub const EXCEPTION: u8 = 0;
    pub const ERROR: u8 = 1;
    pub const WARNING: u8 = 2;
    pub const INFO: u8 = 3;
}

/// Packets a client sends to the controller.
#[derive(Debug, Clone, PartialEq)]
pub enum ToServer {
    RequestProtocolVersion {
        version: u16,
    },
    GetControllerVersion,
    TextMessage(TextMessage),
    SetupOutputs {
        frequency_hz: f64,
        names: Vec<String>,
    },
    SetupInputs {
        names: Vec<String>,
    },
    Start,
    Pause,
    /// Input data package; decode the payload with the input recipe's types ([`decode_values`]).
    DataPackage {
        recipe_id: u8,
        payload: Vec<u8>,
    },
}

/// Packets the controller sends to a client.
#[derive(Debug, Clone, PartialEq)]
pub enum ToClient {
    ProtocolVersionReply {
        accepted: bool,
    },
    ControllerVersion(ControllerVersion),
    TextMessage(TextMessage),
    /// Recipe id 0 means the setup was refused.
    SetupOutputsReply {
        recipe_id: u8,
        fields: Vec<RecipeField>,
    },
    SetupInputsReply {
        recipe_id: u8,
        fields: Vec<RecipeField>,
    },
    StartReply {
        accepted: bool,
    },
    PauseReply {
        accepted: bool,
    },
    /// Output data package; decode the payload with the output recipe's types.
    DataPackage {
        recipe_id: u8,
        payload: Vec<u8>,
    },
}

/// Either direction, for [`encode`].
#[derive(Debug, Clone, PartialEq)]
pub enum Packet {
    ToServer(ToServer),
    ToClient(ToClient),
}

impl From<ToServer> for Packet {
    fn from(p: ToServer) -> Self {
        Packet::ToServer(p)
    }
}

impl From<ToClient> for Packet {
    fn from(p: ToClient) -> Self {
        Packet::ToClient(p)
    }
}

impl ToServer {
    /// An input data package from values (in recipe order).
    pub fn data(recipe_id: u8, values: &[Value]) -> Self {
        ToServer::DataPackage {
            recipe_id,
            payload: encode_values(values),
        }
    }
}

impl ToClient {
    /// An output data package from values (in recipe order).
    pub fn data(recipe_id: u8, values: &[Value]) -> Self {
        ToClient::DataPackage {
            recipe_id,
            payload: encode_values(values),
        }
    }
}

mod decode;
mod encode;

pub use decode::*;
pub use encode::*;

#[cfg(test)]
mod tests;
