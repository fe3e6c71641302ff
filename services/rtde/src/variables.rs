//! The controller's RTDE variables and their types: what a UR controller (CB3 3.x, e-Series 5.x)
//! offers as outputs and accepts as inputs. The simulator answers recipes from this table
//! (a name not in it is `NOT_FOUND`); a client can check a recipe before sending it.
//!
//! It covers everything the Python `ur-rtde` 1.6 `RTDEReceiveInterface` asks for (logged from
//! its setup request), the general-purpose registers, and the common I/O inputs.

use crate::protocol::VarType;
use VarType::*;

/// Number of int and double registers in each direction (0..=47).
pub const REGISTER_COUNT: u32 = 48;
/// The single bit registers are numbered 64..=127 (0..63 are packed in two UINT32 words).
pub const BIT_REGISTER_FIRST: u32 = 64;
pub const BIT_REGISTER_LAST: u32 = 127;

/// Named (non-register) output variables.
pub const OUTPUTS: &[(&str, VarType)] = &[
    ("timestamp", Double),
    ("target_q", Vector6d),
    ("target_qd", Vector6d),
    ("target_qdd", Vector6d),
    ("target_current", Vector6d),
    ("target_moment", Vector6d),
    ("actual_q", Vector6d),
    ("actual_qd", Vector6d),
    ("actual_current", Vector6d),
    ("actual_current_window", Vector6d),
    ("joint_control_output", Vector6d),
    ("actual_TCP_pose", Vector6d),
    ("actual_TCP_speed", Vector6d),
    ("actual_TCP_force", Vector6d),
    ("target_TCP_pose", Vector6d),
    ("target_TCP_speed", Vector6d),
    ("actual_digital_input_bits", Uint64),
    ("joint_temperatures", Vector6d),
    ("actual_execution_time", Double),
    ("robot_mode", Int32),
    ("joint_mode", Vector6Int32),
    ("safety_mode", Int32),
    ("safety_status", Int32),
    ("actual_tool_accelerometer", Vector3d),
    ("speed_scaling", Double),
    ("target_speed_fraction", Double),
    ("actual_momentum", Double),
    ("actual_main_voltage", Double),
    ("actual_robot_voltage", Double),
    ("actual_robot_current", Double),
    ("actual_joint_voltage", Vector6d),
    ("actual_digital_output_bits", Uint64),
    ("runtime_state", Uint32),
    ("elbow_position", Vector3d),
    ("elbow_velocity", Vector3d),
    ("robot_status_bits", Uint32),
    ("safety_status_bits", Uint32),
    ("analog_io_types", Uint32),
    ("standard_analog_input0", Double),
    ("standard_analog_input1", Double),
    ("standard_analog_output0", Double),
    ("standard_analog_output1", Double),
    ("io_current", Double),
    ("euromap67_input_bits", Uint32),
    ("euromap67_output_bits", Uint32),
    ("euromap67_24V_voltage", Double),
    ("euromap67_24V_current", Double),
    ("tool_mode", Uint32),
    ("tool_analog_input_types", Uint32),
    ("tool_analog_input0", Double),
    ("tool_analog_input1", Double),
    ("tool_output_voltage", Int32),
    ("tool_output_current", Double),
    ("tool_temperature", Double),
    ("tcp_force_scalar", Double),
    ("output_bit_registers0_to_31", Uint32),
    ("output_bit_registers32_to_63", Uint32),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("tool_output_mode", Uint8),
    ("tool_digital_output0_mode", Uint8),
    ("tool_digital_output1_mode", Uint8),
    ("payload", Double),
    ("payload_cog", Vector3d),
    ("payload_inertia", Vector6d),
    ("script_control_line", Uint32),
    ("ft_raw_wrench", Vector6d),
    ("joint_position_deviation_ratio", Double),
    ("collision_detection_ratio", Double),
    ("tcp_offset", Vector6d),
    ("speed_slider_mask", Uint32),
    ("speed_slider_fraction", Double),
];

