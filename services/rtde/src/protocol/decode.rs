//! Decoding: data package values by their recipe, a bounds-checked reader over one payload, the
//! typed packets of each direction, and the incremental stream decoder.

use std::marker::PhantomData;

use super::*;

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
        Ok(self
            .buf
            .get(HEADER_SIZE..size)
            .map(|payload| (type_byte, payload)))
    }

    /// Drops the frame [`Decoder::peek_frame`] returned (nothing when none is complete).
    pub fn consume_frame(&mut self) {
        let Some(header) = self.buf.get(0..HEADER_SIZE) else {
            return;
        };
        let size = usize::from(u16::from_be_bytes([header[0], header[1]]));
        if (HEADER_SIZE..=self.buf.len()).contains(&size) {
            self.buf.drain(..size);
        }
    }
}
