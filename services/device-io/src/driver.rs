//! The interfaces device-io drives hardware through. The simulated UR10 and wearable here
//! implement them now; the RTDE client and the serial wearable link implement the same ones,
//! so only the driver changes between the desk and the workcell.

use ipc_types::{RobotState, WearableCommand, WearableState};

use crate::guard::RobotAction;

/// A driver failed.
#[derive(Debug, thiserror::Error)]
pub enum DriverError {
    /// The link to the device is down.
    #[error("link to {device} lost: {why}")]
    LinkLost {
        /// Which device.
        device: String,
        /// Why.
        why: String,
    },
    /// The link is down and the driver is getting it back by itself: no state this cycle
    /// (the driver's notices say why it went down and how the attempts go).
    #[error("link to {device} down, reconnecting")]
    Reconnecting {
        /// Which device.
        device: &'static str,
    },
}

/// The robot, one controller cycle at a time: first the measured state, then this cycle's
/// action, decided from commands as fresh as that state; and a new command as soon as it
/// comes, between cycles, so it makes the controller's next cycle.
pub trait RobotDriver {
    /// The controller's measured state of this cycle (stamp left to the caller); a self-paced
    /// driver waits for it.
    fn read_state(&mut self) -> Result<RobotState, DriverError>;

    /// Sends an action: this cycle's, or a newer one between cycles (acting on the newest
    /// measured state).
    fn command(&mut self, action: &RobotAction) -> Result<(), DriverError>;

    /// The controller's cycle, seconds (2 ms e-Series, 8 ms CB3).
    fn period_s(&self) -> f64;

    /// True when `cycle` itself waits for the controller's clock (a real RTDE link);
    /// otherwise the stage paces the loop.
    fn self_paced(&self) -> bool;

    /// A descriptor that turns readable when the controller's next state arrives (a
    /// self-paced driver's socket), so device-io can wait for it and for new commands at once.
    fn ready_fd(&self) -> Option<std::os::fd::RawFd> {
        None
    }

    /// What the controller said and what the driver decided since the last call, for the
    /// journal.
    fn take_notices(&mut self) -> Vec<String> {
        Vec::new()
    }

    /// The connected controller's software version (major, minor, bugfix, build), when known.
    fn controller_version(&self) -> Option<[u32; 4]> {
        None
    }

    /// How many states the controller delivered into the last `read_state`: more than one when
    /// the driver kept the newest of several that had queued up (device-io was late to read),
    /// so the controller's stream rate is judged by what it sent, not by how often device-io
    /// read. One for a driver that hands over every state.
    fn states_in_last_read(&self) -> u32 {
        1
    }
}

/// The wearable.
pub trait WearableDriver {
    /// Sends the newest command (`None`: nothing fresh to send) and advances `dt_s`; returns
    /// the device's state (stamp left to the caller; `link_up` 0 while the link is down).
    fn cycle(
        &mut self,
        command: Option<&WearableCommand>,
        dt_s: f64,
    ) -> Result<WearableState, DriverError>;

    /// What the driver noticed since the last call (link lost or back, wrong firmware), for
    /// the journal.
    fn take_notices(&mut self) -> Vec<String> {
        Vec::new()
    }
}
