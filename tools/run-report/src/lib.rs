//! Run records. Every stage journals its safety-relevant events to `<stage>.journal.jsonl` in
//! the run folder and, when it stops, its counts; this merges them in time order into
//! `journal.jsonl` and condenses them into `summary.json`: per-stage message counts and rates,
//! time in each safety mode, minimum and mean `d_RO`, FDCM entries, the TCP's path length,
//! task cycles, and — given the run folder of a no-person run — the avoidance path (the path
//! the TCP travelled per task cycle beyond the no-person run's, as the paper reports it).
//! [`plots`] draws the paper's figures from a run's recording.

pub mod plots;
pub mod stats;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use glide_runtime::journal::{self, Entry, Event, StageSummary};
use serde_json::{Value, json};

/// A run folder that cannot be read or written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// A stage journal that cannot be read.
    #[error(transparent)]
    Journal(#[from] journal::ReadError),
    /// The baseline's summary is not JSON.
    #[error("{path}, line {line}: not a summary ({why})")]
    BadLine {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// Why.
        why: String,
    },
    /// A file that is not a recording of this build's pipeline (named in it).
    #[error(transparent)]
    Recording(glide_record::replay::FileError),
    /// A recording the figures cannot be drawn from, or a figure not written.
    #[error("{path}: {source}")]
    Plot {
        /// The recording.
        path: PathBuf,
        /// Why.
        source: plots::PlotError,
    },
    /// The folder has no stage journals.
    #[error("{0} has no <stage>.journal.jsonl files: is it a run folder of services/start.sh?")]
    NoJournals(PathBuf),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_owned(),
        source,
    }
}

/// A run folder's stage journals, read.
#[derive(Debug, Default)]
pub struct Journals {
    /// Every entry of every stage journal, in time order.
    pub entries: Vec<Entry>,
    /// The lines that were no entry (a torn last line of a killed writer, a malformed line),
    /// each with its file.
    pub skipped: Vec<(PathBuf, journal::SkippedLine)>,
    /// The journals that could not be read at all (not a regular file, no permission): the run
    /// is reported from the others.
    pub unreadable: Vec<journal::ReadError>,
}

impl Journals {
    /// One warning a journal not read or a skipped line, naming the file (and the line).
    pub fn warnings(&self) -> Vec<String> {
        self.unreadable
            .iter()
            .map(|e| format!("{e}: left out of the report"))
            .chain(
                self.skipped
                    .iter()
                    .map(|(file, line)| format!("{}, {line}", file.display())),
            )
            .collect()
    }
}

