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
use std::marker::PhantomData;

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

/// Packs values back to back, big-endian.
pub fn encode_values(values: &[Value]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.iter().map(|v| v.var_type().size_bytes()).sum());
    for v in values {
        v.put(&mut out);
    }
    out
}

/// Appends one framed data package (`U`: recipe id, then the values) to `out`, the same bytes
/// as [`encode`] of [`ToServer::data`] or [`ToClient::data`] but without building the packet,
/// so a buffer kept by the caller makes it allocation-free.
pub fn encode_data_package(recipe_id: u8, values: &[Value], out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let size = HEADER_SIZE + 1 + values.iter().map(|v| v.var_type().size_bytes()).sum::<usize>();
    if size > MAX_PACKET_SIZE {
        return Err(ProtocolError::Oversized { size, max: MAX_PACKET_SIZE });
    }
    out.extend_from_slice(&(size as u16).to_be_bytes());
    out.push(packet_type::DATA_PACKAGE);
    out.push(recipe_id);
    for v in values {
        v.put(out);
    }
    Ok(())
}

/// Checks that `values` have exactly the recipe's types.
pub fn check_values(types: &[VarType], values: &[Value]) -> Result<(), ProtocolError> {
    if types.len() != values.len() {
        return Err(ProtocolError::ValueCount {
            expected: types.len(),
            found: values.len(),
        });
    }
    for (index, (t, v)) in types.iter().zip(values).enumerate() {
        if v.var_type() != *t {
            return Err(ProtocolError::ValueType {
                index,
                expected: t.name(),
                found: v.var_type().name(),
            });
        }
    }
    Ok(())
}

/// Byte size of a data package payload for a recipe, without the recipe id.
pub fn recipe_size_bytes(types: &[VarType]) -> usize {
    types.iter().map(|t| t.size_bytes()).sum()
}

/// Unpacks a data package payload (after the recipe id) with the recipe's types. The payload
/// must be exactly as long as the recipe says.
pub fn decode_values(
    recipe_id: u8,
    types: &[VarType],
    payload: &[u8],
) -> Result<Vec<Value>, ProtocolError> {
    let mut values = Vec::with_capacity(types.len());
    decode_values_into(recipe_id, types, payload, &mut values)?;
    Ok(values)
}

/// [`decode_values`] into `values` (cleared first), so a vector kept by the caller makes it
/// allocation-free. On an error `values` holds what was decoded before it.
pub fn decode_values_into(
    recipe_id: u8,
    types: &[VarType],
    payload: &[u8],
    values: &mut Vec<Value>,
) -> Result<(), ProtocolError> {
    values.clear();
    let expected = recipe_size_bytes(types);
    if payload.len() != expected {
        return Err(ProtocolError::DataLength {
            recipe_id,
            expected,
            found: payload.len(),
        });
    }
    let mut r = Reader {
        buf: payload,
        pos: 0,
        packet: "DATA_PACKAGE (U)",
    };
    for t in types {
        values.push(match t {
            VarType::Bool => Value::Bool(r.u8()? != 0),
            VarType::Uint8 => Value::Uint8(r.u8()?),
            VarType::Uint32 => Value::Uint32(r.u32()?),
            VarType::Uint64 => Value::Uint64(r.u64()?),
            VarType::Int32 => Value::Int32(r.u32()? as i32),
            VarType::Double => Value::Double(r.f64()?),
            VarType::Vector3d => Value::Vector3d([r.f64()?, r.f64()?, r.f64()?]),
            VarType::Vector6d => {
                Value::Vector6d([r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?, r.f64()?])
            }
            VarType::Vector6Int32 => Value::Vector6Int32([
                r.u32()? as i32,
                r.u32()? as i32,
                r.u32()? as i32,
                r.u32()? as i32,
                r.u32()? as i32,
                r.u32()? as i32,
            ]),
            VarType::Vector6Uint32 => {
                Value::Vector6Uint32([r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?, r.u32()?])
            }
        });
    }
    Ok(())
}

