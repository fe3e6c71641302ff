//! A simulated UR10: integrates the commanded joint speeds with the arm's kinematics at the
//! controller rate. Joint speeds change at most at the commanded (and the arm's) acceleration;
//! freedrive and stop bring the arm to standstill at a fixed deceleration, and freedrive then
//! holds still (nobody pushes the simulated arm).

use glide_ur10::{MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S, Ur10};
use ipc_types::{RobotMode, RobotState};
use nalgebra::Vector6;

use crate::driver::{DriverError, RobotDriver};
use crate::guard::RobotAction;

/// Deceleration of a stop or of entering freedrive, rad/s² (a controlled stop, like `stopj`).
pub const STOP_DECEL_RAD_S2: f64 = 10.0;

/// The simulated arm.
pub struct SimUr10 {
    arm: Ur10,
    q_rad: [f64; 6],
    qd_rad_s: [f64; 6],
    mode: RobotMode,
    time_s: f64,
    period_s: f64,
    /// The action latched for the next cycle, as a controller latches its input registers.
    latched: RobotAction,
}

impl SimUr10 {
    /// An arm at `q_rad`, at rest, cycling at `rate_hz`.
    pub fn new(arm: Ur10, q_rad: [f64; 6], rate_hz: f64) -> Self {
        Self { arm, q_rad, qd_rad_s: [0.0; 6], mode: RobotMode::Stopped, time_s: 0.0, period_s: 1.0 / rate_hz, latched: RobotAction::Stop { reason: 0 } }
    }

    /// Advances `dt_s` under `action`.
    pub fn step(&mut self, action: &RobotAction, dt_s: f64) {
        let (target, accel, mode) = match action {
            RobotAction::JointSpeed { qd_rad_s, accel_rad_s2 } => (*qd_rad_s, accel_rad_s2.min(MAX_JOINT_ACCEL_RAD_S2), RobotMode::Running),
            RobotAction::Freedrive { .. } => ([0.0; 6], STOP_DECEL_RAD_S2, RobotMode::Freedrive),
            RobotAction::Stop { .. } => ([0.0; 6], STOP_DECEL_RAD_S2, RobotMode::Stopped),
        };
        let max_change = accel * dt_s;
        for j in 0..6 {
            let wanted = target[j].clamp(-MAX_JOINT_SPEED_RAD_S, MAX_JOINT_SPEED_RAD_S);
            let change = (wanted - self.qd_rad_s[j]).clamp(-max_change, max_change);
            self.qd_rad_s[j] += change;
            self.q_rad[j] += self.qd_rad_s[j] * dt_s;
        }
        self.mode = mode;
        self.time_s += dt_s;
    }

    /// The measured state (stamp left to the caller).
    pub fn state(&self) -> RobotState {
        let tcp = self.arm.forward(&self.q_rad);
        let twist = self.arm.jacobian(&self.q_rad) * Vector6::from(self.qd_rad_s);
        RobotState {
            mode: self.mode as u32,
            safety_mode: 1, // UR's NORMAL
            controller_time_s: self.time_s,
            q_rad: self.q_rad,
            qd_rad_s: self.qd_rad_s,
            tcp_in_base_m: tcp.translation.vector.into(),
            tcp_rotation_base: tcp.rotation.scaled_axis().into(),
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

    const DT: f64 = 0.002;

    #[test]
    fn speeds_ramp_at_the_commanded_acceleration_and_positions_integrate() {
        let mut arm = SimUr10::new(Ur10::cb3(), [0.0; 6], 500.0);
        let action = RobotAction::JointSpeed { qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, -0.1], accel_rad_s2: 1.0 };
        arm.step(&action, DT);
        // 1 rad/s² for 2 ms: 0.002 rad/s.
        assert!((arm.state().qd_rad_s[0] - 0.002).abs() < 1e-12);
        for _ in 0..500 {
            arm.step(&action, DT);
        }
        let s = arm.state();
        assert!((s.qd_rad_s[0] - 0.2).abs() < 1e-12 && (s.qd_rad_s[5] + 0.1).abs() < 1e-12);
        // Ramp 0.2 s to 0.2 rad/s (0.02 rad), then 0.802 s at 0.2 rad/s: about 0.18 rad.
        assert!((s.q_rad[0] - 0.18).abs() < 0.002, "{}", s.q_rad[0]);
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
        // 1 rad/s at 10 rad/s²: still after 0.1 s.
        for _ in 0..50 {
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
    fn reports_tcp_pose_and_velocity_from_the_kinematics() {
        let arm_model = Ur10::cb3();
        let q = [0.1, -1.4, 1.5, -1.6, -1.57, 0.2];
        let mut arm = SimUr10::new(Ur10::cb3(), q, 500.0);
        let s = arm.state();
        let tcp = arm_model.forward(&q);
        assert_eq!(s.tcp_in_base_m, <[f64; 3]>::from(tcp.translation.vector));
        arm.step(&RobotAction::JointSpeed { qd_rad_s: [0.3, 0.0, 0.0, 0.0, 0.0, 0.0], accel_rad_s2: 40.0 }, 0.01);
        let s = arm.state();
        // Turning the base joint moves the TCP tangentially: speed = 0.3 rad/s × radius in xy.
        let r = s.tcp_in_base_m[0].hypot(s.tcp_in_base_m[1]);
        let v = s.tcp_velocity_base_m_s[0].hypot(s.tcp_velocity_base_m_s[1]);
        assert!((v - 0.3 * r).abs() < 1e-6, "v {v}, expected {}", 0.3 * r);
    }
}
