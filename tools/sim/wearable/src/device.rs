//! The Rust twin of `firmware/src/glide_device.c`: the wearable's behaviour, step by step in
//! integer milliseconds and centidegrees exactly as the firmware does it (SG90 speed and range,
//! motors, 500 ms link watchdog, HELLO at boot and every second, STATE every 20 ms). Checked
//! against the shared scenario `firmware/vectors/behaviour.txt`
//! (`tools/sim/wearable/tests/behaviour.rs`). `glide-wearable-sim` runs it on a pty;
//! device-io's stage hands its wearable driver one behind an in-memory stream ([`LoopbackPort`],
//! `wearable.driver = "in-process"`), so the real link and protocol run there too.

use glide_wearable_link::protocol::{self, Decoder, Frame, LINK_WATCHDOG_MS, Packet};

/// Servo range, centidegrees.
pub const SERVO_RANGE_CENTIDEG: (i16, i16) = (0, 18000);
/// Where the servos start, centidegrees.
pub const SERVO_CENTRE_CENTIDEG: i16 = 9000;
/// SG90 rated speed, 60° per 0.1 s, in centidegrees per millisecond.
pub const SERVO_CENTIDEG_PER_MS: i32 = 60;
/// STATE period, milliseconds.
pub const STATE_PERIOD_MS: u32 = 20;
/// HELLO period, milliseconds.
pub const HELLO_PERIOD_MS: u32 = 1000;
/// Longest step applied at once, milliseconds.
pub const MAX_STEP_MS: u32 = 1000;

/// The device.
#[derive(Debug, Clone)]
pub struct Device {
    decoder: Decoder,
    firmware_version: u32,
    servo_centideg: [i16; 2],
    target_centideg: [i16; 2],
    motors: u8,
    watchdog_tripped: bool,
    faults: u16,
    booted: bool,
    tx_seq: u8,
    last_step_ms: u32,
    last_rx_ms: u32,
    last_state_ms: u32,
    last_hello_ms: u32,
    frames_rejected: u32,
    states_sent: u32,
    hellos_sent: u32,
    /// Scratch for a frame's bytes before COBS (kept: sending allocates nothing).
    tx_raw: Vec<u8>,
}

impl Device {
    /// Boots at `now_ms`: servos centred, motors off, watchdog armed from now.
    pub fn new(firmware_version: u32, now_ms: u32) -> Self {
        Self {
            decoder: Decoder::new(),
            firmware_version,
            servo_centideg: [SERVO_CENTRE_CENTIDEG; 2],
            target_centideg: [SERVO_CENTRE_CENTIDEG; 2],
            motors: 0,
            watchdog_tripped: false,
            faults: 0,
            booted: false,
            tx_seq: 0,
            last_step_ms: now_ms,
            last_rx_ms: now_ms,
            last_state_ms: now_ms,
            last_hello_ms: now_ms,
            frames_rejected: 0,
            states_sent: 0,
            hellos_sent: 0,
            tx_raw: Vec::with_capacity(protocol::MAX_FRAME),
        }
    }

    /// Bytes arrived on the link at `now_ms`.
    pub fn on_bytes(&mut self, bytes: &[u8], now_ms: u32) {
        for &b in bytes {
            match self.decoder.push(b) {
                None => {}
                Some(Ok(p)) => self.on_packet(&p, now_ms),
                Some(Err(_)) => {
                    self.frames_rejected = self.frames_rejected.wrapping_add(1);
                    self.faults |= protocol::FAULT_RX_REJECTED;
                }
            }
        }
    }

    /// A decoded frame arrived at `now_ms`; COMMAND and HEARTBEAT act, others are ignored.
    pub fn on_packet(&mut self, p: &Packet, now_ms: u32) {
        match p.frame {
            Frame::Command(c) => {
                self.faults &= !protocol::FAULT_TARGET_CLAMPED;
                self.target_centideg = [
                    self.clamp(c.servo_lower_centideg),
                    self.clamp(c.servo_upper_centideg),
                ];
                self.motors = c.motors & (protocol::MOTOR_LEFT | protocol::MOTOR_RIGHT);
                self.watchdog_tripped = false;
                self.last_rx_ms = now_ms;
            }
            // Keeps the watchdog quiet; only a COMMAND clears a tripped one.
            Frame::Heartbeat => self.last_rx_ms = now_ms,
            Frame::State(_) | Frame::Hello(_) => {}
        }
    }

    fn clamp(&mut self, v: i16) -> i16 {
        let c = v.clamp(SERVO_RANGE_CENTIDEG.0, SERVO_RANGE_CENTIDEG.1);
        if c != v {
            self.faults |= protocol::FAULT_TARGET_CLAMPED;
        }
        c
    }

