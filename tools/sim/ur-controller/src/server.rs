//! The simulator's network side: the RTDE server (a reader and a writer thread per session),
//! the script port (a URScript program as text, run by the interpreter), and a small
//! dashboard server.
//!
//! The script port's answer is simplified: after the upload (the peer closes its sending side,
//! or stops sending for [`SCRIPT_IDLE`]) the simulator writes one line — nothing for a program
//! that started, `Program refused: line N: …` for one that did not compile — and closes. A real
//! controller's primary/secondary port instead streams binary packages (version, robot state
//! at 10 Hz, and for a refused program a runtime-exception message with line and column) for as
//! long as the connection stays open.

use std::io::{BufRead, BufReader, ErrorKind, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, mpsc};
use std::thread;
use std::time::{Duration, Instant};

use glide_rtde::protocol::{
    self, Decoder, PROTOCOL_VERSION, ProtocolError, RecipeField, TextMessage, ToClient, ToServer,
};
use glide_rtde::variables;

use crate::controller::{Controller, SimOutputRecipe};

/// The controller shared by the tick thread and the servers.
pub type Shared = Arc<Mutex<Controller>>;

/// Locks the controller; a panic elsewhere must not take the servers down with it.
pub fn lock(shared: &Shared) -> MutexGuard<'_, Controller> {
    shared
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Largest script accepted on the script port.
const MAX_SCRIPT_BYTES: usize = 1 << 20;
/// A script connection that stays open is taken as complete after this long without bytes.
const SCRIPT_IDLE: Duration = Duration::from_millis(300);

pub fn serve_rtde(listener: TcpListener, shared: Shared) {
    for stream in listener.incoming() {
        match stream {
            Ok(stream) => {
                let shared = shared.clone();
                let spawned = thread::Builder::new()
                    .name("rtde-session".into())
                    .spawn(move || rtde_session(stream, shared));
                if let Err(e) = spawned {
                    eprintln!("glide-ur-sim: cannot start an RTDE session thread: {e}");
                }
            }
            Err(e) => eprintln!("glide-ur-sim: RTDE accept failed: {e}"),
        }
    }
}

fn rtde_session(stream: TcpStream, shared: Shared) {
    let peer = stream
        .peer_addr()
        .map(|a| a.to_string())
        .unwrap_or_else(|_| "?".into());
    let _ = stream.set_nodelay(true);
    let Ok(mut write_half) = stream.try_clone() else {
        eprintln!("glide-ur-sim: cannot clone the RTDE stream of {peer}");
        return;
    };
    let (tx, rx) = mpsc::channel::<Vec<u8>>();
    let queued = Arc::new(AtomicUsize::new(0));
    let id = lock(&shared).add_session(tx, queued.clone());
    eprintln!("glide-ur-sim: RTDE client {peer} connected (session {id})");

    let writer = thread::Builder::new()
        .name("rtde-writer".into())
        .spawn(move || {
            for bytes in rx {
                queued.fetch_sub(1, Ordering::Relaxed);
                if write_half.write_all(&bytes).is_err() {
                    let _ = write_half.shutdown(Shutdown::Both);
                    break;
                }
            }
        });

    let mut reader = stream;
    let mut decoder = Decoder::<ToServer>::new();
    let mut buf = vec![0u8; 8192];
    'session: loop {
        let n = match reader.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::Interrupted => continue,
            Err(_) => break,
        };
        decoder.push(buf.get(..n).unwrap_or(&[]));
        loop {
            match decoder.next_packet() {
                Ok(Some(p)) => handle(&shared, id, p),
                Ok(None) => break,
                Err(e) => {
                    let fatal = matches!(
                        e,
                        ProtocolError::SizeTooSmall { .. }
                            | ProtocolError::Oversized { .. }
                            | ProtocolError::Poisoned(_)
                    );
                    tell(
                        &shared,
                        id,
                        TextMessage::ERROR,
                        &format!("RTDE: malformed packet: {e}"),
                    );
                    if fatal {
                        break 'session;
                    }
                }
            }
        }
    }
    lock(&shared).remove_session(id);
    let _ = reader.shutdown(Shutdown::Both);
    if let Ok(w) = writer {
        let _ = w.join();
    }
    eprintln!("glide-ur-sim: RTDE client {peer} disconnected (session {id})");
}

