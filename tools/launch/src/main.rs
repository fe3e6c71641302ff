//! `glide-launch`: `services/start.sh` once it has built the pipeline. Parses the command line,
//! then shows the health view (`--status`) or runs a pipeline to its end ([`glide_launch::run`]).

use std::os::unix::process::CommandExt;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use glide_launch::args::{Args, Request};
use glide_launch::run::{Binaries, run};
use glide_runtime::{EXIT_BAD_INPUT, Fatal, exit_on_error};

fn main() -> ExitCode {
    match launch(Args::parse()) {
        Ok(code) => ExitCode::from(code),
        Err(e) => exit_on_error("start.sh", Err(e)),
    }
}

/// The exit code of the run (or of the health view, which replaces this process).
fn launch(args: Args) -> Result<u8, Fatal> {
    let root = match &args.root {
        Some(r) => r.clone(),
        None => std::env::current_dir()
            .map_err(|e| Fatal::runtime(format!("the current folder: {e}")))?,
    };
    let bin_dir = match &args.bin_dir {
        Some(d) => d.clone(),
        None => glide_runtime::process::own_folder()
            .ok_or_else(|| Fatal::runtime("cannot find this binary's folder; pass --bin-dir"))?,
    };
    let bin_dir = std::fs::canonicalize(&bin_dir)
        .map_err(|e| Fatal::runtime(format!("the binaries' folder {}: {e}", bin_dir.display())))?;
    let bins = Binaries { dir: bin_dir };
    let request = args.request(&root).map_err(|e| Fatal {
        message: format!("{e} (services/start.sh --help lists the options)"),
        code: EXIT_BAD_INPUT,
    })?;
    let launch = match request {
        Request::Status { config, instance } => {
            let mut status = std::process::Command::new(bins.get("glide-watchdog")?);
            status.arg("--config").arg(config);
            if let Some(i) = instance {
                status.args(["--instance", &i]);
            }
            let e = status.arg("status").exec();
            return Err(Fatal::runtime(format!(
                "cannot run glide-watchdog status: {e}"
            )));
        }
        Request::Run(launch) => launch,
    };
    // Ctrl-C, SIGTERM, and SIGHUP too (a lost terminal must stop the pipeline in order, not
    // orphan it): the watchdog then puts the arm in FDCM and stops every stage, device-io last.
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .map_err(|e| Fatal::runtime(format!("cannot handle signal {signal}: {e}")))?;
    }
    run(&launch, &root, &bins, stop)
}
