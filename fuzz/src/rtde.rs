//! The RTDE fuzz harness shared by `rtde_client_stream` and `rtde_server_stream`: feeds bytes to
//! a `Decoder<P>` in chunks chosen by the input, and checks properties of everything decoded
//! (chunking does not change the results, framing agrees with an independent model, every
//! packet re-encodes and decodes back to itself, data payloads round-trip through a recipe).
//!
//! Input layout: `[chunk_a, chunk_b, n, t1..tn, stream...]`. The stream is pushed in chunks of
//! `chunk_a`, `chunk_b`, `chunk_a`, ... bytes (0 means "all the rest"); `n % 17` types
//! `VarType::ALL[t % 10]` form the recipe the data packages are decoded against. Missing header
//! bytes default to 0 (one push, empty recipe).

use std::fmt::Debug;

use glide_rtde::protocol::{
    Decode, Decoder, HEADER_SIZE, MAX_PACKET_SIZE, Packet, ProtocolError, ToClient, ToServer,
    VarType, check_values, decode_values, encode_to_vec, encode_values, parse_name_list,
    recipe_size_bytes,
};

/// The harness's view of one packet direction.
pub trait Direction: Decode + Clone + Debug + Into<Packet> {
    /// `(recipe_id, payload)` of a data package.
    fn data_package(&self) -> Option<(u8, &[u8])>;
    /// A data package of this direction built from values.
    fn from_values(recipe_id: u8, values: &[glide_rtde::Value]) -> Self;
    /// Whether the encoder may legitimately refuse this decoded packet: a text message whose
    /// invalid UTF-8 was replaced by U+FFFD (3 bytes each) can outgrow its one-byte length.
    fn may_refuse_reencode(&self, e: &ProtocolError) -> bool;
    /// Whether re-encoding must reproduce the received frame byte for byte (false where the
    /// decoder normalises: name lists, booleans other than 0/1, lossy text).
    fn reproduces(&self, frame: &[u8]) -> bool;
}

fn lossy(s: &str) -> bool {
    s.contains('\u{FFFD}')
}

fn text_too_long(e: &ProtocolError) -> bool {
    matches!(e, ProtocolError::TooLong { max: 255, found, .. } if *found > 255)
}

impl Direction for ToServer {
    fn data_package(&self) -> Option<(u8, &[u8])> {
        match self {
            ToServer::DataPackage { recipe_id, payload } => Some((*recipe_id, payload)),
            _ => None,
        }
    }
    fn from_values(recipe_id: u8, values: &[glide_rtde::Value]) -> Self {
        ToServer::data(recipe_id, values)
    }
    fn may_refuse_reencode(&self, e: &ProtocolError) -> bool {
        matches!(self, ToServer::TextMessage(m) if (lossy(&m.text) || lossy(&m.source)) && text_too_long(e))
    }
    fn reproduces(&self, _frame: &[u8]) -> bool {
        match self {
            ToServer::SetupOutputs { .. } | ToServer::SetupInputs { .. } => false,
            ToServer::TextMessage(m) => !lossy(&m.text) && !lossy(&m.source),
            _ => true,
        }
    }
}

impl Direction for ToClient {
    fn data_package(&self) -> Option<(u8, &[u8])> {
        match self {
            ToClient::DataPackage { recipe_id, payload } => Some((*recipe_id, payload)),
            _ => None,
        }
    }
    fn from_values(recipe_id: u8, values: &[glide_rtde::Value]) -> Self {
        ToClient::data(recipe_id, values)
    }
    fn may_refuse_reencode(&self, e: &ProtocolError) -> bool {
        matches!(self, ToClient::TextMessage(m) if (lossy(&m.text) || lossy(&m.source)) && text_too_long(e))
    }
    fn reproduces(&self, frame: &[u8]) -> bool {
        match self {
            ToClient::SetupOutputsReply { .. } | ToClient::SetupInputsReply { .. } => false,
            ToClient::TextMessage(m) => !lossy(&m.text) && !lossy(&m.source),
            ToClient::ProtocolVersionReply { .. }
            | ToClient::StartReply { .. }
            | ToClient::PauseReply { .. } => frame.get(HEADER_SIZE).is_some_and(|&b| b <= 1),
            _ => true,
        }
    }
}

/// One decoder result, compared by its `Debug` text so that a NaN frequency compares equal to
/// itself (both sides decode the same bits).
#[derive(Debug, Clone, PartialEq, Eq)]
enum Event {
    Packet(String),
    Error(String),
}

fn event<P: Debug>(r: &Result<P, ProtocolError>) -> Event {
    match r {
        Ok(p) => Event::Packet(format!("{p:?}")),
        Err(e) => Event::Error(format!("{e:?}")),
    }
}

fn is_framing(e: &ProtocolError) -> bool {
    matches!(
        e,
        ProtocolError::SizeTooSmall { .. } | ProtocolError::Oversized { .. }
    )
}

/// The decoded input header.
pub struct Input<'a> {
    pub chunks: [usize; 2],
    pub recipe: Vec<VarType>,
    pub stream: &'a [u8],
}

