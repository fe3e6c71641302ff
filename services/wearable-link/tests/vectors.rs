//! Checks the Rust protocol against the shared vectors in `firmware/vectors/frames.txt`, and
//! runs the C firmware's host tests (`make -C firmware test`) so one `cargo test` covers both
//! sides of the link.

use std::path::PathBuf;

use glide_wearable_link::protocol::{self, Command, Decoder, Frame, Hello, Packet, State};

fn firmware_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../firmware")
}

fn format_packet(p: &Packet) -> String {
    let seq = p.seq;
    match p.frame {
        Frame::Command(c) => format!(
            "command seq={seq} lower={} upper={} motors={} mode={}",
            c.servo_lower_centideg, c.servo_upper_centideg, c.motors, c.mode
        ),
        Frame::Heartbeat => format!("heartbeat seq={seq}"),
        Frame::State(s) => format!(
            "state seq={seq} lower={} upper={} motors={} watchdog={} faults={} fw={}",
            s.servo_lower_centideg,
            s.servo_upper_centideg,
            s.motors,
            s.link_watchdog_tripped,
            s.faults,
            s.firmware_version
        ),
        Frame::Hello(h) => format!(
            "hello seq={seq} fw={} proto={}",
            h.firmware_version, h.protocol_version
        ),
    }
}

fn decode_events(bytes: &[u8]) -> String {
    let mut d = Decoder::new();
    let mut events = Vec::new();
    d.push_all(bytes, |r| {
        events.push(match r {
            Ok(p) => format!("ok {}", format_packet(&p)),
            Err(e) => format!("err {}", e.code()),
        })
    });
    if events.is_empty() {
        "none".to_owned()
    } else {
        events.join("; ")
    }
}

fn hex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2), "odd hex {s}");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap_or_else(|_| panic!("bad hex {s}")))
        .collect()
}

fn to_hex(b: &[u8]) -> String {
    b.iter().map(|b| format!("{b:02x}")).collect()
}

fn spec_packet(spec: &str) -> Packet {
    let mut words = spec.split_whitespace();
    let kind = words.next().unwrap_or_default();
    let v: Vec<i64> = words
        .map(|w| {
            w.split_once('=')
                .and_then(|(_, v)| v.parse().ok())
                .unwrap_or_else(|| panic!("bad field {w}"))
        })
        .collect();
    let frame = match (kind, v.len()) {
        ("command", 5) => Frame::Command(Command {
            servo_lower_centideg: v[1] as i16,
            servo_upper_centideg: v[2] as i16,
            motors: v[3] as u8,
            mode: v[4] as u8,
        }),
        ("heartbeat", 1) => Frame::Heartbeat,
        ("state", 7) => Frame::State(State {
            servo_lower_centideg: v[1] as i16,
            servo_upper_centideg: v[2] as i16,
            motors: v[3] as u8,
            link_watchdog_tripped: v[4] as u8,
            faults: v[5] as u16,
            firmware_version: v[6] as u32,
        }),
        ("hello", 3) => Frame::Hello(Hello {
            firmware_version: v[1] as u32,
            protocol_version: v[2] as u8,
        }),
        _ => panic!("unknown encode spec {spec}"),
    };
    Packet {
        seq: v[0] as u8,
        frame,
    }
}

#[test]
fn shared_frame_vectors() {
    let path = firmware_dir().join("vectors/frames.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut n = 0;
    let mut kinds = std::collections::BTreeSet::new();
    for line in text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
    {
        let (lhs, want) = line
            .split_once(" => ")
            .unwrap_or_else(|| panic!("malformed: {line}"));
        n += 1;
        if let Some(spec) = lhs.strip_prefix("encode ") {
            let p = spec_packet(spec);
            assert_eq!(to_hex(&protocol::encode(&p)), want, "encode {spec}");
            assert_eq!(
                decode_events(&hex(want)),
                format!("ok {spec}"),
                "decode of encode {spec}"
            );
        } else if let Some(h) = lhs.strip_prefix("decode ") {
            assert_eq!(decode_events(&hex(h)), want, "decode {h}");
            for e in want.split("; ").filter_map(|e| e.strip_prefix("err ")) {
                kinds.insert(e.to_owned());
            }
        } else {
            panic!("unknown vector {line}");
        }
    }
    assert!(n >= 15, "{n} vectors");
    for k in [
        "oversize", "cobs", "short", "crc", "version", "type", "length",
    ] {
        assert!(kinds.contains(k), "no vector rejects with {k}");
    }
}

#[test]
fn c_firmware_host_tests_pass() {
    let build = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("firmware-host");
    let out = std::process::Command::new("make")
        .arg("-C")
        .arg(firmware_dir())
        .arg("test")
        .arg(format!("BUILD={}", build.display()))
        .output()
        .expect("run make (is make installed?)");
    let log = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "make -C firmware test failed:\n{log}");
    assert!(log.contains(" 0 failures"), "{log}");
}
