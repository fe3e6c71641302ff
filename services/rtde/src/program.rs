//! The register contract between our PC-side driver and our URScript program: which RTDE
//! registers carry what, the command words and program states, and the program's timing
//! constants. The program (written elsewhere) and the simulator both implement this contract.
//!
//! Inputs (driver → program): `input_int_register_0` command word, `input_int_register_1`
//! watchdog counter (the driver changes it every cycle), `input_double_register_0..5` joint
//! speed targets in rad/s, `input_double_register_6` the speedj acceleration in rad/s².
//! Outputs (program → driver): `output_int_register_0` program state, `output_int_register_1`
//! the last counter value the program saw.
//!
//! A counter unchanged for longer than [`WATCHDOG_S`] makes the program stopj at
//! [`STOP_DECEL_RAD_S2`], leave freedrive, and report [`STATE_WATCHDOG_STOP`]. After that it
//! accepts [`CMD_SPEEDJ`] / [`CMD_FREEDRIVE`] again only once it has seen the counter advance
//! while the command word was [`CMD_STOP`] (re-arm).

/// First line of our program; the controller (and the simulator) know it by this.
pub const PROGRAM_HEADER: &str = "# glide-urscript v1";

/// Command word values (`input_int_register_0`).
pub const CMD_STOP: i32 = 0;
pub const CMD_SPEEDJ: i32 = 1;
pub const CMD_FREEDRIVE: i32 = 2;

/// Program states (`output_int_register_0`). 0 is also what an idle register file reads.
pub const STATE_NOT_RUNNING: i32 = 0;
pub const STATE_SPEEDJ: i32 = 1;
pub const STATE_FREEDRIVE: i32 = 2;
pub const STATE_STOPPED: i32 = 3;
pub const STATE_WATCHDOG_STOP: i32 = 4;

/// Longest the watchdog counter may stay unchanged, s.
pub const WATCHDOG_S: f64 = 0.1;
/// stopj's deceleration, rad/s².
pub const STOP_DECEL_RAD_S2: f64 = 4.0;

pub const REG_COMMAND: &str = "input_int_register_0";
pub const REG_WATCHDOG_COUNTER: &str = "input_int_register_1";
pub const REG_SPEED_TARGET_RAD_S: [&str; 6] = [
    "input_double_register_0",
    "input_double_register_1",
    "input_double_register_2",
    "input_double_register_3",
    "input_double_register_4",
    "input_double_register_5",
];
pub const REG_ACCEL_RAD_S2: &str = "input_double_register_6";
pub const REG_STATE: &str = "output_int_register_0";
pub const REG_COUNTER_SEEN: &str = "output_int_register_1";

/// Register indices (for the register file) of the same.
pub const IDX_COMMAND: usize = 0;
pub const IDX_WATCHDOG_COUNTER: usize = 1;
pub const IDX_SPEED_TARGET_FIRST: usize = 0;
pub const IDX_ACCEL: usize = 6;
pub const IDX_STATE: usize = 0;
pub const IDX_COUNTER_SEEN: usize = 1;

/// The driver's input recipe, in this order: command, counter, six speed targets, acceleration.
pub const DRIVER_INPUTS: [&str; 9] = [
    REG_COMMAND,
    REG_WATCHDOG_COUNTER,
    REG_SPEED_TARGET_RAD_S[0],
    REG_SPEED_TARGET_RAD_S[1],
    REG_SPEED_TARGET_RAD_S[2],
    REG_SPEED_TARGET_RAD_S[3],
    REG_SPEED_TARGET_RAD_S[4],
    REG_SPEED_TARGET_RAD_S[5],
    REG_ACCEL_RAD_S2,
];

/// The driver's output recipe (`payload` and `tcp_offset`: checked before freedrive).
pub const DRIVER_OUTPUTS: [&str; 12] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "payload",
    "tcp_offset",
    REG_STATE,
    REG_COUNTER_SEEN,
];

/// Name of a program state, for logs.
pub fn state_name(state: i32) -> &'static str {
    match state {
        STATE_NOT_RUNNING => "NOT_RUNNING",
        STATE_SPEEDJ => "SPEEDJ",
        STATE_FREEDRIVE => "FREEDRIVE",
        STATE_STOPPED => "STOPPED",
        STATE_WATCHDOG_STOP => "WATCHDOG_STOP",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::{input_type, output_type};

    #[test]
    fn contract_names_are_real_variables() {
        for n in DRIVER_INPUTS {
            assert!(input_type(n).is_some(), "{n}");
        }
        for n in DRIVER_OUTPUTS {
            assert!(output_type(n).is_some(), "{n}");
        }
        assert_eq!(REG_COMMAND, format!("input_int_register_{IDX_COMMAND}"));
        assert_eq!(
            REG_WATCHDOG_COUNTER,
            format!("input_int_register_{IDX_WATCHDOG_COUNTER}")
        );
        assert_eq!(
            REG_ACCEL_RAD_S2,
            format!("input_double_register_{IDX_ACCEL}")
        );
        assert_eq!(REG_STATE, format!("output_int_register_{IDX_STATE}"));
        assert_eq!(
            REG_COUNTER_SEEN,
            format!("output_int_register_{IDX_COUNTER_SEEN}")
        );
    }
}
