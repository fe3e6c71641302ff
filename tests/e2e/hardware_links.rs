//! The simulated workcell over the real drivers: device-io talks RTDE to `glide-ur-sim` (our
//! URScript program's behaviour, with its own watchdog) and the framed serial protocol to
//! `glide-wearable-sim` on a pseudo-terminal. These tests break those links and check what the
//! robot does: the program stops the arm when device-io dies and the restart resumes from the
//! measured state; a stalled controller is reconnected by device-io itself, the wearable link
//! kept; a lost wearable means FDCM; an unreachable controller or a missing serial
//! port is named and nothing moves; a tool on the flange is the TCP on every side.

use std::time::Duration;

use glide_harness::pipeline::Pipeline;
use glide_harness::{
    ActionKind, Event, bin, config_with, run_to_end, serial, t_ns, unique_instance,
};
use ipc_types::{RobotMode, StageId, monotonic_now_ns};

const LONG: Duration = Duration::from_secs(60);

fn send(pid: u32, signal: i32) {
    // SAFETY: kill(2) on a pid of this test's own pipeline.
    let rc = unsafe { libc::kill(pid as i32, signal) };
    assert_eq!(rc, 0, "kill({pid}, {signal})");
}

fn sim_pid(p: &Pipeline, name: &str) -> u32 {
    let text = std::fs::read_to_string(p.dir.path().join("pids").join(format!("{name}.pid")))
        .unwrap_or_else(|e| panic!("{name}.pid: {e}\n{}", p.console()));
    text.trim()
        .parse()
        .unwrap_or_else(|e| panic!("{name}.pid holds '{text}': {e}"))
}