/// Named (non-register) input variables.
pub const INPUTS: &[(&str, VarType)] = &[
    ("speed_slider_mask", Uint32),
    ("speed_slider_fraction", Double),
    ("standard_digital_output_mask", Uint8),
    ("standard_digital_output", Uint8),
    ("configurable_digital_output_mask", Uint8),
    ("configurable_digital_output", Uint8),
    ("tool_digital_output_mask", Uint8),
    ("tool_digital_output", Uint8),
    ("standard_analog_output_mask", Uint8),
    ("standard_analog_output_type", Uint8),
    ("standard_analog_output_0", Double),
    ("standard_analog_output_1", Double),
    ("input_bit_registers0_to_31", Uint32),
    ("input_bit_registers32_to_63", Uint32),
    ("external_force_torque", Vector6d),
    ("payload_mass", Double),
    ("payload_cog", Vector3d),
    ("payload_inertia", Vector6d),
];

/// A general-purpose register named by one of the patterns `<prefix>N`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Register {
    Int(usize),
    Double(usize),
    /// Bit register 64..=127, as its number.
    Bit(usize),
}

impl Register {
    pub fn var_type(self) -> VarType {
        match self {
            Register::Int(_) => Int32,
            Register::Double(_) => Double,
            Register::Bit(_) => Bool,
        }
    }
}

/// Register direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    Input,
    Output,
}

/// Parses `input_int_register_7`, `output_double_register_47`, `input_bit_register_64`...
/// Only canonical numbers count (no leading zeros, no sign).
pub fn parse_register(name: &str) -> Option<(Direction, Register)> {
    let (direction, rest) = if let Some(r) = name.strip_prefix("input_") {
        (Direction::Input, r)
    } else if let Some(r) = name.strip_prefix("output_") {
        (Direction::Output, r)
    } else {
        return None;
    };
    let (kind, digits) = if let Some(d) = rest.strip_prefix("int_register_") {
        ('i', d)
    } else if let Some(d) = rest.strip_prefix("double_register_") {
        ('d', d)
    } else if let Some(d) = rest.strip_prefix("bit_register_") {
        ('b', d)
    } else {
        return None;
    };
    if digits.is_empty() || digits.len() > 3 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let n: u32 = digits.parse().ok()?;
    if n.to_string() != digits {
        return None;
    }
    let reg = match kind {
        'i' if n < REGISTER_COUNT => Register::Int(n as usize),
        'd' if n < REGISTER_COUNT => Register::Double(n as usize),
        'b' if (BIT_REGISTER_FIRST..=BIT_REGISTER_LAST).contains(&n) => Register::Bit(n as usize),
        _ => return None,
    };
    Some((direction, reg))
}

