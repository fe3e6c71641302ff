//! The watchdog supervisor: it launches every stage of the pipeline as a child process, waits
//! on all their heartbeats in one WaitSet, forces FDCM (the override device-io obeys) the moment
//! a stage misses its deadline, dies or exits, restarts stages with exponential back-off while
//! the rest run on, and lifts the override only after every stage has been healthy for a hold
//! time. Device-io watches the watchdog in turn: a missing or stale override means FDCM.
//!
//! - [`policy`]: the decisions, plain logic driven by unit tests;
//! - [`launcher`]: the processes (start, adopt, reap, kill, pid files, logs);
//! - [`run`]: the loop wiring both to iceoryx2;
//! - [`status`]: the health view of a running pipeline (`start.sh --status`).

pub mod launcher;
pub mod policy;
pub mod run;
pub mod status;

/// The SCHED_FIFO priority of the simulated workcell's hardware simulators (the UR controller,
/// the wearable). Real hardware has its own processor: the controller steps at 500 Hz whatever
/// the PC does. Its simulators share the PC's cores with the camera and the detector, so they
/// run below device-io's and the watchdog's priority and above the normal scheduler, or a busy
/// detector would starve the simulated controller and the pipeline would see a late robot that
/// a real workcell never has. `start.sh --sim` reads it (`glide-watchdog sim-priority`), and so
/// does `glide-replay --robot sim`.
pub const SIMULATOR_REALTIME_PRIORITY: u8 = 22;
