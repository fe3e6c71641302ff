//! The simulated controller: the register file, the arm (`glide_ur10::ArmMotion`, the motion
//! model device-io's in-process arm uses too), our URScript program's behaviour (the register
//! contract of `glide_rtde::program`), and the RTDE output values. One
//! [`Controller::step`] is one controller cycle; the tick thread calls it at the controller rate
//! and it also hands the due output data packages to the connected RTDE sessions.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::Sender;

use glide_rtde::program::{self, *};
use glide_rtde::protocol::{self, ControllerVersion, TextMessage, ToClient, Value, VarType};
use glide_rtde::variables::{self, Direction, Register};
use glide_ur10::{ArmMotion, Ur10};

use crate::Model;

pub use glide_ur10::JOINT_LIMIT_RAD;
/// robot_mode RUNNING.
pub const ROBOT_MODE_RUNNING: i32 = 7;
/// safety_mode NORMAL.
pub const SAFETY_MODE_NORMAL: i32 = 1;
/// runtime_state values.
pub const RUNTIME_STOPPED: u32 = 1;
pub const RUNTIME_PLAYING: u32 = 2;
/// Data packages queued for one session beyond which new ones are dropped (a client that
/// does not read).
const MAX_QUEUED: usize = 2000;
const MESSAGE_SOURCE: &str = "glide-ur-sim";

/// One output recipe of one session.
pub struct SimOutputRecipe {
    pub id: u8,
    /// A package every `divisor` controller cycles.
    pub divisor: u64,
    pub names: Vec<String>,
    pub types: Vec<VarType>,
}

/// What the controller keeps of a connected RTDE session.
pub struct SessionLink {
    pub tx: Sender<Vec<u8>>,
    pub queued: Arc<AtomicUsize>,
    pub started: bool,
    pub outputs: Vec<SimOutputRecipe>,
    pub inputs: HashMap<u8, Vec<(String, VarType)>>,
    pub next_recipe_id: u8,
}

impl SessionLink {
    /// Queues encoded bytes; replies always go, data packages only while the client keeps up.
    pub fn push(&self, packet: ToClient, is_data: bool) {
        if is_data && self.queued.load(Ordering::Relaxed) >= MAX_QUEUED {
            return;
        }
        let mut bytes = Vec::new();
        match protocol::encode(&packet.into(), &mut bytes) {
            Ok(()) => {
                self.queued.fetch_add(1, Ordering::Relaxed);
                if self.tx.send(bytes).is_err() {
                    self.queued.fetch_sub(1, Ordering::Relaxed);
                }
            }
            Err(e) => eprintln!("glide-ur-sim: cannot encode a packet: {e}"),
        }
    }
}

/// Our program's run state.
#[derive(Debug, Clone, Copy)]
struct ProgramRun {
    state: i32,
    last_counter: i32,
    last_change_s: f64,
}

pub struct Controller {
    pub model: Model,
    pub period_s: f64,
    pub tick: u64,
    pub time_s: f64,
    /// The arm with the tool of `tcp_offset`.
    arm: ArmMotion,
    /// `actual_TCP_pose` and `actual_TCP_speed` of this cycle.
    tcp_pose_base: [f64; 6],
    tcp_speed_base: [f64; 6],
    payload_kg: f64,
    tcp_offset: [f64; 6],
    in_int: [i32; 48],
    in_double: [f64; 48],
    in_bits: u64,
    out_int: [i32; 48],
    out_double: [f64; 48],
    out_bits: u64,
    named_inputs: HashMap<String, Value>,
    program: Option<ProgramRun>,
    pub sessions: HashMap<u64, SessionLink>,
    /// The highest RTDE protocol version this controller speaks.
    pub rtde_protocol_version: u16,
    /// Input variable → the session that owns it.
    pub input_owner: HashMap<String, u64>,
    next_session: u64,
}

