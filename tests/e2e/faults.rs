//! The fault-injection suite: faults in each of the six processes of a running simulated
//! workcell (`services/start.sh --sim`, the watchdog launching every stage), each asserting that
//! the robot goes to FDCM within a bound, the faulty stage is back when it crashed, no other
//! stage restarted, FDCM is released only after the hold time, the task resumes, and the
//! journal tells the story in order.
//!
//! Bounds are generous (a loaded 2-core machine); the real figures come from
//! `tools/fault-bench`, reported in BENCHMARKS.md.

use std::time::Duration;

use glide_harness::pipeline::{Finished, Pipeline, processes_of, send};
use glide_harness::{ActionKind, Event, is_action, serial, shm_files, unique_instance};
use ipc_types::{RobotMode, StageId, fdcm_reason, monotonic_now_ns};

/// A fault must bring the arm to FDCM within this, ns (measured: well under 0.3 s).
const FDCM_BOUND_NS: u64 = 1_500_000_000;
/// The shipped config's watchdog.hold_s, ns.
const HOLD_NS: u64 = 1_000_000_000;
const LONG: Duration = Duration::from_secs(30);
/// Config edits for a pipeline without `--sim` (a recorded camera): the arm and the wearable
/// simulated inside device-io instead of by the hardware simulators.
const IN_PROCESS_ROBOT: (&str, &str) = ("driver = \"rtde\"", "driver = \"in-process\"");
const IN_PROCESS_WEARABLE: (&str, &str) = ("driver = \"serial\"", "driver = \"in-process\"");

/// One injected fault, for the journal checks after the run.
struct Phase {
    name: &'static str,
    stage: StageId,
    fault_ns: u64,
    restarted: bool,
}

fn fault_env(stage: StageId, dir: &std::path::Path) -> Vec<(String, String)> {
    vec![(
        glide_runtime::fault::FaultPlan::variable(stage),
        format!(
            "exit-while={},stall-while={},stall-s=0.4",
            dir.join("exit").display(),
            dir.join("stall").display()
        ),
    )]
}

fn pid_of(p: &Pipeline, stage: StageId) -> u32 {
    let pid = if stage == StageId::Watchdog {
        p.watchdog_pid
    } else {
        p.pid(stage)
    };
    pid.unwrap_or_else(|| panic!("no pid for {stage}"))
}

/// Asserts the arm was in freedrive within the bound after `fault_ns`, and stayed out of
/// Running for at least the hold time.
fn assert_fdcm_after(p: &mut Pipeline, what: &str, fault_ns: u64, bound_ns: u64) {
    p.wait_until(&format!("freedrive after {what}"), LONG, |p| {
        p.first_freedrive_after(fault_ns).is_some()
    });
    let first = p
        .first_freedrive_after(fault_ns)
        .map_or(0, |s| s.publish_ns);
    assert!(
        first - fault_ns <= bound_ns,
        "{what}: freedrive {:.3} s after the fault (bound {:.1} s)",
        (first - fault_ns) as f64 / 1e9,
        bound_ns as f64 / 1e9
    );
}

/// Waits for the release, checks it came no earlier than a hold time after the fault, and
/// that no stage other than `restarted` changed its pid.
fn assert_recovered(
    p: &mut Pipeline,
    what: &str,
    fault_ns: u64,
    pids_before: &[(StageId, Option<u32>)],
    restarted: Option<StageId>,
) {
    p.wait_released_and_moving(LONG, what);
    // The release of the override this fault raised (a transient freedrive of the pipeline's
    // own checks before it does not count).
    let raised = p
        .first_forced_after(fault_ns)
        .unwrap_or_else(|| panic!("{what}: the watchdog never forced FDCM"));
    // Device-io obeys the override on its next cycle: the release is the first Running state
    // after the freedrive that followed it (a cycle already under way may still say Running).
    let obeyed = p
        .first_freedrive_after(raised)
        .map_or(u64::MAX, |s| s.publish_ns);
    let first_running = p
        .robot
        .iter()
        .find(|s| s.publish_ns > obeyed && s.mode == Some(RobotMode::Running))
        .map_or(u64::MAX, |s| s.publish_ns);
    assert!(
        first_running < u64::MAX,
        "{what}: never running again after the override"
    );
    assert!(
        first_running - fault_ns >= HOLD_NS,
        "{what}: released {:.3} s after the fault, before a hold time",
        (first_running - fault_ns) as f64 / 1e9
    );
    for (stage, before) in pids_before {
        let now = p.pid(*stage);
        if Some(*stage) == restarted {
            assert_ne!(now, *before, "{what}: {stage} was not restarted");
            assert!(now.is_some(), "{what}: {stage} is not running");
        } else {
            assert_eq!(
                now, *before,
                "{what}: {stage} restarted though it was healthy"
            );
        }
    }
}

