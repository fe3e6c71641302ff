//! A third-party peer: the Python `ur-rtde` package's `RTDEReceiveInterface` reads
//! `getActualQ()` from our simulator. It negotiates version 2, asks for ~58 outputs with a
//! trailing comma, and refuses a controller that answers NOT_FOUND for any of them.
//!
//! `RTDEReceiveInterface` cannot be given a port (ur-rtde 1.6.5: `hostname, frequency,
//! variables, verbose, use_upper_range_registers, rt_priority`), so the simulator listens on
//! the standard 30004, but on a loopback address of its own picked from 127.0.0.0/8 (Linux
//! answers the whole block on `lo`): two runs at once, or a real service on 127.0.0.1:30004,
//! do not collide. The interpreter is the venv that `tools/install-deps.sh` makes.

mod common;

use std::net::{IpAddr, Ipv4Addr};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::Sim;

const INITIAL_Q: [f64; 6] = [0.123456789, -1.4, 1.6180339887, -1.7, -1.2345678901, 0.25];

const SCRIPT: &str = r#"
import sys, time
import rtde_receive
r = rtde_receive.RTDEReceiveInterface(sys.argv[1], float(sys.argv[2]), [], False, False)
deadline = time.time() + 10
q = r.getActualQ()
while all(x == 0.0 for x in q) and time.time() < deadline:
    time.sleep(0.01)
    q = r.getActualQ()
print("Q " + ",".join(repr(x) for x in q), flush=True)
r.disconnect()
"#;

fn python() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../..");
    let py = root.join("target/py-venv/bin/python");
    assert!(
        py.exists(),
        "{} is missing: run tools/install-deps.sh (it creates target/py-venv with ur-rtde) before this test",
        py.display()
    );
    py
}

/// A loopback address of this run's own, 127.a.b.c.
fn loopback_address(attempt: u32) -> IpAddr {
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let seed =
        std::process::id().wrapping_mul(2_654_435_761) ^ nanos ^ attempt.wrapping_mul(40_503);
    let a = 1 + (seed % 250) as u8;
    let b = 1 + ((seed >> 8) % 250) as u8;
    let c = 2 + ((seed >> 16) % 250) as u8;
    IpAddr::V4(Ipv4Addr::new(127, a, b, c))
}

fn read_actual_q(model: &str, frequency_hz: f64) {
    let py = python();
    let q_arg = INITIAL_Q.map(|x| format!("{x:.17e}")).join(",");
    let mut sim = None;
    let mut errors = Vec::new();
    for attempt in 0..8 {
        match Sim::try_start(
            loopback_address(attempt),
            &[("--rtde-port", "30004")],
            &["--model", model, "--initial-q", &q_arg],
        ) {
            Ok(s) => {
                sim = Some(s);
                break;
            }
            Err(e) => errors.push(e),
        }
    }
    let sim = sim.unwrap_or_else(|| {
        panic!("could not start the simulator on port 30004 of any loopback address: {errors:#?}")
    });
    let mut child = Command::new(&py)
        .arg("-c")
        .arg(SCRIPT)
        .arg(sim.ip.to_string())
        .arg(frequency_hz.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", py.display()));
    let deadline = Instant::now() + Duration::from_secs(60);
    while child.try_wait().ok().flatten().is_none() {
        if Instant::now() > deadline {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().expect("python output");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "ur-rtde failed ({}):\nstdout: {stdout}\nstderr: {stderr}",
        out.status
    );
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("Q "))
        .unwrap_or_else(|| panic!("no Q line in {stdout}"));
    let q: Vec<f64> = line
        .split(',')
        .map(|x| x.trim().parse().expect("a float"))
        .collect();
    assert_eq!(q.len(), 6, "{line}");
    for (got, want) in q.iter().zip(INITIAL_Q) {
        assert!(
            (got - want).abs() <= 1e-9,
            "getActualQ() = {q:?}, --initial-q = {INITIAL_Q:?}"
        );
    }
}

#[test]
fn ur_rtde_receive_interface_reads_initial_q_from_e_series() {
    read_actual_q("e-series", 500.0);
}

#[test]
fn ur_rtde_receive_interface_reads_initial_q_from_cb3() {
    read_actual_q("cb3", 125.0);
}
