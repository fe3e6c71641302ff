//! What `services/start.sh` is asked to do: its command line, and the checks it passes before
//! anything starts (each refusal names the option and what was expected; exit code 2).

use std::path::PathBuf;
use std::time::Duration;

use clap::Parser;
use glide_record::frames::FrameSelection;

/// The port the live view listens on unless `--live-port` says another.
pub const DEFAULT_LIVE_PORT: u16 = 8765;

/// Starts the ArUcoGlide pipeline: the watchdog, which launches camera -> detector ->
/// supervisor -> control -> device-io (UR10 over RTDE, wearable over serial), forces FDCM on
/// any stage's fault and restarts crashed or hung stages while the rest run on. With --sim, the
/// UR controller simulator (glide-ur-sim) and the wearable simulator (glide-wearable-sim, on a
/// pty) stand in for the hardware, driven through the same drivers.
#[derive(Debug, Clone, Parser)]
#[command(
    name = "services/start.sh",
    bin_name = "services/start.sh",
    version,
    long_about = None,
    after_help = "\
Examples:
  services/start.sh --sim                     the simulated workcell, until Ctrl-C
  services/start.sh --sim --duration 20       ... stops by itself after 20 s, exit 0
  services/start.sh --config FILE             another workcell file (e.g. a real webcam)
  services/start.sh --status                  the health of a running pipeline

Stage output goes to <run-dir>/<stage>.log; the console shows one line per watchdog event (also
in <run-dir>/watchdog.log) and the pipeline's status (safety mode, separation and FDCM threshold,
FDCM and why, task cycles and waypoints, frames and the marker found): on a terminal one line
redrawn each second, otherwise a plain line every 5 s; the run's records go to <run-dir>/journal.jsonl (one line per
safety-relevant event, CLOCK_MONOTONIC ns) and <run-dir>/summary.json. If the watchdog itself
dies, the stages run on (device-io holds the arm in FDCM) and it is restarted with the config's
back-off (watchdog.backoff_initial_s, doubling up to watchdog.backoff_max_s); the new one adopts
them. Ctrl-C, SIGTERM or SIGHUP: FDCM first, then every stage stops, device-io last.

start.sh builds the pipeline (release) first unless --no-build, then runs glide-launch.
Exit codes: 0 after --duration or Ctrl-C with every stage stopped cleanly; 1 when something
failed; 2 for bad arguments or config."
)]
pub struct Args {
    /// Run the simulated workcell (config/workcell.toml unless --config; its camera.source
    /// "sim", or "file" for a video of it, e.g. one written by glide-camera --render-frames).
    #[arg(long)]
    pub sim: bool,
    /// The workcell configuration.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Scenario of the simulated workcell (a name in config/scenarios/ or a file).
    #[arg(long, value_name = "NAME")]
    pub scenario: Option<String>,
    /// Stop after S seconds and exit 0.
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub duration: Option<String>,
    /// Instance name (service names are rooted at it; default: the config's).
    #[arg(long, value_name = "NAME")]
    pub instance: Option<String>,
    /// Where stage logs go (default: runs/<timestamp>/).
    #[arg(long, value_name = "DIR")]
    pub run_dir: Option<PathBuf>,
    /// Record every service and the journal into <run-dir>/run.mcap (glide-record, read-only;
    /// play it back with glide-replay).
    #[arg(long)]
    pub record: bool,
    /// With --record: split the recording into parts of at most MB megabytes (10^6 bytes;
    /// at least 4), each a complete file: run-001.mcap, run-002.mcap, ...
    #[arg(long, value_name = "MB", allow_hyphen_values = true)]
    pub record_split_mb: Option<String>,
    /// With --record: split the recording into parts of at most S seconds (at least 1).
    #[arg(long, value_name = "S", allow_hyphen_values = true)]
    pub record_split_s: Option<String>,
    /// Serve the run live to Foxglove over its WebSocket protocol on 127.0.0.1:8765 (read-only:
    /// no client can publish or call anything); the same channels as a recording.
    #[arg(long)]
    pub live: bool,
    /// The live view on another port (implies --live; refused before the pipeline starts if in
    /// use).
    #[arg(long, value_name = "PORT", allow_hyphen_values = true)]
    pub live_port: Option<String>,
    /// With --record or --live: camera frames too, "all" or "every:N" (JPEG, the detected
    /// marker drawn; default none).
    #[arg(long, value_name = "SPEC", default_value = "none")]
    pub frames: String,
    /// With --record: draw the run's figures into <run-dir>/plots/ at the end (glide-report
    /// --plots; with --baseline, its recorded TCP path beside).
    #[arg(long)]
    pub plots: bool,
    /// The run folder of a no-person run: summary.json then gives the avoidance path (the extra
    /// TCP path per task cycle).
    #[arg(long, value_name = "DIR")]
    pub baseline: Option<PathBuf>,
    /// Print the robot link, the wearable link, the safety mode and FDCM reasons, and each
    /// stage's state, pid, restarts, heartbeat age and deadline misses of the running pipeline
    /// (--instance / --config say which), and exit.
    #[arg(long)]
    pub status: bool,
    /// start.sh's: do not install packages or build; use the binaries in target/release (or
    /// GLIDE_BIN_DIR).
    #[arg(long)]
    pub no_build: bool,
    /// The workspace (start.sh passes its own): the default config and runs/ are in it.
    #[arg(long, value_name = "DIR", hide = true)]
    pub root: Option<PathBuf>,
    /// The pipeline's binaries (start.sh passes target/release or GLIDE_BIN_DIR; default: this
    /// binary's folder).
    #[arg(long, value_name = "DIR", hide = true)]
    pub bin_dir: Option<PathBuf>,
}

