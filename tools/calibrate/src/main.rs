//! `glide-calibrate`: measures `T_B^C` from the reference marker and writes the extrinsics
//! file the detector reads. One command sets up the workcell:
//!
//! ```text
//! glide-calibrate --config config/workcell.toml --frames 60 --output config/extrinsics.toml
//! ```

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Parser;
use glide_calibrate::{CalibrateError, calibrate_with_progress};
use glide_config::CommonArgs;
use glide_runtime::progress::Progress;
use glide_runtime::{Fatal, exit_on_error};

/// Measures the camera's pose in the robot base frame from the reference marker.
#[derive(Parser)]
#[command(version, about)]
struct Args {
    #[command(flatten)]
    common: CommonArgs,
    /// Frames to watch.
    #[arg(long, default_value_t = 60)]
    frames: u32,
    /// Where to write the extrinsics (default: the config's `calibration.extrinsics_file`).
    #[arg(long)]
    output: Option<PathBuf>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    exit_on_error("glide-calibrate", run(args))
}

fn run(args: Args) -> Result<(), Fatal> {
    let config = args.common.load(None)?;
    if args.common.check_config {
        // Calibration writes the extrinsics file, so it need not exist yet.
        println!(
            "glide-calibrate: config {} checked",
            config.source_path.display()
        );
        return Ok(());
    }
    let output = args
        .output
        .unwrap_or_else(|| config.calibration.extrinsics_file.clone());
    // Progress on stderr, one unit per frame watched.
    let progress = Progress::new("glide-calibrate", "frames", u64::from(args.frames));
    let extrinsics =
        calibrate_with_progress(&config, args.frames, &progress).map_err(|e| match e {
            CalibrateError::OpenCv(_) | CalibrateError::Detect(_) => Fatal::runtime(e),
            other => Fatal::bad_input(other),
        })?;
    progress.finish();
    let comment = format!(
        "T_B^C: the camera's pose in the UR10 base frame (paper eq. 1), measured by glide-calibrate\nfrom the reference marker (id {}) over {} frames of the source configured in {}.",
        config.markers.reference.id,
        args.frames,
        config.source_path.display()
    );
    extrinsics.save(&output, &comment).map_err(Fatal::runtime)?;
    let c = &extrinsics.camera_in_base;
    println!(
        "glide-calibrate: camera in base at {:.4?} m, rotation {:.4?} rad",
        c.position_m, c.rotation_rodrigues_rad
    );
    if let Some(s) = &extrinsics.spread {
        println!(
            "glide-calibrate: {} of {} frames used; position std {:.5?} m, rotation rms {:.5} rad, reprojection {:.3} px",
            s.frames_used,
            s.frames_watched,
            s.position_std_m,
            s.rotation_rms_rad,
            s.mean_reprojection_error_px
        );
    }
    println!("glide-calibrate: wrote {}", output.display());
    Ok(())
}
