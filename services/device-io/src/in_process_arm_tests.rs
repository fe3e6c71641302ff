//! The driver against the controller simulator's own controller in this process
//! (`glide_ur_sim::in_process::InProcessArm`, a dev-dependency): our real program moves the
//! arm, enters freedrive and stops on a NaN speed, through the same driver as over RTDE.

use ipc_types::{RobotMode, RobotState};

use crate::driver::RobotDriver;
use crate::guard::RobotAction;
use crate::rtde_robot::RtdeUr10;
use glide_ur_sim::in_process::InProcessArm;

fn robot() -> RtdeUr10 {
    let robot: crate::params::RobotConfig = crate::params::shipped_section("robot");
    let setup = robot.arm_setup();
    RtdeUr10::in_process(&robot, |program| InProcessArm::open(setup, program))
        .expect("in-process controller")
}

/// `n` cycles as device-io runs them: the state, then the action.
fn cycles(r: &mut RtdeUr10, action: &RobotAction, n: usize) -> RobotState {
    let mut last = None;
    for _ in 0..n {
        last = Some(r.read_state().expect("state"));
        r.command(action).expect("command");
    }
    last.expect("at least one cycle")
}

#[test]
fn the_real_program_moves_the_arm_and_enters_freedrive() {
    let mut r = robot();
    assert!(!r.self_paced() && r.ready_fd().is_none());
    let notices = r.take_notices();
    assert!(
        notices.iter().any(|n| n.contains("glide_control: started")),
        "{notices:?}"
    );
    let first = cycles(&mut r, &RobotAction::Stop { reason: 0 }, 1);
    assert_eq!(RobotMode::from_u32(first.mode), Some(RobotMode::Stopped));
    // 10 rad/s asked: the script clamps it to the joint limit.
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 10.0],
        accel_rad_s2: 40.0,
    };
    let s = cycles(&mut r, &go, 100);
    assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Running));
    assert_eq!(
        (s.qd_rad_s[0], s.qd_rad_s[5]),
        (0.2, glide_ur10::MAX_JOINT_SPEED_RAD_S)
    );
    assert!((s.controller_time_s - first.controller_time_s - 100.0 * 0.002).abs() < 1e-9);
    let s = cycles(&mut r, &RobotAction::Freedrive { reason: 1 }, 500);
    assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Freedrive));
    assert_eq!(s.qd_rad_s, [0.0; 6], "stopj before freedrive");
}

#[test]
fn a_nan_speed_stops_the_arm() {
    let mut r = robot();
    cycles(
        &mut r,
        &RobotAction::JointSpeed {
            qd_rad_s: [0.5; 6],
            accel_rad_s2: 10.0,
        },
        100,
    );
    let s = cycles(
        &mut r,
        &RobotAction::JointSpeed {
            qd_rad_s: [0.5, f64::NAN, 0.5, 0.5, 0.5, 0.5],
            accel_rad_s2: 10.0,
        },
        100,
    );
    assert_eq!(s.qd_rad_s, [0.0; 6]);
    assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Stopped));
}

/// The in-process stepping cost per cycle, for the figure in `glide_ur_sim::in_process`'s header (run with
/// `--ignored --nocapture`).
#[test]
#[ignore]
fn cost_per_cycle() {
    let mut r = robot();
    let go = RobotAction::JointSpeed {
        qd_rad_s: [0.1, -0.1, 0.05, 0.0, 0.2, 0.0],
        accel_rad_s2: 2.0,
    };
    let n = 100_000;
    let t0 = std::time::Instant::now();
    cycles(&mut r, &go, n);
    println!(
        "in-process cycle (driver + controller + our program + arm): {:.2} µs",
        t0.elapsed().as_secs_f64() / n as f64 * 1e6
    );
}
