//! The register contract between our PC-side driver and our URScript program: which RTDE
//! registers carry what, the command words and program states, and the program's timing
//! constants. The program itself, `services/device-io/urscript/glide_control.script`, is
//! embedded here as [`PROGRAM`] and is the one home of its constants: the command words, the
//! program states, [`WATCHDOG_S`] and [`STOP_DECEL_RAD_S2`] are read out of its text at compile
//! time ([`script_constant`]), so an edit to the script changes the PC side with it, and a
//! constant the script no longer defines stops the build.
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

/// Our program, as device-io uploads it and the controller simulator runs it.
pub const PROGRAM: &str = include_str!("../../device-io/urscript/glide_control.script");

/// Command word values (`input_int_register_0`).
pub const CMD_STOP: i32 = script_int("CMD_STOP");
pub const CMD_SPEEDJ: i32 = script_int("CMD_SPEEDJ");
pub const CMD_FREEDRIVE: i32 = script_int("CMD_FREEDRIVE");

/// Program states (`output_int_register_0`). 0 is also what an idle register file reads
/// (the PC side's name; the program never writes it).
pub const STATE_NOT_RUNNING: i32 = 0;
pub const STATE_SPEEDJ: i32 = script_int("STATE_SPEEDJ");
pub const STATE_FREEDRIVE: i32 = script_int("STATE_FREEDRIVE");
pub const STATE_STOPPED: i32 = script_int("STATE_STOPPED");
pub const STATE_WATCHDOG_STOP: i32 = script_int("STATE_WATCHDOG_STOP");
/// Braking (stopj) on the way into freedrive: no speed command followed, not yet pushable.
pub const STATE_BRAKING: i32 = script_int("STATE_BRAKING");

/// Longest the watchdog counter may stay unchanged, s (the script's `WATCHDOG_S`).
pub const WATCHDOG_S: f64 = script_number("WATCHDOG_S");
/// stopj's deceleration, rad/s² (the script's `STOP_DECEL`).
pub const STOP_DECEL_RAD_S2: f64 = script_number("STOP_DECEL");
/// The joint speed the program clamps every target to, rad/s (the script's `MAX_JOINT_SPEED`).
pub const MAX_JOINT_SPEED_RAD_S: f64 = script_number("MAX_JOINT_SPEED");
/// The longest the program brakes (from the clamped speed at `STOP_DECEL`), s.
pub const MAX_BRAKING_S: f64 = MAX_JOINT_SPEED_RAD_S / STOP_DECEL_RAD_S2;

/// [`script_constant`] of [`PROGRAM`], or a build error naming the constant.
const fn script_number(name: &str) -> f64 {
    match script_constant(PROGRAM, name) {
        Some(v) => v,
        None => panic!("glide_control.script does not assign this constant a plain number"),
    }
}

const fn script_int(name: &str) -> i32 {
    let v = script_number(name);
    let i = v as i32;
    if i as f64 != v {
        panic!("glide_control.script gives this constant a value that is not an integer");
    }
    i
}

/// The value of the first line of `text` that reads `NAME = <number>` (leading spaces allowed,
/// a plain non-negative decimal such as `0.1`, `4` or `40.0`, anything after it a comment);
/// None when no such line exists. A `const fn`, so the PC side's constants come out of the
/// script at build time; tests use it on rewritten copies of the script.
pub const fn script_constant(text: &str, name: &str) -> Option<f64> {
    let t = text.as_bytes();
    let n = name.as_bytes();
    let mut line_start = 0;
    while line_start < t.len() {
        let mut i = line_start;
        while i < t.len() && (t[i] == b' ' || t[i] == b'\t') {
            i += 1;
        }
        // The name, then not another name character.
        let mut k = 0;
        while k < n.len() && i + k < t.len() && t[i + k] == n[k] {
            k += 1;
        }
        if k == n.len() {
            let mut j = i + k;
            while j < t.len() && t[j] == b' ' {
                j += 1;
            }
            if j < t.len() && t[j] == b'=' && (j + 1 >= t.len() || t[j + 1] != b'=') {
                j += 1;
                while j < t.len() && t[j] == b' ' {
                    j += 1;
                }
                let mut mantissa: u64 = 0;
                let mut scale: u64 = 1;
                let mut digits = 0;
                let mut in_fraction = false;
                while j < t.len()
                    && (t[j].is_ascii_digit() || (t[j] == b'.' && !in_fraction))
                    && digits < 18
                {
                    if t[j] == b'.' {
                        in_fraction = true;
                    } else {
                        mantissa = mantissa * 10 + (t[j] - b'0') as u64;
                        digits += 1;
                        if in_fraction {
                            scale *= 10;
                        }
                    }
                    j += 1;
                }
                let ends_well =
                    j >= t.len() || t[j] == b'\n' || t[j] == b' ' || t[j] == b'\r' || t[j] == b'#';
                if digits > 0 && ends_well {
                    // One correctly rounded division: the same f64 as parsing the text.
                    return Some(mantissa as f64 / scale as f64);
                }
            }
        }
        while line_start < t.len() && t[line_start] != b'\n' {
            line_start += 1;
        }
        line_start += 1;
    }
    None
}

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
        STATE_BRAKING => "BRAKING",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::variables::{input_type, output_type};

    #[test]
    fn constants_come_out_of_the_script() {
        assert_eq!((WATCHDOG_S, STOP_DECEL_RAD_S2), (0.1, 4.0));
        assert_eq!((CMD_STOP, CMD_SPEEDJ, CMD_FREEDRIVE), (0, 1, 2));
        assert_eq!(
            (
                STATE_SPEEDJ,
                STATE_FREEDRIVE,
                STATE_STOPPED,
                STATE_WATCHDOG_STOP
            ),
            (1, 2, 3, 4)
        );
        let edited = PROGRAM.replace("WATCHDOG_S = 0.1", "WATCHDOG_S = 0.25");
        assert_eq!(script_constant(&edited, "WATCHDOG_S"), Some(0.25));
        // A longer name that starts with the asked one, a comparison, and a missing name.
        assert_eq!(
            script_constant("  X_LONG = 3\n  X == 2\n  X = 7 # note\n", "X"),
            Some(7.0)
        );
        assert_eq!(script_constant("Y = a\n", "Y"), None);
        assert_eq!(script_constant("", "Y"), None);
        assert!(PROGRAM.trim_start().starts_with("def ") && PROGRAM.trim_end().ends_with("end"));
    }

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
