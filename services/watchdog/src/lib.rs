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
