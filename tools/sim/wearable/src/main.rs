//! `glide-wearable-sim`: the simulated ArUcoGlide wearable on a pseudo-terminal. The PC side
//! opens `--link PATH` as it would `/dev/rfcomm0`. Exits cleanly on SIGTERM or SIGINT, removing
//! the symlink.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use glide_wearable_link::protocol::FIRMWARE_VERSION;
use glide_wearable_sim::{SimOptions, run};

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

fn parse_u32(s: &str) -> Result<u32, String> {
    let r = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u32::from_str_radix(h, 16),
        None => s.parse(),
    };
    r.map_err(|e| format!("{s}: {e}"))
}

/// The simulated ArUcoGlide wearable on a pseudo-terminal.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Symlink to create to the pty slave (the PC opens this path).
    #[arg(long)]
    link: PathBuf,
    /// Firmware version to report (decimal or 0x-hex).
    #[arg(long, default_value_t = FIRMWARE_VERSION, value_parser = parse_u32)]
    firmware_version: u32,
    /// Inject a burst of random bytes into the output every this many seconds.
    #[arg(long)]
    garbage_every_s: Option<f64>,
}

/// Bad arguments, refused before anything starts (exit code 2, as docs/running.md documents).
fn check_args(args: &Args) -> Result<(), String> {
    if let Some(every) = args.garbage_every_s
        && !(every.is_finite() && every > 0.0)
    {
        return Err(format!(
            "--garbage-every-s {every}: expected a number of seconds greater than 0"
        ));
    }
    let parent = args
        .link
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !parent.is_dir() {
        return Err(format!(
            "--link {}: the folder {} does not exist",
            args.link.display(),
            parent.display()
        ));
    }
    if std::fs::symlink_metadata(&args.link).is_ok_and(|m| !m.file_type().is_symlink()) {
        return Err(format!(
            "--link {}: exists and is not a symlink; not replacing it",
            args.link.display()
        ));
    }
    Ok(())
}

fn main() -> ExitCode {
    let args = Args::parse();
    if let Err(e) = check_args(&args) {
        eprintln!("glide-wearable-sim: {e}");
        return ExitCode::from(2);
    }
    let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGTERM, handler);
        libc::signal(libc::SIGINT, handler);
    }
    let opts = SimOptions {
        link: args.link,
        firmware_version: args.firmware_version,
        garbage_every_s: args.garbage_every_s,
    };
    match run(&opts, &STOP) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("glide-wearable-sim: {e:#}");
            ExitCode::FAILURE
        }
    }
}
