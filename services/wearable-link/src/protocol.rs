//! The ArUcoGlide link protocol, the Rust twin of `firmware/src/glide_proto.c`: frame layout,
//! COBS framing with a 0x00 delimiter, CRC-16/CCITT-FALSE and a streaming decoder that
//! resynchronises at the next delimiter. Layout in `firmware/PROTOCOL.md`; both sides are
//! checked against `firmware/vectors/frames.txt`. Nothing here panics on any input.

/// Silence after which the device warns the wearer by itself (both motors on, servos held),
/// milliseconds: the firmware's link watchdog (`firmware/src/glide_device.c`), which the PC side
/// relies on (device-io sends no command older than this).
pub const LINK_WATCHDOG_MS: u32 = 500;

/// Protocol version carried in every frame's first byte.
pub const PROTOCOL_VERSION: u8 = 1;
/// The current firmware version, `major << 16 | minor << 8 | patch` (1.0.0).
pub const FIRMWARE_VERSION: u32 = 0x0001_0000;
/// Largest decoded frame (version..CRC), bytes.
pub const MAX_FRAME: usize = 64;
/// Largest COBS-encoded frame without its delimiter.
pub const MAX_ENCODED: usize = MAX_FRAME + 1;
/// Largest frame on the wire, delimiter included.
pub const MAX_WIRE: usize = MAX_ENCODED + 1;
/// Header (version, type, seq) plus CRC, bytes.
pub const OVERHEAD: usize = 5;

/// Frame type bytes.
pub mod frame_type {
    /// PC → device: servo targets, motors, mode.
    pub const COMMAND: u8 = 0x01;
    /// PC → device: keeps the device's link watchdog quiet.
    pub const HEARTBEAT: u8 = 0x02;
    /// Device → PC: servo positions, motors, watchdog, faults, firmware version.
    pub const STATE: u8 = 0x81;
    /// Device → PC: firmware and protocol version, at boot and every second.
    pub const HELLO: u8 = 0x82;
}

/// Motor bits.
pub const MOTOR_LEFT: u8 = 0x01;
/// Motor bits.
pub const MOTOR_RIGHT: u8 = 0x02;
/// STATE fault bit: a frame was rejected since the previous STATE.
pub const FAULT_RX_REJECTED: u16 = 0x0001;
/// STATE fault bit: the last COMMAND's target was out of range and clamped.
pub const FAULT_TARGET_CLAMPED: u16 = 0x0002;

/// PC → device command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Command {
    /// Lower servo target, centidegrees.
    pub servo_lower_centideg: i16,
    /// Upper servo target, centidegrees.
    pub servo_upper_centideg: i16,
    /// Bit 0 left, bit 1 right.
    pub motors: u8,
    /// The `SafetyMode` wire value.
    pub mode: u8,
}

/// Device → PC state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct State {
    /// Lower servo position reached, centidegrees.
    pub servo_lower_centideg: i16,
    /// Upper servo position reached, centidegrees.
    pub servo_upper_centideg: i16,
    /// Bit 0 left, bit 1 right, as driven.
    pub motors: u8,
    /// 1 while the device's link watchdog is tripped.
    pub link_watchdog_tripped: u8,
    /// `FAULT_*` bits.
    pub faults: u16,
    /// The device's firmware version.
    pub firmware_version: u32,
}

/// Device → PC hello.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Hello {
    /// The device's firmware version.
    pub firmware_version: u32,
    /// The protocol version the device speaks.
    pub protocol_version: u8,
}

/// A frame's body.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// `0x01`.
    Command(Command),
    /// `0x02`.
    Heartbeat,
    /// `0x81`.
    State(State),
    /// `0x82`.
    Hello(Hello),
}

impl Frame {
    /// The type byte.
    pub fn type_byte(&self) -> u8 {
        match self {
            Frame::Command(_) => frame_type::COMMAND,
            Frame::Heartbeat => frame_type::HEARTBEAT,
            Frame::State(_) => frame_type::STATE,
            Frame::Hello(_) => frame_type::HELLO,
        }
    }
}

/// A frame with its sequence number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Packet {
    /// Sender's sequence number, wrapping.
    pub seq: u8,
    /// The frame.
    pub frame: Frame,
}

