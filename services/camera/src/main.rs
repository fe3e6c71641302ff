//! `glide-camera`: the camera stage. See the crate docs of `glide_camera`.

use std::process::ExitCode;

use clap::Parser;
use glide_runtime::{CommonArgs, Fatal, exit_on_error};

/// The camera stage of the ArUcoGlide pipeline.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Override the simulated workcell's scenario (a name or a file).
    #[arg(long)]
    scenario: Option<String>,
    /// Stop after this many frames.
    #[arg(long)]
    frames: Option<u64>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-camera", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(args.scenario.as_deref())?;
    let mut journal = args.common.open_journal("camera")?;
    journal.event("stage_started", &[]);
    let summary = glide_camera::run::run(&config, args.frames)?;
    let rate = if summary.elapsed_s > 0.0 { (summary.frames.saturating_sub(1)) as f64 / summary.elapsed_s } else { 0.0 };
    println!(
        "glide-camera: summary frames={} dropped={} rate_hz={rate:.1}",
        summary.frames, summary.dropped
    );
    journal.event("stage_stopped", &[("messages", summary.frames.into()), ("dropped", summary.dropped.into()), ("rate_hz", rate.into())]);
    Ok(())
}
