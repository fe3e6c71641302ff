//! A blocking RTDE client: connect and negotiate protocol version 2, set up output and input
//! recipes, start/pause the stream, receive output data packages, send input data packages.
//! Text messages the controller sends at any time are queued for [`RtdeClient::take_messages`].

use std::collections::{HashMap, VecDeque};
use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::protocol::{
    self, ControllerVersion, Decoder, PROTOCOL_VERSION, ProtocolError, RecipeField, TextMessage,
    ToClient, ToServer, Value, VarType,
};

/// How long a request (version, setup, start, pause) waits for its reply.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// Data packages that arrive while waiting for a reply are kept, up to this many.
const MAX_PENDING_DATA: usize = 1024;
/// Text messages kept until taken.
const MAX_MESSAGES: usize = 256;

#[derive(Debug, thiserror::Error)]
pub enum RtdeError {
    #[error("cannot connect to the RTDE server at {addr}: {source}")]
    Connect {
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("RTDE I/O with {addr} failed ({doing}): {source}")]
    Io {
        addr: SocketAddr,
        doing: &'static str,
        source: std::io::Error,
    },
    #[error("timed out after {timeout:?}: expected {expected}, nothing came")]
    Timeout {
        expected: &'static str,
        timeout: Duration,
    },
    #[error(
        "the controller at {addr} refused RTDE protocol version {asked}; expected a controller that speaks it (one that speaks only version 1 runs older software: update it)"
    )]
    VersionRefused { addr: SocketAddr, asked: u16 },
    #[error("the controller has no variable {name:?} (NOT_FOUND); expected a known RTDE variable")]
    UnknownVariable { name: String },
    #[error("input {name:?} is IN_USE by another RTDE client; expected it to be free")]
    InputInUse { name: String },
    #[error("the controller refused the {what} request (recipe id 0); {hint}")]
    SetupRefused { what: &'static str, hint: String },
    #[error("the controller refused {what}; expected it to accept")]
    Refused { what: &'static str },
    #[error("RTDE protocol error: {0}")]
    Protocol(#[from] ProtocolError),
    #[error("the RTDE connection is closed; expected {expected}")]
    Closed { expected: &'static str },
    #[error("recipe mismatch: expected {expected}, found {found}")]
    RecipeMismatch { expected: String, found: String },
    #[error("unexpected packet: expected {expected}, found {found}")]
    Unexpected {
        expected: &'static str,
        found: String,
    },
}

/// An output recipe the controller accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputRecipe {
    pub id: u8,
    pub frequency_hz: f64,
    pub names: Arc<[String]>,
    pub types: Arc<[VarType]>,
}

/// An input recipe the controller accepted.
#[derive(Debug, Clone, PartialEq)]
pub struct InputRecipe {
    pub id: u8,
    pub names: Arc<[String]>,
    pub types: Arc<[VarType]>,
}

/// One output data package, values in recipe order.
#[derive(Debug, Clone, PartialEq)]
pub struct DataPackage {
    pub recipe_id: u8,
    pub names: Arc<[String]>,
    pub values: Vec<Value>,
}

impl DataPackage {
    /// A package of no recipe yet, to receive into.
    pub fn empty() -> Self {
        Self {
            recipe_id: 0,
            names: Arc::from(Vec::new()),
            values: Vec::new(),
        }
    }

    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }
    pub fn get(&self, name: &str) -> Option<&Value> {
        self.index_of(name).and_then(|i| self.values.get(i))
    }
    pub fn value(&self, index: usize) -> Option<&Value> {
        self.values.get(index)
    }
    pub fn get_f64(&self, name: &str) -> Option<f64> {
        match self.get(name)? {
            Value::Double(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_i32(&self, name: &str) -> Option<i32> {
        match self.get(name)? {
            Value::Int32(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_u32(&self, name: &str) -> Option<u32> {
        match self.get(name)? {
            Value::Uint32(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_u64(&self, name: &str) -> Option<u64> {
        match self.get(name)? {
            Value::Uint64(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_u8(&self, name: &str) -> Option<u8> {
        match self.get(name)? {
            Value::Uint8(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_bool(&self, name: &str) -> Option<bool> {
        match self.get(name)? {
            Value::Bool(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_vec3(&self, name: &str) -> Option<[f64; 3]> {
        match self.get(name)? {
            Value::Vector3d(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_vec6(&self, name: &str) -> Option<[f64; 6]> {
        match self.get(name)? {
            Value::Vector6d(v) => Some(*v),
            _ => None,
        }
    }
    pub fn get_vec6_i32(&self, name: &str) -> Option<[i32; 6]> {
        match self.get(name)? {
            Value::Vector6Int32(v) => Some(*v),
            _ => None,
        }
    }
}

/// What [`RtdeClient::next_packet`] found.
enum Next {
    /// A data package, decoded into the caller's package.
    Data,
    /// Any other packet.
    Packet(ToClient),
}

/// A connection to one controller's RTDE interface.
pub struct RtdeClient {
    addr: SocketAddr,
    stream: TcpStream,
    decoder: Decoder<ToClient>,
    version: ControllerVersion,
    outputs: HashMap<u8, OutputRecipe>,
    pending_data: VecDeque<DataPackage>,
    messages: Vec<TextMessage>,
    read_buf: Vec<u8>,
    write_buf: Vec<u8>,
}

impl RtdeClient {
    /// TCP connect within `timeout`, TCP_NODELAY, negotiate protocol version 2 (a controller
    /// that refuses → [`RtdeError::VersionRefused`]), read the controller version.
    pub fn connect(addr: SocketAddr, timeout: Duration) -> Result<Self, RtdeError> {
        let stream = TcpStream::connect_timeout(&addr, timeout)
            .map_err(|source| RtdeError::Connect { addr, source })?;
        stream
            .set_nodelay(true)
            .map_err(|source| RtdeError::Connect { addr, source })?;
        let mut client = RtdeClient {
            addr,
            stream,
            decoder: Decoder::new(),
            version: ControllerVersion {
                major: 0,
                minor: 0,
                bugfix: 0,
                build: 0,
            },
            outputs: HashMap::new(),
            pending_data: VecDeque::new(),
            messages: Vec::new(),
            read_buf: vec![0; 8192],
            write_buf: Vec::with_capacity(512),
        };
        client.write(
            ToServer::RequestProtocolVersion {
                version: PROTOCOL_VERSION,
            },
            "to request the protocol version",
        )?;
        match client.wait_reply(
            "a REQUEST_PROTOCOL_VERSION reply",
            protocol::packet_type::REQUEST_PROTOCOL_VERSION,
        )? {
            ToClient::ProtocolVersionReply { accepted: true } => {}
            ToClient::ProtocolVersionReply { accepted: false } => {
                return Err(RtdeError::VersionRefused {
                    addr,
                    asked: PROTOCOL_VERSION,
                });
            }
            other => return Err(unexpected("a REQUEST_PROTOCOL_VERSION reply", &other)),
        }
        client.write(
            ToServer::GetControllerVersion,
            "to ask the controller version",
        )?;
        match client.wait_reply(
            "a GET_CONTROLLER_VERSION reply",
            protocol::packet_type::GET_CONTROLLER_VERSION,
        )? {
            ToClient::ControllerVersion(v) => client.version = v,
            other => return Err(unexpected("a GET_CONTROLLER_VERSION reply", &other)),
        }
        Ok(client)
    }

    pub fn controller_version(&self) -> ControllerVersion {
        self.version
    }

    /// The socket, for a caller that waits on it together with other events: it turns
    /// readable when the next package arrives. Wait on it only after
    /// [`RtdeClient::receive_latest_into`], which leaves no whole package buffered.
    pub fn as_raw_fd(&self) -> std::os::fd::RawFd {
        std::os::fd::AsRawFd::as_raw_fd(&self.stream)
    }

    /// The controller's address.
    pub fn peer(&self) -> SocketAddr {
        self.addr
    }

    /// Output recipe at `frequency_hz`; any NOT_FOUND → [`RtdeError::UnknownVariable`].
    pub fn setup_outputs(
        &mut self,
        frequency_hz: f64,
        names: &[&str],
    ) -> Result<OutputRecipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        self.write(
            ToServer::SetupOutputs {
                frequency_hz,
                names: names.clone(),
            },
            "to set up outputs",
        )?;
        let (recipe_id, fields) = match self.wait_reply(
            "a SETUP_OUTPUTS reply",
            protocol::packet_type::SETUP_OUTPUTS,
        )? {
            ToClient::SetupOutputsReply { recipe_id, fields } => (recipe_id, fields),
            other => return Err(unexpected("a SETUP_OUTPUTS reply", &other)),
        };
        let types = check_fields(&names, &fields)?;
        if recipe_id == 0 {
            return Err(RtdeError::SetupRefused {
                what: "SETUP_OUTPUTS",
                hint: format!(
                    "expected a frequency within the controller's rate (asked {frequency_hz} Hz) and a paused stream"
                ),
            });
        }
        let recipe = OutputRecipe {
            id: recipe_id,
            frequency_hz,
            names: names.into(),
            types: types.into(),
        };
        self.outputs.insert(recipe_id, recipe.clone());
        Ok(recipe)
    }

    /// Input recipe; NOT_FOUND → [`RtdeError::UnknownVariable`], IN_USE →
    /// [`RtdeError::InputInUse`] (another client owns it).
    pub fn setup_inputs(&mut self, names: &[&str]) -> Result<InputRecipe, RtdeError> {
        let names: Vec<String> = names.iter().map(|s| s.to_string()).collect();
        self.write(
            ToServer::SetupInputs {
                names: names.clone(),
            },
            "to set up inputs",
        )?;
        let (recipe_id, fields) =
            match self.wait_reply("a SETUP_INPUTS reply", protocol::packet_type::SETUP_INPUTS)? {
                ToClient::SetupInputsReply { recipe_id, fields } => (recipe_id, fields),
                other => return Err(unexpected("a SETUP_INPUTS reply", &other)),
            };
        let types = check_fields(&names, &fields)?;
        if recipe_id == 0 {
            return Err(RtdeError::SetupRefused {
                what: "SETUP_INPUTS",
                hint: "expected a paused stream".to_string(),
            });
        }
        Ok(InputRecipe {
            id: recipe_id,
            names: names.into(),
            types: types.into(),
        })
    }

    pub fn start(&mut self) -> Result<(), RtdeError> {
        self.write(ToServer::Start, "to start the stream")?;
        match self.wait_reply("a START reply", protocol::packet_type::START)? {
            ToClient::StartReply { accepted: true } => Ok(()),
            ToClient::StartReply { accepted: false } => Err(RtdeError::Refused { what: "START" }),
            other => Err(unexpected("a START reply", &other)),
        }
    }

    pub fn pause(&mut self) -> Result<(), RtdeError> {
        self.write(ToServer::Pause, "to pause the stream")?;
        match self.wait_reply("a PAUSE reply", protocol::packet_type::PAUSE)? {
            ToClient::PauseReply { accepted: true } => Ok(()),
            ToClient::PauseReply { accepted: false } => Err(RtdeError::Refused { what: "PAUSE" }),
            other => Err(unexpected("a PAUSE reply", &other)),
        }
    }

    /// Next output data package within `timeout` ([`RtdeError::Timeout`] otherwise); text
    /// messages that arrive meanwhile are queued.
    pub fn receive(&mut self, timeout: Duration) -> Result<DataPackage, RtdeError> {
        let mut package = DataPackage::empty();
        self.receive_into(timeout, &mut package)?;
        Ok(package)
    }

    /// [`RtdeClient::receive`] into `package`, whose vector is reused: allocation-free once
    /// it has held a package of the recipe.
    pub fn receive_into(
        &mut self,
        timeout: Duration,
        package: &mut DataPackage,
    ) -> Result<(), RtdeError> {
        if let Some(p) = self.pending_data.pop_front() {
            *package = p;
            return Ok(());
        }
        let deadline = Instant::now() + timeout;
        match self.next_packet(deadline, "an output data package", timeout, package)? {
            Next::Data => Ok(()),
            Next::Packet(other) => Err(unexpected("an output data package", &other)),
        }
    }

    /// The latest of the data packages already received, into `package`, without waiting:
    /// drains what the socket holds and keeps the newest, or waits up to `timeout` if none is
    /// there. Allocation-free, as [`RtdeClient::receive_into`]. Returns how many packages it
    /// took in (the newest kept, the others dropped): the controller sent that many states, so
    /// a caller measuring the controller's rate counts them all.
    pub fn receive_latest_into(
        &mut self,
        timeout: Duration,
        package: &mut DataPackage,
    ) -> Result<u32, RtdeError> {
        self.receive_into(timeout, package)?;
        self.drain_into(package)
            .map(|drained| drained.saturating_add(1))
    }

    /// Replaces `package` by each newer package already there; how many it replaced.
    fn drain_into(&mut self, package: &mut DataPackage) -> Result<u32, RtdeError> {
        let mut drained = 0u32;
        loop {
            match self.receive_into(Duration::ZERO, package) {
                Ok(()) => drained = drained.saturating_add(1),
                Err(RtdeError::Timeout { .. }) => return Ok(drained),
                Err(e) => return Err(e),
            }
        }
    }

    pub fn take_messages(&mut self) -> Vec<TextMessage> {
        std::mem::take(&mut self.messages)
    }

    /// Sends one input data package; the values must match the recipe's types
    /// ([`RtdeError::RecipeMismatch`] otherwise).
    pub fn send(&mut self, recipe: &InputRecipe, values: &[Value]) -> Result<(), RtdeError> {
        if let Err(e) = protocol::check_values(&recipe.types, values) {
            let expected = recipe
                .types
                .iter()
                .map(|t| t.name())
                .collect::<Vec<_>>()
                .join(",");
            let found = values
                .iter()
                .map(|v| v.var_type().name())
                .collect::<Vec<_>>()
                .join(",");
            return Err(RtdeError::RecipeMismatch {
                expected: format!(
                    "values of types [{expected}] for input recipe {}",
                    recipe.id
                ),
                found: format!("[{found}] ({e})"),
            });
        }
        // Framed straight into the kept buffer: no packet built, nothing allocated.
        self.write_buf.clear();
        protocol::encode_data_package(recipe.id, values, &mut self.write_buf)?;
        self.flush_write_buf("to send an input data package")
    }

    /// Sends a text message to the controller's log.
    pub fn send_message(&mut self, message: TextMessage) -> Result<(), RtdeError> {
        self.write(ToServer::TextMessage(message), "to send a text message")
    }

    fn write(&mut self, packet: ToServer, doing: &'static str) -> Result<(), RtdeError> {
        self.write_buf.clear();
        protocol::encode(&packet.into(), &mut self.write_buf)?;
        self.flush_write_buf(doing)
    }

    fn flush_write_buf(&mut self, doing: &'static str) -> Result<(), RtdeError> {
        let addr = self.addr;
        self.stream
            .write_all(&self.write_buf)
            .map_err(|source| match source.kind() {
                ErrorKind::BrokenPipe
                | ErrorKind::ConnectionReset
                | ErrorKind::ConnectionAborted => RtdeError::Closed { expected: doing },
                _ => RtdeError::Io {
                    addr,
                    doing,
                    source,
                },
            })
    }

    /// Decodes a data package frame (recipe id, values) into `package` with the recipe of its
    /// id; allocation-free once `package` has held one.
    fn decode_data_into(
        outputs: &HashMap<u8, OutputRecipe>,
        frame: &[u8],
        package: &mut DataPackage,
    ) -> Result<(), RtdeError> {
        let Some((&recipe_id, payload)) = frame.split_first() else {
            return Err(ProtocolError::PayloadTooShort {
                packet: "DATA_PACKAGE (U)",
                expected: 1,
                found: 0,
            }
            .into());
        };
        let recipe = outputs
            .get(&recipe_id)
            .ok_or_else(|| RtdeError::RecipeMismatch {
                expected: format!(
                    "a data package for one of our output recipes {:?}",
                    outputs.keys().collect::<Vec<_>>()
                ),
                found: format!("recipe id {recipe_id}"),
            })?;
        protocol::decode_values_into(recipe_id, &recipe.types, payload, &mut package.values)?;
        package.recipe_id = recipe_id;
        if !Arc::ptr_eq(&package.names, &recipe.names) {
            package.names = Arc::clone(&recipe.names);
        }
        Ok(())
    }

    /// Waits for the reply of the given type; data packages that come first are kept for
    /// `receive`.
    fn wait_reply(&mut self, expected: &'static str, type_byte: u8) -> Result<ToClient, RtdeError> {
        let deadline = Instant::now() + REPLY_TIMEOUT;
        debug_assert_ne!(
            type_byte,
            protocol::packet_type::DATA_PACKAGE,
            "data packages come through receive"
        );
        loop {
            let mut data = DataPackage::empty();
            match self.next_packet(deadline, expected, REPLY_TIMEOUT, &mut data)? {
                Next::Data => {
                    if self.pending_data.len() >= MAX_PENDING_DATA {
                        self.pending_data.pop_front();
                    }
                    self.pending_data.push_back(data);
                }
                Next::Packet(other) => return Ok(other),
            }
        }
    }

    /// Next packet other than a text message (those are queued), by `deadline`. A data
    /// package is decoded into `data` without allocating; any other packet is returned.
    fn next_packet(
        &mut self,
        deadline: Instant,
        expected: &'static str,
        timeout: Duration,
        data: &mut DataPackage,
    ) -> Result<Next, RtdeError> {
        loop {
            while let Some((type_byte, frame)) = self.decoder.peek_frame()? {
                if type_byte == protocol::packet_type::DATA_PACKAGE {
                    let decoded = Self::decode_data_into(&self.outputs, frame, data);
                    self.decoder.consume_frame();
                    decoded?;
                    return Ok(Next::Data);
                }
                match self.decoder.next_packet()? {
                    Some(ToClient::TextMessage(m)) => {
                        if self.messages.len() >= MAX_MESSAGES {
                            self.messages.remove(0);
                        }
                        self.messages.push(m);
                    }
                    Some(other) => return Ok(Next::Packet(other)),
                    None => break,
                }
            }
            let now = Instant::now();
            let remaining = deadline.saturating_duration_since(now);
            let addr = self.addr;
            if remaining.is_zero() {
                // One non-blocking look, so a zero timeout still takes what has arrived.
                self.stream
                    .set_nonblocking(true)
                    .map_err(|source| RtdeError::Io {
                        addr,
                        doing: "polling",
                        source,
                    })?;
                let r = self.stream.read(&mut self.read_buf);
                self.stream
                    .set_nonblocking(false)
                    .map_err(|source| RtdeError::Io {
                        addr,
                        doing: "polling",
                        source,
                    })?;
                match r {
                    Ok(0) => return Err(RtdeError::Closed { expected }),
                    Ok(n) => {
                        self.decoder.push(self.read_buf.get(..n).unwrap_or(&[]));
                        continue;
                    }
                    Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                        return Err(RtdeError::Timeout { expected, timeout });
                    }
                    Err(e) if e.kind() == ErrorKind::Interrupted => continue,
                    Err(source) => return Err(io_or_closed(addr, expected, source)),
                }
            }
            self.stream
                .set_read_timeout(Some(remaining))
                .map_err(|source| RtdeError::Io {
                    addr,
                    doing: "setting a read timeout",
                    source,
                })?;
            match self.stream.read(&mut self.read_buf) {
                Ok(0) => return Err(RtdeError::Closed { expected }),
                Ok(n) => self.decoder.push(self.read_buf.get(..n).unwrap_or(&[])),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    if Instant::now() >= deadline {
                        return Err(RtdeError::Timeout { expected, timeout });
                    }
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(source) => return Err(io_or_closed(addr, expected, source)),
            }
        }
    }
}

fn io_or_closed(addr: SocketAddr, expected: &'static str, source: std::io::Error) -> RtdeError {
    match source.kind() {
        ErrorKind::ConnectionReset | ErrorKind::ConnectionAborted | ErrorKind::BrokenPipe => {
            RtdeError::Closed { expected }
        }
        _ => RtdeError::Io {
            addr,
            doing: "reading",
            source,
        },
    }
}

fn unexpected(expected: &'static str, found: &ToClient) -> RtdeError {
    let found = match found {
        ToClient::ProtocolVersionReply { .. } => "a REQUEST_PROTOCOL_VERSION reply".to_string(),
        ToClient::ControllerVersion(_) => "a GET_CONTROLLER_VERSION reply".to_string(),
        ToClient::TextMessage(_) => "a text message".to_string(),
        ToClient::SetupOutputsReply { .. } => "a SETUP_OUTPUTS reply".to_string(),
        ToClient::SetupInputsReply { .. } => "a SETUP_INPUTS reply".to_string(),
        ToClient::StartReply { .. } => "a START reply".to_string(),
        ToClient::PauseReply { .. } => "a PAUSE reply".to_string(),
        ToClient::DataPackage { recipe_id, .. } => format!("a data package for recipe {recipe_id}"),
    };
    RtdeError::Unexpected { expected, found }
}

/// Types of a setup reply, or the first name the controller could not give.
fn check_fields(names: &[String], fields: &[RecipeField]) -> Result<Vec<VarType>, RtdeError> {
    let names: Vec<&String> = names.iter().filter(|n| !n.trim().is_empty()).collect();
    if names.len() != fields.len() {
        return Err(RtdeError::RecipeMismatch {
            expected: format!("{} types, one for each name asked", names.len()),
            found: format!("{} types in the reply", fields.len()),
        });
    }
    let mut types = Vec::with_capacity(fields.len());
    for (name, field) in names.iter().zip(fields) {
        match field {
            RecipeField::Type(t) => types.push(*t),
            RecipeField::NotFound => {
                return Err(RtdeError::UnknownVariable {
                    name: name.to_string(),
                });
            }
            RecipeField::InUse => {
                return Err(RtdeError::InputInUse {
                    name: name.to_string(),
                });
            }
        }
    }
    Ok(types)
}