/// Why a frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ProtocolError {
    /// More bytes than a frame may have before a delimiter.
    #[error("frame too long: at most {max_bytes} bytes expected, found {found_bytes} or more")]
    Oversize {
        /// The limit, decoded bytes.
        max_bytes: usize,
        /// What arrived (decoded bytes it would have had).
        found_bytes: usize,
    },
    /// A COBS code byte points past the end of the frame.
    #[error(
        "malformed COBS: code byte at {at} expects {expected_bytes} more bytes, found {found_bytes}"
    )]
    Cobs {
        /// Offset of the code byte.
        at: usize,
        /// Bytes it announces.
        expected_bytes: usize,
        /// Bytes left.
        found_bytes: usize,
    },
    /// Shorter than header plus CRC (truncated).
    #[error("frame too short: at least {min_bytes} bytes expected, found {found_bytes}")]
    Short {
        /// The minimum.
        min_bytes: usize,
        /// What arrived.
        found_bytes: usize,
    },
    /// CRC mismatch.
    #[error("CRC mismatch: expected {expected:#06x}, found {found:#06x}")]
    Crc {
        /// Computed over the frame.
        expected: u16,
        /// Carried in the frame.
        found: u16,
    },
    /// Wrong protocol version.
    #[error("protocol version: expected {expected}, found {found}")]
    Version {
        /// [`PROTOCOL_VERSION`].
        expected: u8,
        /// Carried in the frame.
        found: u8,
    },
    /// Unknown frame type.
    #[error("unknown frame type {found:#04x}")]
    Type {
        /// Carried in the frame.
        found: u8,
    },
    /// Payload length wrong for the type.
    #[error("frame type {frame_type:#04x}: payload of {expected} bytes expected, found {found}")]
    Length {
        /// The type.
        frame_type: u8,
        /// Its payload length.
        expected: usize,
        /// What arrived.
        found: usize,
    },
}

impl ProtocolError {
    /// The short name used in the shared vectors and by the C firmware's `glide_error_name`.
    pub fn code(&self) -> &'static str {
        match self {
            ProtocolError::Oversize { .. } => "oversize",
            ProtocolError::Cobs { .. } => "cobs",
            ProtocolError::Short { .. } => "short",
            ProtocolError::Crc { .. } => "crc",
            ProtocolError::Version { .. } => "version",
            ProtocolError::Type { .. } => "type",
            ProtocolError::Length { .. } => "length",
        }
    }
}

/// CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor.
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc: u16 = 0xFFFF;
    for &b in data {
        crc ^= u16::from(b) << 8;
        for _ in 0..8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x1021
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// COBS-encodes `data` (no delimiter appended) onto `out`.
pub fn cobs_encode(data: &[u8], out: &mut Vec<u8>) {
    let mut code_at = out.len();
    out.push(0);
    let mut code: u8 = 1;
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            code_at = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(b);
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_at] = code;
}

/// COBS-decodes `data` (no delimiter) onto `out`.
pub fn cobs_decode(data: &[u8], out: &mut Vec<u8>) -> Result<(), ProtocolError> {
    let mut i = 0;
    while i < data.len() {
        let code = usize::from(data[i]);
        let left = data.len() - i;
        if code == 0 || code > left {
            return Err(ProtocolError::Cobs {
                at: i,
                expected_bytes: code.saturating_sub(1),
                found_bytes: left - 1,
            });
        }
        out.extend_from_slice(&data[i + 1..i + code]);
        i += code;
        if code < 0xFF && i < data.len() {
            out.push(0);
        }
    }
    Ok(())
}

fn payload_len(frame_type: u8) -> Option<usize> {
    match frame_type {
        frame_type::COMMAND => Some(6),
        frame_type::HEARTBEAT => Some(0),
        frame_type::STATE => Some(12),
        frame_type::HELLO => Some(5),
        _ => None,
    }
}

/// The decoded (un-COBSed) bytes of `packet`: version, type, seq, payload, CRC.
pub fn raw_bytes(packet: &Packet) -> Vec<u8> {
    let mut raw = Vec::with_capacity(MAX_FRAME);
    raw_bytes_into(packet, &mut raw);
    raw
}

/// [`raw_bytes`] into `raw` (cleared first): allocation-free with a kept buffer.
pub fn raw_bytes_into(packet: &Packet, raw: &mut Vec<u8>) {
    raw.clear();
    raw.extend_from_slice(&[PROTOCOL_VERSION, packet.frame.type_byte(), packet.seq]);
    match packet.frame {
        Frame::Command(c) => {
            raw.extend_from_slice(&c.servo_lower_centideg.to_le_bytes());
            raw.extend_from_slice(&c.servo_upper_centideg.to_le_bytes());
            raw.extend_from_slice(&[c.motors, c.mode]);
        }
        Frame::Heartbeat => {}
        Frame::State(s) => {
            raw.extend_from_slice(&s.servo_lower_centideg.to_le_bytes());
            raw.extend_from_slice(&s.servo_upper_centideg.to_le_bytes());
            raw.extend_from_slice(&[s.motors, s.link_watchdog_tripped]);
            raw.extend_from_slice(&s.faults.to_le_bytes());
            raw.extend_from_slice(&s.firmware_version.to_le_bytes());
        }
        Frame::Hello(h) => {
            raw.extend_from_slice(&h.firmware_version.to_le_bytes());
            raw.push(h.protocol_version);
        }
    }
    let crc = crc16(raw);
    raw.extend_from_slice(&crc.to_le_bytes());
}

