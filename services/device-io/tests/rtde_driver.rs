//! device-io's RTDE driver against the real controller simulator (`glide-ur-sim`, built by the
//! workspace next to this test): connect and program upload, joint speeds that move the arm,
//! freedrive entered only with the right payload, no motion while the controller's TCP is not
//! the configured one, a lost link got back in the background with motion resuming from the
//! measured state, a wrong controller generation or RTDE protocol version refused, and a program
//! the controller refuses, or a script port that answers nothing, reported with the reason.

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use glide_device_io::driver::{DriverError, RobotDriver};
use glide_device_io::guard::RobotAction;
use glide_device_io::rtde_robot::{RtdeSettings, RtdeUr10};
use glide_ur10::Model as RobotModel;
use ipc_types::RobotMode;

/// `target/<profile>/glide-ur-sim`, next to this test's `deps/` folder.
fn ur_sim_binary() -> PathBuf {
    let exe = std::env::current_exe().expect("test exe");
    let profile_dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>");
    let path = profile_dir.join("glide-ur-sim");
    assert!(
        path.exists(),
        "{} is missing: build the workspace first (cargo build --release --workspace --bins)",
        path.display()
    );
    path
}

struct Sim {
    child: Child,
    rtde: u16,
    script: u16,
    _dir: tempfile::TempDir,
}

impl Drop for Sim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn start_sim(model: &str, payload_kg: f64) -> Sim {
    start_sim_with(model, payload_kg, &[])
}