    /// Advances to `now_ms` and appends the frames due (HELLO, STATE) to `out` as wire bytes.
    pub fn step(&mut self, now_ms: u32, out: &mut Vec<u8>) {
        let dt = now_ms.wrapping_sub(self.last_step_ms).min(MAX_STEP_MS);
        self.last_step_ms = now_ms;
        if !self.watchdog_tripped && now_ms.wrapping_sub(self.last_rx_ms) > LINK_WATCHDOG_MS {
            self.watchdog_tripped = true;
            self.motors = protocol::MOTOR_LEFT | protocol::MOTOR_RIGHT;
            self.target_centideg = self.servo_centideg;
        }
        let max_step = dt as i32 * SERVO_CENTIDEG_PER_MS;
        for i in 0..2 {
            let at = i32::from(self.servo_centideg[i]);
            let d = (i32::from(self.target_centideg[i]) - at).clamp(-max_step, max_step);
            // Between two i16 values, so it fits.
            self.servo_centideg[i] = i16::try_from(at + d).unwrap_or(self.target_centideg[i]);
        }
        if !self.booted || now_ms.wrapping_sub(self.last_hello_ms) >= HELLO_PERIOD_MS {
            let hello = protocol::Hello {
                firmware_version: self.firmware_version,
                protocol_version: protocol::PROTOCOL_VERSION,
            };
            self.send(Frame::Hello(hello), out);
            self.last_hello_ms = now_ms;
            self.hellos_sent = self.hellos_sent.wrapping_add(1);
        }
        if !self.booted || now_ms.wrapping_sub(self.last_state_ms) >= STATE_PERIOD_MS {
            self.send(Frame::State(self.state()), out);
            self.faults &= !protocol::FAULT_RX_REJECTED;
            self.last_state_ms = now_ms;
            self.states_sent = self.states_sent.wrapping_add(1);
        }
        self.booted = true;
    }

    fn send(&mut self, frame: Frame, out: &mut Vec<u8>) {
        protocol::encode_with(
            &Packet {
                seq: self.tx_seq,
                frame,
            },
            &mut self.tx_raw,
            out,
        );
        self.tx_seq = self.tx_seq.wrapping_add(1);
    }

    /// What the next STATE would carry.
    pub fn state(&self) -> protocol::State {
        protocol::State {
            servo_lower_centideg: self.servo_centideg[0],
            servo_upper_centideg: self.servo_centideg[1],
            motors: self.motors,
            link_watchdog_tripped: u8::from(self.watchdog_tripped),
            faults: self.faults,
            firmware_version: self.firmware_version,
        }
    }

    /// Servo positions (lower, upper), centidegrees.
    pub fn servo_centideg(&self) -> [i16; 2] {
        self.servo_centideg
    }

    /// Motor bits as driven.
    pub fn motors(&self) -> u8 {
        self.motors
    }

    /// True while the link watchdog is tripped.
    pub fn watchdog_tripped(&self) -> bool {
        self.watchdog_tripped
    }

    /// Fault bits the next STATE carries.
    pub fn faults(&self) -> u16 {
        self.faults
    }

    /// Frames rejected since boot.
    pub fn frames_rejected(&self) -> u32 {
        self.frames_rejected
    }

    /// STATE and HELLO frames sent since boot.
    pub fn frames_sent(&self) -> (u32, u32) {
        (self.states_sent, self.hellos_sent)
    }
}

/// The device at the far end of an in-memory byte stream, as a [`glide_wearable_link::Port`] for
/// [`glide_wearable_link::WearableLink::from_port`]: what the link writes reaches [`Device::on_bytes`], and
/// each read first steps the device to now (real time since the port was made) and returns the
/// frames it sent. No serial port, same protocol and behaviour.
pub struct LoopbackPort {
    device: Device,
    start: std::time::Instant,
    /// Wire bytes from the device not yet read, from `read_at` on.
    from_device: Vec<u8>,
    read_at: usize,
}

impl LoopbackPort {
    /// A device with `firmware_version`, booting now.
    pub fn new(firmware_version: u32) -> Self {
        Self {
            device: Device::new(firmware_version, 0),
            start: std::time::Instant::now(),
            from_device: Vec::with_capacity(4 * protocol::MAX_WIRE),
            read_at: 0,
        }
    }

    fn now_ms(&self) -> u32 {
        // Wraps after 49 days, as the firmware's millisecond clock does.
        self.start.elapsed().as_millis() as u32
    }

    /// The device, for tests.
    pub fn device(&self) -> &Device {
        &self.device
    }
}

impl std::io::Write for LoopbackPort {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let now = self.now_ms();
        self.device.on_bytes(buf, now);
        Ok(buf.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl std::io::Read for LoopbackPort {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        if self.read_at >= self.from_device.len() {
            self.from_device.clear();
            self.read_at = 0;
            let now = self.now_ms();
            self.device.step(now, &mut self.from_device);
        }
        let pending = self.from_device.get(self.read_at..).unwrap_or(&[]);
        let n = pending.len().min(buf.len());
        buf[..n].copy_from_slice(&pending[..n]);
        self.read_at += n;
        Ok(n)
    }
}