/// A text message to one session.
fn tell(shared: &Shared, id: u64, level: u8, text: &str) {
    eprintln!("glide-ur-sim: session {id}: {text}");
    let c = lock(shared);
    if let Some(s) = c.sessions.get(&id) {
        let text: String = text.chars().filter(char::is_ascii).take(255).collect();
        s.push(
            ToClient::TextMessage(TextMessage {
                level,
                source: "RTDE".into(),
                text,
            }),
            false,
        );
    }
}

fn handle(shared: &Shared, id: u64, packet: ToServer) {
    let mut c = lock(shared);
    let rate_hz = c.rate_hz();
    let version = c.version();
    let max_protocol = c.rtde_protocol_version;
    // Split borrows: the session entry and the ownership map.
    let Controller {
        sessions,
        input_owner,
        ..
    } = &mut *c;
    let Some(session) = sessions.get_mut(&id) else {
        return;
    };
    match packet {
        ToServer::RequestProtocolVersion { version } => {
            // Only the v2 layouts are implemented, so v1 is refused; a controller set to speak
            // only v1 (older software) refuses v2 as well.
            session.push(
                ToClient::ProtocolVersionReply {
                    accepted: version == PROTOCOL_VERSION && version <= max_protocol,
                },
                false,
            );
        }
        ToServer::GetControllerVersion => session.push(ToClient::ControllerVersion(version), false),
        ToServer::SetupOutputs {
            frequency_hz,
            names,
        } => {
            let fields: Vec<RecipeField> = names
                .iter()
                .map(|n| variables::output_type(n).map_or(RecipeField::NotFound, RecipeField::Type))
                .collect();
            let types: Vec<_> = fields
                .iter()
                .filter_map(|f| match f {
                    RecipeField::Type(t) => Some(*t),
                    _ => None,
                })
                .collect();
            let payload_size = 1 + protocol::HEADER_SIZE + protocol::recipe_size_bytes(&types);
            let usable = !names.is_empty()
                && types.len() == names.len()
                && frequency_hz.is_finite()
                && frequency_hz > 0.0
                && frequency_hz <= rate_hz + 1e-9
                && !session.started
                && payload_size <= protocol::MAX_PACKET_SIZE
                && session.next_recipe_id != 0;
            let recipe_id = if usable { session.next_recipe_id } else { 0 };
            if usable {
                session.next_recipe_id = session.next_recipe_id.wrapping_add(1);
                let divisor = (rate_hz / frequency_hz).round().max(1.0) as u64;
                session.outputs.push(SimOutputRecipe {
                    id: recipe_id,
                    divisor,
                    names,
                    types,
                });
            }
            session.push(ToClient::SetupOutputsReply { recipe_id, fields }, false);
        }
        ToServer::SetupInputs { names } => {
            let fields: Vec<RecipeField> = names
                .iter()
                .map(|n| match variables::input_type(n) {
                    None => RecipeField::NotFound,
                    Some(_) if input_owner.get(n).is_some_and(|owner| *owner != id) => {
                        RecipeField::InUse
                    }
                    Some(t) => RecipeField::Type(t),
                })
                .collect();
            let all_typed = fields.iter().all(|f| matches!(f, RecipeField::Type(_)));
            let usable =
                !names.is_empty() && all_typed && !session.started && session.next_recipe_id != 0;
            let recipe_id = if usable { session.next_recipe_id } else { 0 };
            if usable {
                session.next_recipe_id = session.next_recipe_id.wrapping_add(1);
                let recipe: Vec<_> = names
                    .iter()
                    .zip(&fields)
                    .filter_map(|(n, f)| match f {
                        RecipeField::Type(t) => Some((n.clone(), *t)),
                        _ => None,
                    })
                    .collect();
                for n in &names {
                    input_owner.insert(n.clone(), id);
                }
                session.inputs.insert(recipe_id, recipe);
            }
            session.push(ToClient::SetupInputsReply { recipe_id, fields }, false);
        }
        ToServer::Start => {
            session.started = true;
            session.push(ToClient::StartReply { accepted: true }, false);
        }
        ToServer::Pause => {
            session.started = false;
            session.push(ToClient::PauseReply { accepted: true }, false);
        }
        ToServer::TextMessage(m) => {
            eprintln!("glide-ur-sim: session {id} says ({}): {}", m.source, m.text)
        }
        ToServer::DataPackage { recipe_id, payload } => {
            let Some(recipe) = session.inputs.get(&recipe_id).cloned() else {
                drop(c);
                tell(
                    shared,
                    id,
                    TextMessage::ERROR,
                    &format!("RTDE: data package for unknown input recipe {recipe_id}"),
                );
                return;
            };
            let types: Vec<_> = recipe.iter().map(|(_, t)| *t).collect();
            match protocol::decode_values(recipe_id, &types, &payload) {
                Ok(values) => c.apply_inputs(&recipe, &values),
                Err(e) => {
                    drop(c);
                    tell(shared, id, TextMessage::ERROR, &format!("RTDE: {e}"));
                }
            }
        }
    }
}