fn kill(p: &mut Pipeline, stage: StageId, phases: &mut Vec<Phase>) {
    let before = p.stage_pids();
    let fault_ns = monotonic_now_ns();
    send(pid_of(p, stage), libc::SIGKILL);
    // Device-io is the robot's driver: the program's own watchdog stops the arm, and the
    // restarted device-io (which connects and re-arms the program first) must bring it to
    // freedrive.
    let bound = if stage == StageId::DeviceIo {
        5_000_000_000
    } else {
        FDCM_BOUND_NS
    };
    assert_fdcm_after(p, &format!("SIGKILL of {stage}"), fault_ns, bound);
    let restarted = (stage != StageId::Watchdog).then_some(stage);
    if stage == StageId::Watchdog {
        let old = p.watchdog_pid;
        p.wait_until("a new watchdog", LONG, |p| {
            p.watchdog_pid.is_some() && p.watchdog_pid != old
        });
    }
    assert_recovered(
        p,
        &format!("SIGKILL of {stage}"),
        fault_ns,
        &before,
        restarted,
    );
    phases.push(Phase {
        name: "sigkill",
        stage,
        fault_ns,
        restarted: restarted.is_some(),
    });
}

fn stop_cont(p: &mut Pipeline, stage: StageId, stopped: Duration, phases: &mut Vec<Phase>) {
    let before = p.stage_pids();
    let pid = pid_of(p, stage);
    let fault_ns = monotonic_now_ns();
    send(pid, libc::SIGSTOP);
    p.watch_for(stopped);
    send(pid, libc::SIGCONT);
    let what = format!("SIGSTOP of {stage} for {stopped:?}");
    let hung = stopped > Duration::from_millis(1500) && stage != StageId::Watchdog;
    // A stopped device-io publishes nothing, and the program's own watchdog stops the arm; after
    // SIGCONT device-io re-arms the program and puts the arm in freedrive within the bound.
    let bound = if stage == StageId::DeviceIo {
        stopped.as_nanos() as u64 + FDCM_BOUND_NS
    } else {
        FDCM_BOUND_NS
    };
    assert_fdcm_after(p, &what, fault_ns, bound);
    assert_recovered(p, &what, fault_ns, &before, hung.then_some(stage));
    if stage == StageId::Watchdog {
        assert_eq!(
            p.watchdog_pid,
            Some(pid),
            "{what}: the watchdog was replaced"
        );
    }
    phases.push(Phase {
        name: if hung { "hung" } else { "sigstop" },
        stage,
        fault_ns,
        restarted: hung,
    });
}

fn slow(p: &mut Pipeline, stage: StageId, phases: &mut Vec<Phase>) {
    let before = p.stage_pids();
    let flag = p.path("faults/stall");
    let fault_ns = monotonic_now_ns();
    std::fs::write(&flag, b"").expect("stall flag");
    p.watch_for(Duration::from_millis(2000));
    let what = format!("{stage} stalling 0.4 s per heartbeat");
    assert_fdcm_after(p, &what, fault_ns, FDCM_BOUND_NS);
    std::fs::remove_file(&flag).expect("stall flag");
    assert_recovered(p, &what, fault_ns, &before, None);
    phases.push(Phase {
        name: "slow",
        stage,
        fault_ns,
        restarted: false,
    });
}

fn crash_loop(p: &mut Pipeline, stage: StageId, phases: &mut Vec<Phase>) {
    let before = p.stage_pids();
    let flag = p.path("faults/exit");
    std::fs::write(&flag, b"").expect("exit flag");
    let fault_ns = monotonic_now_ns();
    send(pid_of(p, stage), libc::SIGKILL);
    p.watch_for(Duration::from_millis(4500));
    let what = format!("{stage} exiting at once on every start");
    if stage != StageId::DeviceIo {
        assert_fdcm_after(p, &what, fault_ns, FDCM_BOUND_NS);
    }
    // FDCM holds through the whole loop: nothing runs.
    let now = monotonic_now_ns();
    let running: Vec<_> = p
        .robot_between(fault_ns + FDCM_BOUND_NS, now)
        .filter(|s| s.mode == Some(RobotMode::Running))
        .collect();
    assert!(
        running.is_empty(),
        "{what}: the arm ran during the crash loop: {running:?}"
    );
    if stage == StageId::DeviceIo {
        assert!(
            p.robot_between(fault_ns + FDCM_BOUND_NS, now)
                .next()
                .is_none(),
            "no device-io, no robot state"
        );
    }
    std::fs::remove_file(&flag).expect("exit flag");
    if stage == StageId::DeviceIo {
        // The device-io that finally starts never moves the arm before the release: its first
        // state is the program standing still (it starts stopped and is re-armed by the stop
        // command), and freedrive follows within the bound.
        p.wait_until("device-io back", LONG, |p| {
            p.robot.iter().any(|s| s.publish_ns > now)
        });
        let first = *p
            .robot
            .iter()
            .find(|s| s.publish_ns > now)
            .expect("a state");
        assert!(
            matches!(first.mode, Some(RobotMode::Freedrive | RobotMode::Stopped)),
            "{what}: the restarted device-io started in {:?}",
            first.mode
        );
        assert_fdcm_after(p, &what, first.publish_ns, FDCM_BOUND_NS);
    }
    if stage == StageId::Watchdog {
        let old = p.watchdog_pid;
        p.wait_until("the watchdog back after its crash loop", LONG, |p| {
            p.watchdog_pid.is_some() && p.watchdog_pid != old
        });
    }
    assert_recovered(
        p,
        &what,
        fault_ns,
        &before,
        (stage != StageId::Watchdog).then_some(stage),
    );
    phases.push(Phase {
        name: "crash-loop",
        stage,
        fault_ns,
        restarted: stage != StageId::Watchdog,
    });
}

