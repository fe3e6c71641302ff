//! The seed inputs in `fuzz/seeds/<target>/`, built from real packets of the workcell's own
//! exchanges (device-io's RTDE recipes from `glide_rtde::program`, the wearable frames of
//! `firmware/vectors/frames.txt`). The tests below check the files are current and
//! that every seed passes its harness; `GLIDE_FUZZ_WRITE_SEEDS=1 cargo test` rewrites them.

use glide_rtde::program::{DRIVER_INPUTS, DRIVER_OUTPUTS, REG_COUNTER_SEEN, REG_STATE, STATE_SPEEDJ};
use glide_rtde::protocol::{
    ControllerVersion, RecipeField, TextMessage, ToClient, ToServer, Value, VarType, encode_to_vec,
};
use glide_rtde::variables::{input_type, output_type};
use glide_wearable_link::protocol::{Command, Frame, Hello, Packet, State, encode};

/// The types of the output recipe device-io asks for (`glide_rtde::program::DRIVER_OUTPUTS`).
pub fn output_recipe() -> Vec<VarType> {
    DRIVER_OUTPUTS.iter().map(|n| output_type(n).expect("a known output")).collect()
}

/// The types of our URScript program's input recipe (`DRIVER_INPUTS`).
pub fn input_recipe() -> Vec<VarType> {
    DRIVER_INPUTS.iter().map(|n| input_type(n).expect("a known input")).collect()
}

fn rtde(p: impl Into<glide_rtde::Packet>) -> Vec<u8> {
    encode_to_vec(&p.into()).expect("seed packet encodes")
}

/// A state package as the controller sends it mid-motion: plausible values by name, zeros of
/// their type for the rest.
fn output_data() -> ToClient {
    use std::f64::consts::{FRAC_PI_2, PI};
    let values: Vec<Value> = DRIVER_OUTPUTS
        .iter()
        .zip(output_recipe())
        .map(|(name, t)| match *name {
            "timestamp" => Value::Double(1234.008),
            "actual_q" => Value::Vector6d([0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]),
            "actual_qd" => Value::Vector6d([0.0, 0.01, -0.01, 0.0, 0.0, 0.0]),
            "actual_TCP_pose" => Value::Vector6d([0.4, -0.2, 0.3, 0.0, PI, 0.0]),
            "robot_mode" => Value::Int32(7),
            "safety_mode" => Value::Int32(1),
            "runtime_state" => Value::Uint32(2),
            "payload" => Value::Double(1.2),
            n if n == REG_STATE => Value::Int32(STATE_SPEEDJ),
            n if n == REG_COUNTER_SEEN => Value::Int32(41),
            _ => Value::zero(t),
        })
        .collect();
    ToClient::data(1, &values)
}

fn input_data() -> ToServer {
    let mut values = vec![Value::Int32(1), Value::Int32(42)];
    values.extend([0.1, -0.1, 0.0, 0.0, 0.2, 0.0, 1.2].map(Value::Double));
    assert_eq!(values.iter().map(Value::var_type).collect::<Vec<_>>(), input_recipe(), "the input seed follows DRIVER_INPUTS");
    ToServer::data(1, &values)
}

