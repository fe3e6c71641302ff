//! `glide-supervisor`: the safety supervisor stage. Its logic is the `glide_supervisor` crate;
//! [`run`] wires it to its services.

mod run;

use std::process::ExitCode;

use clap::Parser;
use glide_config::CommonArgs;
use glide_runtime::{Fatal, exit_on_error};

/// The safety supervisor of the ArUcoGlide pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-supervisor", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(None)?;
    if args.common.check_config {
        return args
            .common
            .check("glide-supervisor", &config, |c| run::machines(c).map(drop));
    }
    let mut journal = args.common.open_journal("supervisor", &config)?;
    let s = run::run(&config, &mut journal)?;
    glide_runtime::say!(
        "glide-supervisor: summary verdicts={} fdcm_entries={} lost_frames_bridged={}",
        s.verdicts,
        s.fdcm_entries,
        s.lost_frames_bridged
    );
    Ok(())
}
