//! `glide-device-io`: the device-I/O stage. See the crate docs of `glide_device_io`.

use std::process::ExitCode;

use clap::Parser;
use glide_runtime::{CommonArgs, Fatal, exit_on_error};

/// The device-I/O stage of the ArUcoGlide pipeline (simulated UR10 and wearable).
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-device-io", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(None)?;
    let mut journal = args.common.open_journal("device-io")?;
    let s = glide_device_io::run::run(&config, &mut journal)?;
    println!("glide-device-io: summary cycles={} freedrive_cycles={}", s.cycles, s.freedrive_cycles);
    Ok(())
}
