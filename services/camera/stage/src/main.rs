//! `glide-camera`: the camera stage. Its logic (the sources) is the `glide_camera` crate, the
//! simulated workcell `glide_sim_workcell`;
//! [`run`] wires it to shared memory and its services.

mod run;

use std::process::ExitCode;

use clap::Parser;
use glide_config::CommonArgs;
use glide_runtime::journal::{Event, StageSummary};
use glide_runtime::{Fatal, exit_on_error};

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
    /// List the V4L2 capture devices (/dev/video*) with their pixel formats, frame sizes and
    /// frame rates, and exit (no config needed).
    #[arg(long)]
    list_devices: bool,
    /// Render the simulated workcell's first --frames frames into this folder as images (frame
    /// i at i / camera.fps_hz, servos centred; the simulated webcam's with
    /// [camera.sim.webcam]) for the `file` source, each frame's truth in truth.jsonl beside
    /// them, and exit (no IPC).
    #[arg(long, value_name = "DIR", requires = "frames")]
    render_frames: Option<std::path::PathBuf>,
    /// With --render-frames: follow the frames with the same frames backwards (hard links), so
    /// a looped playback has no jump.
    #[arg(long, requires = "render_frames")]
    there_and_back: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    if args.list_devices {
        for line in glide_camera::v4l2::list_devices() {
            glide_runtime::say!("{line}");
        }
        return ExitCode::SUCCESS;
    }
    exit_on_error("glide-camera", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(args.scenario.as_deref())?;
    if args.common.check_config {
        return args.common.check("glide-camera", &config, |c| {
            glide_sim_workcell::WorkcellSource::check(&c.camera_source_setup())
                .map_err(Fatal::bad_input)
        });
    }
    if let Some(dir) = &args.render_frames {
        let frames = args.frames.unwrap_or(0);
        let written = glide_sim_workcell::prerender::render_frames(
            &config.camera_source_setup(),
            dir,
            frames,
            args.there_and_back,
        )
        .map_err(Fatal::bad_input)?;
        glide_runtime::say!(
            "glide-camera: rendered {} frames to {}",
            written.len(),
            dir.display()
        );
        return Ok(());
    }
    let mut journal = args.common.open_journal("camera", &config)?;
    // `stage_started` is journaled by the run loop once the source is open (with what it is).
    let summary = run::run(&config, args.frames, &mut journal)?;
    let rate = if summary.elapsed_s > 0.0 {
        (summary.frames.saturating_sub(1)) as f64 / summary.elapsed_s
    } else {
        0.0
    };
    glide_runtime::say!(
        "glide-camera: summary frames={} dropped={} rate_hz={rate:.1}",
        summary.frames,
        summary.dropped
    );
    journal.event(&Event::StageStopped(StageSummary::Camera {
        messages: summary.frames,
        dropped: summary.dropped,
        rate_hz: rate,
    }));
    Ok(())
}
