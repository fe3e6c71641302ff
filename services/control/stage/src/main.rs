//! `glide-control`: the control stage. Its logic is the `glide_control` crate; [`run`] wires
//! it to its services.

mod run;

use std::process::ExitCode;

use clap::Parser;
use glide_config::CommonArgs;
use glide_runtime::{Fatal, exit_on_error};

/// The APF controller of the ArUcoGlide pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-control", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(None)?;
    if args.common.check_config {
        return args
            .common
            .check("glide-control", &config, |c| run::controller(c).map(drop));
    }
    let mut journal = args.common.open_journal("control", &config)?;
    let s = run::run(&config, &mut journal)?;
    glide_runtime::say!(
        "glide-control: summary commands={} freedrive={} cycles={} tcp_path_m={:.3}",
        s.commands,
        s.freedrive,
        s.cycles,
        s.tcp_path_m
    );
    Ok(())
}