/// Appends one framed packet to `out`. Fails only when the packet would not fit the 16-bit
/// size field or [`MAX_PACKET_SIZE`] (then `out` is left as it was), or a text field is
/// longer than its one-byte length allows.
pub fn encode(packet: &Packet, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let start = out.len();
    out.extend_from_slice(&[0, 0, 0]);
    let result = encode_body(packet, out);
    if let Err(e) = result {
        out.truncate(start);
        return Err(e);
    }
    let size = out.len() - start;
    if size > MAX_PACKET_SIZE {
        out.truncate(start);
        return Err(ProtocolError::Oversized {
            size,
            max: MAX_PACKET_SIZE,
        });
    }
    let (type_byte, size16) = (packet_type_of(packet), size as u16);
    if let Some(header) = out.get_mut(start..start + HEADER_SIZE) {
        header[0..2].copy_from_slice(&size16.to_be_bytes());
        header[2] = type_byte;
    }
    Ok(())
}

/// Convenience: one packet as a fresh buffer.
pub fn encode_to_vec(packet: &Packet) -> Result<Vec<u8>, ProtocolError> {
    let mut out = Vec::new();
    encode(packet, &mut out)?;
    Ok(out)
}

fn packet_type_of(packet: &Packet) -> u8 {
    use packet_type::*;
    match packet {
        Packet::ToServer(p) => match p {
            ToServer::RequestProtocolVersion { .. } => REQUEST_PROTOCOL_VERSION,
            ToServer::GetControllerVersion => GET_CONTROLLER_VERSION,
            ToServer::TextMessage(_) => TEXT_MESSAGE,
            ToServer::SetupOutputs { .. } => SETUP_OUTPUTS,
            ToServer::SetupInputs { .. } => SETUP_INPUTS,
            ToServer::Start => START,
            ToServer::Pause => PAUSE,
            ToServer::DataPackage { .. } => DATA_PACKAGE,
        },
        Packet::ToClient(p) => match p {
            ToClient::ProtocolVersionReply { .. } => REQUEST_PROTOCOL_VERSION,
            ToClient::ControllerVersion(_) => GET_CONTROLLER_VERSION,
            ToClient::TextMessage(_) => TEXT_MESSAGE,
            ToClient::SetupOutputsReply { .. } => SETUP_OUTPUTS,
            ToClient::SetupInputsReply { .. } => SETUP_INPUTS,
            ToClient::StartReply { .. } => START,
            ToClient::PauseReply { .. } => PAUSE,
            ToClient::DataPackage { .. } => DATA_PACKAGE,
        },
    }
}

fn put_short_text(what: &'static str, text: &str, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let len = u8::try_from(text.len()).map_err(|_| ProtocolError::TooLong {
        what,
        found: text.len(),
        max: 255,
    })?;
    out.push(len);
    out.extend_from_slice(text.as_bytes());
    Ok(())
}

fn put_names(what: &'static str, names: &[String], out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    for (i, n) in names.iter().enumerate() {
        if let Some((offset, byte)) = n
            .bytes()
            .enumerate()
            .find(|(_, b)| !b.is_ascii() || *b == b',')
        {
            return Err(ProtocolError::NotAscii { what, byte, offset });
        }
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(n.as_bytes());
    }
    Ok(())
}

fn put_fields(fields: &[RecipeField], out: &mut Vec<u8>) {
    for (i, f) in fields.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        out.extend_from_slice(f.name().as_bytes());
    }
}

fn put_message(m: &TextMessage, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    put_short_text("text message", &m.text, out)?;
    put_short_text("text message source", &m.source, out)?;
    out.push(m.level);
    Ok(())
}

fn encode_body(packet: &Packet, out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    match packet {
        Packet::ToServer(p) => match p {
            ToServer::RequestProtocolVersion { version } => {
                out.extend_from_slice(&version.to_be_bytes())
            }
            ToServer::GetControllerVersion | ToServer::Start | ToServer::Pause => {}
            ToServer::TextMessage(m) => put_message(m, out)?,
            ToServer::SetupOutputs {
                frequency_hz,
                names,
            } => {
                out.extend_from_slice(&frequency_hz.to_be_bytes());
                put_names("setup outputs variable names", names, out)?;
            }
            ToServer::SetupInputs { names } => {
                put_names("setup inputs variable names", names, out)?
            }
            ToServer::DataPackage { recipe_id, payload } => {
                out.push(*recipe_id);
                out.extend_from_slice(payload);
            }
        },
        Packet::ToClient(p) => match p {
            ToClient::ProtocolVersionReply { accepted }
            | ToClient::StartReply { accepted }
            | ToClient::PauseReply { accepted } => out.push(u8::from(*accepted)),
            ToClient::ControllerVersion(v) => {
                for x in [v.major, v.minor, v.bugfix, v.build] {
                    out.extend_from_slice(&x.to_be_bytes());
                }
            }
            ToClient::TextMessage(m) => put_message(m, out)?,
            ToClient::SetupOutputsReply { recipe_id, fields }
            | ToClient::SetupInputsReply { recipe_id, fields } => {
                out.push(*recipe_id);
                put_fields(fields, out);
            }
            ToClient::DataPackage { recipe_id, payload } => {
                out.push(*recipe_id);
                out.extend_from_slice(payload);
            }
        },
    }
    Ok(())
}

