//! Runs the Rust device twin through the shared scenario `firmware/vectors/behaviour.txt`, the
//! same one the C firmware's host tests run, so both behave alike step for step.

use std::path::PathBuf;

use glide_wearable_link::protocol::{self, Command, Frame, Packet};
use glide_wearable_sim::device::Device;

fn hex(s: &str) -> Vec<u8> {
    (0..s.len() / 2)
        .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).expect("hex"))
        .collect()
}

#[test]
fn shared_behaviour_scenario() {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../firmware/vectors/behaviour.txt");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut dev = Device::new(protocol::FIRMWARE_VERSION, 0);
    let mut out = Vec::new();
    let mut lines = 0;
    let mut expects = 0;
    for (no, line) in text.lines().enumerate().map(|(i, l)| (i + 1, l.trim())) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        lines += 1;
        let words: Vec<&str> = line.split_whitespace().collect();
        let n = |i: usize| -> i64 {
            words
                .get(i)
                .and_then(|w| w.parse().ok())
                .unwrap_or_else(|| panic!("line {no}: {line}"))
        };
        let feed = |dev: &mut Device, frame: Frame, t: i64| {
            dev.on_bytes(&protocol::encode(&Packet { seq: 0, frame }), t as u32);
        };
        match words[0] {
            "init" => dev = Device::new(n(1) as u32, 0),
            "step" => dev.step(n(1) as u32, &mut out),
            "run" => {
                let (from, to, every) = (n(1), n(2), n(3));
                assert!(every > 0, "line {no}");
                let mut t = from;
                while t <= to {
                    dev.step(t as u32, &mut out);
                    t += every;
                }
            }
            "command" => feed(
                &mut dev,
                Frame::Command(Command {
                    servo_lower_centideg: n(2) as i16,
                    servo_upper_centideg: n(3) as i16,
                    motors: n(4) as u8,
                    mode: n(5) as u8,
                }),
                n(1),
            ),
            "heartbeat" => feed(&mut dev, Frame::Heartbeat, n(1)),
            "bytes" => dev.on_bytes(&hex(words[2]), n(1) as u32),
            "expect" => {
                expects += 1;
                let got = (
                    dev.servo_centideg(),
                    dev.motors(),
                    u8::from(dev.watchdog_tripped()),
                );
                let want = ([n(1) as i16, n(2) as i16], n(3) as u8, n(4) as u8);
                assert_eq!(got, want, "line {no}: {line}");
            }
            "expect_faults" => assert_eq!(i64::from(dev.faults()), n(1), "line {no}: {line}"),
            "expect_tx" => assert_eq!(
                dev.frames_sent(),
                (n(1) as u32, n(2) as u32),
                "line {no}: {line}"
            ),
            "expect_rejected" => {
                assert_eq!(i64::from(dev.frames_rejected()), n(1), "line {no}: {line}")
            }
            other => panic!("line {no}: unknown {other}"),
        }
    }
    assert!(
        lines > 20 && expects > 10,
        "{lines} lines, {expects} expects"
    );
    // What the device sent all decodes, and it is HELLO and STATE only.
    let mut d = protocol::Decoder::new();
    let mut kinds = (0, 0);
    d.push_all(&out, |r| match r.map(|p| p.frame) {
        Ok(Frame::State(_)) => kinds.0 += 1,
        Ok(Frame::Hello(_)) => kinds.1 += 1,
        other => panic!("device sent {other:?}"),
    });
    assert_eq!(kinds, dev.frames_sent());
}