/// The launcher's options that split a recording, as its messages name them.
pub const SPLIT_FLAGS: (&str, &str) = ("--record-split-mb", "--record-split-s");

/// A command line that cannot be run.
#[derive(Debug, PartialEq, Eq, thiserror::Error)]
pub enum ArgError {
    /// Neither the simulated workcell nor a config was asked for.
    #[error("say --sim for the simulated workcell, or --config FILE")]
    NothingToRun,
    /// `--plots` without a recording to draw from.
    #[error("--plots draws from the run's recording: add --record")]
    PlotsWithoutRecord,
    /// `--frames` that is not a frame selection.
    #[error("--frames '{spec}': {why}")]
    Frames { spec: String, why: String },
    /// `--frames` with nothing to put them in.
    #[error("--frames goes into a recording or the live view: add --record or --live")]
    FramesWithoutOutput,
    /// `--live-port` out of range.
    #[error("--live-port '{0}': expected a TCP port, 1 to 65535")]
    LivePort(String),
    /// `--duration` that is not a positive number of seconds.
    #[error("--duration '{0}' is not a positive number of seconds")]
    Duration(String),
    /// The config file is not there.
    #[error("config file '{0}' does not exist")]
    NoConfig(PathBuf),
    /// `--record-split-mb` or `--record-split-s` without a recording to split.
    #[error("{0} splits the run's recording: add --record")]
    SplitWithoutRecord(&'static str),
    /// A split size or duration that is no number, or one that cannot work.
    #[error("{0}")]
    Split(String),
}

/// What to do, checked.
#[derive(Debug, Clone, PartialEq)]
pub enum Request {
    /// `--status`: the health view of the running pipeline of `config` / `instance`.
    Status {
        config: PathBuf,
        instance: Option<String>,
    },
    /// Start a pipeline.
    Run(Launch),
}

/// A pipeline to start, its options checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Launch {
    /// With the simulated hardware.
    pub sim: bool,
    /// The workcell file (it exists).
    pub config: PathBuf,
    /// The simulated workcell's scenario.
    pub scenario: Option<String>,
    /// Stop after this long.
    pub duration: Option<Duration>,
    /// The instance, if not the config's.
    pub instance: Option<String>,
    /// The run folder, if not a new one under runs/.
    pub run_dir: Option<PathBuf>,
    /// Record into run.mcap.
    pub record: bool,
    /// Split the recording (checked; the run folder's disk checked when it is known).
    pub split: glide_record::parts::SplitPolicy,
    /// Draw the figures at the end (with `record`).
    pub plots: bool,
    /// Serve the live view on this port.
    pub live_port: Option<u16>,
    /// `--frames`, as the recorder is given it (checked).
    pub frames: String,
    /// A no-person run to compare with.
    pub baseline: Option<PathBuf>,
}

