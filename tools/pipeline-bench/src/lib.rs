//! pipeline-bench: measures the whole ArUcoGlide pipeline as a user runs it. Each run writes a
//! derived workcell config (size, rate, intrinsics), starts `services/start.sh --sim
//! --no-build` with its own instance name and run folder, waits a warm-up, attaches
//! `latency-probe --json` for the measuring window while sampling every process's CPU from
//! `/proc/<pid>/stat`, counts deadline misses and restarts in the watchdog's journal, and waits
//! for start.sh to stop by itself. Three modes:
//!
//! - default: one run per resolution (`--resolutions`, 640x480, 1280x720, 1920x1080);
//! - `--max-rate`: one run per camera rate (`--rates`) at `--resolution`, and the highest rate
//!   sustained (within 5 %, no deadline miss, no skipped frame);
//! - `--soak-s N`: one run of N seconds at `--resolution`.
//!
//! Output: tables on stdout, every figure as JSON (`--json`), BENCHMARKS.md tables
//! (`--markdown`). Modules: [`derive`] (the config text edits), [`procstat`] (CPU),
//! [`journal`] (the watchdog's events), [`probe`] (the probe's JSON), [`rate`] (the sustained
//! rate), [`pipeline`] (the processes), [`report`] (output), [`machine`].

pub mod derive;
pub mod journal;
pub mod machine;
pub mod pipeline;
pub mod probe;
pub mod procstat;
pub mod rate;
pub mod report;

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use glide_runtime::progress::Progress;

use crate::pipeline::{Env, RunProgress, RunSpec};
use crate::rate::RateStep;
use crate::report::Report;

/// The whole pipeline on the simulated workcell: latency per hop and end to end, CPU per
/// stage, deadline misses and restarts — per resolution, per camera rate (--max-rate), or over
/// a soak (--soak-s).
#[derive(Parser, Debug)]
#[command(name = "pipeline-bench", version, about)]
pub struct Args {
    /// Resolutions to measure, WIDTHxHEIGHT, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "640x480,1280x720,1920x1080"
    )]
    pub resolutions: Vec<String>,
    /// The resolution of --max-rate and --soak-s.
    #[arg(long, default_value = "1280x720")]
    pub resolution: String,
    /// Camera rate, Hz (camera.fps_hz), for the resolution runs and the soak.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Scenario of the simulated workcell (config/scenarios/<name>.toml or a file).
    #[arg(long, default_value = "collaborative-task")]
    pub scenario: String,
    /// Seconds from start.sh to the start of the measuring window.
    #[arg(long, default_value_t = 6.0)]
    pub warmup_s: f64,
    /// Seconds measured per run.
    #[arg(long, default_value_t = 20.0)]
    pub measure_s: f64,
    /// Step the camera rate through --rates at --resolution and find the highest sustained.
    #[arg(long, conflicts_with = "soak_s")]
    pub max_rate: bool,
    /// Camera rates of --max-rate, Hz, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "30,45,60,75,90,120")]
    pub rates: Vec<f64>,
    /// One run of this many seconds at --resolution (600 for the 10-minute soak).
    #[arg(long)]
    pub soak_s: Option<f64>,
    /// Write every figure here as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write BENCHMARKS.md-ready tables here.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Busy processes (shell loops on the normal scheduler) competing for the cores during
    /// every run: a workcell PC that also runs something else.
    #[arg(long, default_value_t = 0)]
    pub load: u32,
    /// Play a pre-rendered video of the scenario (this many seconds of it, there and back,
    /// looped) through the camera's file source instead of rendering each frame live: the
    /// renderer's CPU then does not compete with the detector, as on a real workcell.
    #[arg(long, value_name = "SECONDS")]
    pub video_s: Option<f64>,
    /// Folder of the runs (default: runs/pipeline-bench-<UTC time>/ in the workspace).
    #[arg(long)]
    pub out_dir: Option<PathBuf>,
    /// The workspace root (default: the current folder if it holds services/start.sh, else
    /// the one this was built in).
    #[arg(long)]
    pub root: Option<PathBuf>,
}

/// `WIDTHxHEIGHT`.
pub fn parse_resolution(s: &str) -> Result<(u32, u32)> {
    let (w, h) = s
        .trim()
        .split_once(['x', 'X', '×'])
        .with_context(|| format!("resolution '{s}': expected WIDTHxHEIGHT, e.g. 1280x720"))?;
    let w: u32 = w
        .trim()
        .parse()
        .with_context(|| format!("resolution '{s}': width is not a whole number"))?;
    let h: u32 = h
        .trim()
        .parse()
        .with_context(|| format!("resolution '{s}': height is not a whole number"))?;
    if !(16..=8192).contains(&w) || !(16..=8192).contains(&h) {
        bail!("resolution '{s}': expected 16 to 8192 pixels each way");
    }
    Ok((w, h))
}

