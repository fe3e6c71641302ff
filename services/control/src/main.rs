//! `glide-control`: the control stage. See the crate docs of `glide_control`.

use std::process::ExitCode;

use clap::Parser;
use glide_runtime::{CommonArgs, Fatal, exit_on_error};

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
    let mut journal = args.common.open_journal("control")?;
    let s = glide_control::run::run(&config, &mut journal)?;
    println!(
        "glide-control: summary commands={} freedrive={} cycles={} tcp_path_m={:.3}",
        s.commands, s.freedrive, s.cycles, s.tcp_path_m
    );
    Ok(())
}
