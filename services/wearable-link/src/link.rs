//! The PC side of the wearable's serial link, called once per robot cycle: sends the newest
//! command (or a heartbeat), reads whatever the device sent without blocking, and reports the
//! device's state with `link_up` judged by how recently a STATE or HELLO arrived. Runs over a
//! serial port (`/dev/rfcommN`) or any non-blocking byte stream.

use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

use ipc_types::{WearableCommand, WearableState};

use crate::protocol::{self, Command, Decoder, Frame, Packet, ProtocolError};

/// `WearableState::faults` bit: the device's own link watchdog is tripped (it heard nothing
/// valid from us for 500 ms; both motors on). The low 16 bits are the device's `FAULT_*` bits.
pub const FAULT_DEVICE_WATCHDOG: u32 = 1 << 16;
/// `WearableState::faults` bit: the device's firmware version is not the expected one.
pub const FAULT_FIRMWARE_MISMATCH: u32 = 1 << 17;
/// `WearableState::faults` bit: the device's HELLO announced another protocol version.
pub const FAULT_PROTOCOL_MISMATCH: u32 = 1 << 18;

/// How the link behaves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// `link_up` stays 1 this long after the last STATE or HELLO, seconds.
    pub link_timeout_s: f64,
    /// With nothing new to send, a heartbeat (or the unchanged command again) goes out at
    /// least this often, seconds. Must be well under the device's 0.5 s watchdog.
    pub heartbeat_period_s: f64,
    /// Commands are sent at most this often; a newer one waits, seconds.
    pub min_command_period_s: f64,
    /// Longest time one `cycle` spends reading, seconds.
    pub read_budget_s: f64,
    /// The firmware version the device must report; `None` accepts any.
    pub expected_firmware_version: Option<u32>,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            link_timeout_s: 0.3,
            heartbeat_period_s: 0.1,
            min_command_period_s: 0.01,
            read_budget_s: 0.001,
            expected_firmware_version: Some(protocol::FIRMWARE_VERSION),
        }
    }
}

/// The link failed.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The port could not be opened (missing, busy, no permission...).
    #[error("cannot open wearable link {path}: {why}")]
    Open {
        /// The port's path.
        path: String,
        /// The operating system's reason.
        why: String,
        /// Its kind, when it was an I/O error.
        kind: Option<ErrorKind>,
    },
    /// The device runs another firmware version (reported once per change; afterwards the
    /// state carries [`FAULT_FIRMWARE_MISMATCH`]).
    #[error("wearable firmware version: expected {expected:#010x}, found {found:#010x}")]
    FirmwareMismatch {
        /// [`LinkConfig::expected_firmware_version`].
        expected: u32,
        /// What the device reported.
        found: u32,
    },
}

/// What the link has counted since it was opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkCounters {
    /// Valid frames received.
    pub frames_received: u64,
    /// Frames rejected, all reasons.
    pub frames_rejected: u64,
    /// Rejected frames by reason: oversize, cobs, short, crc, version, type, length.
    pub rejected_by_reason: [u64; 7],
    /// Bytes read.
    pub bytes_received: u64,
    /// COMMAND frames sent.
    pub commands_sent: u64,
    /// HEARTBEAT frames sent.
    pub heartbeats_sent: u64,
    /// Read or write errors other than "nothing to read now" (the frame in flight is dropped).
    pub io_errors: u64,
}

fn reason_index(e: &ProtocolError) -> usize {
    match e {
        ProtocolError::Oversize { .. } => 0,
        ProtocolError::Cobs { .. } => 1,
        ProtocolError::Short { .. } => 2,
        ProtocolError::Crc { .. } => 3,
        ProtocolError::Version { .. } => 4,
        ProtocolError::Type { .. } => 5,
        ProtocolError::Length { .. } => 6,
    }
}

/// The serial port read and written straight through its descriptor, non-blocking.
/// serialport's own `read` with a zero timeout reports "nothing yet" as a freshly allocated
/// `io::Error` on every call; this reports it as `WouldBlock` from the OS error, allocating
/// nothing, so the link's 500 Hz polling stays allocation-free.
struct RawTty {
    /// Kept for its settings, its exclusive lock and closing the descriptor on drop.
    port: serialport::TTYPort,
}