fn label(w: u32, h: u32) -> String {
    match (w, h) {
        (640, 480) | (1280, 720) | (1920, 1080) => format!("{h}p"),
        _ => format!("{w}x{h}"),
    }
}

/// A valid instance name (1-48 of [A-Za-z0-9_-]) for a run.
fn instance_name(tag: u32, label: &str) -> String {
    format!("pbench-{tag}-{label}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .take(48)
        .collect()
}

fn find_root(arg: Option<&Path>) -> PathBuf {
    if let Some(r) = arg {
        return r.to_owned();
    }
    if let Ok(cwd) = std::env::current_dir()
        && cwd.join("services/start.sh").is_file()
    {
        return cwd;
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn check_seconds(name: &str, v: f64, min: f64) -> Result<()> {
    if !(v.is_finite() && v >= min && v <= 86_400.0) {
        bail!("{name} {v}: expected {min} to 86400 seconds");
    }
    Ok(())
}

/// Runs the benchmark; returns the process exit code (0: every run clean, 1: a start.sh
/// exited non-zero at its end).
pub fn run(args: Args) -> Result<i32> {
    check_seconds("--warmup-s", args.warmup_s, 1.0)?;
    check_seconds("--measure-s", args.measure_s, 1.0)?;
    if let Some(s) = args.soak_s {
        check_seconds("--soak-s", s, 1.0)?;
    }
    for r in args.rates.iter().chain([&args.fps]) {
        if !(r.is_finite() && *r > 0.0 && *r <= 240.0) {
            bail!("camera rate {r}: expected more than 0 and at most 240 Hz");
        }
    }
    if args.scenario.is_empty() {
        bail!("--scenario: expected a name");
    }
    if let Some(s) = args.video_s {
        check_seconds("--video-s", s, 0.5)?;
        if s > 60.0 {
            bail!(
                "--video-s {s}: expected at most 60 s (the frames are uncompressed in the run folder)"
            );
        }
    }
    if args.load > 64 {
        bail!("--load {}: expected at most 64 busy processes", args.load);
    }
    let single = parse_resolution(&args.resolution)?;
    let resolutions = args
        .resolutions
        .iter()
        .map(|r| parse_resolution(r))
        .collect::<Result<Vec<_>>>()?;
    let root = std::fs::canonicalize(find_root(args.root.as_deref()))
        .context("find the workspace root")?;
    let env = Env::new(&root)?;
    let scenario_file = root
        .join("config/scenarios")
        .join(format!("{}.toml", args.scenario));
    // A name in config/scenarios/, or a file (passed on as an absolute path).
    let scenario = if scenario_file.is_file() {
        args.scenario.clone()
    } else if Path::new(&args.scenario).is_file() {
        std::fs::canonicalize(&args.scenario)
            .with_context(|| format!("resolve {}", args.scenario))?
            .to_string_lossy()
            .into_owned()
    } else {
        bail!(
            "--scenario {}: neither {} nor a file of that name exists",
            args.scenario,
            scenario_file.display()
        );
    };
    let machine = machine::describe(&root);
    let out_dir = args.out_dir.clone().unwrap_or_else(|| {
        root.join("runs")
            .join(format!("pipeline-bench-{}", machine::utc_stamp()))
    });
    std::fs::create_dir_all(&out_dir).with_context(|| format!("create {}", out_dir.display()))?;
    let out_dir = std::fs::canonicalize(&out_dir)
        .with_context(|| format!("resolve {}", out_dir.display()))?;
    pipeline::install_signal_handlers();

    let tag = std::process::id();
    let loaded = |lbl: String| {
        let lbl = if args.video_s.is_some() {
            format!("{lbl}-video")
        } else {
            lbl
        };
        if args.load > 0 {
            format!("{lbl}-load{}", args.load)
        } else {
            lbl
        }
    };
    let spec = |lbl: String, (w, h): (u32, u32), fps: f64, measure_s: f64| RunSpec {
        instance: instance_name(tag, &loaded(lbl.clone())),
        dir: out_dir.join(loaded(lbl.clone())),
        label: loaded(lbl),
        width_px: w,
        height_px: h,
        fps_hz: fps,
        scenario: scenario.clone(),
        warmup_s: args.warmup_s,
        measure_s,
        load: args.load,
        video_s: args.video_s,
    };
    let (mode, specs) = if args.max_rate {
        (
            "max-rate",
            args.rates
                .iter()
                .map(|r| {
                    spec(
                        format!("{}-{}hz", label(single.0, single.1), r),
                        single,
                        *r,
                        args.measure_s,
                    )
                })
                .collect::<Vec<_>>(),
        )
    } else if let Some(s) = args.soak_s {
        (
            "soak",
            vec![spec(
                format!("soak-{}", label(single.0, single.1)),
                single,
                args.fps,
                s,
            )],
        )
    } else {
        (
            "resolutions",
            resolutions
                .iter()
                .map(|&res| spec(label(res.0, res.1), res, args.fps, args.measure_s))
                .collect(),
        )
    };
    // Each run its own folder and instance: repeated steps get a suffix; a folder holding an
    // earlier run is refused (its journal would be appended to).
    let mut specs = specs;
    let mut seen = std::collections::BTreeSet::new();
    for (i, s) in specs.iter_mut().enumerate() {
        if !seen.insert(s.label.clone()) {
            s.label = format!("{}-{}", s.label, i + 1);
            s.dir = out_dir.join(&s.label);
            s.instance = instance_name(tag, &s.label);
        }
        if s.dir.join("run").exists() {
            bail!(
                "{} already holds a run; choose another --out-dir",
                s.dir.display()
            );
        }
    }
    let planned_s = |s: &RunSpec| s.warmup_s + s.measure_s + 7.0;
    let total: f64 = specs.iter().map(planned_s).sum();
    eprintln!(
        "pipeline-bench: {} run(s), about {:.0} s in all; results in {}",
        specs.len(),
        total,
        out_dir.display()
    );

    // Progress on stderr in seconds of that plan (a run is long and there are few, often one:
    // counting runs would give no estimate until the first ended), moved on as each run goes.
    let progress = Progress::new(
        "pipeline-bench",
        "s of the plan",
        specs.iter().map(|s| planned_s(s).ceil() as u64).sum(),
    );
    let began = Instant::now();
    let mut runs = Vec::new();
    let mut first_s = 0;
    for (index, s) in specs.iter().enumerate() {
        let run_progress = RunProgress {
            progress: &progress,
            first_s,
            planned_s: planned_s(s).ceil() as u64,
            name: format!("run {} of {}, {}", index + 1, specs.len(), s.label),
        };
        let r = pipeline::run_with_progress(&env, s, &run_progress)
            .with_context(|| format!("run {}", s.label))?;
        first_s += run_progress.planned_s;
        progress.set_position(first_s);
        progress.suspend(|| println!("{}", report::human_run(&r)));
        runs.push(r);
    }
    progress.finish();
    let rate_steps: Vec<RateStep> = if args.max_rate {
        runs.iter()
            .map(|r| RateStep {
                asked_hz: r.spec.fps_hz,
                achieved_hz: r.figures.camera_rate_hz,
                detector_frames_skipped: r.figures.detector_frames_skipped,
                deadline_misses: r.journal_window.deadline_misses,
                clean_run: r.start_sh_exit_code == Some(0),
            })
            .collect()
    } else {
        Vec::new()
    };
    let (highest_sustained_hz, lower_rate_failed) = rate::highest_sustained(&rate_steps);
    let report = Report {
        mode: mode.into(),
        machine,
        out_dir,
        wall_s: began.elapsed().as_secs_f64(),
        runs,
        rate_steps,
        highest_sustained_hz,
        lower_rate_failed,
    };
    print!("{}", report::human_compare(&report.runs, args.max_rate));
    if args.max_rate {
        print!("{}", report::human_rates(&report));
    }
    if let Some(p) = &args.json {
        let text = serde_json::to_string_pretty(&report).context("serialise the report")?;
        std::fs::write(p, text + "\n").with_context(|| format!("write {}", p.display()))?;
        eprintln!("pipeline-bench: figures written to {}", p.display());
    }
    if let Some(p) = &args.markdown {
        std::fs::write(p, report::markdown(&report))
            .with_context(|| format!("write {}", p.display()))?;
        eprintln!("pipeline-bench: markdown tables written to {}", p.display());
    }
    let unclean: Vec<&str> = report
        .runs
        .iter()
        .filter(|r| r.start_sh_exit_code != Some(0))
        .map(|r| r.spec.label.as_str())
        .collect();
    if unclean.is_empty() {
        Ok(0)
    } else {
        eprintln!(
            "pipeline-bench: start.sh did not exit 0 in: {} (see start.sh.log in their folders)",
            unclean.join(", ")
        );
        Ok(1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolutions_parse_and_bad_ones_are_named() {
        assert_eq!(parse_resolution("1280x720").ok(), Some((1280, 720)));
        assert_eq!(parse_resolution(" 640×480").ok(), Some((640, 480)));
        assert!(parse_resolution("1280").is_err());
        assert!(parse_resolution("0x720").is_err());
        assert!(parse_resolution("ax720").is_err());
        assert_eq!(instance_name(7, "720p-7.5hz"), "pbench-7-720p-7_5hz");
    }
}