/// `start.sh --status` on the running pipeline: a row per stage with its state and its pid
/// from the run folder, and at least `min_restarts` for the given stages (0 for the rest).
fn assert_status_view(p: &Pipeline, min_restarts: &[(StageId, u32)]) {
    let out = glide_harness::start_sh_status(&p.instance)
        .output()
        .expect("start.sh --status");
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("override released"), "{text}");
    for (stage, pid) in p.stage_pids() {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("{stage} ")))
            .unwrap_or_else(|| panic!("no row for {stage}: {text}"));
        let cols: Vec<&str> = row.split_whitespace().collect();
        assert_eq!(cols[1], "healthy", "{row}");
        assert_eq!(cols[2].parse::<u32>().ok(), pid, "{row}");
        let restarts: u32 = cols[3].parse().expect("restarts column");
        let min = min_restarts
            .iter()
            .find(|(s, _)| *s == stage)
            .map_or(0, |(_, n)| *n);
        assert!(
            if min == 0 {
                restarts == 0
            } else {
                restarts >= min
            },
            "{stage}: {restarts} restarts: {row}"
        );
        assert!(row.contains(" ms "), "a heartbeat age in ms: {row}");
        assert!(row.ends_with("  ok"), "its journal written: {row}");
    }
    assert!(text.contains("\nwatchdog journal: ok\n"), "{text}");
}

/// The journal checks for every phase.
fn assert_journal(run: &Finished, phases: &[Phase]) {
    for (i, phase) in phases.iter().enumerate() {
        let s = phase.stage.as_str();
        let until = phases.get(i + 1).map_or(u64::MAX, |n| n.fault_ns);
        let end = run.index_at(until);
        let context = format!("{} of {s}", phase.name);
        let story: Vec<(&str, &str, Option<&str>)> = match (phase.stage, phase.name) {
            (StageId::Watchdog, "sigkill" | "crash-loop") => vec![
                ("device-io", "robot_action", None),
                ("watchdog", "stage_started", None),
                ("watchdog", "stage_adopted", Some("device-io")),
                ("watchdog", "override_lifted", None),
            ],
            (StageId::Watchdog, _) => vec![
                ("watchdog", "watchdog_late", None),
                ("watchdog", "override_raised", Some("watchdog")),
                ("watchdog", "override_lifted", None),
            ],
            (_, "sigkill" | "crash-loop") => vec![
                ("watchdog", "stage_exited", Some(s)),
                ("watchdog", "override_raised", Some(s)),
                ("watchdog", "stage_launched", Some(s)),
                ("watchdog", "stage_healthy", Some(s)),
                ("watchdog", "override_lifted", None),
            ],
            (_, "hung") => vec![
                ("watchdog", "missed_deadline", Some(s)),
                ("watchdog", "override_raised", Some(s)),
                ("watchdog", "stage_killed", Some(s)),
                ("watchdog", "stage_launched", Some(s)),
                ("watchdog", "stage_healthy", Some(s)),
                ("watchdog", "override_lifted", None),
            ],
            _ => vec![
                ("watchdog", "missed_deadline", Some(s)),
                ("watchdog", "override_raised", Some(s)),
                ("watchdog", "stage_healthy", Some(s)),
                ("watchdog", "override_lifted", None),
            ],
        };
        let steps = run.assert_story(phase.fault_ns, &story);
        assert!(
            steps.iter().all(|&i| i < end),
            "{context}: the story spills into the next phase"
        );
        let lifted = steps[steps.len() - 1];
        // Device-io put the arm in freedrive between the fault and the release, and moved it
        // again only after.
        let journal = &run.journal;
        let freedrive = (run.index_at(phase.fault_ns)..lifted).any(|i| {
            journal[i].stage == "device-io" && is_action(&journal[i], ActionKind::Freedrive)
        });
        // After the override, the stages' own checks may hold freedrive a little longer, for
        // these reasons alone, never one about the person: the supervisor's deliberate release
        // (the arm still for its dwell) and, after a stall, the late reaction it measured until
        // the next frame's is measured; the override and stale inputs still reported while the
        // pipeline's newest messages catch up; and device-io's hold of its own reasons (a stale
        // command or override, the wearable link, a new connection's stream not yet watched for
        // a second) for the watchdog's hold time. Then the arm moves.
        let recovering = fdcm_reason::RELEASE_PENDING
            | fdcm_reason::PIPELINE_LATE
            | fdcm_reason::STARTING
            | fdcm_reason::OVERRIDE
            | fdcm_reason::SAFETY_STALE
            | fdcm_reason::ROBOT_STATE_STALE
            | fdcm_reason::HAND_STALE
            | glide_device_io::guard::OWN_REASONS;
        let release_pending = |i: usize| matches!(journal[i].event, Event::RobotAction { action: ActionKind::Freedrive, reason } if reason != 0 && reason & !recovering == 0);
        let joint_speed_at = (lifted..end)
            .filter(|&i| {
                journal[i].stage == "device-io"
                    && matches!(journal[i].event, Event::RobotAction { .. })
            })
            .find(|&i| !release_pending(i));
        assert!(
            freedrive || phase.stage == StageId::DeviceIo,
            "{context}: no freedrive at device-io before the release"
        );
        let next_actions: Vec<String> = (lifted..end)
            .filter(|&i| journal[i].stage == "device-io")
            .take(6)
            .map(|i| journal[i].to_line())
            .collect();
        assert!(
            joint_speed_at.is_some_and(|j| is_action(&journal[j], ActionKind::JointSpeed)),
            "{context}: the arm did not move again after the release; device-io then: {next_actions:?}"
        );
        // Only the faulty stage was launched again.
        let launched: Vec<&str> = journal[run.index_at(phase.fault_ns)..end]
            .iter()
            .filter_map(|e| match &e.event {
                Event::StageLaunched { subject, .. } => Some(subject.as_str()),
                _ => None,
            })
            .collect();
        if phase.restarted {
            assert!(
                !launched.is_empty() && launched.iter().all(|l| *l == s),
                "{context}: launched {launched:?}"
            );
        } else {
            assert!(launched.is_empty(), "{context}: launched {launched:?}");
        }
        if phase.name == "crash-loop" && phase.stage != StageId::Watchdog {
            let delays: Vec<f64> = journal[run.index_at(phase.fault_ns)..end]
                .iter()
                .filter_map(|e| match &e.event {
                    Event::BackingOff { subject, delay_ms } if subject == s => Some(*delay_ms),
                    _ => None,
                })
                .collect();
            assert!(
                delays.len() >= 3 && delays.windows(2).all(|w| w[1] > w[0]),
                "{context}: back-off did not grow: {delays:?}"
            );
        }
        if phase.stage == StageId::Watchdog && matches!(phase.name, "sigkill" | "crash-loop") {
            let stale = journal[run.index_at(phase.fault_ns)..lifted]
                .iter()
                .any(|e| {
                    e.stage == "device-io"
                        && e.event
                            .fdcm_reason()
                            .is_some_and(|r| r & fdcm_reason::WATCHDOG_STALE != 0)
                });
            assert!(
                stale,
                "{context}: device-io did not report the watchdog stale"
            );
        }
    }
}