/// Bounds-checked big-endian reader over one payload.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    packet: &'static str,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], ProtocolError> {
        let end = self.pos.saturating_add(n);
        let s = self
            .buf
            .get(self.pos..end)
            .ok_or(ProtocolError::PayloadTooShort {
                packet: self.packet,
                expected: end,
                found: self.buf.len(),
            })?;
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N], ProtocolError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, ProtocolError> {
        Ok(self.array::<1>()?[0])
    }
    fn u16(&mut self) -> Result<u16, ProtocolError> {
        Ok(u16::from_be_bytes(self.array()?))
    }
    fn u32(&mut self) -> Result<u32, ProtocolError> {
        Ok(u32::from_be_bytes(self.array()?))
    }
    fn u64(&mut self) -> Result<u64, ProtocolError> {
        Ok(u64::from_be_bytes(self.array()?))
    }
    fn f64(&mut self) -> Result<f64, ProtocolError> {
        Ok(f64::from_be_bytes(self.array()?))
    }
    fn rest(&mut self) -> &'a [u8] {
        let s = self.buf.get(self.pos..).unwrap_or(&[]);
        self.pos = self.buf.len();
        s
    }
    fn short_text(&mut self) -> Result<String, ProtocolError> {
        let n = usize::from(self.u8()?);
        // Free text from the controller: kept even when it is not valid UTF-8.
        Ok(String::from_utf8_lossy(self.take(n)?).into_owned())
    }
    /// The whole payload must have been read.
    fn finish(&self) -> Result<(), ProtocolError> {
        if self.pos == self.buf.len() {
            Ok(())
        } else {
            Err(ProtocolError::PayloadLength {
                packet: self.packet,
                expected: self.pos,
                found: self.buf.len(),
            })
        }
    }
}

/// Splits a comma-separated ASCII name list; empty names (a trailing comma, `a,,b`) are
/// ignored, as the controller does.
pub fn parse_name_list(what: &'static str, bytes: &[u8]) -> Result<Vec<String>, ProtocolError> {
    if let Some((offset, &byte)) = bytes
        .iter()
        .enumerate()
        .find(|(_, b)| !b.is_ascii() || b.is_ascii_control())
    {
        return Err(ProtocolError::NotAscii { what, byte, offset });
    }
    // All bytes are printable ASCII, so this conversion cannot fail; map the impossible error anyway.
    let text = std::str::from_utf8(bytes).map_err(|e| ProtocolError::NotAscii {
        what,
        byte: bytes.get(e.valid_up_to()).copied().unwrap_or(0),
        offset: e.valid_up_to(),
    })?;
    Ok(text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(String::from)
        .collect())
}

fn parse_fields(bytes: &[u8]) -> Result<Vec<RecipeField>, ProtocolError> {
    parse_name_list("setup reply type names", bytes)?
        .iter()
        .map(|n| RecipeField::parse(n))
        .collect()
}

/// A packet type that can be decoded from one frame (`type byte`, `payload`).
pub trait Decode: Sized {
    fn decode_frame(type_byte: u8, payload: &[u8]) -> Result<Self, ProtocolError>;
}

