//! The wearable-link fuzz harness behind `wearable_frames`: feeds the input byte by byte to the
//! streaming `Decoder`, and runs `parse`, `cobs_decode` and `cobs_encode` on the whole input,
//! checking that the streaming decoder agrees with an independent split-at-delimiter model,
//! that every decoded packet re-encodes to exactly the bytes it came from (COBS and the frame
//! layout are canonical for frames this short), and that the decoder resynchronises.

use glide_wearable_link::protocol::{
    Decoder, Frame, MAX_ENCODED, MAX_FRAME, MAX_WIRE, OVERHEAD, Packet, ProtocolError, cobs_decode,
    cobs_encode, encode, parse, raw_bytes,
};

/// What the streaming decoder must report for one delimited, non-empty segment.
fn model(segment: &[u8]) -> Result<Packet, ProtocolError> {
    if segment.len() > MAX_ENCODED {
        return Err(ProtocolError::Oversize {
            max_bytes: MAX_FRAME,
            found_bytes: segment.len() - 1,
        });
    }
    let mut raw = Vec::new();
    cobs_decode(segment, &mut raw)?;
    parse(&raw)
}

fn check_packet(p: &Packet, segment: &[u8]) {
    let wire = encode(p);
    assert!(
        wire.len() <= MAX_WIRE,
        "encoded frame too long: {}",
        wire.len()
    );
    assert_eq!(wire.last(), Some(&0));
    assert!(
        !wire[..wire.len() - 1].contains(&0),
        "zero inside an encoded frame"
    );
    assert_eq!(
        &wire[..wire.len() - 1],
        segment,
        "re-encoding changed the frame of {p:?}"
    );
    let mut d = Decoder::new();
    let mut got = Vec::new();
    d.push_all(&wire, |r| got.push(r));
    assert_eq!(got, vec![Ok(*p)], "re-encoded frame decodes differently");
    let raw = raw_bytes(p);
    assert_eq!(parse(&raw), Ok(*p));
    let mut decoded = Vec::new();
    cobs_decode(segment, &mut decoded).expect("segment decoded once already");
    assert_eq!(raw, decoded, "raw bytes differ from the received frame");
}

/// The whole harness.
pub fn run(data: &[u8]) {
    // 1. Streaming decoder, one byte at a time, against the model.
    let mut d = Decoder::new();
    let mut start = 0;
    for (i, &b) in data.iter().enumerate() {
        let r = d.push(b);
        if b != 0 {
            assert!(r.is_none(), "a result before a delimiter");
            continue;
        }
        let segment = &data[start..i];
        start = i + 1;
        if segment.is_empty() {
            assert!(r.is_none(), "an empty frame produced a result");
            continue;
        }
        let r = r.expect("a non-empty frame ended without a result");
        let want = model(segment);
        match (&r, &want) {
            (
                Err(ProtocolError::Oversize {
                    max_bytes,
                    found_bytes,
                }),
                Err(ProtocolError::Oversize { .. }),
            ) => {
                assert_eq!(*max_bytes, MAX_FRAME);
                assert!(
                    *found_bytes > MAX_FRAME,
                    "oversize reported for {found_bytes} bytes"
                );
            }
            _ => assert_eq!(
                r, want,
                "streaming decoder disagrees with the model on {segment:02x?}"
            ),
        }
        if let Ok(p) = &r {
            check_packet(p, segment);
        }
    }

    // 2. Resynchronisation: after a delimiter any garbage is forgotten.
    let hb = Packet {
        seq: 7,
        frame: Frame::Heartbeat,
    };
    let mut got = Vec::new();
    d.push_all(&[0], |_| {});
    d.push_all(&encode(&hb), |r| got.push(r));
    assert_eq!(got, vec![Ok(hb)], "decoder did not resynchronise");

    // 3. `parse` on the whole input as raw frame bytes.
    match parse(data) {
        Ok(p) => {
            assert!((OVERHEAD..=MAX_FRAME).contains(&data.len()));
            assert_eq!(raw_bytes(&p), data, "parse accepted a non-canonical frame");
        }
        Err(ProtocolError::Short { .. }) => assert!(data.len() < OVERHEAD),
        Err(ProtocolError::Oversize { .. }) => assert!(data.len() > MAX_FRAME),
        Err(_) => assert!((OVERHEAD..=MAX_FRAME).contains(&data.len())),
    }

    // 4. `cobs_decode` on the whole input; whatever it yields must survive encode/decode.
    let mut out = vec![0xA5];
    match cobs_decode(data, &mut out) {
        Ok(()) => {
            assert_eq!(out[0], 0xA5, "cobs_decode overwrote bytes already in `out`");
            let decoded = &out[1..];
            assert!(decoded.len() <= data.len());
            let mut enc = Vec::new();
            cobs_encode(decoded, &mut enc);
            assert!(!enc.contains(&0));
            let mut back = Vec::new();
            cobs_decode(&enc, &mut back).expect("own encoding decodes");
            assert_eq!(back, decoded);
            if !data.is_empty() && !data.contains(&0) && data.len() < 0xFF {
                // Short zero-free input: COBS is canonical, so the re-encoding is the input.
                assert_eq!(enc, data);
            }
        }
        Err(ProtocolError::Cobs { at, .. }) => assert!(at < data.len()),
        Err(e) => panic!("cobs_decode reported {e:?}"),
    }

    // 5. `cobs_encode` then `cobs_decode` is the identity on any bytes.
    let mut enc = Vec::new();
    cobs_encode(data, &mut enc);
    assert!(!enc.contains(&0), "zero in COBS output");
    assert!(enc.len() <= data.len() + data.len() / 254 + 1);
    let mut back = Vec::new();
    cobs_decode(&enc, &mut back).expect("own encoding decodes");
    assert_eq!(back, data);
}