/// Every fault that applies to `stage`, one after the other on one pipeline.
fn faults_of(stage: StageId) {
    let _serial = serial();
    let instance = unique_instance(&format!("fault-{}", stage.as_str()));
    let dir = tempfile::tempdir().expect("run dir");
    std::fs::create_dir_all(dir.path().join("faults")).expect("faults dir");
    let env = fault_env(stage, &dir.path().join("faults"));
    let mut p = Pipeline::start_in(dir, "no-person", &instance, None, &env);
    assert_status_view(&p, &[]);
    let mut phases = Vec::new();
    kill(&mut p, stage, &mut phases);
    // Longer than the deadline (0.2 s), well short of the restart limit (1 s).
    stop_cont(&mut p, stage, Duration::from_millis(400), &mut phases);
    if stage != StageId::Watchdog {
        stop_cont(&mut p, stage, Duration::from_millis(2500), &mut phases);
    }
    slow(&mut p, stage, &mut phases);
    crash_loop(&mut p, stage, &mut phases);
    // The health view counts the restarts: a kill, a hang and a crash loop of at least three.
    if stage != StageId::Watchdog {
        assert_status_view(&p, &[(stage, 5)]);
    }
    let run = p.stop();
    assert_eq!(run.code, Some(0), "start.sh exit code:\n{}", run.output);
    if stage == StageId::Watchdog {
        // The first restart of a dead watchdog waits the config's initial back-off.
        let initial_s = glide_config::WorkcellConfig::load(&glide_harness::workcell_config())
            .expect("shipped config")
            .watchdog
            .backoff_initial_s;
        assert!(
            run.output
                .contains(&format!("restarting it in {initial_s} s")),
            "{}",
            run.output
        );
    }
    assert_journal(&run, &phases);
    assert!(
        processes_of(&instance).is_empty(),
        "left running: {:?}",
        processes_of(&instance)
    );
}

#[test]
fn camera_faults() {
    faults_of(StageId::Camera);
}

#[test]
fn detector_faults() {
    faults_of(StageId::Detector);
}

#[test]
fn supervisor_faults() {
    faults_of(StageId::Supervisor);
}

#[test]
fn control_faults() {
    faults_of(StageId::Control);
}

#[test]
fn device_io_faults() {
    faults_of(StageId::DeviceIo);
}

#[test]
fn watchdog_faults() {
    faults_of(StageId::Watchdog);
}

