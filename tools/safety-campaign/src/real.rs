//! `--real K`: paths through the real processes. Each path becomes a scenario file (its
//! marker keyframes, occlusions and image noise) that `services/start.sh --sim` plays; the
//! renderer's ground truth (the person's true forearm and hand) and device-io's robot states
//! are read from shared memory while it runs, and every robot state is judged against the
//! truth with the same judge as the lock-step runs.
//!
//! The task's progress is control's task replayed on device-io's robot states (the TCP it
//! reports; a waypoint counts while the arm follows speed commands, as control counts it only
//! when it commands motion), from the arm's first motion, so the stages' start-up, which
//! differs from run to run, does not count. The baseline is one real run without the person
//! ([`no_person_real`], the hand parked as `config/scenarios/no-person.toml` parks it), as
//! long as the longest real path; each path's baseline is its timeline at that path's own time
//! since the arm first moved.

use std::fmt::Write as _;
use std::path::Path;

use glide_control::task::Task;
use glide_harness::{Probe, drain, run_scenario_with, unique_instance};
use glide_separation::truth::axis_at;
use ipc_types::{GroundTruth, RobotMode, RobotState, ServiceNames};
use nalgebra::Vector3;

use crate::judge::{Judge, PathVerdict};
use crate::lockstep::{NO_PERSON_INDEX, World};
use crate::paths::{PathKind, PathSpec};
use crate::task_progress::{ProgressSample, Timeline};

/// The real pipeline's start-up before the arm moves (stages starting, the watchdog's hold,
/// the supervisor's release dwell), s: a path's keyframes are shifted by this, so the hand
/// meets the arm about where the lock-step aimed it.
pub const STARTUP_S: f64 = 3.0;

/// The scenario file for `path`, its times shifted by `shift_s`.
pub fn scenario_toml(path: &PathSpec, shift_s: f64) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "description = \"safety campaign path {} ({} {} at {:.2} m/s)\"",
        path.index,
        path.kind.as_str(),
        path.target,
        path.speed_m_s
    );
    let _ = writeln!(
        s,
        "loop_path = false\n\n[image]\nbackground_gray = 150\nnoise_sigma = {:.2}\nblur_sigma_px = 0.6\n",
        2.0 * path.noise_scale
    );
    // The hand waits at its first keyframe while the pipeline starts.
    let first = path.keyframes.first().map(|k| (0.0, k.1, k.2, k.3, k.4));
    for (t, p, ix, iy, roll) in first.iter().chain(
        path.keyframes
            .iter()
            .map(|k| (k.0 + shift_s, k.1, k.2, k.3, k.4))
            .collect::<Vec<_>>()
            .iter(),
    ) {
        let _ = writeln!(
            s,
            "[[keyframe]]\nt_s = {:.4}\nmarker_in_base_m = [{:.5}, {:.5}, {:.5}]\ninclination_x_rad = {ix:.5}\ninclination_y_rad = {iy:.5}\nroll_rad = {roll:.5}\n",
            t, p[0], p[1], p[2]
        );
    }
    for (a, b) in &path.occlusions {
        let _ = writeln!(
            s,
            "[[occlusion]]\nstart_s = {:.4}\nend_s = {:.4}\n",
            a + shift_s,
            b + shift_s
        );
    }
    s
}

/// Nobody at the table for `duration_s` (the path's own time, before [`STARTUP_S`]): the
/// wearable parked where `config/scenarios/no-person.toml` parks it, on a shelf in the
/// camera's view and out of the arm's reach, so the supervisor sees it and the task runs.
pub fn no_person_real(duration_s: f64) -> PathSpec {
    PathSpec {
        index: NO_PERSON_INDEX,
        kind: PathKind::Approach,
        target: "none",
        speed_m_s: 0.0,
        arrival_s: 0.0,
        duration_s,
        keyframes: vec![(0.0, [0.55, 0.80, 0.05], 0.349, 0.698, 0.0)],
        occlusions: Vec::new(),
        noise_scale: 1.0,
        orientation_drift: false,
        start_in_view: true,
    }
}

