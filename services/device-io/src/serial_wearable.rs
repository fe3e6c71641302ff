//! The wearable over its framed serial link (`glide_wearable_link`: COBS frames with a CRC,
//! `firmware/PROTOCOL.md`): Bluetooth SPP on the workcell (`/dev/rfcommN`), the simulator's
//! pseudo-terminal on the desk, or — `wearable.driver = "in-process"` — any byte stream the stage
//! hands it (the wearable simulator's firmware twin), so even then the real link and protocol
//! run. A link that goes
//! quiet is reported (`link_up = 0`) and the port is opened again; what a down link means for
//! the robot is device-io's policy (`wearable.on_link_loss`).

use std::time::{Duration, Instant};

use crate::params::WearableConfig;
use glide_wearable_link::link::{
    FAULT_FIRMWARE_MISMATCH, LinkConfig, LinkError, Port, WearableLink,
};
use ipc_types::{WearableCommand, WearableState};

use crate::driver::{DriverError, WearableDriver};

/// How often a lost port is opened again, seconds.
const REOPEN_PERIOD_S: f64 = 0.5;

/// The device behind its serial port.
pub struct SerialWearable {
    port: String,
    /// Opens the link (again).
    opener: Box<dyn FnMut() -> Result<WearableLink, LinkError> + Send>,
    link_timeout: Duration,
    link: Option<WearableLink>,
    /// I/O errors of the open link when it was last seen up.
    io_errors_when_up: u64,
    last_open_attempt: Instant,
    notices: Vec<String>,
    /// The last thing reported, so each change is reported once.
    reported_up: Option<bool>,
}

fn link_error(port: &str, e: impl std::fmt::Display) -> DriverError {
    DriverError::LinkLost {
        device: format!("wearable on {port}"),
        why: e.to_string(),
    }
}

impl SerialWearable {
    /// Opens `port`; a port that does not exist or is busy is an error at start (the robot
    /// stays stopped: device-io does not start).
    pub fn open(port: &str, cfg: &WearableConfig) -> Result<Self, DriverError> {
        let (path, baud, link_config) = (port.to_owned(), cfg.baud, Self::link_config(cfg));
        Self::with_opener(
            port,
            cfg,
            Box::new(move || WearableLink::open_with(&path, baud, link_config)),
        )
    }

    /// A device inside device-io, behind the same link over the byte stream `open_port` makes
    /// (again after a loss; `wearable.driver = "in-process"`: the stage hands it the wearable
    /// simulator's firmware twin, `glide_wearable_sim::device::LoopbackPort`).
    pub fn in_process(
        cfg: &WearableConfig,
        mut open_port: impl FnMut() -> Box<dyn Port> + Send + 'static,
    ) -> Result<Self, DriverError> {
        let link_config = Self::link_config(cfg);
        let opener = Box::new(move || Ok(WearableLink::from_port(open_port(), link_config)));
        Self::with_opener("the in-process wearable", cfg, opener)
    }

    fn link_config(cfg: &WearableConfig) -> LinkConfig {
        LinkConfig {
            link_timeout_s: cfg.link_timeout_s,
            expected_firmware_version: Some(cfg.firmware_version),
            ..LinkConfig::default()
        }
    }

    fn with_opener(
        port: &str,
        cfg: &WearableConfig,
        mut opener: Box<dyn FnMut() -> Result<WearableLink, LinkError> + Send>,
    ) -> Result<Self, DriverError> {
        let link = opener().map_err(|e| link_error(port, e))?;
        Ok(Self {
            port: port.to_owned(),
            opener,
            link_timeout: Duration::from_secs_f64(cfg.link_timeout_s),
            link: Some(link),
            io_errors_when_up: 0,
            last_open_attempt: Instant::now(),
            notices: Vec::new(),
            reported_up: None,
        })
    }

    fn down_state() -> WearableState {
        WearableState {
            link_up: 0,
            ..WearableState::default()
        }
    }
}

impl WearableDriver for SerialWearable {
    fn cycle(
        &mut self,
        command: Option<&WearableCommand>,
        _dt_s: f64,
    ) -> Result<WearableState, DriverError> {
        let now = Instant::now();
        if self.link.is_none()
            && now.duration_since(self.last_open_attempt).as_secs_f64() >= REOPEN_PERIOD_S
        {
            self.last_open_attempt = now;
            match (self.opener)() {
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
                    self.notices.push(format!(
                        "link on {} failed: {e}; opening it again",
                        self.port
                    ));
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
                self.notices.push(format!(
                    "{} failed: {}; opening it again",
                    self.port,
                    link.last_io_error().unwrap_or("I/O error")
                ));
                self.link = None;
                self.last_open_attempt = now;
            }
        }
        let up = state.link_up != 0;
        if self.reported_up != Some(up) {
            self.notices.push(if up {
                format!(
                    "link up on {}, firmware {}",
                    self.port, state.firmware_version
                )
            } else {
                format!(
                    "link down on {} (no state for {} s)",
                    self.port,
                    self.link_timeout.as_secs_f64()
                )
            });
            self.reported_up = Some(up);
        }
        Ok(state)
    }

    fn take_notices(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notices)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    fn wearable_config() -> WearableConfig {
        crate::params::shipped_section("wearable")
    }

    #[test]
    fn the_in_process_wearable_speaks_the_real_protocol() {
        let cfg = wearable_config();
        let firmware_version = cfg.firmware_version;
        let mut w = SerialWearable::in_process(&cfg, move || {
            Box::new(glide_wearable_sim::device::LoopbackPort::new(
                firmware_version,
            ))
        })
        .expect("in-process wearable");
        let command = WearableCommand {
            servo_angle_rad: [1.0, 2.0],
            motor_on: [1, 0],
            ..WearableCommand::default()
        };
        let mut state = WearableState::default();
        // Commands go out framed, the device twin answers with STATE frames: within a second
        // (generous: the servos need 0.1 s per 60°) the link is up, the firmware is the one
        // the config expects, the motors are as commanded and the servos at their targets.
        let until = Instant::now() + Duration::from_secs(10);
        while Instant::now() < until {
            state = w.cycle(Some(&command), 0.002).expect("cycle");
            if state.link_up == 1
                && state.motor_on == [1, 0]
                && (state.servo_angle_rad[0] - 1.0).abs() < 0.01
                && (state.servo_angle_rad[1] - 2.0).abs() < 0.01
            {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        assert_eq!(
            (state.link_up, state.motor_on, state.firmware_version),
            (1, [1, 0], cfg.firmware_version),
            "{state:?}"
        );
        assert!(
            (state.servo_angle_rad[0] - 1.0).abs() < 0.01
                && (state.servo_angle_rad[1] - 2.0).abs() < 0.01,
            "{state:?}"
        );
        assert!(w.take_notices().iter().any(|n| n.contains("link up")));
    }
}