/// Appends `packet`'s wire bytes (COBS, delimiter included) to `out`.
pub fn encode_into(packet: &Packet, out: &mut Vec<u8>) {
    encode_with(packet, &mut Vec::with_capacity(MAX_FRAME), out);
}

/// [`encode_into`] with `raw` as the scratch for the un-COBSed bytes: allocation-free when
/// both buffers are kept by the caller.
pub fn encode_with(packet: &Packet, raw: &mut Vec<u8>, out: &mut Vec<u8>) {
    raw_bytes_into(packet, raw);
    cobs_encode(raw, out);
    out.push(0);
}

/// `packet`'s wire bytes, delimiter included.
pub fn encode(packet: &Packet) -> Vec<u8> {
    let mut out = Vec::with_capacity(MAX_WIRE);
    encode_into(packet, &mut out);
    out
}

fn le16(b: &[u8], at: usize) -> u16 {
    match b.get(at..at + 2) {
        Some(&[lo, hi]) => u16::from_le_bytes([lo, hi]),
        _ => 0,
    }
}

fn le32(b: &[u8], at: usize) -> u32 {
    match b.get(at..at + 4) {
        Some(&[a, b1, c, d]) => u32::from_le_bytes([a, b1, c, d]),
        _ => 0,
    }
}

/// Parses decoded (un-COBSed) frame bytes.
pub fn parse(raw: &[u8]) -> Result<Packet, ProtocolError> {
    if raw.len() < OVERHEAD {
        return Err(ProtocolError::Short {
            min_bytes: OVERHEAD,
            found_bytes: raw.len(),
        });
    }
    if raw.len() > MAX_FRAME {
        return Err(ProtocolError::Oversize {
            max_bytes: MAX_FRAME,
            found_bytes: raw.len(),
        });
    }
    let body_len = raw.len() - 2;
    let found = le16(raw, body_len);
    let expected = crc16(&raw[..body_len]);
    if expected != found {
        return Err(ProtocolError::Crc { expected, found });
    }
    if raw[0] != PROTOCOL_VERSION {
        return Err(ProtocolError::Version {
            expected: PROTOCOL_VERSION,
            found: raw[0],
        });
    }
    let ty = raw[1];
    let seq = raw[2];
    let want = payload_len(ty).ok_or(ProtocolError::Type { found: ty })?;
    let p = &raw[3..body_len];
    if p.len() != want {
        return Err(ProtocolError::Length {
            frame_type: ty,
            expected: want,
            found: p.len(),
        });
    }
    let frame = match ty {
        frame_type::COMMAND => Frame::Command(Command {
            servo_lower_centideg: le16(p, 0) as i16,
            servo_upper_centideg: le16(p, 2) as i16,
            motors: p[4],
            mode: p[5],
        }),
        frame_type::HEARTBEAT => Frame::Heartbeat,
        frame_type::STATE => Frame::State(State {
            servo_lower_centideg: le16(p, 0) as i16,
            servo_upper_centideg: le16(p, 2) as i16,
            motors: p[4],
            link_watchdog_tripped: p[5],
            faults: le16(p, 6),
            firmware_version: le32(p, 8),
        }),
        _ => Frame::Hello(Hello {
            firmware_version: le32(p, 0),
            protocol_version: p[4],
        }),
    };
    Ok(Packet { seq, frame })
}

/// Streaming decoder: one byte at a time, a result at each delimiter; after garbage it is back
/// in step at the next 0x00. Fixed memory.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    overflow_bytes: usize,
    scratch: Vec<u8>,
}

impl Default for Decoder {
    fn default() -> Self {
        Self {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow_bytes: 0,
            scratch: Vec::with_capacity(MAX_ENCODED),
        }
    }
}