/// One real run: the verdict (with the path's own progress, no baseline yet), the task's
/// progress since the arm first moved, and the waypoints control's journal reports.
pub struct RealRun {
    /// The verdict.
    pub verdict: PathVerdict,
    /// The task's progress, replayed on the robot states, from the arm's first motion.
    pub progress: Timeline,
    /// `waypoint_reached` events in control's journal over the whole run (a check of the
    /// replay, which counts from the first motion only).
    pub journal_waypoints: usize,
    /// The reasons of the supervisor's FDCM entries, in order (why a run without the person
    /// stopped).
    pub fdcm_reasons: Vec<String>,
}

/// Control's task (`[control]`'s waypoints and tolerance) replayed on `robot` (in time order):
/// the progress at every state from the first one in which the arm follows speed commands.
/// A waypoint is reached only in such states (control updates its task only when it commands
/// motion); the progress is measured at every state's TCP. Empty if the arm never moved.
pub fn replay_task(world: &World, robot: &[RobotState]) -> anyhow::Result<Timeline> {
    let control = &world.config.control;
    let mut task = Task::new(
        control
            .waypoints_base_m
            .iter()
            .map(|w| Vector3::from(*w))
            .collect(),
        control.waypoint_tolerance_m,
    )
    .map_err(|e| anyhow::anyhow!("[control] waypoints_base_m: {e}"))?;
    let running = |r: &RobotState| r.mode == RobotMode::Running as u32;
    let Some(first) = robot.iter().position(running) else {
        return Ok(Timeline::default());
    };
    let origin_ns = robot[first].stamp.publish_ns;
    let mut timeline = Timeline::with_capacity(robot.len() - first);
    for r in &robot[first..] {
        let tcp = Vector3::from(r.tcp_in_base_m);
        if running(r) {
            task.update(tcp);
        }
        timeline.push(ProgressSample {
            t_s: r.stamp.publish_ns.saturating_sub(origin_ns) as f64 * 1e-9,
            progress_m: task.progress_m(tcp),
            waypoints_reached: task.waypoints_reached(),
        });
    }
    Ok(timeline)
}

/// A workcell file written beside another, removed when dropped: relative paths in it resolve
/// as in the one it was made from.
pub struct DerivedConfig {
    /// Where it is.
    pub path: std::path::PathBuf,
}

