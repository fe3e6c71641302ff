//! `glide-device-io`: the device-I/O stage. Its logic (the guard, the drivers) is the
//! `glide_device_io` crate; [`run`] wires it to its services.

mod run;

use std::process::ExitCode;

use clap::Parser;
use glide_config::CommonArgs;
use glide_runtime::{Fatal, exit_on_error};

/// The device-I/O stage of the ArUcoGlide pipeline: the UR10 (RTDE) and the wearable (serial).
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// The controller's ports from a file written by `glide-ur-sim --ports-file` (replaces
    /// robot.rtde.rtde_port and script_port).
    #[arg(long)]
    ur_ports_file: Option<std::path::PathBuf>,
    /// The wearable's serial port (replaces wearable.port), e.g. the simulator's pty link.
    #[arg(long)]
    wearable_port: Option<String>,
    /// No wearable here: another process publishes its state (glide-replay --robot sim). The
    /// wearable section is not used; the supervisor alone judges the wearable's state.
    #[arg(long, conflicts_with = "wearable_port")]
    no_wearable: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-device-io", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let mut config = args.common.load(None)?;
    if args.common.check_config {
        // The port it would open: the simulator's link when given.
        if let Some(port) = &args.wearable_port {
            config.wearable.port = port.clone();
        }
        let no_wearable = args.no_wearable;
        return args.common.check("glide-device-io", &config, |c| {
            if no_wearable {
                Ok(())
            } else {
                c.check_wearable_port().map_err(Fatal::from)
            }
        });
    }
    let mut journal = args.common.open_journal("device-io", &config)?;
    let endpoints = run::Endpoints {
        ur_ports_file: args.ur_ports_file,
        wearable_port: args.wearable_port,
        no_wearable: args.no_wearable,
    };
    let s = run::run(&config, &endpoints, &mut journal)?;
    glide_runtime::say!(
        "glide-device-io: summary cycles={} freedrive_cycles={} brief_stale_recoveries={}",
        s.cycles,
        s.freedrive_cycles,
        s.brief_stale_recoveries
    );
    Ok(())
}
