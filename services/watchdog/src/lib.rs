//! The watchdog supervisor: it launches every stage of the pipeline as a child process, waits
//! on all their heartbeats in one WaitSet, forces FDCM (the override device-io obeys) the moment
//! a stage misses its deadline, dies or exits, restarts stages with exponential back-off while
//! the rest run on, and lifts the override only after every stage has been healthy for a hold
//! time. Device-io watches the watchdog in turn: a missing or stale override means FDCM.
//!
//! This crate is the watchdog's logic, with no processes and no IPC:
//!
//! - [`policy`]: the decisions, plain logic driven by unit tests;
//! - [`params`]: `[watchdog]`, owned and validated here (the workcell config checks what spans
//!   sections: the hold and restart times against the stages' deadlines, the override period
//!   against device-io's, the priorities).
//!
//! The binary, `glide-watchdog` (`services/watchdog/stage`), holds the launcher, the loop and
//! the health view.

pub mod params;
pub mod policy;

/// The SCHED_FIFO priority of the simulated workcell's hardware simulators (the UR controller,
/// the wearable). Real hardware has its own processor: the controller steps at 500 Hz whatever
/// the PC does. Its simulators share the PC's cores with the camera and the detector, so they
/// run below device-io's and the watchdog's priority and above the normal scheduler, or a busy
/// detector would starve the simulated controller and the pipeline would see a late robot that
/// a real workcell never has. `glide-launch` (`start.sh --sim`) gives it them, and so does
/// `glide-replay --robot sim`.
pub const SIMULATOR_REALTIME_PRIORITY: u8 = 22;
