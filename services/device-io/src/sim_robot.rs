//! The UR10 simulated inside device-io, for desk runs without `glide-ur-sim`: the simulator's
//! own controller (`glide_ur_sim::Controller`: the URScript interpreter running our real
//! program, [`crate::rtde_robot::PROGRAM`], on the arm model `glide_ur10::ArmMotion`), stepped
//! one cycle per `read_state` by device-io's loop. device-io drives it through the same driver
//! as a real controller ([`crate::rtde_robot::RtdeUr10::in_process`]): the same input recipe
//! written into the registers, the same output recipe read back, the same re-arming and
//! checks — so the tree has one robot-side behaviour, not a model per simulator.
//!
//! Measured cost of one cycle (interpreter on our program plus the arm model and its
//! kinematics, release build, 2-core VM): about 5 µs for the controller alone, about 6 µs with
//! this driver around it, against a 2 ms period at 500 Hz.

use std::sync::Arc;

use glide_rtde::client::DataPackage;
use glide_rtde::program;
use glide_rtde::protocol::{TextMessage, Value, VarType};
use glide_rtde::variables;
use crate::params::RobotConfig;
use glide_ur_sim::Controller;

use crate::driver::DriverError;

/// A controller in this process, running our program.
pub struct InProcessController {
    controller: Controller,
    /// The driver's input recipe, as the controller applies it.
    inputs: Vec<(String, VarType)>,
    outputs: Arc<[String]>,
    output_types: Vec<VarType>,
}

impl InProcessController {
    /// The arm of `robot` (model, rate, initial joints, tool, payload), our program uploaded.
    pub fn new(robot: &RobotConfig, script: &str) -> Result<Self, DriverError> {
        let mut controller = Controller::new(robot.model, robot.initial_q_rad, robot.rtde.payload_kg, robot.tcp_offset);
        controller.period_s = 1.0 / robot.rate_hz;
        controller.log_to_stderr = false;
        controller.keep_messages();
        controller
            .load_script(script)
            .map_err(|e| DriverError::LinkLost { device: "in-process UR controller".into(), why: format!("our program was refused: {e}") })?;
        let typed = |names: &[&str], table: fn(&str) -> Option<VarType>| -> Vec<(String, VarType)> {
            names.iter().filter_map(|n| table(n).map(|t| (n.to_string(), t))).collect()
        };
        let inputs = typed(&program::DRIVER_INPUTS, variables::input_type);
        let outputs = typed(&program::DRIVER_OUTPUTS, variables::output_type);
        Ok(Self {
            controller,
            inputs,
            outputs: outputs.iter().map(|(n, _)| n.clone()).collect(),
            output_types: outputs.iter().map(|(_, t)| *t).collect(),
        })
    }

    /// One controller cycle, then its state package in the driver's output recipe (the
    /// package's buffers are reused: no allocation per cycle).
    pub fn cycle_into(&mut self, package: &mut DataPackage) {
        self.controller.step();
        if !Arc::ptr_eq(&package.names, &self.outputs) {
            package.names = self.outputs.clone();
        }
        package.values.clear();
        for (name, t) in self.outputs.iter().zip(&self.output_types) {
            package.values.push(self.controller.output_value(name, *t));
        }
    }

    /// Writes the driver's input registers, as an RTDE input package does.
    pub fn write_inputs(&mut self, values: &[Value]) {
        self.controller.apply_inputs(&self.inputs, values);
    }

    pub fn take_messages(&mut self) -> Vec<TextMessage> {
        self.controller.take_messages()
    }
}

#[cfg(test)]
mod tests {
    use ipc_types::{RobotMode, RobotState};

    use crate::driver::RobotDriver;
    use crate::guard::RobotAction;
    use crate::rtde_robot::RtdeUr10;

    fn robot() -> RtdeUr10 {
        RtdeUr10::in_process(&crate::params::shipped_section("robot")).expect("in-process controller")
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
        assert!(notices.iter().any(|n| n.contains("glide_control: started")), "{notices:?}");
        let first = cycles(&mut r, &RobotAction::Stop { reason: 0 }, 1);
        assert_eq!(RobotMode::from_u32(first.mode), Some(RobotMode::Stopped));
        // 10 rad/s asked: the script clamps it to the joint limit.
        let go = RobotAction::JointSpeed { qd_rad_s: [0.2, 0.0, 0.0, 0.0, 0.0, 10.0], accel_rad_s2: 40.0 };
        let s = cycles(&mut r, &go, 100);
        assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Running));
        assert_eq!((s.qd_rad_s[0], s.qd_rad_s[5]), (0.2, glide_ur10::MAX_JOINT_SPEED_RAD_S));
        assert!((s.controller_time_s - first.controller_time_s - 100.0 * 0.002).abs() < 1e-9);
        let s = cycles(&mut r, &RobotAction::Freedrive { reason: 1 }, 500);
        assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Freedrive));
        assert_eq!(s.qd_rad_s, [0.0; 6], "stopj before freedrive");
    }

    #[test]
    fn a_nan_speed_stops_the_arm() {
        let mut r = robot();
        cycles(&mut r, &RobotAction::JointSpeed { qd_rad_s: [0.5; 6], accel_rad_s2: 10.0 }, 100);
        let s = cycles(&mut r, &RobotAction::JointSpeed { qd_rad_s: [0.5, f64::NAN, 0.5, 0.5, 0.5, 0.5], accel_rad_s2: 10.0 }, 100);
        assert_eq!(s.qd_rad_s, [0.0; 6]);
        assert_eq!(RobotMode::from_u32(s.mode), Some(RobotMode::Stopped));
    }

    /// The in-process stepping cost per cycle, for the figure in this file's header (run with
    /// `--ignored --nocapture`).
    #[test]
    #[ignore]
    fn cost_per_cycle() {
        let mut r = robot();
        let go = RobotAction::JointSpeed { qd_rad_s: [0.1, -0.1, 0.05, 0.0, 0.2, 0.0], accel_rad_s2: 2.0 };
        let n = 100_000;
        let t0 = std::time::Instant::now();
        cycles(&mut r, &go, n);
        println!("in-process cycle (driver + controller + our program + arm): {:.2} µs", t0.elapsed().as_secs_f64() / n as f64 * 1e6);
    }
}
