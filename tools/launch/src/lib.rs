//! `glide-launch`, what `services/start.sh` runs once the pipeline is built: the one way a
//! pipeline is started, by an operator, a test or a benchmark.
//!
//! - [`args`]: the command line and its checks (a refusal names the option; exit code 2);
//! - [`simulators`]: the simulated hardware of `--sim` (controller, wearable), started before
//!   the pipeline and stopped after it;
//! - [`run`]: the watchdog (restarted with the config's own back-off when it dies), the recorder,
//!   the stop on a signal or after `--duration`, and the run's records;
//! - [`console`]: what the user follows on the console: where the run is and how to watch it,
//!   then the pipeline's status in one line (redrawn in place on a terminal).
//!
//! Every process it starts is a `glide_runtime::process::Supervised` child: it dies with the
//! launcher and is stopped with a grace period.
//! The watchdog supervises the stages; this supervises the watchdog. Its decisions are made on
//! processes, files and the journal; the only shared memory it touches is the status line's
//! read-only subscribers ([`console::Sources`]), whose failure only the line shows.

pub mod args;
pub mod console;
pub mod run;
pub mod simulators;