impl Decode for ToServer {
    fn decode_frame(type_byte: u8, payload: &[u8]) -> Result<Self, ProtocolError> {
        use packet_type::*;
        let mut r = Reader {
            buf: payload,
            pos: 0,
            packet: packet_type_name(type_byte),
        };
        let p = match type_byte {
            REQUEST_PROTOCOL_VERSION => ToServer::RequestProtocolVersion { version: r.u16()? },
            GET_CONTROLLER_VERSION => ToServer::GetControllerVersion,
            START => ToServer::Start,
            PAUSE => ToServer::Pause,
            TEXT_MESSAGE => ToServer::TextMessage(read_message(&mut r)?),
            SETUP_OUTPUTS => {
                let frequency_hz = r.f64()?;
                ToServer::SetupOutputs {
                    frequency_hz,
                    names: parse_name_list("setup outputs variable names", r.rest())?,
                }
            }
            SETUP_INPUTS => ToServer::SetupInputs {
                names: parse_name_list("setup inputs variable names", r.rest())?,
            },
            DATA_PACKAGE => {
                let recipe_id = r.u8()?;
                ToServer::DataPackage {
                    recipe_id,
                    payload: r.rest().to_vec(),
                }
            }
            other => return Err(ProtocolError::UnknownPacketType { type_byte: other }),
        };
        r.finish()?;
        Ok(p)
    }
}

impl Decode for ToClient {
    fn decode_frame(type_byte: u8, payload: &[u8]) -> Result<Self, ProtocolError> {
        use packet_type::*;
        let mut r = Reader {
            buf: payload,
            pos: 0,
            packet: packet_type_name(type_byte),
        };
        let p = match type_byte {
            REQUEST_PROTOCOL_VERSION => ToClient::ProtocolVersionReply {
                accepted: r.u8()? != 0,
            },
            GET_CONTROLLER_VERSION => ToClient::ControllerVersion(ControllerVersion {
                major: r.u32()?,
                minor: r.u32()?,
                bugfix: r.u32()?,
                build: r.u32()?,
            }),
            START => ToClient::StartReply {
                accepted: r.u8()? != 0,
            },
            PAUSE => ToClient::PauseReply {
                accepted: r.u8()? != 0,
            },
            TEXT_MESSAGE => ToClient::TextMessage(read_message(&mut r)?),
            SETUP_OUTPUTS => {
                let recipe_id = r.u8()?;
                ToClient::SetupOutputsReply {
                    recipe_id,
                    fields: parse_fields(r.rest())?,
                }
            }
            SETUP_INPUTS => {
                let recipe_id = r.u8()?;
                ToClient::SetupInputsReply {
                    recipe_id,
                    fields: parse_fields(r.rest())?,
                }
            }
            DATA_PACKAGE => {
                let recipe_id = r.u8()?;
                ToClient::DataPackage {
                    recipe_id,
                    payload: r.rest().to_vec(),
                }
            }
            other => return Err(ProtocolError::UnknownPacketType { type_byte: other }),
        };
        r.finish()?;
        Ok(p)
    }
}

fn read_message(r: &mut Reader<'_>) -> Result<TextMessage, ProtocolError> {
    let text = r.short_text()?;
    let source = r.short_text()?;
    let level = r.u8()?;
    Ok(TextMessage {
        level,
        source,
        text,
    })
}

/// Incremental decoder for one direction of a stream: feed it bytes as they arrive
/// ([`Decoder::push`]) and take complete packets ([`Decoder::next_packet`]).
///
/// A frame whose payload is malformed is dropped and reported; the stream stays usable, since
/// the frame's size was sound. A size field below 3 or above [`MAX_PACKET_SIZE`] means the
/// stream has lost its framing: that error is reported, and every later call reports it again.
pub struct Decoder<P> {
    buf: Vec<u8>,
    poisoned: Option<ProtocolError>,
    _direction: PhantomData<fn() -> P>,
}

impl<P: Decode> Default for Decoder<P> {
    fn default() -> Self {
        Self::new()
    }
}

impl<P: Decode> Decoder<P> {
    pub fn new() -> Self {
        Decoder {
            buf: Vec::new(),
            poisoned: None,
            _direction: PhantomData,
        }
    }