#[test]
fn everything_sigkilled_then_a_fresh_start_works_and_leaves_no_shared_memory() {
    let _serial = serial();
    let shm_before = shm_files();
    let instance = unique_instance("fault-all");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    let mut pids: Vec<u32> = p
        .stage_pids()
        .into_iter()
        .filter_map(|(_, pid)| pid)
        .collect();
    pids.push(pid_of(&p, StageId::Watchdog));
    pids.push(p.start_sh_pid());
    assert_eq!(pids.len(), 7);
    for pid in &pids {
        send(*pid, libc::SIGKILL);
    }
    let _ = p.stop_with(0); // reaps start.sh
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        processes_of(&instance).is_empty(),
        "still running: {:?}",
        processes_of(&instance)
    );
    assert!(
        shm_files().len() > shm_before.len(),
        "SIGKILL left no stale shared memory to clean up"
    );
    drop(p); // and the test's own node

    let mut fresh = Pipeline::start("no-person", &instance, None, &[]);
    fresh.watch_for(Duration::from_secs(2));
    let run = fresh.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    assert!(
        run.events("watchdog", "stage_launched")
            .all(|e| matches!(e.event, Event::StageLaunched { restarts: 0, .. }))
    );
    assert!(processes_of(&instance).is_empty());
    let left: Vec<_> = shm_files()
        .into_iter()
        .filter(|f| !shm_before.contains(f))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

#[test]
fn the_camera_source_failing_forces_fdcm_and_a_returning_source_is_picked_up() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    let frames = dir.path().join("frames");
    let video = dir.path().join("clip.avi");
    std::fs::create_dir_all(&frames).expect("frames folder");
    glide_harness::write_marker_frames(&frames, &video, 90);
    let frames_s = frames.display().to_string();
    // config_with makes the shipped relative path absolute; that is what is replaced.
    let shipped_path = format!(
        "path = \"{}/../recordings/session.mp4\"",
        glide_harness::repo_root().join("config").display()
    );
    let config = glide_harness::config_with(
        dir.path(),
        // A recorded camera on the desk: no hardware simulators run (no --sim), so the arm and the
        // wearable are simulated inside device-io.
        &[
            ("source = \"sim\"", "source = \"file\""),
            (shipped_path.as_str(), &format!("path = \"{frames_s}\"")),
            ("loop_playback = false", "loop_playback = true"),
            IN_PROCESS_ROBOT,
            IN_PROCESS_WEARABLE,
        ],
    );
    let instance = unique_instance("fault-source");
    let run_dir = tempfile::tempdir().expect("run dir");
    let mut p = start_file_pipeline(run_dir, &instance, &config);
    let before = p.stage_pids();
    // The "device" goes away: the folder of frames disappears under the running camera.
    let gone = dir.path().join("frames-gone");
    let fault_ns = monotonic_now_ns();
    std::fs::rename(&frames, &gone).expect("hide frames");
    p.wait_until("the camera failing", LONG, |p| {
        p.pid(StageId::Camera) != before[0].1
    });
    p.wait_until("freedrive after the source failed", LONG, |p| {
        p.override_
            .is_some_and(|o| o.force_fdcm == 1 && o.stage == StageId::Camera as u32)
    });
    p.watch_for(Duration::from_secs(2));
    std::fs::rename(&gone, &frames).expect("restore frames");
    p.wait_until("the camera back", LONG, |p| {
        p.pid(StageId::Camera).is_some()
    });
    p.watch_for(Duration::from_secs(2));
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    run.assert_story(
        fault_ns,
        &[
            ("watchdog", "stage_exited", Some("camera")),
            ("watchdog", "override_raised", Some("camera")),
            ("watchdog", "backing_off", Some("camera")),
            ("watchdog", "stage_launched", Some("camera")),
            ("watchdog", "stage_healthy", Some("camera")),
        ],
    );
    let exits: Vec<_> = run
        .events("watchdog", "stage_exited")
        .filter(|e| e.event.subject() == Some("camera"))
        .collect();
    assert!(
        exits
            .iter()
            .all(|e| !matches!(&e.event, Event::StageExited { how, .. } if how == "exit code 0")),
        "{exits:?}"
    );
    for (stage, pid) in &before[1..] {
        assert!(
            run.events("watchdog", "stage_launched")
                .filter(|e| e.event.subject() == Some(stage.as_str()))
                .count()
                == 1,
            "{stage} (pid {pid:?}) restarted"
        );
    }

    // A file that ends (no loop): the camera finishes, is not restarted, FDCM stays.
    let config = glide_harness::config_with(
        dir.path(),
        &[
            ("source = \"sim\"", "source = \"file\""),
            (
                shipped_path.as_str(),
                &format!("path = \"{}\"", video.display()),
            ),
            IN_PROCESS_ROBOT,
            IN_PROCESS_WEARABLE,
        ],
    );
    let instance = unique_instance("fault-file-end");
    let mut p = start_file_pipeline(tempfile::tempdir().expect("run dir"), &instance, &config);
    p.wait_until("the file ending", LONG, |p| {
        p.override_
            .is_some_and(|o| o.force_fdcm == 1 && o.stage == StageId::Camera as u32)
    });
    let ended_ns = monotonic_now_ns();
    p.watch_for(Duration::from_secs(2));
    assert!(
        p.robot_between(ended_ns + FDCM_BOUND_NS, monotonic_now_ns())
            .all(|s| s.mode == Some(RobotMode::Freedrive)),
        "the arm ran after the camera finished"
    );
    assert_eq!(
        p.pid(StageId::Camera),
        None,
        "a finished camera is not restarted"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    run.assert_story(
        0,
        &[
            ("watchdog", "stage_exited", Some("camera")),
            ("watchdog", "stage_finished", Some("camera")),
            ("watchdog", "override_raised", Some("camera")),
        ],
    );
    assert_eq!(
        run.events("watchdog", "stage_launched").count(),
        5,
        "nothing restarted"
    );
}

