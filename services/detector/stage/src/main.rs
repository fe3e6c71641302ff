//! `glide-detector`: the detector stage (`run`, the default) and offline tracking (`track`).
//! Its logic is the `glide_detector` crate; [`run`] wires it to its services.

mod run;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use glide_config::CommonArgs;
use glide_detector::CornerRefinement;
use glide_detector::track::{self, TrackError, TrackOptions};
use glide_runtime::journal::{Event, StageSummary, StartDetails};
use glide_runtime::{Fatal, exit_on_error};
use glide_vision::markers::ArucoDictionary;

/// The detector stage of the ArUcoGlide pipeline, and offline marker tracking.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    common: CommonArgs,
    /// Stop after this many frames (the stage).
    #[arg(long)]
    frames: Option<u64>,
}

#[derive(Subcommand)]
enum Command {
    /// Run the detector stage (the default).
    Run,
    /// Track every marker of a dictionary in a video file or image folder into JSON lines.
    Track {
        /// A video file, or a folder of images (taken in name order).
        #[arg(long)]
        input: PathBuf,
        /// Camera calibration: OpenCV calibration YAML or ROS camera_info YAML.
        #[arg(long)]
        calibration: PathBuf,
        /// ArUco dictionary, e.g. DICT_4X4_50.
        #[arg(long, value_parser = track::parse_dictionary)]
        dictionary: ArucoDictionary,
        /// Marker side length, metres.
        #[arg(long)]
        marker_length: f64,
        /// Output file, one JSON object per input frame.
        #[arg(long)]
        output: PathBuf,
        /// Corner refinement: edge-lines, subpix or none.
        #[arg(long, default_value = "edge-lines", value_parser = CornerRefinement::from_name)]
        corner_refinement: CornerRefinement,
    },
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-detector", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    match args.command {
        None | Some(Command::Run) => {
            let config = args.common.load(None)?;
            if args.common.check_config {
                return args
                    .common
                    .check("glide-detector", &config, |c| run::observer(c).map(drop));
            }
            let mut journal = args.common.open_journal("detector", &config)?;
            journal.event(&Event::StageStarted(StartDetails::Plain {}));
            let s = run::run(&config, args.frames)?;
            glide_runtime::say!(
                "glide-detector: summary frames={} visible={} dropped={} rejected={} searched_whole={} searched_region={} whole_after_region={} region_errors={}",
                s.frames,
                s.visible,
                s.dropped,
                s.rejected,
                s.search.whole,
                s.search.region,
                s.search.whole_after_region,
                s.search.region_errors
            );
            journal.event(&Event::StageStopped(StageSummary::Detector {
                messages: s.frames,
                visible: s.visible,
                dropped: s.dropped,
                rejected: s.rejected,
            }));
            Ok(())
        }
        Some(Command::Track {
            input,
            calibration,
            dictionary,
            marker_length,
            output,
            corner_refinement,
        }) => {
            let options = TrackOptions {
                input,
                calibration,
                dictionary,
                marker_length_m: marker_length,
                output,
                corner_refinement,
            };
            track::check_output(&options.output).map_err(Fatal::bad_input)?;
            let summary = track::track(&options).map_err(|e| match e {
                TrackError::Detect(_) | TrackError::OpenCv(_) => Fatal::runtime(e),
                other => Fatal::bad_input(other),
            })?;
            glide_runtime::say!(
                "glide-detector: tracked {} frames, markers in {}, searched whole {} -> {}",
                summary.frames,
                summary.frames_with_markers,
                summary.frames_searched_whole,
                options.output.display()
            );
            Ok(())
        }
    }
}