fn start_sim_with(model: &str, payload_kg: f64, extra_args: &[&str]) -> Sim {
    let dir = tempfile::tempdir().expect("dir");
    let ports = dir.path().join("ports.toml");
    let child = Command::new(ur_sim_binary())
        .args([
            "--model",
            model,
            "--rtde-port",
            "0",
            "--script-port",
            "0",
            "--dashboard-port",
            "0",
            "--payload-kg",
            &payload_kg.to_string(),
        ])
        .args(["--initial-q", "3.1416,-1.5708,1.5708,-1.5708,-1.5708,0"])
        .args(extra_args)
        .arg("--ports-file")
        .arg(&ports)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("glide-ur-sim");
    let start = Instant::now();
    let text = loop {
        if let Ok(t) = std::fs::read_to_string(&ports) {
            break t;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "glide-ur-sim wrote no ports file"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let table: toml::Table = text.parse().expect("ports TOML");
    let port = |k: &str| table.get(k).and_then(|v| v.as_integer()).expect("port") as u16;
    Sim {
        rtde: port("rtde"),
        script: port("script"),
        child,
        _dir: dir,
    }
}

fn settings(sim: &Sim, model: RobotModel, rate_hz: f64) -> RtdeSettings {
    RtdeSettings {
        rtde: ([127, 0, 0, 1], sim.rtde).into(),
        script: ([127, 0, 0, 1], sim.script).into(),
        connect_timeout: Duration::from_secs(5),
        // Wide: a loaded 2-core machine may stall the simulator for tens of ms.
        receive_timeout: Duration::from_millis(500),
        model,
        rate_hz,
        payload_kg: 1.2,
        payload_tolerance_kg: 0.1,
        tcp_offset: [0.0; 6],
        tcp_tolerance: 0.005,
        program: glide_device_io::rtde_robot::PROGRAM.to_string(),
        // As the stage runs it.
        on_side_thread: glide_runtime::stage::this_thread_on_normal_scheduler,
    }
}

/// One controller cycle as device-io runs it: the measured state, then the action.
fn cycle(
    robot: &mut RtdeUr10,
    action: &RobotAction,
) -> Result<ipc_types::RobotState, glide_device_io::driver::DriverError> {
    let state = robot.read_state()?;
    robot.command(action)?;
    Ok(state)
}

#[test]
fn joint_speeds_move_the_arm_and_freedrive_needs_the_right_payload() {
    let sim = start_sim("e-series", 1.2);
    let mut robot = RtdeUr10::connect(settings(&sim, RobotModel::ESeries, 500.0)).expect("connect");
    let notices = robot.take_notices();
    assert!(
        notices
            .iter()
            .any(|n| n.starts_with("connected to UR controller 5.")),
        "{notices:?}"
    );
    let first = cycle(&mut robot, &RobotAction::Stop { reason: 0 }).expect("cycle");
    assert_eq!(RobotMode::from_u32(first.mode), Some(RobotMode::Stopped));
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        accel_rad_s2: 2.0,
    };
    let mut last = first;
    for _ in 0..250 {
        last = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(RobotMode::from_u32(last.mode), Some(RobotMode::Running));
    assert!(
        (last.qd_rad_s[0] - 0.2).abs() < 1e-6,
        "base joint at {} rad/s",
        last.qd_rad_s[0]
    );
    assert!(
        last.q_rad[0] > first.q_rad[0] + 0.05,
        "the base joint turned: {} → {}",
        first.q_rad[0],
        last.q_rad[0]
    );
    // Freedrive: the payload matches, so the program enters it and the state says so.
    let free = RobotAction::Freedrive { reason: 1 };
    let mut mode = None;
    for _ in 0..500 {
        mode = RobotMode::from_u32(cycle(&mut robot, &free).expect("cycle").mode);
        if mode == Some(RobotMode::Freedrive) {
            break;
        }
    }
    assert_eq!(mode, Some(RobotMode::Freedrive));

    // A controller with another payload: freedrive is refused, a stop held, and it says why.
    let wrong = start_sim("e-series", 0.0);
    let mut robot =
        RtdeUr10::connect(settings(&wrong, RobotModel::ESeries, 500.0)).expect("connect");
    let _ = robot.take_notices();
    let mut state = cycle(&mut robot, &free).expect("cycle");
    for _ in 0..100 {
        state = cycle(&mut robot, &free).expect("cycle");
    }
    assert_eq!(
        RobotMode::from_u32(state.mode),
        Some(RobotMode::Fault),
        "freedrive with a wrong payload must not be entered"
    );
    let notices = robot.take_notices();
    assert!(
        notices
            .iter()
            .any(|n| n.contains("freedrive refused") && n.contains("payload")),
        "{notices:?}"
    );
}

#[test]
fn nothing_moves_while_the_controllers_tcp_is_not_the_configured_one() {
    // The controller carries a 0.15 m tool; the config says there is none.
    let sim = start_sim_with("e-series", 1.2, &["--tcp-offset", "0,0,0.15,0,0,0"]);
    let mut robot = RtdeUr10::connect(settings(&sim, RobotModel::ESeries, 500.0)).expect("connect");
    let _ = robot.take_notices();
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        accel_rad_s2: 2.0,
    };
    let first = cycle(&mut robot, &go).expect("cycle");
    let mut last = first;
    for _ in 0..250 {
        last = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(
        RobotMode::from_u32(last.mode),
        Some(RobotMode::Fault),
        "a stop held for the wrong TCP is a fault"
    );
    assert_eq!(last.q_rad, first.q_rad, "the arm moved with the wrong TCP");
    let free = RobotAction::Freedrive { reason: 1 };
    for _ in 0..100 {
        last = cycle(&mut robot, &free).expect("cycle");
    }
    assert_eq!(
        RobotMode::from_u32(last.mode),
        Some(RobotMode::Fault),
        "freedrive entered with the wrong TCP"
    );
    let notices = robot.take_notices();
    let named: Vec<_> = notices
        .iter()
        .filter(|n| n.contains("TCP offset [0.0, 0.0, 0.15") && n.contains("robot.tcp_offset"))
        .collect();
    assert_eq!(named.len(), 1, "one notice naming both TCPs: {notices:?}");

    // Configured with the controller's tool, such a controller moves (a fresh one: the first
    // session's input registers stay owned until the simulator notices it closed).
    let sim = start_sim_with("e-series", 1.2, &["--tcp-offset", "0,0,0.15,0,0,0"]);
    let mut with_tool = settings(&sim, RobotModel::ESeries, 500.0);
    with_tool.tcp_offset = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0];
    let mut robot = RtdeUr10::connect(with_tool).expect("connect");
    let first = cycle(&mut robot, &go).expect("cycle");
    for _ in 0..250 {
        last = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(RobotMode::from_u32(last.mode), Some(RobotMode::Running));
    assert!(
        last.q_rad[0] > first.q_rad[0] + 0.05,
        "the base joint turned: {} → {}",
        first.q_rad[0],
        last.q_rad[0]
    );
}

fn signal(sim: &Sim, signal: i32) {
    // SAFETY: kill(2) on this test's own child process.
    let rc = unsafe { libc::kill(sim.child.id() as i32, signal) };
    assert_eq!(rc, 0, "kill({}, {signal})", sim.child.id());
}

#[test]
fn a_lost_link_is_got_back_in_the_background_and_motion_resumes_from_the_measured_state() {
    let sim = start_sim("e-series", 1.2);
    let mut robot = RtdeUr10::connect(settings(&sim, RobotModel::ESeries, 500.0)).expect("connect");
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        accel_rad_s2: 2.0,
    };
    let mut before = cycle(&mut robot, &go).expect("cycle");
    for _ in 0..200 {
        before = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(RobotMode::from_u32(before.mode), Some(RobotMode::Running));
    let _ = robot.take_notices();

    // The controller stalls for longer than the receive timeout (0.5 s here): the link is lost.
    signal(&sim, libc::SIGSTOP);
    let stalled = Instant::now();
    let mut down = None;
    while stalled.elapsed() < Duration::from_secs(10) {
        match cycle(&mut robot, &go) {
            Ok(_) => {}
            Err(DriverError::Reconnecting { .. }) => {
                down = Some(Instant::now());
                break;
            }
            Err(e) => panic!("the driver gave up instead of reconnecting: {e}"),
        }
    }
    assert!(
        down.is_some(),
        "no link loss reported while the controller was stopped"
    );
    // While it is down every cycle says so at once, and commands go nowhere without error.
    for _ in 0..20 {
        let t = Instant::now();
        assert!(matches!(
            robot.read_state(),
            Err(DriverError::Reconnecting { .. })
        ));
        robot
            .command(&go)
            .expect("a command while reconnecting is no error");
        assert!(
            t.elapsed() < Duration::from_millis(200),
            "a cycle while reconnecting blocked for {:?}",
            t.elapsed()
        );
    }
    signal(&sim, libc::SIGCONT);

    // Back within the reconnection attempts (the first may meet the old session's inputs
    // still owned): the program re-armed, so the first state is not moving under the old command.
    let resumed = Instant::now();
    let first_after = loop {
        assert!(
            resumed.elapsed() < Duration::from_secs(30),
            "not reconnected: {:?}",
            robot.take_notices()
        );
        match robot.read_state() {
            Ok(state) => break state,
            Err(DriverError::Reconnecting { .. }) => std::thread::sleep(Duration::from_millis(2)),
            Err(e) => panic!("{e}"),
        }
    };
    assert_ne!(
        RobotMode::from_u32(first_after.mode),
        Some(RobotMode::Running),
        "moving at once after the reconnection"
    );
    // From where the arm stands: it went on at most 0.2 rad/s for the stall's first 0.1 s (the
    // program's watchdog) plus its stop (0.2²/(2·4) rad), with margin.
    let jump = (first_after.q_rad[0] - before.q_rad[0]).abs();
    assert!(
        jump < 0.06,
        "the base joint is {jump:.3} rad from where it was: a jump"
    );
    let notices = robot.take_notices();
    assert!(
        notices
            .iter()
            .any(|n| n.contains("lost") && n.contains("reconnecting")),
        "{notices:?}"
    );
    assert!(
        notices
            .iter()
            .any(|n| n.starts_with("reconnected to the controller")),
        "{notices:?}"
    );
    // And it moves again on command, from the measured state.
    robot.command(&go).expect("command");
    let mut last = first_after;
    for _ in 0..300 {
        last = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(RobotMode::from_u32(last.mode), Some(RobotMode::Running));
    assert!(
        last.q_rad[0] > first_after.q_rad[0] + 0.05,
        "moving again: {} → {}",
        first_after.q_rad[0],
        last.q_rad[0]
    );
}

#[test]
fn a_controller_that_drops_every_link_soon_after_connecting_is_given_up_on() {
    let sim = start_sim("e-series", 1.2);
    let mut robot = RtdeUr10::connect(settings(&sim, RobotModel::ESeries, 500.0)).expect("connect");
    let stop = RobotAction::Stop { reason: 0 };
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut losses = 0;
    let gave_up = 'stalls: loop {
        // Each session dies within a second of opening: the controller stalls past the receive
        // timeout, then comes back.
        signal(&sim, libc::SIGSTOP);
        loop {
            assert!(
                Instant::now() < deadline,
                "still reconnecting after {losses} losses"
            );
            match cycle(&mut robot, &stop) {
                Ok(_) => {}
                Err(DriverError::Reconnecting { .. }) => break,
                Err(DriverError::LinkLost { why, .. }) => break 'stalls why,
            }
        }
        losses += 1;
        signal(&sim, libc::SIGCONT);
        loop {
            assert!(Instant::now() < deadline, "not back after {losses} losses");
            match robot.read_state() {
                Ok(_) => break,
                Err(DriverError::Reconnecting { .. }) => {
                    std::thread::sleep(Duration::from_millis(2))
                }
                Err(DriverError::LinkLost { why, .. }) => break 'stalls why,
            }
        }
    };
    signal(&sim, libc::SIGCONT);
    assert_eq!(losses, 4, "gave up at the fifth quick loss: {gave_up}");
    assert!(gave_up.contains("lost 5 times in a row"), "{gave_up}");
    // It stays given up: the watchdog's restart policy takes over from here.
    assert!(matches!(
        robot.read_state(),
        Err(DriverError::LinkLost { .. })
    ));
    let notices = robot.take_notices();
    assert!(
        notices.iter().any(|n| n.contains("reconnecting in 0.1 s")),
        "a quick loss waits before the next attempt: {notices:?}"
    );
}

#[test]
fn a_tcp_rotation_written_another_way_is_the_same_tcp() {
    // A half turn about z: (0, 0, π) and (0, 0, −π) are one rotation.
    use std::f64::consts::PI;
    let sim = start_sim_with(
        "e-series",
        1.2,
        &["--tcp-offset", &format!("0,0,0.15,0,0,{PI}")],
    );
    let mut s = settings(&sim, RobotModel::ESeries, 500.0);
    s.tcp_offset = [0.0, 0.0, 0.15, 0.0, 0.0, -PI];
    let mut robot = RtdeUr10::connect(s).expect("connect");
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
        accel_rad_s2: 2.0,
    };
    let mut last = cycle(&mut robot, &go).expect("cycle");
    for _ in 0..250 {
        last = cycle(&mut robot, &go).expect("cycle");
    }
    assert_eq!(
        RobotMode::from_u32(last.mode),
        Some(RobotMode::Running),
        "{:?}",
        robot.take_notices()
    );
}

#[test]
fn a_controller_of_another_generation_is_refused_by_name() {
    let sim = start_sim("cb3", 1.2);
    let err = RtdeUr10::connect(settings(&sim, RobotModel::ESeries, 500.0))
        .err()
        .expect("refused");
    let text = err.to_string();
    assert!(
        text.contains("expects controller version 5.x") && text.contains("3.15"),
        "{text}"
    );
    // The same controller with the right model connects at its own 125 Hz.
    let mut robot =
        RtdeUr10::connect(settings(&sim, RobotModel::Cb3, 125.0)).expect("connect at 125 Hz");
    let a = cycle(&mut robot, &RobotAction::Stop { reason: 0 }).expect("cycle");
    let b = cycle(&mut robot, &RobotAction::Stop { reason: 0 }).expect("cycle");
    let dt = b.controller_time_s - a.controller_time_s;
    assert!(
        (dt - 0.008).abs() < 1e-6,
        "controller clock step {dt} s, expected 8 ms"
    );

    // A controller whose software speaks only RTDE version 1: refused before anything is set up.
    let old = start_sim_with("cb3", 1.2, &["--rtde-protocol", "1"]);
    let err = RtdeUr10::connect(settings(&old, RobotModel::Cb3, 125.0))
        .err()
        .expect("refused");
    let text = err.to_string();
    assert!(
        text.contains("refused RTDE protocol version 2")
            && text.contains(&format!("127.0.0.1:{}", old.rtde)),
        "{text}"
    );
}

#[test]
fn a_refused_program_is_reported_with_the_controllers_line_and_reason() {
    let sim = start_sim("e-series", 1.2);
    let mut s = settings(&sim, RobotModel::ESeries, 500.0);
    s.program = glide_device_io::rtde_robot::PROGRAM.replace(
        "stopj(STOP_DECEL)\n      sync()",
        "stopj_now(STOP_DECEL)\n      sync()",
    );
    let line = s
        .program
        .lines()
        .position(|l| l.contains("stopj_now"))
        .expect("edited")
        + 1;
    let e = RtdeUr10::connect(s).err().expect("refused");
    let text = e.to_string();
    assert!(
        text.contains("refused the program")
            && text.contains(&format!("line {line}: unknown function 'stopj_now'")),
        "{text}"
    );
}

#[test]
fn a_script_port_that_says_nothing_names_the_likely_causes() {
    let sim = start_sim("e-series", 1.2);
    // Not the controller's secondary interface: a port that takes the bytes and says nothing.
    let silent = std::net::TcpListener::bind("127.0.0.1:0").expect("a port");
    let mut s = settings(&sim, RobotModel::ESeries, 500.0);
    s.script = silent.local_addr().expect("addr");
    let holder = std::thread::spawn(move || {
        let conn = silent.accept();
        std::thread::sleep(Duration::from_secs(5));
        drop(conn);
    });
    let started = Instant::now();
    let e = RtdeUr10::connect(s)
        .err()
        .expect("the program never starts");
    let text = e.to_string();
    assert!(
        text.contains("did not start")
            && text.contains("remote control")
            && text.contains("rejected")
            && text.contains("secondary interface"),
        "{text}"
    );
    assert!(
        started.elapsed() < Duration::from_secs(30),
        "{:?}",
        started.elapsed()
    );
    let _ = holder.join();
}