/// Splits fuzz input into chunk sizes, a recipe and the byte stream.
pub fn split_input(data: &[u8]) -> Input<'_> {
    let byte = |i: usize| data.get(i).copied().unwrap_or(0);
    let n = usize::from(byte(2) % 17);
    let types_end = (3 + n).min(data.len());
    let recipe = data
        .get(3.min(data.len())..types_end)
        .unwrap_or(&[])
        .iter()
        .map(|t| VarType::ALL[usize::from(*t % 10)])
        .collect();
    Input {
        chunks: [usize::from(byte(0)), usize::from(byte(1))],
        recipe,
        stream: data.get(types_end..).unwrap_or(&[]),
    }
}

/// Builds a harness input: the inverse of [`split_input`] (for seeds and tests).
pub fn make_input(chunks: [u8; 2], recipe: &[VarType], stream: &[u8]) -> Vec<u8> {
    assert!(recipe.len() <= 16);
    let mut v = vec![chunks[0], chunks[1], recipe.len() as u8];
    v.extend(
        recipe
            .iter()
            .map(|t| VarType::ALL.iter().position(|a| a == t).unwrap() as u8),
    );
    v.extend_from_slice(stream);
    v
}

/// Drains `d` after a push; returns false once the stream is poisoned.
fn drain<P: Direction>(d: &mut Decoder<P>, out: &mut Vec<Result<P, ProtocolError>>) -> bool {
    loop {
        match d.next_packet() {
            Ok(None) => return true,
            Ok(Some(p)) => out.push(Ok(p)),
            Err(e) => {
                let framing = is_framing(&e);
                assert!(
                    !matches!(e, ProtocolError::Poisoned(_)),
                    "Poisoned reported before any framing error: {e:?}"
                );
                out.push(Err(e.clone()));
                if framing {
                    // Every later call reports the framing error again, and pushes are ignored.
                    match d.next_packet() {
                        Err(ProtocolError::Poisoned(inner)) => assert_eq!(*inner, e),
                        other => panic!("after {e:?} the decoder returned {:?}", other.map(|_| ())),
                    }
                    d.push(&[0, 5, b'V', 0, 2]);
                    assert_eq!(d.buffered(), 0, "a poisoned decoder kept bytes");
                    return false;
                }
            }
        }
    }
}

/// What [`model`] predicts: results, bytes left over, and the frames behind the results.
type ModelResult<'a, P> = (Vec<Result<P, ProtocolError>>, Option<usize>, Vec<&'a [u8]>);

/// An independent model of the framing: the frames the stream holds, each decoded with
/// `P::decode_frame`, plus the bytes left over (or `None` once the framing is lost).
fn model<P: Direction>(stream: &[u8]) -> ModelResult<'_, P> {
    let mut out = Vec::new();
    let mut frames = Vec::new();
    let mut pos = 0;
    while stream.len() - pos >= HEADER_SIZE {
        let size = usize::from(u16::from_be_bytes([stream[pos], stream[pos + 1]]));
        if size < HEADER_SIZE {
            out.push(Err(ProtocolError::SizeTooSmall { size: size as u16 }));
            return (out, None, frames);
        }
        if size > MAX_PACKET_SIZE {
            out.push(Err(ProtocolError::Oversized {
                size,
                max: MAX_PACKET_SIZE,
            }));
            return (out, None, frames);
        }
        if stream.len() - pos < size {
            break;
        }
        let frame = &stream[pos..pos + size];
        out.push(P::decode_frame(frame[2], &frame[HEADER_SIZE..]));
        frames.push(frame);
        pos += size;
    }
    (out, Some(stream.len() - pos), frames)
}

/// Every decoded packet re-encodes and decodes back to the same packet; where the decoder does
/// not normalise, the re-encoded bytes are the received frame.
fn check_round_trip<P: Direction>(p: &P, frame: &[u8]) {
    let bytes = match encode_to_vec(&p.clone().into()) {
        Ok(b) => b,
        Err(e) => {
            assert!(
                p.may_refuse_reencode(&e),
                "decoded packet does not re-encode: {e:?}\n{p:?}"
            );
            return;
        }
    };
    assert!(bytes.len() <= MAX_PACKET_SIZE && bytes.len() >= HEADER_SIZE);
    let mut d = Decoder::<P>::new();
    d.push(&bytes);
    let back = d.next_packet();
    assert_eq!(
        event(
            &back
                .clone()
                .map(|o| o.expect("re-encoded packet is complete"))
        ),
        event::<P>(&Ok(p.clone())),
        "re-encoded packet decodes differently\nbytes {bytes:02x?}"
    );
    assert_eq!(d.buffered(), 0, "re-encoded packet leaves bytes over");
    let again = encode_to_vec(&back.unwrap().unwrap().into()).expect("second encode");
    assert_eq!(
        again, bytes,
        "encode is not a fixed point after one round trip"
    );
    if p.reproduces(frame) {
        assert_eq!(bytes, frame, "re-encoding changed the frame of {p:?}");
    }
}