impl RawTty {
    fn new(port: serialport::TTYPort) -> std::io::Result<Self> {
        let fd = std::os::fd::AsRawFd::as_raw_fd(&port);
        // SAFETY: `fd` is the open descriptor `port` owns; F_GETFL/F_SETFL touch only its flags.
        let flags = unsafe { libc::fcntl(fd, libc::F_GETFL) };
        if flags < 0 || unsafe { libc::fcntl(fd, libc::F_SETFL, flags | libc::O_NONBLOCK) } < 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Self { port })
    }

    fn fd(&self) -> std::os::fd::RawFd {
        std::os::fd::AsRawFd::as_raw_fd(&self.port)
    }
}

impl Read for RawTty {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        // SAFETY: `buf` is valid for `buf.len()` bytes; the descriptor is open while `self` is.
        let n = unsafe { libc::read(self.fd(), buf.as_mut_ptr().cast(), buf.len()) };
        usize::try_from(n).map_err(|_| std::io::Error::last_os_error())
    }
}

impl Write for RawTty {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        // SAFETY: `buf` is valid for `buf.len()` bytes; the descriptor is open while `self` is.
        let n = unsafe { libc::write(self.fd(), buf.as_ptr().cast(), buf.len()) };
        usize::try_from(n).map_err(|_| std::io::Error::last_os_error())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

/// A byte stream the link can run over.
pub trait Port: Read + Write + Send {}
impl<T: Read + Write + Send + ?Sized> Port for T {}

/// Radians → centidegrees for the wire, saturating; `None` when not finite.
pub fn rad_to_centideg(rad: f64) -> Option<i16> {
    if !rad.is_finite() {
        return None;
    }
    let c = (rad.to_degrees() * 100.0).round();
    Some(c.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16)
}

/// Centidegrees → radians.
pub fn centideg_to_rad(centideg: i16) -> f64 {
    (f64::from(centideg) / 100.0).to_radians()
}

/// The wire command for `c`, `None` if it is malformed (a malformed command is no command).
pub fn to_wire_command(c: &WearableCommand) -> Option<Command> {
    Some(Command {
        servo_lower_centideg: rad_to_centideg(c.servo_angle_rad[0])?,
        servo_upper_centideg: rad_to_centideg(c.servo_angle_rad[1])?,
        motors: (u8::from(c.motor_on[0] != 0) * protocol::MOTOR_LEFT)
            | (u8::from(c.motor_on[1] != 0) * protocol::MOTOR_RIGHT),
        mode: c.mode,
    })
}

/// The wearable's link.
pub struct WearableLink {
    port: Box<dyn Port>,
    config: LinkConfig,
    decoder: Decoder,
    rx_buf: [u8; 256],
    tx_buf: Vec<u8>,
    /// Scratch for a frame's bytes before COBS.
    tx_raw: Vec<u8>,
    tx_seq: u8,
    tx_dirty: bool,
    last_tx: Option<Instant>,
    last_command_tx: Option<Instant>,
    last_sent: Option<Command>,
    pending: Option<Command>,
    last_rx: Option<Instant>,
    device_state: Option<protocol::State>,
    hello: Option<protocol::Hello>,
    firmware_version: Option<u32>,
    mismatch_reported: bool,
    pending_mismatch: Option<u32>,
    counters: LinkCounters,
    last_io_error: Option<String>,
}

impl WearableLink {
    /// Opens the serial port at `path` (e.g. `/dev/rfcomm0`) with the default configuration.
    pub fn open(path: &str, baud: u32) -> Result<Self, LinkError> {
        Self::open_with(path, baud, LinkConfig::default())
    }

