//! Encoding: values packed big-endian (and checked against a recipe), packets framed, for
//! either direction.

use super::*;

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
pub fn encode_data_package(
    recipe_id: u8,
    values: &[Value],
    out: &mut Vec<u8>,
) -> Result<(), ProtocolError> {
    let size = HEADER_SIZE
        + 1
        + values
            .iter()
            .map(|v| v.var_type().size_bytes())
            .sum::<usize>();
    if size > MAX_PACKET_SIZE {
        return Err(ProtocolError::Oversized {
            size,
            max: MAX_PACKET_SIZE,
        });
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