/// Type of an output variable (readable by an output recipe), `None` when the controller has
/// no such output. Both the output and the input registers can be read.
pub fn output_type(name: &str) -> Option<VarType> {
    if let Some((_, reg)) = parse_register(name) {
        return Some(reg.var_type());
    }
    OUTPUTS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Type of an input variable (writable by an input recipe), `None` when the controller has no
/// such input.
pub fn input_type(name: &str) -> Option<VarType> {
    if let Some((direction, reg)) = parse_register(name) {
        return (direction == Direction::Input).then_some(reg.var_type());
    }
    INPUTS.iter().find(|(n, _)| *n == name).map(|(_, t)| *t)
}

/// Every output name, registers included.
pub fn output_names() -> Vec<String> {
    let mut v: Vec<String> = OUTPUTS.iter().map(|(n, _)| n.to_string()).collect();
    for dir in ["input", "output"] {
        for i in 0..REGISTER_COUNT {
            v.push(format!("{dir}_int_register_{i}"));
            v.push(format!("{dir}_double_register_{i}"));
        }
        for i in BIT_REGISTER_FIRST..=BIT_REGISTER_LAST {
            v.push(format!("{dir}_bit_register_{i}"));
        }
    }
    v
}

/// Every input name, registers included.
pub fn input_names() -> Vec<String> {
    let mut v: Vec<String> = INPUTS.iter().map(|(n, _)| n.to_string()).collect();
    for i in 0..REGISTER_COUNT {
        v.push(format!("input_int_register_{i}"));
        v.push(format!("input_double_register_{i}"));
    }
    for i in BIT_REGISTER_FIRST..=BIT_REGISTER_LAST {
        v.push(format!("input_bit_register_{i}"));
    }
    v
}

/// What the Python `ur-rtde` 1.6.5 `RTDEReceiveInterface` asks for on an e-Series controller
/// (on CB3 the same without `ft_raw_wrench`), in its order.
pub const UR_RTDE_RECEIVE_OUTPUTS: &[&str] = &[
    "timestamp",
    "target_q",
    "target_qd",
    "target_qdd",
    "target_current",
    "target_moment",
    "actual_q",
    "actual_qd",
    "actual_current",
    "joint_control_output",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "actual_TCP_force",
    "target_TCP_pose",
    "target_TCP_speed",
    "actual_digital_input_bits",
    "joint_temperatures",
    "actual_execution_time",
    "robot_mode",
    "joint_mode",
    "safety_mode",
    "actual_tool_accelerometer",
    "speed_scaling",
    "target_speed_fraction",
    "actual_momentum",
    "actual_main_voltage",
    "actual_robot_voltage",
    "actual_robot_current",
    "actual_joint_voltage",
    "actual_digital_output_bits",
    "runtime_state",
    "standard_analog_input0",
    "standard_analog_input1",
    "standard_analog_output0",
    "standard_analog_output1",
    "robot_status_bits",
    "safety_status_bits",
    "ft_raw_wrench",
    "payload",
    "payload_cog",
    "payload_inertia",
    "output_int_register_2",
    "output_int_register_12",
    "output_int_register_13",
    "output_int_register_14",
    "output_int_register_15",
    "output_int_register_16",
    "output_int_register_17",
    "output_int_register_18",
    "output_int_register_19",
    "output_double_register_12",
    "output_double_register_13",
    "output_double_register_14",
    "output_double_register_15",
    "output_double_register_16",
    "output_double_register_17",
    "output_double_register_18",
    "output_double_register_19",
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ur_rtde_receive_recipe_is_fully_known() {
        for name in UR_RTDE_RECEIVE_OUTPUTS {
            assert!(
                output_type(name).is_some(),
                "{name} missing from the output table"
            );
        }
    }

    #[test]
    fn registers_parse_only_in_range_and_canonical() {
        assert_eq!(output_type("output_int_register_0"), Some(Int32));
        assert_eq!(output_type("output_int_register_47"), Some(Int32));
        assert_eq!(output_type("output_int_register_48"), None);
        assert_eq!(output_type("output_int_register_07"), None);
        assert_eq!(output_type("output_int_register_"), None);
        assert_eq!(output_type("output_int_register_+1"), None);
        assert_eq!(output_type("output_double_register_5"), Some(Double));
        assert_eq!(output_type("output_bit_register_64"), Some(Bool));
        assert_eq!(output_type("output_bit_register_127"), Some(Bool));
        assert_eq!(output_type("output_bit_register_63"), None);
        assert_eq!(output_type("input_double_register_6"), Some(Double));
        assert_eq!(input_type("input_int_register_1"), Some(Int32));
        assert_eq!(input_type("output_int_register_1"), None);
        assert_eq!(input_type("speed_slider_fraction"), Some(Double));
        assert_eq!(input_type("actual_q"), None);
        assert_eq!(output_type("no_such_variable"), None);
    }

    #[test]
    fn name_lists_agree_with_lookups() {
        for n in output_names() {
            assert!(output_type(&n).is_some(), "{n}");
        }
        for n in input_names() {
            assert!(input_type(&n).is_some(), "{n}");
        }
        assert_eq!(output_names().len(), OUTPUTS.len() + 2 * (48 * 2 + 64));
    }
}
