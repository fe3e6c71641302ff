//! The simulated controller inside the driver's process, for desk runs without the RTDE
//! server: [`Controller`] (the URScript interpreter running our real program on the arm model
//! `glide_ur10::ArmMotion`) behind `glide_rtde::link::InProcessController`, stepped one cycle
//! per state package by device-io's loop. device-io drives it through the same driver as a real
//! controller (`glide_device_io::rtde_robot::RtdeUr10::in_process`): the same input recipe
//! written into the registers, the same output recipe read back, the same re-arming and checks,
//! so the tree has one robot-side behaviour, not a model per simulator.
//!
//! Measured cost of one cycle (interpreter on our program plus the arm model and its
//! kinematics, release build, 2-core VM): about 5 µs for the controller alone, about 6 µs with
//! the driver around it, against a 2 ms period at 500 Hz.

use std::sync::Arc;

use glide_rtde::client::DataPackage;
use glide_rtde::link::InProcessController;
use glide_rtde::program;
use glide_rtde::protocol::{TextMessage, Value, VarType};
use glide_rtde::variables;

use crate::controller::Controller;
use crate::urscript::ScriptError;

/// What the simulated arm starts as (the arm as installed, `[robot]`).
pub use glide_ur10::ArmSetup;

/// The `glide-ur-sim` arguments that start the controller simulator as `setup` (the
/// simulator's rate is its model's): `glide-launch` and `glide-replay --robot sim` start it
/// with them, so the simulator's flags are spelled here, beside the simulator.
pub fn command_line(setup: &ArmSetup) -> Vec<String> {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    vec![
        "--model".into(),
        setup.model.as_str().into(),
        "--initial-q".into(),
        list(&setup.initial_q_rad),
        "--payload-kg".into(),
        setup.payload_kg.to_string(),
        "--tcp-offset".into(),
        list(&setup.tcp_offset),
    ]
}

/// A controller in this process, running the uploaded program.
pub struct InProcessArm {
    controller: Controller,
    /// The driver's input recipe, as the controller applies it.
    inputs: Vec<(String, VarType)>,
    outputs: Arc<[String]>,
    output_types: Vec<VarType>,
}

impl InProcessArm {
    /// The arm of `setup`, with `script` (our program) uploaded and refused if it does not
    /// parse.
    pub fn new(setup: ArmSetup, script: &str) -> Result<Self, ScriptError> {
        let mut controller = Controller::new(
            setup.model,
            setup.initial_q_rad,
            setup.payload_kg,
            setup.tcp_offset,
        );
        controller.period_s = 1.0 / setup.rate_hz;
        controller.log_to_stderr = false;
        controller.keep_messages();
        controller.load_script(script)?;
        let typed =
            |names: &[&str], table: fn(&str) -> Option<VarType>| -> Vec<(String, VarType)> {
                names
                    .iter()
                    .filter_map(|n| table(n).map(|t| (n.to_string(), t)))
                    .collect()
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
}

impl InProcessArm {
    /// [`InProcessArm::new`] as the RTDE driver's `in_process` asks for it: the controller
    /// behind its interface, or why our program was refused.
    pub fn open(setup: ArmSetup, script: &str) -> Result<Box<dyn InProcessController>, String> {
        Self::new(setup, script)
            .map(|arm| Box::new(arm) as Box<dyn InProcessController>)
            .map_err(|e| e.to_string())
    }
}

impl InProcessController for InProcessArm {
    fn cycle_into(&mut self, package: &mut DataPackage) {
        self.controller.step();
        if !Arc::ptr_eq(&package.names, &self.outputs) {
            package.names = self.outputs.clone();
        }
        package.values.clear();
        for (name, t) in self.outputs.iter().zip(&self.output_types) {
            package.values.push(self.controller.output_value(name, *t));
        }
    }

    fn write_inputs(&mut self, values: &[Value]) {
        self.controller.apply_inputs(&self.inputs, values);
    }

    fn take_messages(&mut self) -> Vec<TextMessage> {
        self.controller.take_messages()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Model;

    #[test]
    fn the_command_line_gives_back_every_value_of_the_setup() {
        let setup = ArmSetup {
            model: Model::Cb3,
            rate_hz: 125.0,
            initial_q_rad: [0.1, -std::f64::consts::FRAC_PI_2, 1.2, -0.3, 1e-9, 3.0],
            payload_kg: 2.25,
            tcp_offset: [0.0, 0.0, 0.15, 0.0, 0.0, -0.5],
        };
        let args = command_line(&setup);
        let value = |flag: &str| {
            args.iter()
                .position(|a| a == flag)
                .map(|i| args[i + 1].clone())
                .unwrap_or_else(|| panic!("{flag} missing from {args:?}"))
        };
        let six = |text: String| -> Vec<f64> {
            text.split(',')
                .map(|x| x.parse().expect("number"))
                .collect()
        };
        assert_eq!(value("--model"), "cb3");
        assert_eq!(six(value("--initial-q")), setup.initial_q_rad.to_vec());
        assert_eq!(value("--payload-kg").parse::<f64>().ok(), Some(2.25));
        assert_eq!(six(value("--tcp-offset")), setup.tcp_offset.to_vec());
        assert_eq!(args.len(), 8);
    }
}
