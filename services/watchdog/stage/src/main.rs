//! `glide-watchdog`: the watchdog supervisor, and its health view (`glide-watchdog status`).
//! Its decisions are the `glide_watchdog` crate's ([`glide_watchdog::policy`]); here are the
//! processes and the loop that wire them to iceoryx2:
//!
//! - [`launcher`]: the processes (start, adopt, reap, kill, pid files, logs);
//! - [`run`]: the loop wiring the policy and the launcher to iceoryx2;
//! - [`status`]: the health view of a running pipeline (`start.sh --status`).

mod launcher;
mod run;
mod status;

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};
use glide_config::CommonArgs;
use glide_runtime::{Fatal, exit_on_error};

/// The watchdog supervisor of the ArUcoGlide pipeline: launches every stage, forces FDCM on a
/// missed deadline, a dead or exited stage, and restarts stages with back-off.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Stage logs, journals and pid files go here (created if needed).
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Where bare stage binary names are looked up (default: this binary's folder).
    #[arg(long)]
    bin_dir: Option<PathBuf>,
    /// Scenario of the simulated camera (a name in the scenarios folder, or a file).
    #[arg(long)]
    scenario: Option<String>,
    /// Passed on to device-io: the controller simulator's ports file (`start.sh --sim`).
    #[arg(long)]
    ur_ports_file: Option<PathBuf>,
    /// Passed on to device-io: the wearable's serial port (the simulator's pty link).
    #[arg(long)]
    wearable_port: Option<String>,
    /// Stop the pipeline (as on SIGTERM) when the parent process dies, so a killed
    /// `start.sh` leaves no pipeline behind.
    #[arg(long)]
    exit_with_parent: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Print the health of a running pipeline: each stage's state, pid, restarts, heartbeat
    /// age and deadline misses.
    Status {
        /// How long to wait for the watchdog's status, seconds.
        #[arg(long, default_value_t = 2.0)]
        wait_s: f64,
    },
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-watchdog", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    if let Some(Command::Status { wait_s }) = args.command {
        if !(wait_s.is_finite() && wait_s > 0.0 && wait_s <= 600.0) {
            return Err(Fatal::bad_input(format!(
                "--wait-s {wait_s}: expected 0 to 600 seconds"
            )));
        }
        // The status needs only the instance name; a config is read when one is at hand.
        let instance = match &args.common.instance {
            Some(i) => i.clone(),
            None => args.common.load(None)?.instance,
        };
        return status::print(&instance, Duration::from_secs_f64(wait_s));
    }
    if args.exit_with_parent {
        exit_with_parent();
    }
    let mut config = args.common.load(args.scenario.as_deref())?;
    if let Some(port) = &args.wearable_port {
        // device-io opens this one (the simulator's link): the start checks it, not the file's.
        config.wearable.port = port.clone();
    }
    let bin_dir = match args.bin_dir {
        Some(d) => d,
        None => glide_runtime::process::own_folder()
            .ok_or_else(|| Fatal::runtime("cannot find this binary's folder; pass --bin-dir"))?,
    };
    if args.common.check_config {
        // The whole pipeline's check, as at every start: every file, every stage.
        let device_io_args: Vec<std::ffi::OsString> = args
            .wearable_port
            .iter()
            .flat_map(|p| ["--wearable-port".into(), p.into()])
            .collect();
        let run_dir = args.run_dir.unwrap_or_else(std::env::temp_dir);
        run::check_pipeline(
            &config,
            &bin_dir,
            &run_dir,
            args.scenario.as_deref(),
            &device_io_args,
        )?;
        glide_runtime::say!(
            "glide-watchdog: config {} checked: every stage would start",
            config.source_path.display()
        );
        return Ok(());
    }
    let run_dir = args.run_dir.ok_or_else(|| {
        Fatal::bad_input(
            "--run-dir is required: the folder for the stages' logs, journals and pid files",
        )
    })?;
    let mut journal = args.common.open_journal("watchdog", &config)?;
    let mut device_io_args = Vec::new();
    if let Some(f) = args.ur_ports_file {
        device_io_args.push("--ur-ports-file".into());
        device_io_args.push(f.into_os_string());
    }
    if let Some(p) = args.wearable_port {
        device_io_args.push("--wearable-port".into());
        device_io_args.push(p.into());
    }
    let options = run::Options {
        run_dir,
        bin_dir,
        scenario: args.scenario,
        device_io_args,
    };
    let s = run::run(&config, &options, &mut journal)?;
    use std::io::Write;
    let _ = writeln!(
        std::io::stdout(),
        "glide-watchdog: summary restarts={} killed_at_stop={}",
        s.restarts,
        s.killed_at_stop
    );
    Ok(())
}

/// Asks the kernel for SIGTERM when the parent dies (handled like any SIGTERM: FDCM, then an
/// orderly stop), and ignores SIGHUP: a lost terminal reaches start.sh, which stops the
/// pipeline in order, instead of killing the watchdog outright and orphaning the stages.
fn exit_with_parent() {
    // SAFETY: signal(SIGHUP, SIG_IGN), prctl(PR_SET_PDEATHSIG) and getppid() touch no memory
    // of ours.
    unsafe {
        libc::signal(libc::SIGHUP, libc::SIG_IGN);
        let parent = libc::getppid();
        libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
        // The parent may have died before the call: then no signal would come.
        if libc::getppid() != parent {
            libc::raise(libc::SIGTERM);
        }
    }
}