impl Controller {
    pub fn new(
        model: Model,
        initial_q_rad: [f64; 6],
        payload_kg: f64,
        tcp_offset: [f64; 6],
    ) -> Self {
        let arm = match model {
            Model::Cb3 => Ur10::cb3(),
            Model::ESeries => Ur10::e_series(),
        }
        .with_tcp_offset(&tcp_offset);
        let mut c = Controller {
            model,
            period_s: 1.0 / model.rate_hz(),
            tick: 0,
            time_s: 0.0,
            arm: ArmMotion::at_rest(arm, initial_q_rad),
            tcp_pose_base: [0.0; 6],
            tcp_speed_base: [0.0; 6],
            payload_kg,
            tcp_offset,
            in_int: [0; 48],
            in_double: [0.0; 48],
            in_bits: 0,
            out_int: [0; 48],
            out_double: [0.0; 48],
            out_bits: 0,
            named_inputs: HashMap::new(),
            program: None,
            sessions: HashMap::new(),
            rtde_protocol_version: protocol::PROTOCOL_VERSION,
            input_owner: HashMap::new(),
            next_session: 1,
        };
        c.update_tcp();
        c
    }

    pub fn version(&self) -> ControllerVersion {
        self.model.version()
    }

    pub fn rate_hz(&self) -> f64 {
        self.model.rate_hz()
    }

    pub fn add_session(&mut self, tx: Sender<Vec<u8>>, queued: Arc<AtomicUsize>) -> u64 {
        let id = self.next_session;
        self.next_session += 1;
        self.sessions.insert(
            id,
            SessionLink {
                tx,
                queued,
                started: false,
                outputs: Vec::new(),
                inputs: HashMap::new(),
                next_recipe_id: 1,
            },
        );
        id
    }

    /// Forgets a session and frees the inputs it owned. The registers keep their last values,
    /// as on the real controller; our program's watchdog is what stops the arm.
    pub fn remove_session(&mut self, id: u64) {
        self.sessions.remove(&id);
        self.input_owner.retain(|_, owner| *owner != id);
    }

    /// Sends a text message to every connected session.
    pub fn broadcast(&self, level: u8, text: &str) {
        eprintln!("glide-ur-sim: message: {text}");
        let mut end = text.len().min(255);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let text = text.get(..end).unwrap_or("").to_string();
        for s in self.sessions.values() {
            s.push(
                ToClient::TextMessage(TextMessage {
                    level,
                    source: MESSAGE_SOURCE.into(),
                    text: text.clone(),
                }),
                false,
            );
        }
    }