/// A file-source pipeline: the robot need not be released (the recorded hand may be close).
fn start_file_pipeline(
    dir: tempfile::TempDir,
    instance: &str,
    config: &std::path::Path,
) -> Pipeline {
    Pipeline::start_unreleased(dir, instance, config)
}

/// Runs start.sh to its end with `config`; returns (exit code, output, run folder).
fn start_sh_to_end(
    config: &std::path::Path,
    instance: &str,
) -> (Option<i32>, String, tempfile::TempDir) {
    let (code, text, run_dir, _) = start_sh_with(
        &[
            "--duration",
            "5",
            "--config",
            config.to_str().expect("utf-8"),
        ],
        instance,
    );
    (code, text, run_dir)
}

#[test]
fn a_missing_or_non_executable_stage_binary_is_named_and_nothing_starts() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    let not_executable = dir.path().join("glide-detector");
    std::fs::write(&not_executable, b"#!/bin/sh\n").expect("file");
    for (binary, needle) in [
        ("/nonexistent/glide-detector", "does not exist"),
        (
            not_executable.to_str().expect("utf-8"),
            "is not an executable file",
        ),
    ] {
        let config = glide_harness::config_with(
            dir.path(),
            &[(
                "binary = \"glide-detector\"",
                &format!("binary = \"{binary}\""),
            )],
        );
        let instance = unique_instance("bad-binary");
        let (code, output, run_dir) = start_sh_to_end(&config, &instance);
        assert_eq!(code, Some(2), "{output}");
        assert!(
            output.contains(binary)
                && output.contains(needle)
                && output.contains("stages.detector.binary"),
            "{output}"
        );
        assert!(!output.contains("panicked"), "{output}");
        // Not half-way: no stage was started.
        for stage in ["device-io", "supervisor", "control", "detector", "camera"] {
            assert!(
                !run_dir.path().join(format!("{stage}.log")).exists(),
                "{stage} was started: {output}"
            );
        }
        assert!(processes_of(&instance).is_empty());
    }
}

#[test]
fn the_status_view_says_when_no_pipeline_runs() {
    let instance = unique_instance("nobody");
    let out = glide_harness::start_sh_status(&instance)
        .output()
        .expect("start.sh --status");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("no watchdog of instance '{instance}' is running")),
        "{stderr}"
    );
}

#[test]
fn a_second_pipeline_of_a_running_instance_is_refused() {
    let _serial = serial();
    let instance = unique_instance("twice");
    let p = Pipeline::start("no-person", &instance, None, &[]);
    let (code, output, run_dir) = start_sh_to_end(&glide_harness::workcell_config(), &instance);
    assert_eq!(code, Some(1), "{output}");
    assert!(
        output.contains(&format!(
            "a pipeline of instance '{instance}' is already running"
        )),
        "{output}"
    );
    assert!(
        !run_dir.path().join("camera.log").exists(),
        "the second pipeline started stages"
    );
    let before: Vec<_> = p.stage_pids();
    assert!(
        before.iter().all(|(_, pid)| pid.is_some()),
        "the first pipeline lost a stage"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    assert_eq!(
        run.events("watchdog", "stage_launched").count(),
        5,
        "the first pipeline restarted a stage"
    );
}

#[test]
fn a_deadline_shorter_than_the_stage_period_is_refused() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    let config = glide_harness::config_with(
        dir.path(),
        &[(
            "deadline_s = 0.2\nbinary = \"glide-control\"",
            "deadline_s = 0.01\nbinary = \"glide-control\"",
        )],
    );
    let instance = unique_instance("bad-deadline");
    let (code, output, _run_dir) = start_sh_to_end(&config, &instance);
    assert_eq!(code, Some(2), "{output}");
    assert!(
        output.contains("stages.control.deadline_s")
            && output.contains("more than stages.control.heartbeat_period_s"),
        "{output}"
    );
    assert!(processes_of(&instance).is_empty());
}

