//! `glide-launch`, what `services/start.sh` runs once the pipeline is built: the one way a
//! pipeline is started, by an operator, a test or a benchmark.
//!
//! - [`args`]: the command line and its checks (a refusal names the option; exit code 2);
//! - [`simulators`]: the simulated hardware of `--sim` (controller, wearable), started before
//!   the pipeline and stopped after it;
//! - [`run`]: the watchdog (restarted with the config's own back-off when it dies), the recorder,
//!   the stop on a signal or after `--duration`, and the run's records;
//! - [`child`]: the processes it starts, each dying with it.
//!
//! The watchdog supervises the stages; this supervises the watchdog. Neither shares memory
//! with the pipeline: everything here is processes, files and the journal.

pub mod args;
pub mod child;
pub mod run;
pub mod simulators;
