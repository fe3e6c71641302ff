//! `glide-supervisor`: the safety supervisor stage. See the crate docs of `glide_supervisor`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use glide_runtime::journal::Journal;
use glide_runtime::{CommonArgs, Fatal, exit_on_error};

/// The safety supervisor of the ArUcoGlide pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Append safety-relevant events to this JSON-lines journal.
    #[arg(long)]
    journal: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-supervisor", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(None)?;
    let mut journal = Journal::open(args.journal.as_deref(), "supervisor").map_err(Fatal::bad_input)?;
    let s = glide_supervisor::run::run(&config, &mut journal)?;
    println!("glide-supervisor: summary verdicts={} fdcm_entries={}", s.verdicts, s.fdcm_entries);
    Ok(())
}