    /// A script arrived on the script port.
    pub fn load_script(&mut self, script: &str) {
        let first_line = script
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty())
            .unwrap_or("");
        if first_line == PROGRAM_HEADER {
            self.program = Some(ProgramRun {
                state: STATE_STOPPED,
                last_counter: self.in_int[IDX_WATCHDOG_COUNTER],
                last_change_s: self.time_s,
            });
            self.out_int[IDX_STATE] = STATE_STOPPED;
            self.out_int[IDX_COUNTER_SEEN] = self.in_int[IDX_WATCHDOG_COUNTER];
            self.broadcast(
                TextMessage::INFO,
                &format!(
                    "Program uploaded ({} bytes): {PROGRAM_HEADER}",
                    script.len()
                ),
            );
            self.broadcast(TextMessage::INFO, "Program started");
        } else {
            let was_running = self.program.take().is_some();
            self.out_int[IDX_STATE] = STATE_NOT_RUNNING;
            let shown: String = first_line.chars().take(60).collect();
            self.broadcast(
                TextMessage::WARNING,
                &format!(
                    "Script is not our program (expected first line '{PROGRAM_HEADER}', found '{shown}'); nothing runs{}",
                    if was_running { "; the running program was stopped" } else { "" }
                ),
            );
        }
    }

    /// Stops our program (dashboard `stop`).
    pub fn stop_program(&mut self) {
        if self.program.take().is_some() {
            self.out_int[IDX_STATE] = STATE_NOT_RUNNING;
            self.broadcast(TextMessage::INFO, "Program stopped");
        }
    }

    pub fn program_running(&self) -> bool {
        self.program.is_some()
    }

    /// Applies an input data package's values to the register file.
    pub fn apply_inputs(&mut self, fields: &[(String, VarType)], values: &[Value]) {
        for ((name, _), value) in fields.iter().zip(values) {
            match (variables::parse_register(name), value) {
                (Some((Direction::Input, Register::Int(i))), Value::Int32(v)) => {
                    if let Some(r) = self.in_int.get_mut(i) {
                        *r = *v;
                    }
                }
                (Some((Direction::Input, Register::Double(i))), Value::Double(v)) => {
                    if let Some(r) = self.in_double.get_mut(i) {
                        *r = *v;
                    }
                }
                (Some((Direction::Input, Register::Bit(n))), Value::Bool(b)) => {
                    let bit =
                        1u64 << ((n as u32).saturating_sub(variables::BIT_REGISTER_FIRST) & 63);
                    if *b {
                        self.in_bits |= bit;
                    } else {
                        self.in_bits &= !bit;
                    }
                }
                _ => {
                    self.named_inputs.insert(name.clone(), *value);
                }
            }
        }
    }

    /// One controller cycle: program, kinematics, then the due data packages.
    pub fn step(&mut self) {
        let dt = self.period_s;
        self.tick += 1;
        self.time_s = self.tick as f64 * dt;
        let (target_rad_s, accel_rad_s2) = self.step_program();
        self.arm.step(&target_rad_s, accel_rad_s2, dt);
        self.update_tcp();
        self.emit_data();
    }

    /// Our program's cycle: watchdog, re-arm, then the command, as the joint speeds it asks
    /// for (rad/s) and the acceleration to reach them at (rad/s²).
    fn step_program(&mut self) -> ([f64; 6], f64) {
        const STOP: ([f64; 6], f64) = ([0.0; 6], STOP_DECEL_RAD_S2);
        let Some(mut run) = self.program else {
            // Nothing runs: whatever motion is left stops.
            return STOP;
        };
        let counter = self.in_int[IDX_WATCHDOG_COUNTER];
        let command = self.in_int[IDX_COMMAND];
        let advanced = counter != run.last_counter;
        if advanced {
            run.last_counter = counter;
            run.last_change_s = self.time_s;
        }
        let stale = self.time_s - run.last_change_s > WATCHDOG_S + 1e-9;
        if run.state == STATE_WATCHDOG_STOP {
            if advanced && command == CMD_STOP {
                run.state = STATE_STOPPED;
                self.broadcast(
                    TextMessage::INFO,
                    "Watchdog re-armed: counter advancing with CMD_STOP",
                );
            }
        } else if stale {
            let was = run.state;
            run.state = STATE_WATCHDOG_STOP;
            self.broadcast(
                TextMessage::WARNING,
                &format!(
                    "Watchdog: counter unchanged for more than {WATCHDOG_S} s (was {}); stopj({STOP_DECEL_RAD_S2}), freedrive ended",
                    program::state_name(was)
                ),
            );
        }
        let motion = if run.state == STATE_WATCHDOG_STOP {
            STOP
        } else {
            match command {
                CMD_SPEEDJ => {
                    let target: [f64; 6] =
                        std::array::from_fn(|i| self.in_double[IDX_SPEED_TARGET_FIRST + i]);
                    let accel = self.in_double[IDX_ACCEL];
                    if target.iter().all(|v| v.is_finite()) && accel.is_finite() && accel > 0.0 {
                        // speedj: the arm's model clamps to its speed and acceleration limits.
                        run.state = STATE_SPEEDJ;
                        (target, accel)
                    } else {
                        // The program refuses a malformed command by stopping.
                        run.state = STATE_STOPPED;
                        STOP
                    }
                }
                CMD_FREEDRIVE => {
                    // Nobody pushes the simulated arm: what motion is left decays, then it holds.
                    run.state = STATE_FREEDRIVE;
                    STOP
                }
                _ => {
                    run.state = STATE_STOPPED;
                    STOP
                }
            }
        };
        self.out_int[IDX_STATE] = run.state;
        self.out_int[IDX_COUNTER_SEEN] = run.last_counter;
        self.program = Some(run);
        motion
    }

    fn update_tcp(&mut self) {
        self.tcp_pose_base = self.arm.tcp_pose_vector();
        self.tcp_speed_base = self.arm.tcp_twist().into();
    }

    fn emit_data(&self) {
        for s in self.sessions.values() {
            if !s.started {
                continue;
            }
            for r in &s.outputs {
                if !self.tick.is_multiple_of(r.divisor.max(1)) {
                    continue;
                }
                let values: Vec<Value> = r
                    .names
                    .iter()
                    .zip(&r.types)
                    .map(|(n, t)| self.output_value(n, *t))
                    .collect();
                s.push(ToClient::data(r.id, &values), true);
            }
        }
    }

    /// The value of an output variable now; variables the simulator does not model read as
    /// nominal constants or zeros of their type.
    pub fn output_value(&self, name: &str, t: VarType) -> Value {
        let running = self.program.is_some();
        let v = match name {
            "timestamp" => Value::Double(self.time_s),
            "actual_q" | "target_q" => Value::Vector6d(self.arm.q_rad()),
            "actual_qd" | "target_qd" => Value::Vector6d(self.arm.qd_rad_s()),
            "target_qdd" => Value::Vector6d(self.arm.qdd_rad_s2()),
            "actual_TCP_pose" | "target_TCP_pose" => Value::Vector6d(self.tcp_pose_base),
            "actual_TCP_speed" | "target_TCP_speed" => Value::Vector6d(self.tcp_speed_base),
            "robot_mode" => Value::Int32(ROBOT_MODE_RUNNING),
            "safety_mode" | "safety_status" => Value::Int32(SAFETY_MODE_NORMAL),
            "runtime_state" => Value::Uint32(if running {
                RUNTIME_PLAYING
            } else {
                RUNTIME_STOPPED
            }),
            "payload" => Value::Double(self.payload_kg),
            "tcp_offset" => Value::Vector6d(self.tcp_offset),
            "joint_mode" => Value::Vector6Int32([253; 6]),
            "speed_scaling" | "target_speed_fraction" => Value::Double(1.0),
            "actual_main_voltage" | "actual_robot_voltage" => Value::Double(48.0),
            "actual_joint_voltage" => Value::Vector6d([48.0; 6]),
            "joint_temperatures" => Value::Vector6d([30.0; 6]),
            "tool_temperature" => Value::Double(30.0),
            "actual_tool_accelerometer" => Value::Vector3d([0.0, 0.0, 9.81]),
            "robot_status_bits" => Value::Uint32(1 | (u32::from(running) << 1)),
            "safety_status_bits" => Value::Uint32(1),
            "actual_execution_time" => Value::Double(0.2),
            "output_bit_registers0_to_31" => Value::Uint32(0),
            "output_bit_registers32_to_63" => Value::Uint32(0),
            "speed_slider_fraction" => self
                .named_inputs
                .get(name)
                .copied()
                .unwrap_or(Value::Double(1.0)),
            _ => match variables::parse_register(name) {
                Some((dir, reg)) => self.register_value(dir, reg),
                None => self
                    .named_inputs
                    .get(name)
                    .copied()
                    .unwrap_or(Value::zero(t)),
            },
        };
        // The table decides the type; a mismatch here would be a simulator bug, answered with
        // zero rather than a wrong layout.
        if v.var_type() == t { v } else { Value::zero(t) }
    }

    fn register_value(&self, dir: Direction, reg: Register) -> Value {
        let (ints, doubles, bits) = match dir {
            Direction::Input => (&self.in_int, &self.in_double, self.in_bits),
            Direction::Output => (&self.out_int, &self.out_double, self.out_bits),
        };
        match reg {
            Register::Int(i) => Value::Int32(ints.get(i).copied().unwrap_or(0)),
            Register::Double(i) => Value::Double(doubles.get(i).copied().unwrap_or(0.0)),
            Register::Bit(n) => {
                let shift = (n as u32).saturating_sub(variables::BIT_REGISTER_FIRST) & 63;
                Value::Bool(bits & (1u64 << shift) != 0)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glide_ur10::MAX_JOINT_SPEED_RAD_S;

    fn running(model: Model) -> Controller {
        let mut c = Controller::new(model, [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], 1.2, [0.0; 6]);
        c.load_script(&format!("{PROGRAM_HEADER}\ndef glide():\nend\n"));
        c
    }

    fn command(c: &mut Controller, cmd: i32, counter: i32, qd: [f64; 6], a: f64) {
        c.in_int[IDX_COMMAND] = cmd;
        c.in_int[IDX_WATCHDOG_COUNTER] = counter;
        c.in_double[..6].copy_from_slice(&qd);
        c.in_double[IDX_ACCEL] = a;
    }

    #[test]
    fn speedj_ramps_at_the_asked_acceleration_and_holds_the_target() {
        let mut c = running(Model::ESeries);
        let target = [0.2, -0.1, 0.0, 0.0, 0.0, 0.1];
        for k in 0..5 {
            command(&mut c, CMD_SPEEDJ, k, target, 1.0);
            c.step();
        }
        assert_eq!(c.out_int[IDX_STATE], STATE_SPEEDJ);
        assert!(
            (c.arm.qd_rad_s()[0] - 5.0 * 0.002).abs() < 1e-9,
            "{:?}",
            c.arm.qd_rad_s()
        );
        for k in 5..200 {
            command(&mut c, CMD_SPEEDJ, k, target, 1.0);
            c.step();
        }
        assert_eq!(c.arm.qd_rad_s(), target);
    }

    #[test]
    fn speeds_are_clamped_to_the_joint_limit() {
        let mut c = running(Model::Cb3);
        for k in 0..200 {
            command(&mut c, CMD_SPEEDJ, k, [10.0, 0.0, 0.0, 0.0, 0.0, 0.0], 40.0);
            c.step();
        }
        assert_eq!(c.arm.qd_rad_s()[0], MAX_JOINT_SPEED_RAD_S);
    }

    #[test]
    fn watchdog_stops_and_needs_rearm_with_cmd_stop() {
        let mut c = running(Model::ESeries);
        for k in 0..100 {
            command(&mut c, CMD_SPEEDJ, k, [0.3; 6], 2.0);
            c.step();
        }
        // Counter frozen for 0.1 s + one cycle.
        for _ in 0..52 {
            c.step();
        }
        assert_eq!(c.out_int[IDX_STATE], STATE_WATCHDOG_STOP);
        // Advancing with SPEEDJ does not re-arm.
        for k in 200..400 {
            command(&mut c, CMD_SPEEDJ, k, [0.3; 6], 2.0);
            c.step();
        }
        assert_eq!(c.out_int[IDX_STATE], STATE_WATCHDOG_STOP);
        assert_eq!(c.arm.qd_rad_s(), [0.0; 6]);
        command(&mut c, CMD_STOP, 400, [0.0; 6], 2.0);
        c.step();
        assert_eq!(c.out_int[IDX_STATE], STATE_STOPPED);
        command(&mut c, CMD_SPEEDJ, 401, [0.3; 6], 2.0);
        c.step();
        assert_eq!(c.out_int[IDX_STATE], STATE_SPEEDJ);
        assert_eq!(c.out_int[IDX_COUNTER_SEEN], 401);
    }

    #[test]
    fn other_scripts_run_nothing() {
        let mut c = Controller::new(Model::Cb3, [0.0; 6], 0.0, [0.0; 6]);
        c.load_script("def foo():\n  speedj([1,0,0,0,0,0], 1, 1)\nend\n");
        command(&mut c, CMD_SPEEDJ, 1, [0.3; 6], 2.0);
        c.step();
        assert_eq!(c.out_int[IDX_STATE], STATE_NOT_RUNNING);
        assert_eq!(c.arm.qd_rad_s(), [0.0; 6]);
        assert_eq!(
            c.output_value("runtime_state", VarType::Uint32),
            Value::Uint32(RUNTIME_STOPPED)
        );
    }

    #[test]
    fn tcp_pose_and_speed_include_the_tool_offset() {
        let q = [0.1, -1.2, 1.3, -1.6, -1.57, 0.4];
        let bare = Controller::new(Model::Cb3, q, 0.0, [0.0; 6]);
        let tool = Controller::new(Model::Cb3, q, 0.0, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
        let d: f64 = (0..3)
            .map(|i| (bare.tcp_pose_base[i] - tool.tcp_pose_base[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((d - 0.1).abs() < 1e-12, "{d}");
        // Turning the wrist about an axis across the tool swings the tool tip: its speed is
        // the flange's plus ω × lever, which the bare arm does not have.
        let mut bare = running(Model::Cb3);
        let mut tool = Controller::new(Model::Cb3, [0.0, -1.57, 1.57, -1.57, -1.57, 0.0], 1.2, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
        tool.load_script(&format!("{PROGRAM_HEADER}\ndef glide():\nend\n"));
        for c in [&mut bare, &mut tool] {
            for k in 0..100 {
                command(c, CMD_SPEEDJ, k, [0.0, 0.0, 0.0, 0.0, 0.5, 0.0], 40.0);
                c.step();
            }
        }
        let speed = |c: &Controller| {
            let v = c.tcp_speed_base;
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
        };
        assert!((speed(&tool) - speed(&bare)).abs() > 0.04, "{} vs {}", speed(&tool), speed(&bare));
    }
}