    /// Opens the serial port at `path` with `config`. The port is opened exclusively, read
    /// without waiting, and whatever was buffered before is discarded.
    pub fn open_with(path: &str, baud: u32, config: LinkConfig) -> Result<Self, LinkError> {
        let open_error = |e: serialport::Error| LinkError::Open {
            path: path.to_owned(),
            kind: match e.kind {
                serialport::ErrorKind::Io(k) => Some(k),
                _ => None,
            },
            why: e.to_string(),
        };
        let port = serialport::new(path, baud)
            .timeout(Duration::ZERO)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .open_native()
            .map_err(open_error)?;
        // Stale bytes from before we opened are of no use; a failure here is not fatal.
        let _ = serialport::SerialPort::clear(&port, serialport::ClearBuffer::Input);
        let port = RawTty::new(port).map_err(|e| LinkError::Open {
            path: path.to_owned(),
            kind: Some(e.kind()),
            why: format!("set non-blocking: {e}"),
        })?;
        Ok(Self::from_port(Box::new(port), config))
    }

    /// A link over any byte stream. Reads must not block: the stream should be non-blocking
    /// (`WouldBlock`) or time out at once (`TimedOut`) when there is nothing to read.
    pub fn from_port(port: Box<dyn Port>, config: LinkConfig) -> Self {
        Self {
            port,
            config,
            decoder: Decoder::new(),
            rx_buf: [0; 256],
            tx_buf: Vec::with_capacity(2 * protocol::MAX_WIRE),
            tx_raw: Vec::with_capacity(protocol::MAX_FRAME),
            tx_seq: 0,
            tx_dirty: false,
            last_tx: None,
            last_command_tx: None,
            last_sent: None,
            pending: None,
            last_rx: None,
            device_state: None,
            hello: None,
            firmware_version: None,
            mismatch_reported: false,
            pending_mismatch: None,
            counters: LinkCounters::default(),
            last_io_error: None,
        }
    }

    /// One robot cycle: sends `command` (or a heartbeat when due), reads what arrived, and
    /// returns the device's latest state (stamp left to the caller). `Err` only for
    /// [`LinkError::FirmwareMismatch`], once; I/O trouble shows as `link_up = 0`.
    pub fn cycle(
        &mut self,
        command: Option<&WearableCommand>,
        now: Instant,
    ) -> Result<WearableState, LinkError> {
        if let Some(c) = command.and_then(to_wire_command) {
            self.pending = Some(c);
        }
        self.send_due(now);
        self.receive(now);
        let state = self.state(now);
        if let (Some(found), Some(expected)) = (
            self.pending_mismatch.take(),
            self.config.expected_firmware_version,
        ) {
            return Err(LinkError::FirmwareMismatch { expected, found });
        }
        Ok(state)
    }

    /// The state as of `now` without any I/O.
    pub fn state(&self, now: Instant) -> WearableState {
        let timeout = Duration::try_from_secs_f64(self.config.link_timeout_s.max(0.0))
            .unwrap_or(Duration::MAX);
        let link_up = self
            .last_rx
            .is_some_and(|t| now.saturating_duration_since(t) < timeout);
        let mut s = WearableState {
            link_up: u8::from(link_up),
            ..WearableState::default()
        };
        if let Some(d) = self.device_state {
            s.servo_angle_rad = [
                centideg_to_rad(d.servo_lower_centideg),
                centideg_to_rad(d.servo_upper_centideg),
            ];
            s.motor_on = [
                d.motors & protocol::MOTOR_LEFT,
                (d.motors & protocol::MOTOR_RIGHT) >> 1,
            ];
            s.faults = u32::from(d.faults);
            if d.link_watchdog_tripped != 0 {
                s.faults |= FAULT_DEVICE_WATCHDOG;
            }
        }
        if let Some(fw) = self.firmware_version {
            s.firmware_version = fw;
            if self
                .config
                .expected_firmware_version
                .is_some_and(|e| e != fw)
            {
                s.faults |= FAULT_FIRMWARE_MISMATCH;
            }
        }
        if self
            .hello
            .is_some_and(|h| h.protocol_version != protocol::PROTOCOL_VERSION)
        {
            s.faults |= FAULT_PROTOCOL_MISMATCH;
        }
        s
    }

    /// What the link has counted.
    pub fn counters(&self) -> LinkCounters {
        self.counters
    }

    /// Frames rejected so far (bad CRC, COBS, version, length, oversize...).
    pub fn frames_rejected(&self) -> u64 {
        self.counters.frames_rejected
    }

    /// The latest STATE as the device sent it.
    pub fn device_state(&self) -> Option<protocol::State> {
        self.device_state
    }

