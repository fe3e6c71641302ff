//! The wire format against hand-built packets, and malformed input of every kind.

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
    let bytes =
        encode_to_vec(&ToServer::RequestProtocolVersion { version: 2 }.into()).expect("encodes");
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
    let p: Option<ToServer> = decode_one(&frame(b'I', b"input_int_register_0,")).expect("decodes");
    assert_eq!(
        p,
        Some(ToServer::SetupInputs {
            names: vec!["input_int_register_0".into()]
        })
    );
    let p: Option<ToClient> = decode_one(&frame(b'O', b"\x01DOUBLE,VECTOR6D,")).expect("decodes");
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
    let bytes =
        encode_to_vec(&ToClient::data(1, &[Value::Vector6d([1.0; 6])]).into()).expect("encodes");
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
    bytes.extend(encode_to_vec(&ToClient::PauseReply { accepted: false }.into()).expect("encodes"));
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