/// Every entry of every stage journal in `run_dir`, in time order, and the lines skipped.
pub fn read_journals(run_dir: &Path) -> Result<Journals, ReportError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(run_dir)
        .map_err(io(run_dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(".journal.jsonl"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(ReportError::NoJournals(run_dir.to_owned()));
    }
    let mut journals = Journals::default();
    for file in &files {
        let read = match journal::read_file(file) {
            Ok(read) => read,
            Err(e) => {
                journals.unreadable.push(e);
                continue;
            }
        };
        journals.entries.extend(read.entries);
        journals
            .skipped
            .extend(read.skipped.into_iter().map(|l| (file.clone(), l)));
    }
    journals.entries.sort_by_key(|e| e.t_ns);
    Ok(journals)
}

/// The summary of a run from its time-ordered journal entries.
pub fn summarize(entries: &[Entry], baseline: Option<&Value>) -> Value {
    let (first, last) = (
        entries.first().map_or(0, |e| e.t_ns),
        entries.last().map_or(0, |e| e.t_ns),
    );
    let mut stages = BTreeMap::new();
    let mut started = BTreeMap::new();
    for e in entries {
        match &e.event {
            Event::StageStarted(_) => {
                started.insert(e.stage.clone(), e.t_ns);
            }
            Event::StageStopped(counts) => {
                let Ok(Value::Object(mut fields)) = serde_json::to_value(counts) else {
                    continue;
                };
                let ran_s = started
                    .get(&e.stage)
                    .map_or(0.0, |s| e.t_ns.saturating_sub(*s) as f64 * 1e-9);
                if let (Some(n), true) =
                    (fields.get("messages").and_then(Value::as_f64), ran_s > 0.0)
                {
                    fields.insert("messages_per_s".into(), json!(n / ran_s));
                }
                fields.insert("ran_s".into(), json!(ran_s));
                stages.insert(e.stage.clone(), Value::Object(fields));
            }
            _ => {}
        }
    }
    let stage_field = |stage: &str, key: &str| {
        stages
            .get(stage)
            .and_then(|v| v.get(key))
            .cloned()
            .unwrap_or(Value::Null)
    };
    let cycles = stage_field("control", "task_cycles").as_f64();
    let path = stage_field("control", "tcp_path_m").as_f64();
    let duration_s = last.saturating_sub(first) as f64 * 1e-9;
    // The task's progress in cycles: waypoints reached over the waypoints of a cycle where the
    // journal says both (a run that ends mid-cycle counts its part), else whole cycles.
    let waypoints = stage_field("control", "waypoints_reached").as_f64();
    let task_waypoints = stage_field("control", "task_waypoints")
        .as_f64()
        .filter(|w| *w > 0.0);
    let progress_cycles = match (waypoints, task_waypoints) {
        (Some(w), Some(per_cycle)) => Some(w / per_cycle),
        _ => cycles,
    };
    let positive = progress_cycles.filter(|c| *c > 0.0);
    let path_per_cycle = path.zip(positive).map(|(p, c)| p / c);
    let cycle_time_s = positive.map(|c| duration_s / c);
    let baseline_field = |key: &str| baseline.and_then(|b| b.get(key)).and_then(Value::as_f64);
    let avoidance = match (path_per_cycle, baseline_field("tcp_path_per_cycle_m")) {
        (Some(p), Some(b)) => json!(p - b),
        _ => Value::Null,
    };
    // Task time against the baseline: this run's time a cycle over the baseline's, less one.
    let cycle_time_penalty = match (cycle_time_s, baseline_field("task_cycle_time_s")) {
        (Some(t), Some(b)) if b > 0.0 => json!(t / b - 1.0),
        _ => Value::Null,
    };
    // Waypoints in the same time: this run's rate over the baseline's.
    let rate = |w: Option<f64>, d: Option<f64>| w.zip(d.filter(|d| *d > 0.0)).map(|(w, d)| w / d);
    let waypoints_vs_baseline = match (
        rate(waypoints, Some(duration_s)),
        rate(
            baseline_field("waypoints_reached"),
            baseline_field("duration_s"),
        ),
    ) {
        (Some(r), Some(b)) if b > 0.0 => json!(r / b),
        _ => Value::Null,
    };
    let mode_times = stage_field("supervisor", "mode_time_s");
    let stale = StaleCommandFreedrives::of(entries);
    json!({
        "duration_s": duration_s,
        "stages": stages,
        "mode_time_s": {
            "1_free": mode_times.get(0).cloned().unwrap_or(Value::Null),
            "2_avoid": mode_times.get(1).cloned().unwrap_or(Value::Null),
            "3_critical": mode_times.get(2).cloned().unwrap_or(Value::Null),
            "4_lost": mode_times.get(3).cloned().unwrap_or(Value::Null),
        },
        "min_d_ro_m": stage_field("supervisor", "min_d_ro_m"),
        "mean_d_ro_m": stage_field("supervisor", "mean_d_ro_m"),
        "fdcm_entries": stage_field("supervisor", "fdcm_entries"),
        "tcp_path_m": path,
        "task_cycles": cycles,
        "waypoints_reached": waypoints,
        "task_cycle_time_s": cycle_time_s,
        "tcp_path_per_cycle_m": path_per_cycle,
        "avoidance_path_m": avoidance,
        "cycle_time_penalty": cycle_time_penalty,
        "waypoints_vs_baseline": waypoints_vs_baseline,
        "stale_command_freedrives": stale.entries,
        "stale_command_freedrive_s": stale.seconds,
    })
}

/// The arm's freedrives that a stale command began (device-io's `robot_action` events): how
/// many times the arm went from following speed commands into freedrive for
/// `COMMAND_STALE`, and the time from each such entry to its next speed command (the way back
/// included: the brake, the release hold, the restart), s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StaleCommandFreedrives {
    /// Entries into freedrive from motion for a stale command.
    pub entries: u64,
    /// Their time until the arm followed a speed command again, s.
    pub seconds: f64,
}