#[test]
fn signals_twice_or_during_start_up_leave_no_orphans_and_no_shared_memory() {
    let _serial = serial();
    let shm_before = shm_files();
    for (first_after, second_after) in [
        (Duration::from_millis(150), Duration::from_millis(30)),
        (Duration::from_millis(700), Duration::from_millis(5)),
        (Duration::from_millis(3000), Duration::from_millis(200)),
    ] {
        let instance = unique_instance("signals");
        let run_dir = tempfile::tempdir().expect("run dir");
        let mut child = glide_harness::start_sh(&instance, run_dir.path())
            .arg("--sim")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("start.sh");
        std::thread::sleep(first_after);
        send(child.id(), libc::SIGINT);
        std::thread::sleep(second_after);
        send(child.id(), libc::SIGTERM);
        let started = std::time::Instant::now();
        let status = loop {
            if let Ok(Some(s)) = child.try_wait() {
                break s;
            }
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "start.sh did not stop"
            );
            std::thread::sleep(Duration::from_millis(20));
        };
        assert!(
            status.code().is_some(),
            "start.sh died of a signal: {status:?}"
        );
        std::thread::sleep(Duration::from_millis(200));
        assert!(
            processes_of(&instance).is_empty(),
            "orphans after signals at {first_after:?}+{second_after:?}: {:?}",
            processes_of(&instance)
        );
    }
    let left: Vec<_> = shm_files()
        .into_iter()
        .filter(|f| !shm_before.contains(f))
        .collect();
    assert!(left.is_empty(), "shared memory left behind: {left:?}");
}

/// Only the owner publishes: on a running pipeline, a second publisher on `robot_cmd` and on
/// `override` is refused by iceoryx2's own limit, and a second control stage started by hand
/// refuses to start, naming the process that owns its services; the pipeline runs on.
#[test]
fn a_second_publisher_of_a_safety_service_is_refused() {
    use iceoryx2::port::publisher::PublisherCreateError;
    use ipc_types::{Override, RobotCommand, ServiceNames};

    let _serial = serial();
    let instance = unique_instance("e2e-one-publisher");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    p.wait_released_and_moving(Duration::from_secs(60), "the start");
    let names = ServiceNames::new(&instance).expect("instance");
    let probe = glide_harness::Probe::new("e2e-intruder");
    let commands =
        glide_runtime::stage::open_pubsub::<RobotCommand>(&probe.node, &names.robot_cmd())
            .expect("robot_cmd service");
    assert!(
        matches!(
            commands.publisher_builder().create(),
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers)
        ),
        "a second publisher on {} was admitted",
        names.robot_cmd()
    );
    let override_ = glide_runtime::stage::open_pubsub::<Override>(&probe.node, &names.override_())
        .expect("override service");
    assert!(
        matches!(
            override_.publisher_builder().create(),
            Err(PublisherCreateError::ExceedsMaxSupportedPublishers)
        ),
        "a second publisher on {} was admitted",
        names.override_()
    );

    let control_pid = pid_of(&p, StageId::Control);
    let config = glide_harness::workcell_config();
    let output = glide_harness::run_to_end(
        &glide_harness::bin("glide-control"),
        &[
            "--config",
            config.to_str().expect("utf-8"),
            "--instance",
            &instance,
        ],
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(
        output.status.code(),
        Some(1),
        "a second control must refuse to start: {stderr}"
    );
    assert!(
        stderr.contains("already published by") && stderr.contains(&format!("pid {control_pid}")),
        "the refusal names the owner (pid {control_pid}): {stderr}"
    );

    // The running pipeline never noticed.
    assert_eq!(
        p.pid(StageId::Control),
        Some(control_pid),
        "control was not restarted"
    );
    p.wait_released_and_moving(Duration::from_secs(30), "after the intruders");
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
}

/// Runs `start.sh --sim` with extra arguments to its end; returns (exit code, output, run
/// folder, seconds it took).
fn start_sh_with(args: &[&str], instance: &str) -> (Option<i32>, String, tempfile::TempDir, f64) {
    let run_dir = tempfile::tempdir().expect("run dir");
    let t0 = std::time::Instant::now();
    let out = glide_harness::start_sh(instance, run_dir.path())
        .arg("--sim")
        .args(args)
        .output()
        .expect("start.sh");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.code(), text, run_dir, t0.elapsed().as_secs_f64())
}

/// Configuration errors stop the start: an unknown scenario and a missing intrinsics file each
/// end start.sh with exit code 2 within 10 s, the console naming the file, and no stage left
/// running (none was started).
#[test]
fn an_unknown_scenario_or_a_missing_intrinsics_file_stops_the_start() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    let no_intrinsics = glide_harness::config_with(
        dir.path(),
        &[("camera-sim-720p.yaml\"", "nonexistent-camera.yaml\"")],
    );
    let cases: [(Vec<&str>, &[&str]); 2] = [
        (
            vec!["--duration", "30", "--scenario", "nosuch"],
            &["camera.sim.scenario", "nosuch.toml", "does not exist"],
        ),
        (
            vec![
                "--duration",
                "30",
                "--config",
                no_intrinsics.to_str().expect("utf-8"),
            ],
            &["camera.intrinsics_file", "nonexistent-camera.yaml"],
        ),
    ];
    for (args, needles) in cases {
        let instance = unique_instance("bad-file");
        let (code, output, run_dir, took_s) = start_sh_with(&args, &instance);
        assert_eq!(code, Some(2), "{args:?}: {output}");
        for needle in needles {
            assert!(
                output.contains(needle),
                "{args:?}: the console lacks {needle:?}: {output}"
            );
        }
        assert!(
            took_s < 10.0,
            "{args:?}: start.sh took {took_s:.1} s to refuse"
        );
        assert!(!output.contains("panicked"), "{output}");
        for stage in ["device-io", "supervisor", "control", "detector", "camera"] {
            assert!(
                !run_dir.path().join(format!("{stage}.log")).exists(),
                "{stage} was started: {output}"
            );
        }
        assert!(
            processes_of(&instance).is_empty(),
            "{:?}",
            processes_of(&instance)
        );
    }
}

