//! `glide-report --run-dir DIR [--baseline DIR]`: writes DIR/journal.jsonl and DIR/summary.json
//! from the stages' journals (services/start.sh calls it at the end of every run).

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use glide_runtime::{Fatal, exit_on_error};

/// Run records: the merged journal and the run's summary.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// The run folder (services/start.sh --run-dir).
    #[arg(long)]
    run_dir: PathBuf,
    /// The run folder of a no-person run, for the avoidance path.
    #[arg(long)]
    baseline: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-report", glide_report::report(&args.run_dir, args.baseline.as_deref()).map(|_| ()).map_err(Fatal::bad_input))
}
