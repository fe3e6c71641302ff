//! A simulated UR10 inside device-io: the arm's motion model (`glide_ur10::ArmMotion`, the one
//! `glide-ur-sim` moves by too) stepped at the controller rate under the latched action. Joint
//! speeds ramp at the commanded (and the arm's) acceleration; freedrive and stop bring the arm
//! to standstill at our program's `stopj` deceleration, and freedrive then holds still (nobody
//! pushes the simulated arm).

use glide_rtde::program::STOP_DECEL_RAD_S2;
use glide_ur10::{ArmMotion, Ur10};
use ipc_types::{RobotMode, RobotState};

use crate::driver::{DriverError, RobotDriver};
use crate::guard::RobotAction;

/// The simulated arm.
pub struct SimUr10 {
    motion: ArmMotion,
    mode: RobotMode,
    time_s: f64,
    period_s: f64,
    /// The action latched for the next cycle, as a controller latches its input registers.
    latched: RobotAction,
}

impl SimUr10 {
    /// An arm (with its tool) at `q_rad`, at rest, cycling at `rate_hz`.
    pub fn new(arm: Ur10, q_rad: [f64; 6], rate_hz: f64) -> Self {
        Self { motion: ArmMotion::at_rest(arm, q_rad), mode: RobotMode::Stopped, time_s: 0.0, period_s: 1.0 / rate_hz, latched: RobotAction::Stop { reason: 0 } }
    }

    /// Advances `dt_s` under `action`.
    pub fn step(&mut self, action: &RobotAction, dt_s: f64) {
        let (target, accel, mode) = match action {
            RobotAction::JointSpeed { qd_rad_s, accel_rad_s2 } => (*qd_rad_s, *accel_rad_s2, RobotMode::Running),
            RobotAction::Freedrive { .. } => ([0.0; 6], STOP_DECEL_RAD_S2, RobotMode::Freedrive),
            RobotAction::Stop { .. } => ([0.0; 6], STOP_DECEL_RAD_S2, RobotMode::Stopped),
        };
        self.motion.step(&target, accel, dt_s);
        self.mode = mode;
        self.time_s += dt_s;
    }

    /// The measured state (stamp left to the caller).
    pub fn state(&self) -> RobotState {
        let pose = self.motion.tcp_pose_vector();
        let twist = self.motion.tcp_twist();
        RobotState {
            mode: self.mode as u32,
            safety_mode: 1, // UR's NORMAL
            controller_time_s: self.time_s,
            q_rad: self.motion.q_rad(),
            qd_rad_s: self.motion.qd_rad_s(),
            tcp_in_base_m: [pose[0], pose[1], pose[2]],
            tcp_rotation_base: [pose[3], pose[4], pose[5]],
            tcp_velocity_base_m_s: [twist[0], twist[1], twist[2]],
            ..RobotState::default()
        }
    }
}

impl RobotDriver for SimUr10 {
    /// One controller cycle under the latched action, then its state.
    fn read_state(&mut self) -> Result<RobotState, DriverError> {
        let action = self.latched;
        self.step(&action, self.period_s);
        Ok(self.state())
    }
    /// Latches the action for the next cycle (a newer one between cycles replaces it).
    fn command(&mut self, action: &RobotAction) -> Result<(), DriverError> {
        self.latched = *action;
        Ok(())
    }
    fn period_s(&self) -> f64 {
        self.period_s
    }
    fn self_paced(&self) -> bool {
        false
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    const DT: f64 = 0.002;

    #[test]
    fn joint_speed_commands_move_the_arm_and_report_running() {
        let mut arm = SimUr10::new(Ur10::cb3(), [0.0; 6], 500.0);
        let action = RobotAction::JointSpeed { qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, -0.1], accel_rad_s2: 1.0 };
        for _ in 0..501 {
            arm.step(&action, DT);
        }
        let s = arm.state();
        assert!((s.qd_rad_s[0] - 0.2).abs() < 1e-12 && (s.qd_rad_s[5] + 0.1).abs() < 1e-12);
        assert!((s.q_rad[0] - 0.18).abs() < 0.002, "{}", s.q_rad[0]);
        assert!((s.controller_time_s - 501.0 * DT).abs() < 1e-9);
        assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Running));
    }

    #[test]
    fn freedrive_and_stop_decelerate_to_standstill() {
        let mut arm = SimUr10::new(Ur10::cb3(), [0.0; 6], 500.0);
        let go = RobotAction::JointSpeed { qd_rad_s: [1.0; 6], accel_rad_s2: 40.0 };
        for _ in 0..100 {
            arm.step(&go, DT);
        }
        let free = RobotAction::Freedrive { reason: 1 };
        // 1 rad/s at the program's stopj deceleration (4 rad/s²): still after 0.25 s.
        for _ in 0..125 {
            arm.step(&free, DT);
        }
        let s = arm.state();
        assert!(s.qd_rad_s.iter().all(|v| v.abs() < 1e-9), "{:?}", s.qd_rad_s);
        assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Freedrive));
        let q = s.q_rad;
        for _ in 0..100 {
            arm.step(&free, DT);
        }
        assert_eq!(arm.state().q_rad, q, "freedrive holds still");
        arm.step(&RobotAction::Stop { reason: 0 }, DT);
        assert_eq!(RobotMode::from_u32(arm.state().mode), Some(RobotMode::Stopped));
    }

    #[test]
    fn reports_the_tool_not_the_flange() {
        let tool = [0.0, 0.0, 0.15, 0.0, 0.0, 0.0];
        let q = [0.1, -1.4, 1.5, -1.6, -1.57, 0.2];
        let arm_model = Ur10::cb3().with_tcp_offset(&tool);
        let arm = SimUr10::new(arm_model, q, 500.0);
        let s = arm.state();
        assert_eq!(s.tcp_in_base_m, <[f64; 3]>::from(arm_model.forward(&q).translation.vector));
        let flange = Ur10::cb3().forward(&q).translation.vector;
        assert!((Vector3::from(s.tcp_in_base_m) - flange).norm() > 0.149);
    }

    #[test]
    fn latched_command_applies_from_the_next_cycle() {
        let mut arm = SimUr10::new(Ur10::cb3(), [0.0; 6], 500.0);
        arm.command(&RobotAction::JointSpeed { qd_rad_s: [0.5; 6], accel_rad_s2: 40.0 }).unwrap();
        let s = arm.read_state().unwrap();
        assert!((s.qd_rad_s[0] - 40.0 * DT).abs() < 1e-12, "{:?}", s.qd_rad_s);
    }
}
