//! The stage runtime shared by every ArUcoGlide stage and tool: the workcell configuration
//! ([`config`]), the stage's node, heartbeat, signal handling and the ports with the QoS the
//! whole pipeline agrees on ([`stage`]), the way a binary reports a fatal error
//! ([`exit_on_error`]), and the way a tool shows the progress of a long command on stderr
//! ([`progress`]).
//!
//! A stage's logic never depends on this crate: it is plain Rust driven by its unit tests.
//! Only a stage's `main.rs` and its thin run loop wire that logic to these services.

pub mod alloc_count;
pub mod config;
pub mod fault;
pub mod journal;
pub mod progress;
pub mod stage;
pub mod wait;

pub use config::{ConfigError, WorkcellConfig};
pub use stage::{Flow, HealthCounters, Ipc, Stage, StageError};

use std::process::ExitCode;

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

impl From<ConfigError> for Fatal {
    fn from(e: ConfigError) -> Self {
        Fatal::bad_input(e)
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
            eprintln!("{program}: error: {}", fatal.message);
            ExitCode::from(fatal.code)
        }
    }
}

/// How a tool names the running pipeline it attaches to (`latency-probe`, `glide-record`), to
/// `#[command(flatten)]` into its arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct AttachArgs {
    /// The pipeline's instance name (default: the instance of --config).
    #[arg(long)]
    pub instance: Option<String>,
    /// The workcell file naming the instance.
    #[arg(long, default_value = "config/workcell.toml")]
    pub config: std::path::PathBuf,
}

impl AttachArgs {
    /// `--instance` when given, else the one the workcell file names.
    pub fn instance(&self) -> Result<String, Fatal> {
        match &self.instance {
            Some(i) => Ok(i.clone()),
            None => Ok(WorkcellConfig::load(&self.config).map_err(|e| Fatal::bad_input(format!("{e} (or name the pipeline with --instance)")))?.instance),
        }
    }
}

/// A tool's `--duration`, when given: a positive, finite number of seconds.
pub fn check_duration(duration_s: Option<f64>) -> Result<(), Fatal> {
    match duration_s {
        Some(d) if !(d.is_finite() && d > 0.0) => Err(Fatal::bad_input(format!("--duration {d}: expected a positive number of seconds"))),
        _ => Ok(()),
    }
}

/// The command-line arguments every stage and tool shares, to `#[command(flatten)]` into its
/// own.
#[derive(Debug, Clone, clap::Args)]
pub struct CommonArgs {
    /// The workcell configuration file.
    #[arg(long, default_value = "config/workcell.toml")]
    pub config: std::path::PathBuf,
    /// Run under another instance name than the config's (service names are rooted at it).
    #[arg(long)]
    pub instance: Option<String>,
    /// Append the stage's safety-relevant events to this JSON-lines journal.
    #[arg(long)]
    pub journal: Option<std::path::PathBuf>,
    /// Check the config this stage would run with (the file, every file it names, and what
    /// the stage loads before it starts), say so and exit: 0 when it would start, 2 when not.
    /// Nothing is opened in shared memory and no hardware is touched.
    #[arg(long)]
    pub check_config: bool,
}

impl CommonArgs {
    /// Loads the config and applies `--instance`, plus a scenario override when given.
    pub fn load(&self, scenario: Option<&str>) -> Result<WorkcellConfig, ConfigError> {
        let mut config = WorkcellConfig::load(&self.config)?;
        config.apply_overrides(self.instance.as_deref(), scenario)?;
        Ok(config)
    }

    /// For `--check-config`: every file `config` names, then `stage_check` (what the stage
    /// loads before it starts, e.g. the camera's scenario); prints what passed.
    pub fn check(&self, program: &str, config: &WorkcellConfig, stage_check: impl FnOnce(&WorkcellConfig) -> Result<(), Fatal>) -> Result<(), Fatal> {
        config.check_files()?;
        stage_check(config)?;
        println!("{program}: config {} checked: it would start", config.source_path.display());
        Ok(())
    }

    /// Opens `--journal` for `stage` of the pipeline `config` runs (a journal that records
    /// nothing without it).
    pub fn open_journal(&self, stage: &'static str, config: &WorkcellConfig) -> Result<journal::Journal, Fatal> {
        journal::Journal::open(self.journal.as_deref(), stage, &config.instance).map_err(Fatal::bad_input)
    }
}