    /// The latest HELLO.
    pub fn hello(&self) -> Option<protocol::Hello> {
        self.hello
    }

    /// The latest read or write error other than "nothing to read now".
    pub fn last_io_error(&self) -> Option<&str> {
        self.last_io_error.as_deref()
    }

    /// The configuration.
    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    fn since(t: Option<Instant>, now: Instant) -> Option<f64> {
        t.map(|t| now.saturating_duration_since(t).as_secs_f64())
    }

    fn send_due(&mut self, now: Instant) {
        let since_tx = Self::since(self.last_tx, now);
        let keepalive_due = since_tx.is_none_or(|s| s >= self.config.heartbeat_period_s);
        if let Some(c) = self.pending {
            let changed = self.last_sent != Some(c);
            if changed || keepalive_due {
                let allowed = Self::since(self.last_command_tx, now)
                    .is_none_or(|s| s >= self.config.min_command_period_s);
                if allowed {
                    self.pending = None;
                    self.write_frame(Frame::Command(c), now);
                    self.last_sent = Some(c);
                    self.last_command_tx = Some(now);
                    self.counters.commands_sent += 1;
                }
                return;
            }
            // Unchanged and nothing due: nothing to send.
            self.pending = None;
        }
        if keepalive_due {
            self.write_frame(Frame::Heartbeat, now);
            self.counters.heartbeats_sent += 1;
        }
    }

    fn write_frame(&mut self, frame: Frame, now: Instant) {
        self.tx_buf.clear();
        if self.tx_dirty {
            // A frame was cut short earlier: a leading delimiter ends it at the device.
            self.tx_buf.push(0);
        }
        protocol::encode_with(
            &Packet {
                seq: self.tx_seq,
                frame,
            },
            &mut self.tx_raw,
            &mut self.tx_buf,
        );
        self.tx_seq = self.tx_seq.wrapping_add(1);
        self.last_tx = Some(now);
        match self.port.write_all(&self.tx_buf) {
            Ok(()) => self.tx_dirty = false,
            Err(e) => {
                self.tx_dirty = true;
                self.counters.io_errors += 1;
                self.last_io_error = Some(format!("write: {e}"));
            }
        }
    }

    fn receive(&mut self, now: Instant) {
        let started = Instant::now();
        let budget = Duration::try_from_secs_f64(self.config.read_budget_s.max(0.0))
            .unwrap_or(Duration::ZERO);
        loop {
            match self.port.read(&mut self.rx_buf) {
                Ok(0) => break,
                Ok(n) => {
                    let n = n.min(self.rx_buf.len());
                    self.counters.bytes_received += n as u64;
                    for i in 0..n {
                        let byte = self.rx_buf[i];
                        match self.decoder.push(byte) {
                            None => {}
                            Some(Ok(p)) => self.on_packet(p, now),
                            Some(Err(e)) => {
                                self.counters.frames_rejected += 1;
                                self.counters.rejected_by_reason[reason_index(&e)] += 1;
                            }
                        }
                    }
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    self.counters.io_errors += 1;
                    self.last_io_error = Some(format!("read: {e}"));
                    break;
                }
            }
            if started.elapsed() >= budget {
                break;
            }
        }
    }

    fn check_firmware(&mut self, found: u32) {
        self.firmware_version = Some(found);
        match self.config.expected_firmware_version {
            Some(expected) if expected != found => {
                if !self.mismatch_reported {
                    self.mismatch_reported = true;
                    self.pending_mismatch = Some(found);
                }
            }
            _ => self.mismatch_reported = false,
        }
    }