impl StaleCommandFreedrives {
    /// Counted over time-ordered `entries`.
    pub fn of(entries: &[Entry]) -> Self {
        use glide_runtime::journal::ActionKind;
        let mut out = Self::default();
        let mut moving = false;
        let mut since_ns: Option<u64> = None;
        for e in entries.iter().filter(|e| e.stage == "device-io") {
            let Event::RobotAction { action, reason } = &e.event else {
                continue;
            };
            match action {
                ActionKind::JointSpeed => {
                    if let Some(since) = since_ns.take() {
                        out.seconds += e.t_ns.saturating_sub(since) as f64 * 1e-9;
                    }
                    moving = true;
                }
                _ => {
                    if moving && reason & ipc_types::fdcm_reason::COMMAND_STALE != 0 {
                        out.entries += 1;
                        since_ns = Some(e.t_ns);
                    }
                    moving = false;
                }
            }
        }
        out
    }
}

/// What `services/start.sh` says at the end of a run, read from the journal's typed events:
/// the camera's, the detector's and control's last summaries (a restarted stage's last run)
/// and the restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RunCounts {
    /// Frames the camera published, and its rate, Hz.
    pub camera: Option<(u64, f64)>,
    /// Frames the detector observed, with the hand's marker visible, skipped or rejected.
    pub detector: Option<(u64, u64, u64)>,
    /// Stage restarts (launches after the first).
    pub stage_restarts: u64,
    /// Watchdog restarts (its starts after the first).
    pub watchdog_restarts: u64,
    /// Control's last run: waypoints reached and full task cycles.
    pub task: Option<(u64, u32)>,
}

impl RunCounts {
    /// The counts of the time-ordered `entries`.
    pub fn of(entries: &[Entry]) -> Self {
        let mut counts = RunCounts::default();
        let mut watchdog_starts = 0u64;
        for e in entries {
            match &e.event {
                Event::StageStopped(StageSummary::Camera {
                    messages, rate_hz, ..
                }) => counts.camera = Some((*messages, *rate_hz)),
                Event::StageStopped(StageSummary::Detector {
                    messages,
                    visible,
                    dropped,
                    rejected,
                }) => counts.detector = Some((*messages, *visible, dropped + rejected)),
                Event::StageStopped(StageSummary::Control {
                    waypoints_reached,
                    task_cycles,
                    ..
                }) => counts.task = Some((*waypoints_reached, *task_cycles)),
                Event::StageLaunched { restarts, .. } if *restarts > 0 => {
                    counts.stage_restarts += 1
                }
                Event::StageStarted(_) if e.stage == "watchdog" => watchdog_starts += 1,
                _ => {}
            }
        }
        counts.watchdog_restarts = watchdog_starts.saturating_sub(1);
        counts
    }

