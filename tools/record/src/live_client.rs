//! A plain client of the live view (Foxglove's WebSocket protocol, subprotocol
//! `foxglove.sdk.v1`): what the tests connect with, and `glide-live-watch` (a check from the
//! command line that a live view is up, and the benchmark's client). It subscribes to the
//! channels a filter picks as they are advertised and reports what arrives.

use std::collections::HashMap;
use std::net::TcpStream;
use std::time::{Duration, Instant};

use tungstenite::client::IntoClientRequest;
use tungstenite::{Message, WebSocket};

/// The subprotocol the `foxglove` crate's server speaks.
pub const SUBPROTOCOL: &str = "foxglove.sdk.v1";

/// What went wrong talking to a live view.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// Nothing listens on the port (before the deadline).
    #[error("no live view on 127.0.0.1:{port}: {why}")]
    Connect { port: u16, why: String },
    /// The WebSocket handshake or a read or write failed.
    #[error("live view: {0}")]
    Socket(String),
}

/// What the server sent.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// `serverInfo`: its name and capabilities.
    ServerInfo {
        name: String,
        capabilities: Vec<String>,
    },
    /// Channels advertised (their topics).
    Advertised(Vec<String>),
    /// A message on a subscribed channel: its topic and size.
    Message { topic: String, bytes: usize },
    /// A status message: its level (0 info, 1 warning, 2 error) and text.
    Status { level: u64, message: String },
    /// The server closed the connection.
    Closed,
}

/// A connection to a live view.
pub struct LiveClient {
    socket: WebSocket<TcpStream>,
    want: Box<dyn Fn(&str) -> bool + Send>,
    subscriptions: HashMap<u32, String>,
}

fn socket_error(e: impl std::fmt::Display) -> ClientError {
    ClientError::Socket(e.to_string())
}

impl LiveClient {
    /// Connects to `127.0.0.1:port`, retrying until `deadline` (the view may be starting), and
    /// subscribes to every advertised channel whose topic `want` picks.
    pub fn connect(
        port: u16,
        deadline: Instant,
        want: impl Fn(&str) -> bool + Send + 'static,
    ) -> Result<Self, ClientError> {
        let stream = loop {
            match TcpStream::connect(("127.0.0.1", port)) {
                Ok(s) => break s,
                Err(_) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(100))
                }
                Err(e) => {
                    return Err(ClientError::Connect {
                        port,
                        why: e.to_string(),
                    });
                }
            }
        };
        stream
            .set_read_timeout(Some(Duration::from_millis(200)))
            .map_err(socket_error)?;
        let mut request = format!("ws://127.0.0.1:{port}/")
            .into_client_request()
            .map_err(socket_error)?;
        request.headers_mut().insert(
            "Sec-WebSocket-Protocol",
            tungstenite::http::HeaderValue::from_static(SUBPROTOCOL),
        );
        let (socket, _) = tungstenite::client(request, stream)
            .map_err(|e| ClientError::Socket(format!("handshake: {e}")))?;
        Ok(Self {
            socket,
            want: Box::new(want),
            subscriptions: HashMap::new(),
        })
    }

    /// The next event, or `None` when nothing came for 0.2 s.
    pub fn next_event(&mut self) -> Result<Option<Event>, ClientError> {
        let message = match self.socket.read() {
            Ok(m) => m,
            Err(tungstenite::Error::Io(e))
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(None);
            }
            Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => {
                return Ok(Some(Event::Closed));
            }
            Err(e) => return Err(socket_error(e)),
        };
        match message {
            Message::Text(text) => {
                let v: serde_json::Value = serde_json::from_str(&text).map_err(socket_error)?;
                let strings = |v: &serde_json::Value| {
                    v.as_array()
                        .into_iter()
                        .flatten()
                        .filter_map(|c| c.as_str().map(str::to_owned))
                        .collect()
                };
                Ok(Some(match v["op"].as_str() {
                    Some("serverInfo") => Event::ServerInfo {
                        name: v["name"].as_str().unwrap_or_default().to_owned(),
                        capabilities: strings(&v["capabilities"]),
                    },
                    Some("advertise") => {
                        let mut topics = Vec::new();
                        let mut subscribe = Vec::new();
                        for c in v["channels"].as_array().into_iter().flatten() {
                            let topic = c["topic"].as_str().unwrap_or_default().to_owned();
                            if (self.want)(&topic) {
                                let id = self.subscriptions.len() as u32 + 1;
                                subscribe
                                    .push(serde_json::json!({ "id": id, "channelId": c["id"] }));
                                self.subscriptions.insert(id, topic.clone());
                            }
                            topics.push(topic);
                        }
                        if !subscribe.is_empty() {
                            self.send(serde_json::json!({ "op": "subscribe", "subscriptions": subscribe }))?;
                        }
                        Event::Advertised(topics)
                    }
                    Some("status") => Event::Status {
                        level: v["level"].as_u64().unwrap_or(0),
                        message: v["message"].as_str().unwrap_or_default().to_owned(),
                    },
                    _ => return Ok(None),
                }))
            }
            // A message: opcode 1, subscription id (u32 LE), log time (u64 LE), payload.
            Message::Binary(bytes) if bytes.len() >= 13 && bytes[0] == 1 => {
                let id = u32::from_le_bytes([bytes[1], bytes[2], bytes[3], bytes[4]]);
                Ok(self.subscriptions.get(&id).map(|topic| Event::Message {
                    topic: topic.clone(),
                    bytes: bytes.len() - 13,
                }))
            }
            Message::Close(_) => Ok(Some(Event::Closed)),
            _ => Ok(None),
        }
    }

    /// Asks to publish on `topic`, as a client that wanted to command the pipeline would; a
    /// read-only server answers with an error status.
    pub fn try_to_publish(&mut self, topic: &str) -> Result<(), ClientError> {
        self.send(serde_json::json!({ "op": "advertise", "channels": [{ "id": 1, "topic": topic, "encoding": "json", "schemaName": "any" }] }))
    }

    fn send(&mut self, value: serde_json::Value) -> Result<(), ClientError> {
        self.socket
            .send(Message::text(value.to_string()))
            .map_err(socket_error)
    }
}