impl Drop for DerivedConfig {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// The workcell file `config` with its simulated camera made the webcam `sensor` was measured
/// on: `[camera] intrinsics_file` the bench's lens (`intrinsics_file`, absolute), and
/// `[camera.sim.webcam]` with the model's exposure, readout and latency.
pub fn webcam_config(
    config: &Path,
    intrinsics_file: &Path,
    sensor: &crate::sensor::WebcamSensor,
) -> anyhow::Result<DerivedConfig> {
    let text = std::fs::read_to_string(config)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", config.display()))?;
    let mut doc: toml::Table = text
        .parse()
        .map_err(|e| anyhow::anyhow!("{}: {e}", config.display()))?;
    let intrinsics = std::fs::canonicalize(intrinsics_file).map_err(|e| {
        anyhow::anyhow!(
            "the sensor model's intrinsics {}: {e}",
            intrinsics_file.display()
        )
    })?;
    let camera = doc
        .get_mut("camera")
        .and_then(toml::Value::as_table_mut)
        .ok_or_else(|| anyhow::anyhow!("{}: no [camera]", config.display()))?;
    camera.insert(
        "intrinsics_file".into(),
        toml::Value::String(intrinsics.to_string_lossy().into_owned()),
    );
    let sim = camera
        .get_mut("sim")
        .and_then(toml::Value::as_table_mut)
        .ok_or_else(|| anyhow::anyhow!("{}: no [camera.sim]", config.display()))?;
    let mut webcam = toml::Table::new();
    for (key, value) in [
        ("exposure_s", sensor.exposure_s),
        ("readout_s", sensor.readout_s),
        ("latency_s", sensor.camera_latency_s),
    ] {
        webcam.insert(key.into(), toml::Value::Float(value));
    }
    sim.insert("webcam".into(), toml::Value::Table(webcam));
    let dir = config.parent().unwrap_or(Path::new("."));
    let path = dir.join(format!(".campaign-webcam-{}.toml", std::process::id()));
    std::fs::write(&path, toml::to_string(&doc)?)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(DerivedConfig { path })
}

/// Runs `path` through `services/start.sh --sim` (with the workcell file `config`, or the
/// shipped one) and judges it. `reaction_s` is the true `S_p`'s `T_r`.
pub fn run_real(
    world: &World,
    path: &PathSpec,
    scratch: &Path,
    reaction_s: f64,
    config: Option<&Path>,
) -> anyhow::Result<RealRun> {
    let file = scratch.join(format!("campaign-path-{}.toml", path.index));
    std::fs::write(&file, scenario_toml(path, STARTUP_S))
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", file.display()))?;
    let instance = unique_instance("campaign");
    let names = ServiceNames::new(&instance)?;
    let probe = Probe::new("safety-campaign");
    let robot_sub = probe.subscriber::<RobotState>(&names.robot_state());
    let truth_sub = probe.subscriber::<GroundTruth>(&names.ground_truth());
    let (mut robot, mut truth) = (Vec::new(), Vec::new());
    let seconds = (path.duration_s + STARTUP_S).ceil() as u64 + 1;
    let file_arg = file.to_string_lossy().into_owned();
    let config_arg = config.map(|c| c.to_string_lossy().into_owned());
    let extra: Vec<&str> = config_arg
        .as_deref()
        .map_or(Vec::new(), |c| vec!["--config", c]);
    let run = run_scenario_with(&file_arg, seconds, &instance, &extra, || {
        drain(&robot_sub, &mut robot);
        drain(&truth_sub, &mut truth);
    });
    robot.sort_by_key(|r| r.stamp.publish_ns);
    let samples = glide_harness::truth_samples(&truth);
    anyhow::ensure!(
        samples.len() > 10 && robot.len() > 100,
        "path {}: only {} truths and {} robot states read",
        path.index,
        samples.len(),
        robot.len()
    );
    let still = world.config.separation.ssm.still_joint_speed_rad_s;
    let mut judge = Judge::new(world, path, reaction_s, robot.len() as u64);
    let mut freedrive_since: Option<u64> = Some(robot[0].stamp.publish_ns);
    let mut last_ns = 0;
    for r in &robot {
        let now = r.stamp.publish_ns;
        let running = r.mode == RobotMode::Running as u32;
        if running {
            freedrive_since = None;
        } else if freedrive_since.is_none() {
            freedrive_since = Some(now);
            judge.freedrive_began(now);
        }
        let Some(axis) = axis_at(&samples, now, 100_000_000) else {
            continue;
        };
        let moving = running || r.qd_rad_s.iter().any(|v| v.abs() > still);
        judge.observe(now, &r.q_rad, &r.qd_rad_s, moving, freedrive_since, &axis);
        last_ns = now;
    }
    let mut v = judge.finish(last_ns);
    v.fdcm_entries = run.events("supervisor", "fdcm_entered").count() as u64;
    let progress = replay_task(world, &robot)?;
    crate::task_progress::apply_own(&mut v, &progress);
    if progress.last().is_none() {
        // The arm never moved: no progress, over the run less the start-up the baseline's
        // timeline leaves out, so the ratio is 0 and not missing.
        let span_s = match (robot.first(), robot.last()) {
            (Some(a), Some(b)) => {
                b.stamp.publish_ns.saturating_sub(a.stamp.publish_ns) as f64 * 1e-9
            }
            _ => 0.0,
        };
        v.progress_window_s = (span_s - STARTUP_S).max(0.0);
    }
    Ok(RealRun {
        verdict: v,
        progress,
        journal_waypoints: run.events("control", "waypoint_reached").count(),
        fdcm_reasons: run
            .events("supervisor", "fdcm_entered")
            .filter_map(|e| e.event.fdcm_reason())
            .map(ipc_types::fdcm_reason::describe)
            .collect(),
    })
}
