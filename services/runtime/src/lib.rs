//! The stage runtime shared by every ArUcoGlide stage and tool: the stage's node, heartbeat,
//! signal handling and the ports with the QoS the whole pipeline agrees on ([`stage`]), the
//! journal ([`journal`]), fault injection ([`fault`]), the allocation count ([`alloc_count`]),
//! the way a binary reports a fatal error ([`exit_on_error`]), the process operations the
//! supervisors share ([`process`]), and the way a tool shows the
//! progress of a long command on stderr ([`progress`]). The workcell file is `glide-config`'s.
//!
//! A stage's logic never depends on this crate: it is plain Rust driven by its unit tests.
//! Only a stage's `main.rs` and its thin run loop wire that logic to these services.

pub mod alloc_count;
pub mod fault;
pub mod journal;
pub mod process;
pub mod progress;
pub mod stage;
pub mod wait;

pub use stage::{Flow, HealthCounters, Ipc, Stage, StageError, StageTiming};

use std::process::ExitCode;

/// Prints a line on standard output, as `println!` does, except that a line that cannot be
/// written (the log's disk full, a closed terminal or pipe) is lost, never the process:
/// `println!` panics then, and a stage whose log shares the run folder's full disk would crash
/// and be restarted, with the arm in FDCM, over a log line. Every stage, the watchdog, the
/// launcher and the recorder print with this and [`say_err!`].
#[macro_export]
macro_rules! say {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

/// [`say!`] on standard error.
#[macro_export]
macro_rules! say_err {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Exit code for a configuration or input that cannot be used.
pub const EXIT_BAD_INPUT: u8 = 2;
/// Exit code for a failure at run time (shared memory, device, I/O).
pub const EXIT_RUNTIME: u8 = 1;

/// A fatal error of a binary, with the exit code it maps to.
#[derive(Debug)]
pub struct Fatal {
    /// The message, with its context chain already joined.
    pub message: String,
    /// [`EXIT_BAD_INPUT`] or [`EXIT_RUNTIME`].
    pub code: u8,
}

impl Fatal {
    /// Bad input: config, calibration, arguments, unreadable files.
    pub fn bad_input(message: impl std::fmt::Display) -> Self {
        Self {
            message: message.to_string(),
            code: EXIT_BAD_INPUT,
        }
    }

    /// A failure while running.
    pub fn runtime(message: impl std::fmt::Display) -> Self {
        Self {
            message: message.to_string(),
            code: EXIT_RUNTIME,
        }
    }
}

impl From<StageError> for Fatal {
    fn from(e: StageError) -> Self {
        Fatal::runtime(e)
    }
}

/// Turns a binary's result into its exit code, printing `<program>: error: <message>` on
/// failure: no panic, no backtrace, a code that says what kind of failure it was.
pub fn exit_on_error(program: &str, result: Result<(), Fatal>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(fatal) => {
            // A terminal that has gone must not turn the error into a panic.
            say_err!("{program}: error: {}", fatal.message);
            ExitCode::from(fatal.code)
        }
    }
}

/// A tool's `--duration`, when given: a positive, finite number of seconds.
pub fn check_duration(duration_s: Option<f64>) -> Result<(), Fatal> {
    match duration_s {
        Some(d) if !(d.is_finite() && d > 0.0) => Err(Fatal::bad_input(format!(
            "--duration {d}: expected a positive number of seconds"
        ))),
        _ => Ok(()),
    }
}