impl Decoder {
    /// A decoder waiting for the first byte.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds one byte: `None` until a delimiter ends a non-empty frame, then the frame or why it
    /// was rejected. Empty frames (two delimiters in a row) are skipped.
    pub fn push(&mut self, byte: u8) -> Option<Result<Packet, ProtocolError>> {
        if byte != 0 {
            if self.len < MAX_ENCODED {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overflow_bytes = self.overflow_bytes.saturating_add(1);
            }
            return None;
        }
        let len = std::mem::take(&mut self.len);
        let overflow = std::mem::take(&mut self.overflow_bytes);
        if overflow > 0 {
            return Some(Err(ProtocolError::Oversize {
                max_bytes: MAX_FRAME,
                found_bytes: (len + overflow).saturating_sub(1),
            }));
        }
        if len == 0 {
            return None;
        }
        self.scratch.clear();
        if let Err(e) = cobs_decode(&self.buf[..len], &mut self.scratch) {
            return Some(Err(e));
        }
        Some(parse(&self.scratch))
    }

    /// Feeds `bytes`, calling `each` for every result in stream order.
    pub fn push_all(&mut self, bytes: &[u8], mut each: impl FnMut(Result<Packet, ProtocolError>)) {
        for &b in bytes {
            if let Some(r) = self.push(b) {
                each(r);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_known_value() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
    }

    #[test]
    fn cobs_round_trips() {
        let mut seed: u32 = 7;
        for len in (0..10).chain((10..600).step_by(37)) {
            for pattern in 0..4 {
                let data: Vec<u8> = (0..len)
                    .map(|i| {
                        seed = seed.wrapping_mul(1_103_515_245).wrapping_add(12345);
                        match pattern {
                            0 => 0,
                            1 => (1 + i % 255) as u8,
                            2 => (seed >> 16) as u8,
                            _ => {
                                if i % 5 == 0 {
                                    0
                                } else {
                                    (seed >> 16) as u8
                                }
                            }
                        }
                    })
                    .collect();
                let mut enc = Vec::new();
                cobs_encode(&data, &mut enc);
                assert!(!enc.contains(&0));
                let mut dec = Vec::new();
                cobs_decode(&enc, &mut dec).expect("round trip");
                assert_eq!(dec, data, "len {len} pattern {pattern}");
            }
        }
    }

    #[test]
    fn every_frame_round_trips() {
        let frames = [
            Frame::Command(Command {
                servo_lower_centideg: -5,
                servo_upper_centideg: 18000,
                motors: 3,
                mode: 1,
            }),
            Frame::Heartbeat,
            Frame::State(State {
                servo_lower_centideg: i16::MIN,
                servo_upper_centideg: i16::MAX,
                motors: 2,
                link_watchdog_tripped: 1,
                faults: 0xFFFF,
                firmware_version: u32::MAX,
            }),
            Frame::Hello(Hello {
                firmware_version: FIRMWARE_VERSION,
                protocol_version: 1,
            }),
        ];
        let mut d = Decoder::new();
        for (i, frame) in frames.into_iter().enumerate() {
            let p = Packet {
                seq: i as u8,
                frame,
            };
            let wire = encode(&p);
            assert!(wire.len() <= MAX_WIRE);
            let mut got = Vec::new();
            d.push_all(&wire, |r| got.push(r));
            assert_eq!(got, vec![Ok(p)]);
        }
    }

    #[test]
    fn arbitrary_bytes_never_panic_and_resync() {
        let mut d = Decoder::new();
        let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
        for _ in 0..200_000 {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            let _ = d.push((seed >> 24) as u8);
        }
        let hb = encode(&Packet {
            seq: 1,
            frame: Frame::Heartbeat,
        });
        let mut got = Vec::new();
        d.push_all(&[0], |_| {});
        d.push_all(&hb, |r| got.push(r));
        assert_eq!(
            got,
            vec![Ok(Packet {
                seq: 1,
                frame: Frame::Heartbeat
            })]
        );
    }

    #[test]
    fn errors_name_expected_and_found() {
        let mut raw = raw_bytes(&Packet {
            seq: 0,
            frame: Frame::Heartbeat,
        });
        raw[0] = 9;
        let n = raw.len();
        let crc = crc16(&raw[..n - 2]).to_le_bytes();
        raw[n - 2..].copy_from_slice(&crc);
        assert_eq!(
            parse(&raw),
            Err(ProtocolError::Version {
                expected: 1,
                found: 9
            })
        );
        assert!(
            parse(&raw)
                .err()
                .is_some_and(|e| e.to_string().contains("expected 1, found 9"))
        );
        assert!(matches!(
            parse(&[1, 2, 3]),
            Err(ProtocolError::Short {
                min_bytes: 5,
                found_bytes: 3
            })
        ));
    }
}