    fn on_packet(&mut self, p: Packet, now: Instant) {
        self.counters.frames_received += 1;
        match p.frame {
            Frame::State(s) => {
                self.last_rx = Some(now);
                self.device_state = Some(s);
                self.check_firmware(s.firmware_version);
            }
            // A HELLO says the device is there, not where its servos are: the link is up only
            // with a fresh STATE, so `link_up = 1` always comes with measured servo angles.
            Frame::Hello(h) => {
                self.hello = Some(h);
                self.check_firmware(h.firmware_version);
            }
            // PC → device frames echoed back are not the device speaking.
            Frame::Command(_) | Frame::Heartbeat => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io;
    use std::sync::{Arc, Mutex};

    /// A loopback: what the test puts in `rx` is read; what the link writes lands in `tx`.
    #[derive(Clone, Default)]
    struct Pipe {
        rx: Arc<Mutex<Vec<u8>>>,
        tx: Arc<Mutex<Vec<u8>>>,
        writes: Arc<Mutex<usize>>,
    }

    impl Read for Pipe {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            let mut rx = self.rx.lock().map_err(|_| io::Error::other("poisoned"))?;
            if rx.is_empty() {
                return Err(io::Error::new(ErrorKind::WouldBlock, "empty"));
            }
            let n = buf.len().min(rx.len());
            buf[..n].copy_from_slice(&rx[..n]);
            rx.drain(..n);
            Ok(n)
        }
    }

    impl Write for Pipe {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.tx
                .lock()
                .map_err(|_| io::Error::other("poisoned"))?
                .extend_from_slice(buf);
            *self
                .writes
                .lock()
                .map_err(|_| io::Error::other("poisoned"))? += 1;
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn sent(pipe: &Pipe) -> Vec<Packet> {
        let mut d = Decoder::new();
        let mut out = Vec::new();
        d.push_all(&pipe.tx.lock().expect("lock"), |r| out.extend(r.ok()));
        pipe.tx.lock().expect("lock").clear();
        out
    }

    fn device_says(pipe: &Pipe, frame: Frame) {
        pipe.rx
            .lock()
            .expect("lock")
            .extend(protocol::encode(&Packet { seq: 0, frame }));
    }

    fn state(fw: u32) -> Frame {
        Frame::State(protocol::State {
            servo_lower_centideg: 4500,
            servo_upper_centideg: 18000,
            motors: 2,
            link_watchdog_tripped: 0,
            faults: 0,
            firmware_version: fw,
        })
    }

    #[test]
    fn a_hello_alone_is_no_link_up_only_a_state_is() {
        let pipe = Pipe::default();
        let mut link = WearableLink::from_port(Box::new(pipe.clone()), LinkConfig::default());
        let t0 = Instant::now();
        device_says(
            &pipe,
            Frame::Hello(protocol::Hello {
                firmware_version: 0x0001_0000,
                protocol_version: protocol::PROTOCOL_VERSION,
            }),
        );
        let s = link.cycle(None, t0).expect("cycle");
        // Up with zero servo angles would pass the zeros off as a measurement.
        assert_eq!(s.link_up, 0, "{s:?}");
        device_says(&pipe, state(0x0001_0000));
        let s = link
            .cycle(None, t0 + Duration::from_millis(2))
            .expect("cycle");
        assert_eq!(s.link_up, 1, "{s:?}");
        assert!(
            (s.servo_angle_rad[0] - std::f64::consts::FRAC_PI_4).abs() < 1e-9,
            "{s:?}"
        );
    }

    #[test]
    fn commands_heartbeats_and_rate_limit() {
        let pipe = Pipe::default();
        let mut link = WearableLink::from_port(Box::new(pipe.clone()), LinkConfig::default());
        let t0 = Instant::now();
        let c = WearableCommand {
            servo_angle_rad: [std::f64::consts::FRAC_PI_2, 1.0],
            motor_on: [1, 1],
            mode: 2,
            ..WearableCommand::default()
        };
        link.cycle(Some(&c), t0).expect("cycle");
        let p = sent(&pipe);
        assert_eq!(p.len(), 1);
        assert_eq!(
            p[0].frame,
            Frame::Command(Command {
                servo_lower_centideg: 9000,
                servo_upper_centideg: 5730,
                motors: 3,
                mode: 2
            })
        );
        assert_eq!(*pipe.writes.lock().expect("lock"), 1, "one write per frame");
        // The same command again is not resent before the keep-alive period.
        link.cycle(Some(&c), t0 + Duration::from_millis(2))
            .expect("cycle");
        assert!(sent(&pipe).is_empty());
        // A new command within the rate limit waits, then goes out even with None.
        let c2 = WearableCommand {
            motor_on: [0, 0],
            ..c
        };
        link.cycle(Some(&c2), t0 + Duration::from_millis(4))
            .expect("cycle");
        assert!(sent(&pipe).is_empty());
        link.cycle(None, t0 + Duration::from_millis(12))
            .expect("cycle");
        let p = sent(&pipe);
        assert!(matches!(
            p.as_slice(),
            [Packet {
                frame: Frame::Command(Command { motors: 0, .. }),
                ..
            }]
        ));
        // Nothing new: a heartbeat every 100 ms.
        link.cycle(None, t0 + Duration::from_millis(100))
            .expect("cycle");
        assert!(sent(&pipe).is_empty());
        link.cycle(None, t0 + Duration::from_millis(113))
            .expect("cycle");
        assert_eq!(sent(&pipe).first().map(|p| p.frame), Some(Frame::Heartbeat));
        // A malformed command is not sent.
        let bad = WearableCommand {
            servo_angle_rad: [f64::NAN, 0.0],
            ..c
        };
        link.cycle(Some(&bad), t0 + Duration::from_millis(150))
            .expect("cycle");
        assert!(sent(&pipe).is_empty());
    }

    #[test]
    fn state_link_up_and_timeout() {
        let pipe = Pipe::default();
        let mut link = WearableLink::from_port(Box::new(pipe.clone()), LinkConfig::default());
        let t0 = Instant::now();
        assert_eq!(link.cycle(None, t0).expect("cycle").link_up, 0);
        device_says(&pipe, state(protocol::FIRMWARE_VERSION));
        let s = link.cycle(None, t0).expect("cycle");
        assert_eq!(s.link_up, 1);
        assert_eq!(s.motor_on, [0, 1]);
        assert!((s.servo_angle_rad[0] - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        assert!((s.servo_angle_rad[1] - std::f64::consts::PI).abs() < 1e-12);
        assert_eq!(s.firmware_version, protocol::FIRMWARE_VERSION);
        assert_eq!(
            link.cycle(None, t0 + Duration::from_millis(290))
                .expect("cycle")
                .link_up,
            1
        );
        assert_eq!(
            link.cycle(None, t0 + Duration::from_millis(300))
                .expect("cycle")
                .link_up,
            0
        );
        // Garbage is counted, the next frame still lands.
        pipe.rx
            .lock()
            .expect("lock")
            .extend([0x11, 0x22, 0x00, 0x06, 0x01, 0x00]);
        device_says(&pipe, state(protocol::FIRMWARE_VERSION));
        let s = link
            .cycle(None, t0 + Duration::from_millis(400))
            .expect("cycle");
        assert_eq!(s.link_up, 1);
        assert_eq!(link.frames_rejected(), 2);
        assert_eq!(
            link.counters().rejected_by_reason[1],
            2,
            "both malformed COBS"
        );
    }

    #[test]
    fn firmware_mismatch_reported_once_then_flagged() {
        let pipe = Pipe::default();
        let mut link = WearableLink::from_port(Box::new(pipe.clone()), LinkConfig::default());
        let t0 = Instant::now();
        device_says(
            &pipe,
            Frame::Hello(protocol::Hello {
                firmware_version: 0x0002_0000,
                protocol_version: 1,
            }),
        );
        match link.cycle(None, t0) {
            Err(LinkError::FirmwareMismatch { expected, found }) => {
                assert_eq!((expected, found), (protocol::FIRMWARE_VERSION, 0x0002_0000));
            }
            other => panic!("expected a mismatch, got {other:?}"),
        }
        device_says(&pipe, state(0x0002_0000));
        let s = link.cycle(None, t0).expect("reported once");
        assert_ne!(s.faults & FAULT_FIRMWARE_MISMATCH, 0);
        device_says(&pipe, state(protocol::FIRMWARE_VERSION));
        let s = link.cycle(None, t0).expect("matching");
        assert_eq!(s.faults & FAULT_FIRMWARE_MISMATCH, 0);
    }

    #[test]
    fn open_missing_port_names_path() {
        let Err(e) = WearableLink::open("/nonexistent/rfcomm-glide", 115_200) else {
            panic!("opened a missing port");
        };
        let text = e.to_string();
        assert!(text.contains("/nonexistent/rfcomm-glide"), "{text}");
        assert!(matches!(e, LinkError::Open { .. }));
    }
}
