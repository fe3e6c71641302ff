//! The wearable over its framed serial link (`glide_wearable_link`: COBS frames with a CRC,
//! `firmware/PROTOCOL.md`): Bluetooth SPP on the workcell (`/dev/rfcommN`), the simulator's
//! pseudo-terminal on the desk. A link that goes quiet is reported (`link_up = 0`) and the
//! port is opened again; what a down link means for the robot is device-io's policy
//! (`wearable.on_link_loss`).

use std::time::{Duration, Instant};

use glide_runtime::config::WearableConfig;
use glide_wearable_link::link::{FAULT_FIRMWARE_MISMATCH, LinkConfig, LinkError, WearableLink};
use ipc_types::{WearableCommand, WearableState};

use crate::driver::{DriverError, WearableDriver};

/// How often a lost port is opened again, seconds.
const REOPEN_PERIOD_S: f64 = 0.5;

/// The device behind its serial port.
pub struct SerialWearable {
    port: String,
    baud: u32,
    link_timeout: Duration,
    link_config: LinkConfig,
    link: Option<WearableLink>,
    /// I/O errors of the open link when it was last seen up.
    io_errors_when_up: u64,
    last_open_attempt: Instant,
    notices: Vec<String>,
    /// The last thing reported, so each change is reported once.
    reported_up: Option<bool>,
}

fn link_error(port: &str, e: impl std::fmt::Display) -> DriverError {
    DriverError::LinkLost { device: format!("wearable on {port}"), why: e.to_string() }
}

impl SerialWearable {
    /// Opens `port`; a port that does not exist or is busy is an error at start (the robot
    /// stays stopped: device-io does not start).
    pub fn open(port: &str, cfg: &WearableConfig) -> Result<Self, DriverError> {
        let link_timeout = Duration::from_secs_f64(cfg.link_timeout_s);
        let link_config = LinkConfig { link_timeout_s: cfg.link_timeout_s, expected_firmware_version: Some(cfg.firmware_version), ..LinkConfig::default() };
        let link = WearableLink::open_with(port, cfg.baud, link_config.clone()).map_err(|e| link_error(port, e))?;
        Ok(Self {
            port: port.to_owned(),
            baud: cfg.baud,
            link_timeout,
            link_config,
            link: Some(link),
            io_errors_when_up: 0,
            last_open_attempt: Instant::now(),
            notices: Vec::new(),
            reported_up: None,
        })
    }

    fn down_state() -> WearableState {
        WearableState { link_up: 0, ..WearableState::default() }
    }
}

impl WearableDriver for SerialWearable {
    fn cycle(&mut self, command: Option<&WearableCommand>, _dt_s: f64) -> Result<WearableState, DriverError> {
        let now = Instant::now();
        if self.link.is_none() && now.duration_since(self.last_open_attempt).as_secs_f64() >= REOPEN_PERIOD_S {
            self.last_open_attempt = now;
            match WearableLink::open_with(&self.port, self.baud, self.link_config.clone()) {
                Ok(link) => {
                    self.notices.push(format!("{} opened again", self.port));
                    self.io_errors_when_up = 0;
                    self.link = Some(link);
                }
                Err(e) => {
                    if self.reported_up != Some(false) {
                        self.notices.push(format!("cannot open {}: {e}", self.port));
                    }
                }
            }
        }
        let mut state = match self.link.as_mut() {
            None => Self::down_state(),
            Some(link) => match link.cycle(command, now) {
                Ok(state) => state,
                Err(LinkError::FirmwareMismatch { expected, found }) => {
                    // Another firmware may speak another protocol: its state is never trusted
                    // (the link counts as down, FDCM by the default policy), reported once.
                    self.notices.push(format!("wearable firmware {found:#x}, expected {expected:#x}: not used; flash the firmware in firmware/"));
                    link.state(now)
                }
                Err(e) => {
                    self.notices.push(format!("link on {} failed: {e}; opening it again", self.port));
                    self.link = None;
                    Self::down_state()
                }
            },
        };
        if state.faults & FAULT_FIRMWARE_MISMATCH != 0 {
            state.link_up = 0;
        }
        if let Some(link) = &self.link {
            let io_errors = link.counters().io_errors;
            if state.link_up != 0 {
                self.io_errors_when_up = io_errors;
            } else if io_errors > self.io_errors_when_up {
                // The port itself failed (the Bluetooth link or the simulator went away): open
                // it afresh rather than wait on a dead descriptor.
                self.notices.push(format!("{} failed: {}; opening it again", self.port, link.last_io_error().unwrap_or("I/O error")));
                self.link = None;
                self.last_open_attempt = now;
            }
        }
        let up = state.link_up != 0;
        if self.reported_up != Some(up) {
            self.notices.push(if up { format!("link up on {}, firmware {}", self.port, state.firmware_version) } else { format!("link down on {} (no state for {} s)", self.port, self.link_timeout.as_secs_f64()) });
            self.reported_up = Some(up);
        }
        Ok(state)
    }

    fn take_notices(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notices)
    }
}