/// `start.sh --status` of `instance`, its output.
fn status_text(instance: &str) -> String {
    let out = glide_harness::start_sh_status(instance)
        .output()
        .expect("start.sh --status");
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn a_killed_device_io_is_stopped_by_the_program_and_its_restart_resumes_without_a_jump() {
    let _serial = serial();
    let instance = unique_instance("e2e-rtde-kill");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    p.watch_for(Duration::from_millis(500));
    let last_before = *p.robot.last().expect("robot states");
    assert_eq!(
        last_before.mode,
        Some(RobotMode::Running),
        "moving before the fault"
    );
    let device_io = p.pid(StageId::DeviceIo).expect("device-io pid");
    send(device_io, libc::SIGKILL);
    // The states after the fault are those published once the killed device-io is gone: one
    // it sent between the signal and its death is still its own.
    let gone_by = std::time::Instant::now() + LONG;
    while glide_runtime::process::is_alive(device_io) {
        assert!(
            std::time::Instant::now() < gone_by,
            "device-io outlived SIGKILL"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    let fault_ns = monotonic_now_ns();

    // Nobody feeds the program's counter now: the controller's own watchdog stops the arm.
    let sim_log = p.dir.path().join("ur-sim.log");
    p.wait_until("the program's watchdog stopping the arm", LONG, |_| {
        std::fs::read_to_string(&sim_log).is_ok_and(|t| t.contains("Watchdog: counter unchanged"))
    });

    // The restarted device-io connects afresh, holds FDCM first, and moves again from where the
    // arm stands: its first state is within the stopping distance of the last one before the
    // kill (0.2 m/s at most for the 0.1 s watchdog plus a stop at 4 rad/s², with margin).
    p.wait_until("device-io back", LONG, |p| {
        p.robot.iter().any(|s| s.publish_ns > fault_ns)
    });
    let first_after = *p
        .robot
        .iter()
        .find(|s| s.publish_ns > fault_ns)
        .expect("a state after the restart");
    assert_ne!(
        first_after.mode,
        Some(RobotMode::Running),
        "the restarted device-io must not start moving at once"
    );
    let jump = distance(first_after.tcp_in_base_m, last_before.tcp_in_base_m);
    assert!(
        jump < 0.1,
        "the TCP is {jump:.3} m from where it was before the kill: a jump"
    );
    assert_ne!(
        p.pid(StageId::DeviceIo),
        Some(device_io),
        "device-io was restarted"
    );
    p.wait_released_and_moving(LONG, "device-io's restart over RTDE");
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    // The new device-io re-armed the program and connected to the same controller.
    assert!(run.events("device-io", "robot_notice").filter(|e| matches!(&e.event, Event::RobotNotice { text } if text.starts_with("connected to UR controller"))).count() >= 2, "two connections journaled");
    assert!(
        run.events("device-io", "robot_link_lost").next().is_none(),
        "the killed device-io could not journal anything"
    );
}

#[test]
fn a_stalled_controller_is_reconnected_in_place_and_the_arm_resumes_without_a_jump() {
    let _serial = serial();
    let instance = unique_instance("e2e-rtde-stall");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    p.wait_released_and_moving(LONG, "start");
    let before = status_text(&instance);
    assert!(
        before.contains("robot link:    up"),
        "before the stall: {before}"
    );
    p.watch_for(Duration::from_millis(100));
    let last_before = *p.robot.last().expect("robot states");
    let device_io = p.pid(StageId::DeviceIo).expect("device-io pid");
    // The controller (simulator) stops answering for 1 s: longer than robot.rtde.receive_timeout_s.
    let sim = sim_pid(&p, "ur-sim");
    let fault_ns = monotonic_now_ns();
    send(sim, libc::SIGSTOP);
    p.watch_for(Duration::from_millis(500));
    // The health view tells the truth: the robot link is down, and the robot may not move.
    let during = status_text(&instance);
    assert!(
        during.contains("robot link:    DOWN") && !during.contains("robot may move"),
        "during the stall: {during}"
    );
    p.watch_for(Duration::from_millis(500));
    send(sim, libc::SIGCONT);
    let resumed_ns = monotonic_now_ns();
    p.wait_until("robot states again after the stall", LONG, |p| {
        p.robot.iter().any(|s| s.publish_ns > resumed_ns)
    });
    let first_after = *p
        .robot
        .iter()
        .find(|s| s.publish_ns > resumed_ns)
        .expect("a state after the stall");
    assert_ne!(
        first_after.mode,
        Some(RobotMode::Running),
        "moving at once after the reconnection"
    );
    let jump = distance(first_after.tcp_in_base_m, last_before.tcp_in_base_m);
    assert!(
        jump < 0.1,
        "the TCP is {jump:.3} m from where it was before the stall: a jump"
    );
    p.wait_released_and_moving(LONG, "the reconnection");
    assert_eq!(
        p.pid(StageId::DeviceIo),
        Some(device_io),
        "device-io reconnected by itself, it was not restarted"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    let lost = run
        .events("device-io", "robot_link_lost")
        .map(t_ns)
        .collect::<Vec<_>>();
    let back = run
        .events("device-io", "robot_link_back")
        .map(t_ns)
        .collect::<Vec<_>>();
    assert!(
        lost.len() == 1 && back.len() == 1 && lost[0] > fault_ns && back[0] > lost[0],
        "one loss then one return journaled: lost {lost:?}, back {back:?}"
    );
    assert!(run.events("device-io", "robot_notice").any(|e| matches!(&e.event, Event::RobotNotice { text } if text.starts_with("reconnected to the controller"))), "the reconnection is journaled");
    // The wearer's link was not touched by the robot's.
    assert!(
        run.events("device-io", "wearable_link_lost")
            .find(|e| t_ns(e) > fault_ns)
            .is_none(),
        "the wearable link went down with the robot's"
    );
}

#[test]
fn a_lost_wearable_link_means_fdcm_and_says_so() {
    let _serial = serial();
    let instance = unique_instance("e2e-wearable-lost");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    let fault_ns = monotonic_now_ns();
    send(sim_pid(&p, "wearable-sim"), libc::SIGKILL);
    // The link times out after 0.3 s without state; the policy then holds the arm in freedrive.
    p.wait_until("freedrive after the wearable went silent", LONG, |p| {
        p.first_freedrive_after(fault_ns).is_some()
    });
    let freedrive = p.first_freedrive_after(fault_ns).expect("freedrive");
    let after_s = (freedrive.publish_ns - fault_ns) as f64 / 1e9;
    assert!(
        after_s < 3.0,
        "freedrive {after_s:.3} s after the wearable died (link timeout 0.3 s)"
    );
    // It stays there: nobody can warn the wearer.
    p.watch_for(Duration::from_secs(1));
    let later = monotonic_now_ns();
    assert!(
        p.robot_between(freedrive.publish_ns, later)
            .all(|s| s.mode != Some(RobotMode::Running)),
        "the arm ran again without the wearable"
    );
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    assert!(
        run.events("device-io", "wearable_link_lost")
            .next()
            .is_some(),
        "the loss is journaled"
    );
    let reason = ipc_types::fdcm_reason::WEARABLE_LINK_LOST;
    // Among others that may hold at the same moment (a loaded machine's stale command).
    let names_it = |e: &Event| matches!(e, Event::RobotAction { action: ActionKind::Freedrive, reason: r } if r & reason != 0);
    assert!(
        run.events("device-io", "robot_action")
            .any(|e| names_it(&e.event)),
        "freedrive for the lost wearable is journaled with its reason"
    );
}

#[test]
fn an_unreachable_controller_and_a_missing_serial_port_are_named() {
    let dir = tempfile::tempdir().expect("dir");
    // A port nothing listens on: bind one, note it, close it.
    let closed_port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let ports = dir.path().join("ports.toml");
    std::fs::write(
        &ports,
        format!("rtde = {closed_port}\nscript = {closed_port}\ndashboard = {closed_port}\n"),
    )
    .expect("ports file");
    let config = config_with(dir.path(), &[]);
    let config_s = config.display().to_string();
    let ports_s = ports.display().to_string();
    let out = run_to_end(
        &bin("glide-device-io"),
        &[
            "--config",
            &config_s,
            "--instance",
            &unique_instance("e2e-unreachable"),
            "--ur-ports-file",
            &ports_s,
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(&format!("127.0.0.1:{closed_port}")),
        "the address is named: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");

    let in_process_robot = config_with(
        dir.path(),
        &[("driver = \"rtde\"", "driver = \"in-process\"")],
    );
    let config_s = in_process_robot.display().to_string();
    let out = run_to_end(
        &bin("glide-device-io"),
        &[
            "--config",
            &config_s,
            "--instance",
            &unique_instance("e2e-noport"),
            "--wearable-port",
            "/dev/does-not-exist-rfcomm9",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/dev/does-not-exist-rfcomm9"),
        "the port is named: {stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn a_tool_on_the_flange_is_the_tcp_for_the_controller_the_driver_and_control() {
    let _serial = serial();
    let dir = tempfile::tempdir().expect("dir");
    // A gripper-like tool, 0.15 m along the flange's z (the tool points down at the start).
    let tool = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0];
    let config = config_with(
        dir.path(),
        &[(
            "tcp_offset = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "tcp_offset = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]",
        )],
    );
    let cfg = glide_config::WorkcellConfig::load(&config).expect("test config");
    let instance = unique_instance("e2e-tool");
    let mut p = Pipeline::start("no-person", &instance, Some(&config), &[]);
    // The controller simulator got the tool from the config (glide-launch: the arm as installed, `[robot]`), so
    // device-io's check lets the arm move: the reported TCP is the tool's, not the flange's.
    let first = *p.robot.first().expect("robot states");
    let arm = glide_ur10::Ur10::e_series();
    let flange = arm.forward(&cfg.robot.initial_q_rad).translation.vector;
    let tcp = arm
        .with_tcp_offset(&tool)
        .forward(&cfg.robot.initial_q_rad)
        .translation
        .vector;
    assert!(
        distance(first.tcp_in_base_m, tcp.into()) < 0.002,
        "first TCP {:?}, the tool's is {tcp:?}",
        first.tcp_in_base_m
    );
    assert!(
        distance(first.tcp_in_base_m, flange.into()) > 0.14,
        "the TCP reported is the flange"
    );
    p.wait_released_and_moving(LONG, "start with a tool");
    // Control steers the tool's point to its waypoints (they are TCP positions).
    p.watch_for(Duration::from_secs(8));
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    assert!(
        run.events("control", "waypoint_reached").next().is_some(),
        "no waypoint reached with a tool:\n{}",
        run.output
    );
    let refused: Vec<_> = run
        .events("device-io", "robot_notice")
        .filter(|e| matches!(&e.event, Event::RobotNotice { text } if text.contains("TCP offset")))
        .collect();
    assert!(refused.is_empty(), "device-io saw another TCP: {refused:?}");
}

/// A controller that streams its state at a tenth of its rate (the simulator's
/// `--stream-divisor 10`) is named by device-io with both rates, the arm never runs, and
/// device-io is not killed as hung (restarted at most once).
#[test]
fn a_controller_streaming_at_a_tenth_of_its_rate_is_named_and_the_arm_stays_in_fdcm() {
    let _serial = serial();
    let instance = unique_instance("e2e-rtde-slow");
    let env = [(
        "GLIDE_UR_SIM_ARGS".to_owned(),
        "--stream-divisor 10".to_owned(),
    )];
    let args = ["--sim", "--scenario", "no-person"].map(str::to_owned);
    let mut p = Pipeline::launch(
        tempfile::tempdir().expect("run dir"),
        &instance,
        &args,
        &env,
    );
    let journal = p.path("device-io.journal.jsonl");
    p.wait_until("device-io naming the slow controller", LONG, |_| {
        // The file is being written: a line cut short is not read yet.
        std::fs::read_to_string(&journal)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| glide_harness::Entry::parse(l).ok())
            .any(|e| matches!(e.event, Event::RobotLinkSlow { .. }))
    });
    p.watch_for(Duration::from_secs(4));
    assert!(
        p.robot.len() > 50,
        "robot states still come, slowly: {}",
        p.robot.len()
    );
    assert!(
        p.robot.iter().all(|s| s.mode != Some(RobotMode::Running)),
        "the arm ran on a controller streaming at a tenth of its rate"
    );
    let status = status_text(&instance);
    assert!(!status.contains("robot may move"), "{status}");
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    let why: Vec<&str> = run
        .events("device-io", "robot_link_slow")
        .filter_map(|e| match &e.event {
            Event::RobotLinkSlow { why } => Some(why.as_str()),
            _ => None,
        })
        .collect();
    assert!(
        why.first().is_some_and(
            |w| w.contains("robot.rate_hz = 500 Hz") && w.contains(" Hz, more than 20 % below")
        ),
        "{why:?}"
    );
    let launches = run
        .events("watchdog", "stage_launched")
        .filter(|e| e.event.subject() == Some("device-io"))
        .count();
    assert!(
        launches <= 2,
        "device-io was restarted {} times",
        launches - 1
    );
    assert!(
        run.events("watchdog", "stage_killed")
            .find(|e| e.event.subject() == Some("device-io"))
            .is_none(),
        "device-io was killed as hung"
    );
}

/// A wearable link that comes and goes (the simulator stopped for 0.35 s, then running for
/// 0.05 s, ten times: its state arrives just slower than the 0.3 s link timeout) keeps the arm
/// in freedrive for the whole episode, is journalled as flapping, and the arm is released once,
/// a hold after the link stays up.
#[test]
fn a_flapping_wearable_link_keeps_the_arm_in_freedrive_and_releases_once() {
    let _serial = serial();
    let instance = unique_instance("e2e-wearable-flap");
    let mut p = Pipeline::start("no-person", &instance, None, &[]);
    let sim = sim_pid(&p, "wearable-sim");
    let fault_ns = monotonic_now_ns();
    for _ in 0..10 {
        send(sim, libc::SIGSTOP);
        p.watch_for(Duration::from_millis(350));
        send(sim, libc::SIGCONT);
        p.watch_for(Duration::from_millis(50));
    }
    let episode_end_ns = monotonic_now_ns();
    p.wait_released_and_moving(LONG, "the link staying up");
    let run = p.stop();
    assert_eq!(run.code, Some(0), "{}", run.output);
    let lost: Vec<u64> = run
        .events("device-io", "wearable_link_lost")
        .map(t_ns)
        .filter(|t| *t > fault_ns)
        .collect();
    assert!(
        lost.len() >= 3,
        "the link went down and up several times: {lost:?}"
    );
    // From the first loss to the end of the episode, no joint-speed action at device-io, and
    // after it one release only.
    let actions: Vec<(u64, ActionKind)> = run
        .events("device-io", "robot_action")
        .filter(|e| t_ns(e) > lost[0])
        .filter_map(|e| match e.event {
            Event::RobotAction { action, .. } => Some((t_ns(e), action)),
            _ => None,
        })
        .collect();
    assert!(
        actions
            .iter()
            .filter(|(t, _)| *t < episode_end_ns)
            .all(|(_, a)| *a != ActionKind::JointSpeed),
        "the arm moved during the episode: {actions:?}"
    );
    let releases = actions
        .windows(2)
        .filter(|w| w[0].1 != ActionKind::JointSpeed && w[1].1 == ActionKind::JointSpeed)
        .count();
    assert_eq!(releases, 1, "released more than once: {actions:?}");
    assert!(
        run.events("device-io", "link_flapping").next().is_some(),
        "the flapping is journalled"
    );
}