    /// Appends bytes read from the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.poisoned.is_none() {
            self.buf.extend_from_slice(bytes);
        }
    }

    /// Bytes held that do not yet make a complete packet.
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// The next complete packet, `Ok(None)` when more bytes are needed.
    pub fn next_packet(&mut self) -> Result<Option<P>, ProtocolError> {
        let result = match self.peek_frame()? {
            Some((type_byte, payload)) => P::decode_frame(type_byte, payload).map(Some),
            None => return Ok(None),
        };
        self.consume_frame();
        result
    }

    /// The next complete frame's type byte and payload (after the 3-byte header), borrowed
    /// from the buffer and not decoded; `Ok(None)` when more bytes are needed. It stays next
    /// until [`Decoder::consume_frame`]. Framing errors as [`Decoder::next_packet`].
    pub fn peek_frame(&mut self) -> Result<Option<(u8, &[u8])>, ProtocolError> {
        if let Some(e) = &self.poisoned {
            return Err(ProtocolError::Poisoned(Box::new(e.clone())));
        }
        let Some(header) = self.buf.get(0..HEADER_SIZE) else {
            return Ok(None);
        };
        let size = u16::from_be_bytes([header[0], header[1]]);
        let type_byte = header[2];
        let framing = if usize::from(size) < HEADER_SIZE {
            Some(ProtocolError::SizeTooSmall { size })
        } else if usize::from(size) > MAX_PACKET_SIZE {
            Some(ProtocolError::Oversized {
                size: usize::from(size),
                max: MAX_PACKET_SIZE,
            })
        } else {
            None
        };
        if let Some(e) = framing {
            self.buf.clear();
            self.poisoned = Some(e.clone());
            return Err(e);
        }
        let size = usize::from(size);
        Ok(self.buf.get(HEADER_SIZE..size).map(|payload| (type_byte, payload)))
    }

    /// Drops the frame [`Decoder::peek_frame`] returned (nothing when none is complete).
    pub fn consume_frame(&mut self) {
        let Some(header) = self.buf.get(0..HEADER_SIZE) else { return };
        let size = usize::from(u16::from_be_bytes([header[0], header[1]]));
        if (HEADER_SIZE..=self.buf.len()).contains(&size) {
            self.buf.drain(..size);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(type_byte: u8, payload: &[u8]) -> Vec<u8> {
        let size = (payload.len() + 3) as u16;
        let mut v = size.to_be_bytes().to_vec();
        v.push(type_byte);
        v.extend_from_slice(payload);
        v
    }

    fn decode_one<P: Decode>(bytes: &[u8]) -> Result<Option<P>, ProtocolError> {
        let mut d = Decoder::<P>::new();
        d.push(bytes);
        d.next_packet()
    }

    fn round_trip_server(p: ToServer) {
        let bytes = encode_to_vec(&p.clone().into()).expect("encodes");
        let mut d = Decoder::<ToServer>::new();
        d.push(&bytes);
        assert_eq!(d.next_packet().expect("decodes"), Some(p));
        assert_eq!(d.buffered(), 0);
    }

    fn round_trip_client(p: ToClient) {
        let bytes = encode_to_vec(&p.clone().into()).expect("encodes");
        let mut d = Decoder::<ToClient>::new();
        d.push(&bytes);
        assert_eq!(d.next_packet().expect("decodes"), Some(p));
        assert_eq!(d.buffered(), 0);
    }

    #[test]
    fn round_trips_every_client_packet() {
        round_trip_server(ToServer::RequestProtocolVersion { version: 2 });
        round_trip_server(ToServer::GetControllerVersion);
        round_trip_server(ToServer::Start);
        round_trip_server(ToServer::Pause);
        round_trip_server(ToServer::TextMessage(TextMessage {
            level: 2,
            source: "pc".into(),
            text: "hello".into(),
        }));
        round_trip_server(ToServer::SetupOutputs {
            frequency_hz: 125.0,
            names: vec!["timestamp".into(), "actual_q".into()],
        });
        round_trip_server(ToServer::SetupInputs {
            names: vec!["input_int_register_0".into()],
        });
        round_trip_server(ToServer::data(3, &[Value::Int32(-7), Value::Double(1.5)]));
    }

    #[test]
    fn round_trips_every_controller_packet() {
        round_trip_client(ToClient::ProtocolVersionReply { accepted: true });
        round_trip_client(ToClient::ProtocolVersionReply { accepted: false });
        round_trip_client(ToClient::ControllerVersion(ControllerVersion {
            major: 5,
            minor: 11,
            bugfix: 1,
            build: 108318,
        }));
        round_trip_client(ToClient::TextMessage(TextMessage {
            level: 3,
            source: "sim".into(),
            text: "Program started".into(),
        }));
        round_trip_client(ToClient::SetupOutputsReply {
            recipe_id: 1,
            fields: vec![RecipeField::Type(VarType::Double), RecipeField::NotFound],
        });
        round_trip_client(ToClient::SetupInputsReply {
            recipe_id: 2,
            fields: vec![RecipeField::InUse, RecipeField::Type(VarType::Int32)],
        });
        round_trip_client(ToClient::StartReply { accepted: true });
        round_trip_client(ToClient::PauseReply { accepted: true });
        round_trip_client(ToClient::data(1, &[Value::Double(0.008)]));
    }

    #[test]
    fn round_trips_every_value_type() {
        let values = vec![
            Value::Bool(true),
            Value::Uint8(200),
            Value::Uint32(4_000_000_000),
            Value::Uint64(u64::MAX - 5),
            Value::Int32(-123_456),
            Value::Double(-2.5e-3),
            Value::Vector3d([1.0, -2.0, 3.5]),
            Value::Vector6d([0.1, 0.2, 0.3, -0.4, -0.5, 6.0]),
            Value::Vector6Int32([-1, 2, -3, 4, i32::MIN, i32::MAX]),
            Value::Vector6Uint32([1, 2, 3, 4, 5, u32::MAX]),
        ];
        let types: Vec<VarType> = values.iter().map(Value::var_type).collect();
        assert_eq!(types, VarType::ALL.to_vec());
        let payload = encode_values(&values);
        assert_eq!(payload.len(), recipe_size_bytes(&types));
        assert_eq!(decode_values(1, &types, &payload).expect("decodes"), values);
        for t in VarType::ALL {
            assert_eq!(VarType::parse(t.name()), Ok(t));
        }
    }

    #[test]
    fn values_are_big_endian() {
        assert_eq!(encode_values(&[Value::Int32(1)]), vec![0, 0, 0, 1]);
        assert_eq!(
            encode_values(&[Value::Double(1.0)]),
            1.0f64.to_be_bytes().to_vec()
        );
        let bytes = encode_to_vec(&ToServer::RequestProtocolVersion { version: 2 }.into())
            .expect("encodes");
        assert_eq!(bytes, vec![0, 5, b'V', 0, 2]);
    }

    #[test]
    fn trailing_comma_and_empty_names_are_ignored() {
        let mut payload = 500.0f64.to_be_bytes().to_vec();
        payload.extend_from_slice(b"timestamp,,actual_q,");
        let p: Option<ToServer> = decode_one(&frame(b'O', &payload)).expect("decodes");
        assert_eq!(
            p,
            Some(ToServer::SetupOutputs {
                frequency_hz: 500.0,
                names: vec!["timestamp".into(), "actual_q".into()]
            })
        );
        let p: Option<ToServer> =
            decode_one(&frame(b'I', b"input_int_register_0,")).expect("decodes");
        assert_eq!(
            p,
            Some(ToServer::SetupInputs {
                names: vec!["input_int_register_0".into()]
            })
        );
        let p: Option<ToClient> =
            decode_one(&frame(b'O', b"\x01DOUBLE,VECTOR6D,")).expect("decodes");
        assert_eq!(
            p,
            Some(ToClient::SetupOutputsReply {
                recipe_id: 1,
                fields: vec![
                    RecipeField::Type(VarType::Double),
                    RecipeField::Type(VarType::Vector6d)
                ]
            })
        );
    }

    #[test]
    fn partial_input_waits_for_more_bytes() {
        let bytes = encode_to_vec(&ToClient::data(1, &[Value::Vector6d([1.0; 6])]).into())
            .expect("encodes");
        let mut d = Decoder::<ToClient>::new();
        for chunk in bytes.chunks(7) {
            assert_eq!(d.next_packet().expect("no error"), None);
            d.push(chunk);
        }
        assert!(matches!(
            d.next_packet(),
            Ok(Some(ToClient::DataPackage { recipe_id: 1, .. }))
        ));
        assert_eq!(d.next_packet().expect("no error"), None);
    }

    #[test]
    fn two_packets_in_one_read() {
        let mut bytes =
            encode_to_vec(&ToClient::StartReply { accepted: true }.into()).expect("encodes");
        bytes.extend(
            encode_to_vec(&ToClient::PauseReply { accepted: false }.into()).expect("encodes"),
        );
        let mut d = Decoder::<ToClient>::new();
        d.push(&bytes);
        assert_eq!(
            d.next_packet(),
            Ok(Some(ToClient::StartReply { accepted: true }))
        );
        assert_eq!(
            d.next_packet(),
            Ok(Some(ToClient::PauseReply { accepted: false }))
        );
        assert_eq!(d.next_packet(), Ok(None));
    }

    #[test]
    fn rejects_size_below_header_and_stays_poisoned() {
        let mut d = Decoder::<ToServer>::new();
        d.push(&[0, 2, b'S']);
        assert_eq!(
            d.next_packet(),
            Err(ProtocolError::SizeTooSmall { size: 2 })
        );
        d.push(&frame(b'S', &[]));
        assert!(matches!(d.next_packet(), Err(ProtocolError::Poisoned(_))));
        let e = decode_one::<ToClient>(&[0, 0, b'S']).unwrap_err();
        assert!(e.to_string().contains("below the 3-byte header"), "{e}");
    }

    #[test]
    fn rejects_oversized_packet() {
        let e = decode_one::<ToServer>(&[0x10, 0x01, b'U']).unwrap_err();
        assert_eq!(
            e,
            ProtocolError::Oversized {
                size: 4097,
                max: 4096
            }
        );
        let e = decode_one::<ToClient>(&[0xff, 0xff, b'U', 1]).unwrap_err();
        assert!(e.to_string().contains("oversized"), "{e}");
        // The encoder refuses to produce one either.
        let huge = ToClient::DataPackage {
            recipe_id: 1,
            payload: vec![0; 5000],
        };
        let mut out = vec![9];
        assert!(matches!(
            encode(&huge.into(), &mut out),
            Err(ProtocolError::Oversized { .. })
        ));
        assert_eq!(out, vec![9]);
    }

    #[test]
    fn rejects_unknown_type_byte_then_continues() {
        let mut d = Decoder::<ToServer>::new();
        d.push(&frame(b'X', &[1, 2]));
        d.push(&frame(b'S', &[]));
        assert_eq!(
            d.next_packet(),
            Err(ProtocolError::UnknownPacketType { type_byte: b'X' })
        );
        assert_eq!(d.next_packet(), Ok(Some(ToServer::Start)));
        assert!(decode_one::<ToClient>(&frame(0, &[])).is_err());
    }

    #[test]
    fn rejects_short_and_long_fixed_payloads() {
        let e = decode_one::<ToServer>(&frame(b'V', &[2])).unwrap_err();
        assert!(
            matches!(
                e,
                ProtocolError::PayloadTooShort {
                    expected: 2,
                    found: 1,
                    ..
                }
            ),
            "{e:?}"
        );
        let e = decode_one::<ToServer>(&frame(b'V', &[0, 2, 0])).unwrap_err();
        assert!(
            matches!(
                e,
                ProtocolError::PayloadLength {
                    expected: 2,
                    found: 3,
                    ..
                }
            ),
            "{e:?}"
        );
        assert!(decode_one::<ToServer>(&frame(b'S', &[1])).is_err());
        assert!(decode_one::<ToServer>(&frame(b'P', &[1])).is_err());
        assert!(decode_one::<ToServer>(&frame(b'v', &[1])).is_err());
        assert!(decode_one::<ToServer>(&frame(b'O', &[0, 0, 0])).is_err());
        assert!(decode_one::<ToServer>(&frame(b'U', &[])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'v', &[0; 15])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'v', &[0; 17])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'S', &[])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'V', &[1, 1])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'O', &[])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'I', &[])).is_err());
        // Text message whose lengths point past the payload, or leave bytes over.
        assert!(decode_one::<ToClient>(&frame(b'M', &[5, b'a'])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'M', &[1, b'a', 0])).is_err());
        assert!(decode_one::<ToClient>(&frame(b'M', &[1, b'a', 0, 3, 9])).is_err());
        let e = decode_one::<ToClient>(&frame(b'M', &[0, 0])).unwrap_err();
        assert!(e.to_string().contains("TEXT_MESSAGE"), "{e}");
    }

    #[test]
    fn rejects_data_shorter_or_longer_than_recipe() {
        let types = [VarType::Double, VarType::Int32];
        let payload = encode_values(&[Value::Double(1.0), Value::Int32(2)]);
        let e = decode_values(4, &types, &payload[..11]).unwrap_err();
        assert_eq!(
            e,
            ProtocolError::DataLength {
                recipe_id: 4,
                expected: 12,
                found: 11
            }
        );
        let mut long = payload.clone();
        long.push(0);
        let e = decode_values(4, &types, &long).unwrap_err();
        assert_eq!(
            e,
            ProtocolError::DataLength {
                recipe_id: 4,
                expected: 12,
                found: 13
            }
        );
        assert!(e.to_string().contains("expected 12") && e.to_string().contains("found 13"));
        assert!(decode_values(4, &[], &[]).expect("empty recipe").is_empty());
    }

    #[test]
    fn rejects_values_not_matching_recipe() {
        let types = [VarType::Double, VarType::Int32];
        assert_eq!(
            check_values(&types, &[Value::Double(1.0)]),
            Err(ProtocolError::ValueCount {
                expected: 2,
                found: 1
            })
        );
        assert_eq!(
            check_values(&types, &[Value::Double(1.0), Value::Double(2.0)]),
            Err(ProtocolError::ValueType {
                index: 1,
                expected: "INT32",
                found: "DOUBLE"
            })
        );
        assert_eq!(
            check_values(&types, &[Value::Double(1.0), Value::Int32(2)]),
            Ok(())
        );
    }

    #[test]
    fn rejects_non_ascii_names() {
        let e = decode_one::<ToServer>(&frame(b'I', "input_é".as_bytes())).unwrap_err();
        assert!(
            matches!(e, ProtocolError::NotAscii { offset: 6, .. }),
            "{e:?}"
        );
        let e = decode_one::<ToServer>(&frame(b'I', b"a\xff")).unwrap_err();
        assert!(
            matches!(
                e,
                ProtocolError::NotAscii {
                    byte: 0xff,
                    offset: 1,
                    ..
                }
            ),
            "{e:?}"
        );
        let e = decode_one::<ToClient>(&frame(b'O', b"\x01DOUBLE\x00")).unwrap_err();
        assert!(
            matches!(e, ProtocolError::NotAscii { byte: 0, .. }),
            "{e:?}"
        );
        // And the encoder refuses names it cannot represent.
        let p = ToServer::SetupInputs {
            names: vec!["a,b".into()],
        };
        assert!(encode_to_vec(&p.into()).is_err());
        let p = ToServer::SetupInputs {
            names: vec!["ü".into()],
        };
        assert!(encode_to_vec(&p.into()).is_err());
    }

    #[test]
    fn rejects_unknown_type_names() {
        let e = decode_one::<ToClient>(&frame(b'O', b"\x01DOUBLE,FLOAT32")).unwrap_err();
        assert_eq!(
            e,
            ProtocolError::UnknownTypeName {
                found: "FLOAT32".into()
            }
        );
        assert!(e.to_string().contains("FLOAT32") && e.to_string().contains("expected one of"));
        assert!(VarType::parse("double").is_err());
    }

    #[test]
    fn text_fields_longer_than_255_are_refused_by_the_encoder() {
        let m = TextMessage {
            level: 3,
            source: "s".into(),
            text: "x".repeat(256),
        };
        assert!(matches!(
            encode_to_vec(&ToClient::TextMessage(m).into()),
            Err(ProtocolError::TooLong {
                found: 256,
                max: 255,
                ..
            })
        ));
    }

    #[test]
    fn never_panics_on_arbitrary_bytes() {
        // A small deterministic generator: every prefix of many pseudo-random streams, and every
        // type byte with every short payload length.
        let mut state: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for _ in 0..2000 {
            let len = (next() % 64) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if len >= 2 && next() % 2 == 0 {
                bytes[0] = 0;
                bytes[1] = (len as u8).max(3);
            }
            let mut a = Decoder::<ToServer>::new();
            let mut b = Decoder::<ToClient>::new();
            a.push(&bytes);
            b.push(&bytes);
            for _ in 0..8 {
                let _ = a.next_packet();
                let _ = b.next_packet();
            }
        }
        for type_byte in 0..=255u8 {
            for n in 0..20 {
                let payload: Vec<u8> = (0..n).map(|i| b"DOUBLE,IN_USE"[i % 13]).collect();
                let _ = decode_one::<ToServer>(&frame(type_byte, &payload));
                let _ = decode_one::<ToClient>(&frame(type_byte, &payload));
                let _ = decode_values(1, &VarType::ALL, &payload);
            }
        }
    }
}
