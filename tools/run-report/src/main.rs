//! `glide-report --run-dir DIR [--baseline DIR] [--plots [--recording FILE]]`: writes
//! DIR/journal.jsonl and DIR/summary.json from the stages' journals (services/start.sh calls it
//! at the end of every run), and with `--plots` the paper's figures into DIR/plots/ from the
//! run's recording (DIR/run.mcap of `start.sh --record`, or `--recording FILE`).
//! `glide-report --run-dir DIR --print-summary` prints the end of start.sh's summary.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use glide_runtime::{Fatal, exit_on_error};

/// Run records: the merged journal, the run's summary and its figures.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    /// The run folder (services/start.sh --run-dir).
    #[arg(long)]
    run_dir: PathBuf,
    /// The run folder of a no-person run, for the avoidance path (and, with --plots, its TCP
    /// path beside this run's when it has a run.mcap).
    #[arg(long)]
    baseline: Option<PathBuf>,
    /// Draw the figures into RUN_DIR/plots/ from the run's recording.
    #[arg(long)]
    plots: bool,
    /// The recording to draw from (default: RUN_DIR/run.mcap).
    #[arg(long, requires = "plots")]
    recording: Option<PathBuf>,
    /// Print what the run's journals say of the camera, the detector and the restarts, and
    /// nothing else (the end of services/start.sh's summary); writes nothing.
    #[arg(long, conflicts_with_all = ["plots", "baseline"])]
    print_summary: bool,
}

fn main() -> ExitCode {
    exit_on_error("glide-report", run(Args::parse()))
}

fn run(args: Args) -> Result<(), Fatal> {
    if args.print_summary {
        let journals = glide_report::read_journals(&args.run_dir).map_err(Fatal::bad_input)?;
        for line in glide_report::RunCounts::of(&journals.entries).console_lines() {
            println!("{line}");
        }
        return Ok(());
    }
    // A folder of a recording alone (e.g. copied off a workcell) has no journals to merge.
    let has_journals = std::fs::read_dir(&args.run_dir).is_ok_and(|d| {
        d.filter_map(Result::ok)
            .any(|e| e.file_name().to_string_lossy().ends_with(".journal.jsonl"))
    });
    if has_journals || !args.plots {
        let (_, warnings) = glide_report::report(&args.run_dir, args.baseline.as_deref())
            .map_err(Fatal::bad_input)?;
        // The run is reported from the lines that are entries; the others are named.
        for w in warnings {
            eprintln!("glide-report: warning: {w}");
        }
    }
    if args.plots {
        let recording = args
            .recording
            .clone()
            .unwrap_or_else(|| args.run_dir.join("run.mcap"));
        if !glide_record::parts::recording_exists(&recording) {
            return Err(Fatal::bad_input(format!(
                "{}: no recording to draw from (record the run with services/start.sh --record, or name one with --recording)",
                recording.display()
            )));
        }
        let baseline = args.baseline.as_ref().map(|b| b.join("run.mcap")).filter(|b| {
            let there = glide_record::parts::recording_exists(b);
            if !there {
                eprintln!("glide-report: {}: no recording of the baseline; the path figure shows this run alone", b.display());
            }
            there
        });
        let files = glide_report::plot_recording(
            &recording,
            baseline.as_deref(),
            &args.run_dir.join("plots"),
        )
        .map_err(Fatal::bad_input)?;
        for f in files {
            println!("glide-report: wrote {}", f.display());
        }
    }
    Ok(())
}