/// A stage that refuses its configuration while the pipeline runs (its restart finds the
/// scenario file gone: exit code 2) is not restarted again: the pipeline is brought down with
/// FDCM first, its message is on the console, and start.sh exits 2.
#[test]
fn a_stage_refusing_its_config_at_a_restart_brings_the_pipeline_down_with_exit_code_2() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    let scenario = dir.path().join("vanishing.toml");
    std::fs::copy(
        glide_harness::repo_root().join("config/scenarios/no-person.toml"),
        &scenario,
    )
    .expect("scenario copy");
    let instance = unique_instance("e2e-refuse");
    let mut p = Pipeline::start(scenario.to_str().expect("utf-8"), &instance, None, &[]);
    p.wait_released_and_moving(Duration::from_secs(60), "the start");
    std::fs::remove_file(&scenario).expect("remove the scenario");
    let camera = pid_of(&p, StageId::Camera);
    let fault_ns = monotonic_now_ns();
    send(camera, libc::SIGKILL);
    let journal = p.path("watchdog.journal.jsonl");
    p.wait_until(
        "the watchdog to stop the pipeline",
        Duration::from_secs(60),
        |_| {
            // The file is being written: a line cut short is not read yet.
            let events: Vec<Event> = std::fs::read_to_string(&journal)
                .unwrap_or_default()
                .lines()
                .filter_map(|l| glide_harness::Entry::parse(l).ok())
                .map(|e| e.event)
                .collect();
            events
                .iter()
                .any(|e| matches!(e, Event::ConfigRefused { .. }))
                && events.iter().any(|e| matches!(e, Event::StageStopped(_)))
        },
    );
    assert!(
        p.first_forced_after(fault_ns).is_some(),
        "no FDCM after the kill"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(2), "{}", run.output);
    assert!(
        run.output.contains("camera refused its configuration")
            && run.output.contains("vanishing.toml"),
        "{}",
        run.output
    );
    assert_eq!(
        run.events("watchdog", "config_refused").count(),
        1,
        "{}",
        run.output
    );
    // Restarted once (the restart that refused), never again.
    assert_eq!(
        run.events("watchdog", "stage_launched")
            .filter(|e| e.event.subject() == Some("camera"))
            .count(),
        2,
        "{}",
        run.output
    );
}

/// Ctrl-C on the terminal (SIGINT to start.sh's whole process group) reaches start.sh alone:
/// the simulated controller is still there when device-io stops (its log shows device-io's
/// disconnection), the watchdog stops the pipeline FDCM first, and start.sh exits 0 with
/// nothing left running.
#[test]
fn ctrl_c_on_the_terminal_stops_the_pipeline_in_order() {
    use std::os::unix::process::CommandExt;
    let _serial = serial();
    let instance = unique_instance("e2e-ctrl-c");
    let run_dir = tempfile::tempdir().expect("run dir");
    let child = glide_harness::start_sh(&instance, run_dir.path())
        .args(["--sim", "--scenario", "no-person"])
        .process_group(0)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("start.sh");
    let journal = run_dir.path().join("watchdog.journal.jsonl");
    let started = std::time::Instant::now();
    // Up: the start-up override lifted (every stage healthy for the hold time).
    while !std::fs::read_to_string(&journal)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| glide_harness::Entry::parse(l).ok())
        .any(|e| matches!(e.event, Event::OverrideLifted { .. }))
    {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the pipeline did not come up"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let group = i32::try_from(child.id()).expect("pid");
    // SAFETY: kill(2) on the process group start.sh leads (it was started as its leader).
    unsafe { libc::kill(-group, libc::SIGINT) };
    let out = child.wait_with_output().expect("start.sh output");
    let output = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(out.status.code(), Some(0), "{output}");
    assert!(
        output.contains("stopping: robot in FDCM (confirmed by device-io)"),
        "{output}"
    );
    let ur_log = std::fs::read_to_string(run_dir.path().join("ur-sim.log")).expect("ur-sim.log");
    assert!(
        ur_log.contains("disconnected"),
        "the controller simulator was gone before device-io stopped:\n{ur_log}"
    );
    std::thread::sleep(Duration::from_millis(200));
    assert!(
        processes_of(&instance).is_empty(),
        "left running: {:?}",
        processes_of(&instance)
    );
}