/// Data payloads against the input's recipe.
fn check_values_round_trip<P: Direction>(recipe_id: u8, types: &[VarType], payload: &[u8]) {
    let expected = recipe_size_bytes(types);
    match decode_values(recipe_id, types, payload) {
        Ok(values) => {
            assert_eq!(payload.len(), expected);
            assert_eq!(values.len(), types.len());
            assert_eq!(check_values(types, &values), Ok(()));
            // Values re-pack to the payload, except that a BOOL byte other than 0 reads as
            // true and packs as 1.
            let mut normalised = payload.to_vec();
            let mut at = 0;
            for t in types {
                if *t == VarType::Bool {
                    normalised[at] = u8::from(normalised[at] != 0);
                }
                at += t.size_bytes();
            }
            let packed = encode_values(&values);
            assert_eq!(packed, normalised, "values do not re-pack to the payload");
            let again = decode_values(recipe_id, types, &packed).expect("re-packed values decode");
            assert_eq!(format!("{again:?}"), format!("{values:?}"));
            let p = P::from_values(recipe_id, &values);
            assert_eq!(p.data_package(), Some((recipe_id, &normalised[..])));
        }
        Err(e) => {
            assert_ne!(
                payload.len(),
                expected,
                "right-sized payload refused: {e:?}"
            );
            assert_eq!(
                e,
                ProtocolError::DataLength {
                    recipe_id,
                    expected,
                    found: payload.len()
                }
            );
        }
    }
}

/// The name-list parser on arbitrary bytes.
fn check_name_list(bytes: &[u8]) {
    match parse_name_list("fuzz", bytes) {
        Ok(names) => {
            assert!(bytes.iter().all(|b| b.is_ascii() && !b.is_ascii_control()));
            for n in &names {
                assert!(
                    !n.is_empty() && !n.contains(',') && n.trim() == n,
                    "bad name {n:?}"
                );
            }
            let joined = names.join(",");
            assert_eq!(parse_name_list("fuzz", joined.as_bytes()), Ok(names));
        }
        Err(ProtocolError::NotAscii { byte, offset, .. }) => {
            assert_eq!(bytes.get(offset), Some(&byte));
            assert!(!byte.is_ascii() || byte.is_ascii_control());
            assert!(
                bytes[..offset]
                    .iter()
                    .all(|b| b.is_ascii() && !b.is_ascii_control())
            );
        }
        Err(e) => panic!("unexpected name-list error {e:?}"),
    }
}

/// The whole harness for one direction.
pub fn run<P: Direction>(data: &[u8]) {
    let input = split_input(data);
    let stream = input.stream;

    // 1. Chunked feed, chunk sizes from the input.
    let mut chunked = Decoder::<P>::new();
    let mut chunked_out = Vec::new();
    let mut pos = 0;
    let mut k = 0;
    let mut alive = true;
    while pos < stream.len() && alive {
        let want = match input.chunks[k % 2] {
            0 => stream.len() - pos,
            n => n.min(stream.len() - pos),
        };
        chunked.push(&stream[pos..pos + want]);
        pos += want;
        k += 1;
        alive = drain(&mut chunked, &mut chunked_out);
    }
    if stream.is_empty() {
        alive = drain(&mut chunked, &mut chunked_out);
    }

    // 2. One push of everything gives the same results.
    let mut whole = Decoder::<P>::new();
    let mut whole_out = Vec::new();
    whole.push(stream);
    let whole_alive = drain(&mut whole, &mut whole_out);
    let ev = |v: &[Result<P, ProtocolError>]| v.iter().map(event).collect::<Vec<_>>();
    assert_eq!(
        ev(&chunked_out),
        ev(&whole_out),
        "chunking changed the results"
    );
    assert_eq!(alive, whole_alive);

    // 3. Both agree with the independent framing model.
    let (model_out, left, frames) = model::<P>(stream);
    assert_eq!(
        ev(&whole_out),
        ev(&model_out),
        "decoder disagrees with the framing model"
    );
    match left {
        Some(n) => {
            assert!(whole_alive);
            assert_eq!(whole.buffered(), n);
            assert_eq!(chunked.buffered(), n);
        }
        None => assert!(!whole_alive),
    }

    // 4. Per packet: re-encode round trip; data payloads against the recipe.
    for (r, frame) in whole_out.iter().zip(frames.iter()) {
        if let Ok(p) = r {
            check_round_trip(p, frame);
            if let Some((recipe_id, payload)) = p.data_package() {
                check_values_round_trip::<P>(recipe_id, &input.recipe, payload);
            }
        }
    }

    // 5. The value unpacker and the name-list parser straight on the stream bytes.
    let size = recipe_size_bytes(&input.recipe);
    if let Some(payload) = stream.get(..size) {
        check_values_round_trip::<P>(1, &input.recipe, payload);
    }
    check_values_round_trip::<P>(2, &input.recipe, stream);
    check_name_list(stream);
}