    /// The console lines (`?` where a stage left no summary: killed, or never stopped).
    pub fn console_lines(&self) -> Vec<String> {
        let camera = match self.camera {
            Some((frames, rate_hz)) => {
                format!("  camera:   {frames} frames captured at {rate_hz:.1} Hz")
            }
            None => "  camera:   ? frames captured at ? Hz".to_owned(),
        };
        let detector = match self.detector {
            Some((observed, visible, skipped)) if observed > 0 => {
                format!(
                    "  detector: {observed} frames observed, marker found in {visible} ({:.1}%), {skipped} skipped or rejected",
                    100.0 * visible as f64 / observed as f64
                )
            }
            Some((observed, visible, _)) => {
                format!("  detector: {observed} frames observed, marker found in {visible}")
            }
            None => "  detector: ? frames observed, marker found in ?".to_owned(),
        };
        let watchdog = format!(
            "  watchdog: {} stage restarts, {} watchdog restarts",
            self.stage_restarts, self.watchdog_restarts
        );
        let task = match self.task {
            Some((waypoints, cycles)) => {
                format!("  task:     {waypoints} waypoints reached, {cycles} full cycles")
            }
            None => "  task:     ? waypoints reached".to_owned(),
        };
        vec![camera, detector, task, watchdog]
    }
}

/// Merges the journals of `run_dir` into `journal.jsonl` and writes `summary.json` (its
/// `journals_unreadable` names the journals that could not be read, `journal_lines_skipped`
/// counts the lines that were no entry, `journal_skipped_lines` names them); returns the
/// summary and the journals' warnings, one a journal not read or a skipped line.
pub fn report(
    run_dir: &Path,
    baseline_dir: Option<&Path>,
) -> Result<(Value, Vec<String>), ReportError> {
    let journals = read_journals(run_dir)?;
    let entries = &journals.entries;
    let merged: String = entries.iter().map(|e| e.to_line() + "\n").collect();
    let journal = run_dir.join("journal.jsonl");
    std::fs::write(&journal, merged).map_err(io(&journal))?;
    let baseline = match baseline_dir {
        None => None,
        Some(dir) => {
            let file = dir.join("summary.json");
            let text = std::fs::read_to_string(&file).map_err(io(&file))?;
            Some(
                serde_json::from_str(&text).map_err(|e| ReportError::BadLine {
                    path: file.clone(),
                    line: 1,
                    why: e.to_string(),
                })?,
            )
        }
    };
    let mut summary = summarize(entries, baseline.as_ref());
    summary["journals_unreadable"] = json!(
        journals
            .unreadable
            .iter()
            .map(|e| json!({
                "file": e.path.file_name().map(|n| n.to_string_lossy()),
                "why": e.source.to_string(),
            }))
            .collect::<Vec<_>>()
    );
    summary["journal_lines_skipped"] = json!(journals.skipped.len());
    summary["journal_skipped_lines"] = json!(
        journals
            .skipped
            .iter()
            .map(|(file, l)| json!({
                "file": file.file_name().map(|n| n.to_string_lossy()),
                "line": l.line,
                "torn": l.torn,
                "why": l.why,
            }))
            .collect::<Vec<_>>()
    );
    let file = run_dir.join("summary.json");
    let text = serde_json::to_string_pretty(&summary).map_err(|e| ReportError::Io {
        path: file.clone(),
        source: std::io::Error::other(e),
    })?;
    std::fs::write(&file, text + "\n").map_err(io(&file))?;
    Ok((summary, journals.warnings()))
}

/// The series of the recording `file` (whole, or its parts when it was split), for [`plots`].
pub fn plot_data(file: &Path) -> Result<plots::PlotData, ReportError> {
    let (recording, _) =
        glide_record::replay::Recording::open(file).map_err(ReportError::Recording)?;
    plots::PlotData::from_recording(&recording).map_err(|source| ReportError::Plot {
        path: file.to_owned(),
        source,
    })
}

