//! The `unlock-protective-stop` command end to end against a scripted dashboard server that
//! records every command it receives: proves that nothing but `safetystatus` is sent unless
//! the arm is in a protective stop *and* the operator confirmed (the simulator is always
//! NORMAL, so it cannot show the protective-stop paths).

use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::process::{Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::thread;

/// A dashboard server answering `safetystatus` with `status` and the unlock with
/// `unlock_reply`; returns its port and the commands it has received.
fn scripted_server(
    status: &'static str,
    unlock_reply: &'static str,
) -> (u16, Arc<Mutex<Vec<String>>>) {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("address").port();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let log = seen.clone();
    thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut out) = stream else { continue };
            let Ok(input) = out.try_clone() else { continue };
            let log = log.clone();
            thread::spawn(move || {
                let _ = out.write_all(b"Connected: Universal Robots Dashboard Server\n");
                for line in BufReader::new(input).lines() {
                    let Ok(line) = line else { break };
                    let reply = match line.trim() {
                        "safetystatus" => format!("Safetystatus: {status}"),
                        "unlock protective stop" => unlock_reply.to_owned(),
                        other => format!("could not understand: '{other}'"),
                    };
                    if let Ok(mut l) = log.lock() {
                        l.push(line);
                    }
                    if out.write_all(format!("{reply}\n").as_bytes()).is_err() {
                        break;
                    }
                }
            });
        }
    });
    (port, seen)
}

fn unlock(port: u16, extra: &[&str]) -> Output {
    let port = port.to_string();
    Command::new(env!("CARGO_BIN_EXE_glide-dashboard"))
        .args([
            "--host",
            "127.0.0.1",
            "--port",
            &port,
            "unlock-protective-stop",
        ])
        .args(extra)
        .stdin(Stdio::null())
        .output()
        .expect("run glide-dashboard")
}

fn seen(log: &Arc<Mutex<Vec<String>>>) -> Vec<String> {
    log.lock().map(|l| l.clone()).unwrap_or_default()
}

#[test]
fn other_statuses_send_only_the_status_request() {
    for status in ["NORMAL", "SAFEGUARD_STOP", "ROBOT_EMERGENCY_STOP", "FAULT"] {
        let (port, log) = scripted_server(status, "Protective stop releasing");
        let out = unlock(port, &["--yes-i-checked-the-cell"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{status}: {stderr}");
        assert!(
            stderr.contains(status) && stderr.contains("nothing sent"),
            "{stderr}"
        );
        assert_eq!(seen(&log), ["safetystatus"], "{status}");
    }
}

#[test]
fn protective_stop_without_a_terminal_or_flag_is_aborted() {
    let (port, log) = scripted_server("PROTECTIVE_STOP", "Protective stop releasing");
    let out = unlock(port, &[]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("the arm may move again as soon as the program resumes"),
        "{stderr}"
    );
    assert!(stderr.contains("check the cell is clear"), "{stderr}");
    assert!(stderr.contains("not a terminal"), "{stderr}");
    assert!(stderr.contains("nothing sent"), "{stderr}");
    assert_eq!(seen(&log), ["safetystatus"]);
}

#[test]
fn protective_stop_with_the_flag_is_unlocked() {
    let (port, log) = scripted_server("PROTECTIVE_STOP", "Protective stop releasing");
    let out = unlock(port, &["--yes-i-checked-the-cell"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("check the cell is clear"), "{stderr}");
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        "Protective stop releasing"
    );
    assert_eq!(
        seen(&log),
        ["safetystatus", "safetystatus", "unlock protective stop"]
    );
}

#[test]
fn a_controller_refusal_is_an_error_quoting_it() {
    let refusal = "Cannot unlock protective stop until 5s after occurrence. Always inspect cause \
                   of protective stop before unlocking";
    let (port, _log) = scripted_server("PROTECTIVE_STOP", refusal);
    let out = unlock(port, &["--yes-i-checked-the-cell"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("glide-dashboard: error: "), "{stderr}");
    assert!(
        stderr.contains("Cannot unlock protective stop until 5s"),
        "{stderr}"
    );
}