pub fn serve_script(listener: TcpListener, shared: Shared) {
    for stream in listener.incoming() {
        match stream {
            Ok(stream) => {
                let shared = shared.clone();
                let _ = thread::Builder::new()
                    .name("script".into())
                    .spawn(move || script_session(stream, shared));
            }
            Err(e) => eprintln!("glide-ur-sim: script accept failed: {e}"),
        }
    }
}

/// Reads one script: until the peer closes, or [`SCRIPT_IDLE`] passes without bytes after
/// some arrived (the connection may stay open), or 10 s with nothing.
fn script_session(mut stream: TcpStream, shared: Shared) {
    let _ = stream.set_read_timeout(Some(Duration::from_millis(50)));
    let started = Instant::now();
    let mut last_byte = Instant::now();
    let mut script = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => {
                script.extend_from_slice(buf.get(..n).unwrap_or(&[]));
                last_byte = Instant::now();
                if script.len() > MAX_SCRIPT_BYTES {
                    lock(&shared).broadcast(
                        TextMessage::ERROR,
                        &format!("Script larger than {MAX_SCRIPT_BYTES} bytes; ignored"),
                    );
                    return;
                }
            }
            Err(e)
                if matches!(
                    e.kind(),
                    ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted
                ) =>
            {
                if !script.is_empty() && last_byte.elapsed() >= SCRIPT_IDLE {
                    break;
                }
                if script.is_empty() && started.elapsed() > Duration::from_secs(10) {
                    return;
                }
            }
            Err(_) => break,
        }
    }
    if script.is_empty() {
        return;
    }
    let text = String::from_utf8_lossy(&script);
    let answer = match lock(&shared).load_script(&text) {
        Ok(()) => String::new(),
        Err(e) => format!("Program refused: {e}\n"),
    };
    let _ = stream.set_write_timeout(Some(Duration::from_secs(1)));
    let _ = stream.write_all(answer.as_bytes());
    let _ = stream.shutdown(Shutdown::Both);
}

pub fn serve_dashboard(listener: TcpListener, shared: Shared) {
    for stream in listener.incoming() {
        match stream {
            Ok(stream) => {
                let shared = shared.clone();
                let _ = thread::Builder::new()
                    .name("dashboard".into())
                    .spawn(move || dashboard_session(stream, shared));
            }
            Err(e) => eprintln!("glide-ur-sim: dashboard accept failed: {e}"),
        }
    }
}

/// The reply of the dashboard server to one command line, and whether to close.
pub fn dashboard_reply(command: &str, shared: &Shared) -> (String, bool) {
    let cmd = command.trim();
    match cmd.to_ascii_lowercase().as_str() {
        "robotmode" => ("Robotmode: RUNNING".into(), false),
        "safetystatus" => ("Safetystatus: NORMAL".into(), false),
        "safetymode" => ("Safetymode: NORMAL".into(), false),
        "unlock protective stop" => ("Protective stop releasing".into(), false),
        "programstate" => {
            let running = lock(shared).program_running();
            (
                if running {
                    "PLAYING glide.urp"
                } else {
                    "STOPPED <unnamed>"
                }
                .into(),
                false,
            )
        }
        "running" => (
            format!("Program running: {}", lock(shared).program_running()),
            false,
        ),
        "stop" => {
            lock(shared).stop_program();
            ("Stopped".into(), false)
        }
        "quit" => ("Disconnected".into(), true),
        _ => (format!("could not understand: '{cmd}'"), false),
    }
}

fn dashboard_session(stream: TcpStream, shared: Shared) {
    let Ok(mut out) = stream.try_clone() else {
        return;
    };
    if out
        .write_all(b"Connected: Universal Robots Dashboard Server\n")
        .is_err()
    {
        return;
    }
    let mut reader = BufReader::new(stream.take(1 << 20));
    let mut line = String::new();
    loop {
        line.clear();
        match reader.read_line(&mut line) {
            Ok(0) | Err(_) => break,
            Ok(_) => {}
        }
        let (reply, close) = dashboard_reply(&line, &shared);
        if out.write_all(format!("{reply}\n").as_bytes()).is_err() || close {
            break;
        }
    }
    let _ = out.shutdown(Shutdown::Both);
}