/// Draws the figures of the recording `file` into `out_dir` (see [`plots`]), with the TCP path
/// of the recording `baseline` beside this run's; returns the files written.
pub fn plot_recording(
    file: &Path,
    baseline: Option<&Path>,
    out_dir: &Path,
) -> Result<Vec<PathBuf>, ReportError> {
    let data = plot_data(file)?;
    let baseline = baseline.map(plot_data).transpose()?;
    plots::write_plots(&data, baseline.as_ref(), out_dir).map_err(|source| ReportError::Plot {
        path: file.to_owned(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_command_freedrives_are_counted_from_motion_to_the_next_speed_command() {
        use glide_runtime::journal::ActionKind;
        use ipc_types::fdcm_reason::{COMMAND_STALE, HAND_TOO_CLOSE, RELEASE_PENDING, STARTING};
        let action = |t_ms: u64, action: ActionKind, reason: u32| Entry {
            t_ns: t_ms * 1_000_000,
            stage: "device-io".into(),
            event: Event::RobotAction { action, reason },
            unix_ns: 0,
            instance: "test".into(),
            run_id: None,
        };
        let entries = [
            // Starting: freedrive for no command yet, not from motion.
            action(0, ActionKind::Freedrive, COMMAND_STALE | STARTING),
            action(1000, ActionKind::JointSpeed, 0),
            // A stale command, its release pending, motion again 120 ms after the entry.
            action(2000, ActionKind::Freedrive, COMMAND_STALE),
            action(2020, ActionKind::Freedrive, COMMAND_STALE | RELEASE_PENDING),
            action(2120, ActionKind::JointSpeed, 0),
            // A freedrive for another reason is not counted.
            action(3000, ActionKind::Freedrive, HAND_TOO_CLOSE),
            action(4000, ActionKind::JointSpeed, 0),
            action(5000, ActionKind::Freedrive, COMMAND_STALE),
            action(6000, ActionKind::JointSpeed, 0),
        ];
        let stale = StaleCommandFreedrives::of(&entries);
        assert_eq!(stale.entries, 2);
        assert!((stale.seconds - 1.12).abs() < 1e-9, "{stale:?}");
    }

    #[test]
    fn the_console_summary_counts_the_last_runs_and_the_restarts() {
        let lines = [
            r#"{"t_ns":1,"stage":"watchdog","event":"stage_started","dead_nodes_cleaned":0,"adopted":0,"realtime_priority":0}"#,
            r#"{"t_ns":2,"stage":"watchdog","event":"stage_launched","subject":"camera","pid":10,"restarts":0}"#,
            r#"{"t_ns":3,"stage":"camera","event":"stage_stopped","messages":10,"dropped":0,"rate_hz":29.96}"#,
            r#"{"t_ns":4,"stage":"watchdog","event":"stage_launched","subject":"camera","pid":11,"restarts":1}"#,
            r#"{"t_ns":5,"stage":"watchdog","event":"stage_started","dead_nodes_cleaned":1,"adopted":4,"realtime_priority":0}"#,
            r#"{"t_ns":6,"stage":"camera","event":"stage_stopped","messages":300,"dropped":1,"rate_hz":30.0}"#,
            r#"{"t_ns":7,"stage":"detector","event":"stage_stopped","messages":200,"visible":150,"dropped":3,"rejected":1}"#,
            r#"{"t_ns":8,"stage":"control","event":"stage_stopped","messages":9000,"freedrive_commands":10,"task_cycles":2,"waypoints_reached":14,"task_waypoints":6,"tcp_path_m":5.0}"#,
        ];
        let entries: Vec<Entry> = lines
            .iter()
            .map(|l| Entry::parse(l).expect("an entry"))
            .collect();
        let counts = RunCounts::of(&entries);
        assert_eq!(
            counts,
            RunCounts {
                camera: Some((300, 30.0)),
                detector: Some((200, 150, 4)),
                stage_restarts: 1,
                watchdog_restarts: 1,
                task: Some((14, 2)),
            }
        );
        assert_eq!(
            counts.console_lines(),
            [
                "  camera:   300 frames captured at 30.0 Hz",
                "  detector: 200 frames observed, marker found in 150 (75.0%), 4 skipped or rejected",
                "  task:     14 waypoints reached, 2 full cycles",
                "  watchdog: 1 stage restarts, 1 watchdog restarts",
            ]
        );
        let none = RunCounts::of(&[]).console_lines();
        assert_eq!(none[0], "  camera:   ? frames captured at ? Hz");
        assert_eq!(none[2], "  task:     ? waypoints reached");
        assert_eq!(none[3], "  watchdog: 0 stage restarts, 0 watchdog restarts");
    }

    #[test]
    fn merges_in_time_order_and_summarizes() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join("supervisor.journal.jsonl"),
            "{\"t_ns\":1000000000,\"stage\":\"supervisor\",\"event\":\"stage_started\"}\n{\"t_ns\":3000000000,\"stage\":\"supervisor\",\"event\":\"fdcm_entered\",\"reason\":1}\n{\"t_ns\":11000000000,\"stage\":\"supervisor\",\"event\":\"stage_stopped\",\"messages\":500,\"fdcm_entries\":2,\"mode_time_s\":[6.0,3.0,0.5,0.5],\"min_d_ro_m\":0.08,\"mean_d_ro_m\":0.4}\n",
        )
        .expect("write");
        std::fs::write(
            dir.path().join("control.journal.jsonl"),
            "{\"t_ns\":1500000000,\"stage\":\"control\",\"event\":\"stage_started\"}\n{\"t_ns\":10500000000,\"stage\":\"control\",\"event\":\"stage_stopped\",\"messages\":4500,\"freedrive_commands\":10,\"task_cycles\":2,\"tcp_path_m\":3.0}\n",
        )
        .expect("write");
        let (summary, _) = report(dir.path(), None).expect("report");
        let journal = std::fs::read_to_string(dir.path().join("journal.jsonl")).expect("journal");
        let times: Vec<u64> = journal
            .lines()
            .map(|l| {
                serde_json::from_str::<Value>(l).expect("json")["t_ns"]
                    .as_u64()
                    .expect("t")
            })
            .collect();
        assert_eq!(
            times,
            vec![
                1_000_000_000,
                1_500_000_000,
                3_000_000_000,
                10_500_000_000,
                11_000_000_000
            ]
        );
        assert_eq!(summary["duration_s"].as_f64(), Some(10.0));
        assert_eq!(
            summary["stages"]["control"]["messages_per_s"].as_f64(),
            Some(500.0)
        );
        assert_eq!(summary["tcp_path_per_cycle_m"].as_f64(), Some(1.5));
        assert_eq!(summary["task_cycle_time_s"].as_f64(), Some(5.0));
        assert_eq!(summary["mode_time_s"]["3_critical"].as_f64(), Some(0.5));
        assert_eq!(summary["min_d_ro_m"].as_f64(), Some(0.08));
        assert!(summary["avoidance_path_m"].is_null());
        // With a baseline of 1.2 m a cycle: 0.3 m of avoidance path a cycle.
        let base = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            base.path().join("summary.json"),
            "{\"tcp_path_per_cycle_m\": 1.2}",
        )
        .expect("write");
        let (summary, _) = report(dir.path(), Some(base.path())).expect("report");
        assert!((summary["avoidance_path_m"].as_f64().expect("number") - 0.3).abs() < 1e-12);
    }

    #[test]
    fn the_task_is_measured_in_waypoints_and_against_the_baseline() {
        let dir = tempfile::tempdir().expect("tempdir");
        // 9 waypoints of a 6-waypoint task in 10 s: 1.5 cycles, 6.67 s a cycle, 2 m a cycle.
        std::fs::write(
            dir.path().join("control.journal.jsonl"),
            "{\"t_ns\":1000000000,\"stage\":\"control\",\"event\":\"stage_started\"}\n{\"t_ns\":11000000000,\"stage\":\"control\",\"event\":\"stage_stopped\",\"messages\":5000,\"freedrive_commands\":10,\"task_cycles\":1,\"waypoints_reached\":9,\"task_waypoints\":6,\"tcp_path_m\":3.0}\n",
        )
        .expect("write");
        let (summary, _) = report(dir.path(), None).expect("report");
        assert_eq!(summary["waypoints_reached"].as_f64(), Some(9.0));
        let cycle = summary["task_cycle_time_s"].as_f64().expect("cycle time");
        assert!((cycle - 10.0 / 1.5).abs() < 1e-9, "{cycle}");
        let per_cycle = summary["tcp_path_per_cycle_m"].as_f64().expect("path");
        assert!((per_cycle - 2.0).abs() < 1e-9, "{per_cycle}");
        assert!(summary["cycle_time_penalty"].is_null());
        // The baseline: 5 s a cycle, 1.8 m a cycle, 24 waypoints in 20 s.
        let base = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            base.path().join("summary.json"),
            "{\"task_cycle_time_s\": 5.0, \"tcp_path_per_cycle_m\": 1.8, \"waypoints_reached\": 24, \"duration_s\": 20.0}",
        )
        .expect("write");
        let (summary, _) = report(dir.path(), Some(base.path())).expect("report");
        let number = |key: &str| summary[key].as_f64().unwrap_or(f64::NAN);
        assert!((number("cycle_time_penalty") - (10.0 / 1.5 / 5.0 - 1.0)).abs() < 1e-9);
        assert!((number("avoidance_path_m") - 0.2).abs() < 1e-9);
        assert!((number("waypoints_vs_baseline") - 0.75).abs() < 1e-9);
    }

    #[test]
    fn a_folder_without_journals_is_refused_and_bad_lines_are_named_and_counted() {
        let dir = tempfile::tempdir().expect("tempdir");
        assert!(matches!(
            report(dir.path(), None),
            Err(ReportError::NoJournals(_))
        ));
        let good =
            |t: u64| format!("{{\"t_ns\":{t},\"stage\":\"x\",\"event\":\"robot_link_back\"}}");
        // A malformed line in the middle, and the last line torn (no newline: a killed writer).
        std::fs::write(
            dir.path().join("x.journal.jsonl"),
            format!("{}\nnot json\n{}\n{{\"t_ns\":4,\"sta", good(1), good(3)),
        )
        .expect("write");
        let (summary, warnings) = report(dir.path(), None).expect("the run is reported");
        assert_eq!(summary["journal_lines_skipped"], 2, "{summary}");
        assert_eq!(warnings.len(), 2, "{warnings:?}");
        assert!(
            warnings[0].contains("x.journal.jsonl, line 2: not a journal entry"),
            "{warnings:?}"
        );
        assert!(
            warnings[1].contains("x.journal.jsonl, line 4: the last line is torn"),
            "{warnings:?}"
        );
        let merged =
            std::fs::read_to_string(dir.path().join("journal.jsonl")).expect("journal.jsonl");
        assert_eq!(merged.lines().count(), 2, "{merged}");
        assert_eq!(summary["journals_unreadable"], json!([]), "{summary}");
        assert_eq!(
            summary["journal_skipped_lines"][1]["torn"], true,
            "{summary}"
        );
    }

    #[test]
    fn a_journal_that_is_no_regular_file_is_named_and_the_run_reported_from_the_others() {
        let dir = tempfile::tempdir().expect("tempdir");
        std::fs::write(
            dir.path().join("x.journal.jsonl"),
            "{\"t_ns\":1,\"stage\":\"x\",\"event\":\"robot_link_back\"}\n",
        )
        .expect("write");
        // /dev/zero would be read for ever; a folder cannot be read as a file.
        let odd = if std::path::Path::new("/dev/zero").exists() {
            std::os::unix::fs::symlink("/dev/zero", dir.path().join("y.journal.jsonl"))
                .expect("symlink");
            "y.journal.jsonl"
        } else {
            std::fs::create_dir(dir.path().join("y.journal.jsonl")).expect("dir");
            "y.journal.jsonl"
        };
        let (summary, warnings) = report(dir.path(), None).expect("the run is reported");
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(
            warnings[0].contains(odd)
                && warnings[0].contains("not a regular file")
                && warnings[0].ends_with("left out of the report"),
            "{warnings:?}"
        );
        assert_eq!(summary["journals_unreadable"][0]["file"], odd, "{summary}");
        let merged =
            std::fs::read_to_string(dir.path().join("journal.jsonl")).expect("journal.jsonl");
        assert_eq!(merged.lines().count(), 1, "{merged}");
    }
}