/// `(target, file name, bytes)` for every seed.
pub fn all() -> Vec<(&'static str, &'static str, Vec<u8>)> {
    use crate::rtde::make_input;
    let whole = [0u8, 0];
    let mut v = Vec::new();

    // Client → controller.
    let version = rtde(ToServer::RequestProtocolVersion { version: 2 });
    let setup_out = rtde(ToServer::SetupOutputs {
        frequency_hz: 500.0,
        names: DRIVER_OUTPUTS.map(String::from).to_vec(),
    });
    let setup_in = rtde(ToServer::SetupInputs {
        names: DRIVER_INPUTS.map(String::from).to_vec(),
    });
    let start = rtde(ToServer::Start);
    let data_in = rtde(input_data());
    v.push((
        "rtde_server_stream",
        "version_request",
        make_input(whole, &[], &version),
    ));
    v.push((
        "rtde_server_stream",
        "setup_outputs",
        make_input(whole, &[], &setup_out),
    ));
    v.push((
        "rtde_server_stream",
        "data_package",
        make_input(whole, &input_recipe(), &data_in),
    ));
    let session: Vec<u8> = [
        version,
        rtde(ToServer::GetControllerVersion),
        setup_out,
        setup_in,
        start,
        data_in.clone(),
        data_in,
    ]
    .concat();
    v.push((
        "rtde_server_stream",
        "session_chunked",
        make_input([5, 7], &input_recipe(), &session),
    ));

    // Controller → client.
    let accepted = rtde(ToClient::ProtocolVersionReply { accepted: true });
    let controller = rtde(ToClient::ControllerVersion(ControllerVersion {
        major: 5,
        minor: 11,
        bugfix: 1,
        build: 108318,
    }));
    let setup_reply = rtde(ToClient::SetupOutputsReply {
        recipe_id: 1,
        fields: output_recipe().into_iter().map(RecipeField::Type).collect(),
    });
    let inputs_reply = rtde(ToClient::SetupInputsReply {
        recipe_id: 1,
        fields: vec![
            RecipeField::Type(VarType::Int32),
            RecipeField::InUse,
            RecipeField::NotFound,
        ],
    });
    let text = rtde(ToClient::TextMessage(TextMessage {
        level: TextMessage::INFO,
        source: "rtde".into(),
        text: "Program started".into(),
    }));
    let data_out = rtde(output_data());
    v.push((
        "rtde_client_stream",
        "version_reply",
        make_input(whole, &[], &accepted),
    ));
    v.push((
        "rtde_client_stream",
        "setup_outputs_reply",
        make_input(whole, &[], &setup_reply),
    ));
    v.push((
        "rtde_client_stream",
        "data_package",
        make_input(whole, &output_recipe(), &data_out),
    ));
    let session: Vec<u8> = [
        accepted,
        controller,
        setup_reply,
        inputs_reply,
        text,
        rtde(ToClient::StartReply { accepted: true }),
        data_out.clone(),
        data_out,
    ]
    .concat();
    v.push((
        "rtde_client_stream",
        "session_chunked",
        make_input([3, 64], &output_recipe(), &session),
    ));

    // Wearable link.
    let command = encode(&Packet {
        seq: 1,
        frame: Frame::Command(Command {
            servo_lower_centideg: 18000,
            servo_upper_centideg: 0,
            motors: 1,
            mode: 2,
        }),
    });
    let state = encode(&Packet {
        seq: 4,
        frame: Frame::State(State {
            servo_lower_centideg: 12000,
            servo_upper_centideg: 6000,
            motors: 3,
            link_watchdog_tripped: 1,
            faults: 3,
            firmware_version: 16_909_060,
        }),
    });
    let hello = encode(&Packet {
        seq: 0,
        frame: Frame::Hello(Hello {
            firmware_version: 0x0001_0000,
            protocol_version: 1,
        }),
    });
    let heartbeat = encode(&Packet {
        seq: 200,
        frame: Frame::Heartbeat,
    });
    v.push(("wearable_frames", "command", command.clone()));
    v.push(("wearable_frames", "state", state.clone()));
    // Garbage, then a resync at the delimiter: the link's normal start-up.
    let stream = [
        vec![0x11, 0x22, 0x33, 0x44, 0x00],
        hello,
        state,
        command,
        heartbeat,
    ]
    .concat();
    v.push(("wearable_frames", "stream", stream));
    v
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    fn dir(target: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("seeds")
            .join(target)
    }

    #[test]
    fn seed_files_are_current() {
        let write = std::env::var_os("GLIDE_FUZZ_WRITE_SEEDS").is_some();
        for (target, name, bytes) in super::all() {
            let path = dir(target).join(name);
            if write {
                std::fs::create_dir_all(dir(target)).unwrap();
                std::fs::write(&path, &bytes).unwrap();
            }
            let on_disk = std::fs::read(&path).unwrap_or_else(|e| {
                panic!("{}: {e}; run with GLIDE_FUZZ_WRITE_SEEDS=1", path.display())
            });
            assert_eq!(on_disk, bytes, "{} is stale", path.display());
        }
    }

    #[test]
    fn seeds_pass_their_harness() {
        for (target, _, bytes) in super::all() {
            match target {
                "rtde_client_stream" => crate::rtde::run::<glide_rtde::ToClient>(&bytes),
                "rtde_server_stream" => crate::rtde::run::<glide_rtde::ToServer>(&bytes),
                _ => crate::wearable::run(&bytes),
            }
        }
    }

    #[test]
    fn wearable_seeds_match_the_shared_vectors() {
        // encode command seq=1 ... and encode state seq=4 ... in firmware/vectors/frames.txt.
        let all = super::all();
        let get = |n: &str| {
            all.iter()
                .find(|(t, name, _)| *t == "wearable_frames" && *name == n)
                .unwrap()
                .2
                .clone()
        };
        let hex = |b: Vec<u8>| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        assert_eq!(hex(get("command")), "06010101504601050102e9b300");
        assert_eq!(hex(get("state")), "0b018104e02e701703010307040302010e4f00");
    }

    #[test]
    fn rtde_data_seeds_decode_with_their_recipe() {
        for (target, name, bytes) in super::all() {
            if name != "data_package" {
                continue;
            }
            let input = crate::rtde::split_input(&bytes);
            let payload = &input.stream[4..];
            assert!(target.starts_with("rtde"));
            let values =
                glide_rtde::decode_values(1, &input.recipe, payload).expect("seed data decodes");
            assert_eq!(values.len(), input.recipe.len());
        }
    }
}