impl Launch {
    /// Whether the recorder runs (a recording, the live view, or both).
    pub fn recorder(&self) -> bool {
        self.record || self.live_port.is_some()
    }
}

impl Args {
    /// `--record-split-mb` and `--record-split-s`, checked.
    fn split(&self) -> Result<glide_record::parts::SplitPolicy, ArgError> {
        let number = |flag: &str, text: &Option<String>| match text {
            None => Ok(None),
            Some(t) => t
                .parse::<f64>()
                .map(Some)
                .map_err(|_| ArgError::Split(format!("{flag} '{t}': expected a number"))),
        };
        let mb = number(SPLIT_FLAGS.0, &self.record_split_mb)?;
        let s = number(SPLIT_FLAGS.1, &self.record_split_s)?;
        if !self.record {
            if mb.is_some() {
                return Err(ArgError::SplitWithoutRecord(SPLIT_FLAGS.0));
            }
            if s.is_some() {
                return Err(ArgError::SplitWithoutRecord(SPLIT_FLAGS.1));
            }
        }
        glide_record::parts::SplitPolicy::new(mb, s, SPLIT_FLAGS)
            .map_err(|e| ArgError::Split(e.to_string()))
    }

    /// Checks the command line; `root` holds the default config.
    pub fn request(&self, root: &std::path::Path) -> Result<Request, ArgError> {
        let default_config = || root.join("config/workcell.toml");
        if self.status {
            return Ok(Request::Status {
                config: self.config.clone().unwrap_or_else(default_config),
                instance: self.instance.clone(),
            });
        }
        if self.plots && !self.record {
            return Err(ArgError::PlotsWithoutRecord);
        }
        let split = self.split()?;
        let frames = self
            .frames
            .parse::<FrameSelection>()
            .map_err(|why| ArgError::Frames {
                spec: self.frames.clone(),
                why,
            })?;
        let live = self.live || self.live_port.is_some();
        if frames != FrameSelection::None && !(self.record || live) {
            return Err(ArgError::FramesWithoutOutput);
        }
        let live_port = match (&self.live_port, live) {
            (Some(text), _) => Some(
                text.parse::<u16>()
                    .ok()
                    .filter(|p| *p >= 1)
                    .ok_or_else(|| ArgError::LivePort(text.clone()))?,
            ),
            (None, true) => Some(DEFAULT_LIVE_PORT),
            (None, false) => None,
        };
        if !self.sim && self.config.is_none() {
            return Err(ArgError::NothingToRun);
        }
        let config = self.config.clone().unwrap_or_else(default_config);
        if !config.is_file() {
            return Err(ArgError::NoConfig(config));
        }
        let duration = match &self.duration {
            None => None,
            Some(text) => match text.parse::<f64>() {
                Ok(s) if s.is_finite() && s > 0.0 && s < 1e9 => Some(Duration::from_secs_f64(s)),
                _ => return Err(ArgError::Duration(text.clone())),
            },
        };
        Ok(Request::Run(Launch {
            sim: self.sim,
            config,
            scenario: self.scenario.clone(),
            duration,
            instance: self.instance.clone(),
            run_dir: self.run_dir.clone(),
            record: self.record,
            split,
            plots: self.plots,
            live_port,
            frames: self.frames.clone(),
            baseline: self.baseline.clone(),
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn request(args: &[&str]) -> Result<Request, ArgError> {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let args = Args::try_parse_from(std::iter::once("start.sh").chain(args.iter().copied()))
            .expect("parses");
        args.request(&root)
    }

    fn launch(args: &[&str]) -> Launch {
        match request(args) {
            Ok(Request::Run(l)) => l,
            other => panic!("{args:?}: {other:?}"),
        }
    }

    #[test]
    fn the_simulated_workcell_takes_the_shipped_config_and_its_options() {
        let l = launch(&[
            "--sim",
            "--duration",
            "2.5",
            "--scenario",
            "crossing",
            "--record",
            "--plots",
            "--frames",
            "every:5",
        ]);
        assert!(l.sim && l.record && l.plots && l.recorder());
        assert!(l.config.ends_with("config/workcell.toml"));
        assert_eq!(l.duration, Some(Duration::from_millis(2500)));
        assert_eq!(l.scenario.as_deref(), Some("crossing"));
        assert_eq!(l.live_port, None);
        assert_eq!(
            launch(&["--sim", "--live"]).live_port,
            Some(DEFAULT_LIVE_PORT)
        );
        assert_eq!(
            launch(&["--sim", "--live-port", "9001"]).live_port,
            Some(9001)
        );
        assert!(!launch(&["--sim"]).recorder());
    }

    #[test]
    fn the_status_needs_no_run_options() {
        assert!(
            matches!(request(&["--status", "--instance", "x"]), Ok(Request::Status { instance: Some(i), .. }) if i == "x")
        );
    }

    #[test]
    fn each_bad_option_is_named_with_what_was_expected() {
        let cases: [(&[&str], ArgError); 9] = [
            (&[], ArgError::NothingToRun),
            (&["--sim", "--plots"], ArgError::PlotsWithoutRecord),
            (&["--sim", "--frames", "all"], ArgError::FramesWithoutOutput),
            (
                &["--sim", "--live-port", "0"],
                ArgError::LivePort("0".into()),
            ),
            (
                &["--sim", "--live-port", "70000"],
                ArgError::LivePort("70000".into()),
            ),
            (
                &["--sim", "--duration", "0"],
                ArgError::Duration("0".into()),
            ),
            (
                &["--sim", "--duration", "-3"],
                ArgError::Duration("-3".into()),
            ),
            (
                &["--sim", "--duration", "inf"],
                ArgError::Duration("inf".into()),
            ),
            (
                &["--config", "/nonexistent/workcell.toml"],
                ArgError::NoConfig("/nonexistent/workcell.toml".into()),
            ),
        ];
        for (args, expected) in cases {
            assert_eq!(request(args).err(), Some(expected), "{args:?}");
        }
        let Err(ArgError::Frames { spec, why }) =
            request(&["--sim", "--record", "--frames", "every:0"])
        else {
            panic!("every:0 accepted")
        };
        assert_eq!(spec, "every:0");
        assert!(why.contains("every:N"), "{why}");
        assert!(
            ArgError::LivePort("0".into())
                .to_string()
                .contains("1 to 65535")
        );
    }

    #[test]
    fn a_split_needs_a_recording_and_a_size_or_duration_that_works() {
        let l = launch(&[
            "--sim",
            "--record",
            "--record-split-mb",
            "100",
            "--record-split-s",
            "60",
        ]);
        assert_eq!(l.split.max_bytes, Some(100_000_000));
        assert_eq!(l.split.max_span_ns, Some(60_000_000_000));
        assert!(!launch(&["--sim", "--record"]).split.splits());
        assert_eq!(
            request(&["--sim", "--record-split-mb", "100"]).err(),
            Some(ArgError::SplitWithoutRecord("--record-split-mb"))
        );
        for (args, said) in [
            (
                ["--record-split-mb", "0"],
                "--record-split-mb 0: expected a size in MB of at least 4",
            ),
            (
                ["--record-split-mb", "-2"],
                "--record-split-mb -2: expected a size in MB of at least 4",
            ),
            (
                ["--record-split-mb", "lots"],
                "--record-split-mb 'lots': expected a number",
            ),
            (
                ["--record-split-s", "0.5"],
                "--record-split-s 0.5: expected a duration in s of at least 1",
            ),
        ] {
            let mut all = vec!["--sim", "--record"];
            all.extend(args);
            let Err(ArgError::Split(why)) = request(&all) else {
                panic!("{args:?} accepted")
            };
            assert!(why.starts_with(said), "{why}");
        }
    }
}
