//! The simulated controller: the register file, the arm (`glide_ur10::ArmMotion`, which
//! device-io's in-process arm runs too, through this same controller), the program uploaded on
//! the script port run by the URScript interpreter ([`crate::urscript`]), and the RTDE output
//! values. One [`Controller::step`] is one controller cycle: the program runs until it consumes
//! the cycle, the arm moves one period as it asked, and the due output data packages go to the
//! connected RTDE sessions. The program's `textmsg` lines, its refusal (syntax error, unknown
//! function) and its runtime errors go to the log and, as RTDE text messages, to every
//! session, as a controller reports them.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::Sender;

use glide_rtde::protocol::{self, ControllerVersion, TextMessage, ToClient, Value, VarType};
use glide_rtde::variables::{self, Direction, Register};
use glide_ur10::{ArmMotion, MAX_JOINT_ACCEL_RAD_S2};

use crate::Model;
use crate::urscript::{self, Io, Motion, Registers, Runner, ScriptError, Step};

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
/// Messages kept for [`Controller::take_messages`] beyond which the oldest are dropped.
const MAX_KEPT_MESSAGES: usize = 256;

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
    regs: Registers,
    named_inputs: HashMap<String, Value>,
    /// The program running, if one is.
    program: Option<Runner>,
    /// `textmsg` lines of the current cycle (kept to reuse the buffer).
    program_messages: Vec<String>,
    /// Messages kept for [`Controller::take_messages`] (an in-process controller has no
    /// RTDE session to send them to).
    kept_messages: Option<Vec<TextMessage>>,
    /// Messages also go to stderr (the simulator's log).
    pub log_to_stderr: bool,
    pub sessions: HashMap<u64, SessionLink>,
    /// The highest RTDE protocol version this controller speaks.
    pub rtde_protocol_version: u16,
    /// Output packages go out only every this many times they are due (`--stream-divisor`).
    pub stream_divisor: u64,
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
        let arm = model.kinematics().with_tcp_offset(&tcp_offset);
        let mut c = Controller {
            model,
            period_s: 1.0 / model.rtde_rate_hz(),
            tick: 0,
            time_s: 0.0,
            arm: ArmMotion::at_rest(arm, initial_q_rad),
            tcp_pose_base: [0.0; 6],
            tcp_speed_base: [0.0; 6],
            payload_kg,
            tcp_offset,
            regs: Registers::default(),
            named_inputs: HashMap::new(),
            program: None,
            program_messages: Vec::new(),
            kept_messages: None,
            log_to_stderr: true,
            sessions: HashMap::new(),
            rtde_protocol_version: protocol::PROTOCOL_VERSION,
            stream_divisor: 1,
            input_owner: HashMap::new(),
            next_session: 1,
        };
        c.update_tcp();
        c
    }

    pub fn version(&self) -> ControllerVersion {
        crate::version_of(self.model)
    }

    pub fn rate_hz(&self) -> f64 {
        self.model.rtde_rate_hz()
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

    /// Sends a text message to every connected session (and keeps it, when asked to).
    pub fn broadcast(&mut self, level: u8, text: &str) {
        if self.log_to_stderr {
            eprintln!("glide-ur-sim: message: {text}");
        }
        let mut end = text.len().min(255);
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        let message = TextMessage {
            level,
            source: MESSAGE_SOURCE.into(),
            text: text.get(..end).unwrap_or("").to_string(),
        };
        for s in self.sessions.values() {
            s.push(ToClient::TextMessage(message.clone()), false);
        }
        if let Some(kept) = &mut self.kept_messages {
            if kept.len() >= MAX_KEPT_MESSAGES {
                kept.remove(0);
            }
            kept.push(message);
        }
    }

    /// Keeps every message from now on for [`Controller::take_messages`].
    pub fn keep_messages(&mut self) {
        self.kept_messages.get_or_insert_with(Vec::new);
    }

    /// The messages kept since the last call.
    pub fn take_messages(&mut self) -> Vec<TextMessage> {
        self.kept_messages
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// A script arrived on the script port. A new upload replaces the running program, as on
    /// a controller: the old one stops first; the new one is compiled, and refused with the
    /// line and the reason if it does not compile (nothing runs then).
    pub fn load_script(&mut self, script: &str) -> Result<(), ScriptError> {
        if let Some(old) = self.program.take() {
            let name = old.name().to_string();
            self.broadcast(
                TextMessage::INFO,
                &format!("Program {name} stopped: a new program was uploaded"),
            );
        }
        match urscript::load(script) {
            Ok(code) => {
                let runner = Runner::new(code);
                let name = runner.name().to_string();
                self.program = Some(runner);
                self.broadcast(
                    TextMessage::INFO,
                    &format!("Program {name} started ({} bytes)", script.len()),
                );
                Ok(())
            }
            Err(e) => {
                self.broadcast(TextMessage::ERROR, &format!("Program refused: {e}"));
                Err(e)
            }
        }
    }

    /// Stops the program (dashboard `stop`).
    pub fn stop_program(&mut self) {
        if let Some(p) = self.program.take() {
            let name = p.name().to_string();
            self.broadcast(TextMessage::INFO, &format!("Program {name} stopped"));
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
                    if let Some(r) = self.regs.in_int.get_mut(i) {
                        *r = *v;
                    }
                }
                (Some((Direction::Input, Register::Double(i))), Value::Double(v)) => {
                    if let Some(r) = self.regs.in_double.get_mut(i) {
                        *r = *v;
                    }
                }
                (Some((Direction::Input, Register::Bit(n))), Value::Bool(b)) => {
                    let bit =
                        1u64 << ((n as u32).saturating_sub(variables::BIT_REGISTER_FIRST) & 63);
                    if *b {
                        self.regs.in_bits |= bit;
                    } else {
                        self.regs.in_bits &= !bit;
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
        let motion = self.step_program();
        // No program, or freedrive (nobody pushes the simulated arm): what motion is left
        // stops at the joint acceleration limit, the controller's own stop.
        let (target, accel) = match motion {
            Some(Motion::Speed {
                qd_rad_s,
                accel_rad_s2,
            }) => (qd_rad_s, accel_rad_s2),
            Some(Motion::Stop { accel_rad_s2 }) => ([0.0; 6], accel_rad_s2),
            Some(Motion::Freedrive) | None => ([0.0; 6], MAX_JOINT_ACCEL_RAD_S2),
        };
        self.arm.step(&target, accel, dt);
        self.update_tcp();
        self.emit_data();
    }

    /// The program's share of the cycle: what it asks of the arm (None: nothing runs). Its
    /// `textmsg` lines and its end or runtime error are reported.
    fn step_program(&mut self) -> Option<Motion> {
        let program = self.program.as_mut()?;
        let mut io = Io {
            regs: &mut self.regs,
            q_rad: self.arm.q_rad(),
            qd_rad_s: self.arm.qd_rad_s(),
            steptime_s: self.period_s,
            messages: &mut self.program_messages,
        };
        let result = program.step(&mut io);
        let name = program.name().to_string();
        let mut messages = std::mem::take(&mut self.program_messages);
        for m in messages.drain(..) {
            self.broadcast(TextMessage::INFO, &m);
        }
        self.program_messages = messages;
        match result {
            Ok(Step::Motion(m)) => Some(m),
            Ok(Step::Finished) => {
                self.program = None;
                self.broadcast(TextMessage::INFO, &format!("Program {name} finished"));
                None
            }
            Err(e) => {
                self.program = None;
                self.broadcast(
                    TextMessage::ERROR,
                    &format!("Runtime error in program {name}: {e}; program stopped, arm stopping"),
                );
                None
            }
        }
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
                if !self
                    .tick
                    .is_multiple_of(r.divisor.max(1) * self.stream_divisor.max(1))
                {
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
        let r = &self.regs;
        let (ints, doubles, bits) = match dir {
            Direction::Input => (&r.in_int, &r.in_double, r.in_bits),
            Direction::Output => (&r.out_int, &r.out_double, r.out_bits),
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
    //! The real script (`glide_rtde::program::PROGRAM`, the file device-io uploads), driven
    //! cycle by cycle: deterministic, no clock.
    use super::*;
    use glide_rtde::program::*;
    use glide_ur10::MAX_JOINT_SPEED_RAD_S;

    const Q0: [f64; 6] = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0];

    fn running(model: Model, script: &str) -> Controller {
        let mut c = Controller::new(model, Q0, 1.2, [0.0; 6]);
        c.log_to_stderr = false;
        c.keep_messages();
        c.load_script(script).expect("our program compiles");
        c
    }

    fn command(c: &mut Controller, cmd: i32, counter: i32, qd: [f64; 6], a: f64) {
        c.regs.in_int[IDX_COMMAND] = cmd;
        c.regs.in_int[IDX_WATCHDOG_COUNTER] = counter;
        c.regs.in_double[..6].copy_from_slice(&qd);
        c.regs.in_double[IDX_ACCEL] = a;
    }

    /// `n` cycles of `cmd` with the counter `k` advancing.
    fn drive(c: &mut Controller, k: &mut i32, cmd: i32, qd: [f64; 6], a: f64, n: usize) {
        for _ in 0..n {
            command(c, cmd, *k, qd, a);
            c.step();
            *k += 1;
        }
    }

    /// Arms the program (the stop command with an advancing counter); returns the next counter.
    fn arm(c: &mut Controller) -> i32 {
        for k in 1..=3 {
            command(c, CMD_STOP, k, [0.0; 6], 0.0);
            c.step();
        }
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_STOPPED);
        4
    }

    #[test]
    fn speedj_ramps_at_the_asked_acceleration_and_holds_the_target() {
        let mut c = running(Model::ESeries, PROGRAM);
        let k0 = arm(&mut c);
        let target = [0.2, -0.1, 0.0, 0.0, 0.0, 0.1];
        for k in 0..5 {
            command(&mut c, CMD_SPEEDJ, k0 + k, target, 1.0);
            c.step();
        }
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_SPEEDJ);
        assert!(
            (c.arm.qd_rad_s()[0] - 5.0 * 0.002).abs() < 1e-9,
            "{:?}",
            c.arm.qd_rad_s()
        );
        for k in 5..200 {
            command(&mut c, CMD_SPEEDJ, k0 + k, target, 1.0);
            c.step();
        }
        assert_eq!(c.arm.qd_rad_s(), target);
        assert_eq!(
            c.regs.out_int[IDX_COUNTER_SEEN],
            k0 + 198,
            "the counter of the cycle before"
        );
    }

    #[test]
    fn the_script_clamps_speeds_and_stops_on_nan_infinite_or_huge_registers() {
        assert_eq!(
            script_constant(PROGRAM, "MAX_JOINT_SPEED"),
            Some(MAX_JOINT_SPEED_RAD_S),
            "the script's limit is the arm model's"
        );
        let mut c = running(Model::Cb3, PROGRAM);
        let mut k = arm(&mut c);
        // 0.24 s: at the limit after 0.08 s, and short of the joints' position limits.
        drive(
            &mut c,
            &mut k,
            CMD_SPEEDJ,
            [10.0, -10.0, 0.5, 0.0, 0.0, 0.0],
            40.0,
            30,
        );
        assert_eq!(
            c.arm.qd_rad_s()[..3],
            [MAX_JOINT_SPEED_RAD_S, -MAX_JOINT_SPEED_RAD_S, 0.5]
        );
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_SPEEDJ);
        for bad in [f64::NAN, f64::INFINITY, -f64::INFINITY, 2.0e6] {
            let mut moving = running(Model::ESeries, PROGRAM);
            let mut k = arm(&mut moving);
            drive(&mut moving, &mut k, CMD_SPEEDJ, [0.5; 6], 10.0, 100);
            let mut qd = [0.5; 6];
            qd[3] = bad;
            drive(&mut moving, &mut k, CMD_SPEEDJ, qd, 10.0, 100);
            assert_eq!(moving.regs.out_int[IDX_STATE], STATE_STOPPED, "{bad}");
            // 0.5 rad/s at STOP_DECEL: still within 0.125 s of the 0.2 s.
            assert_eq!(moving.arm.qd_rad_s(), [0.0; 6], "{bad}");
            assert!(moving.arm.q_rad().iter().all(|q| q.is_finite()));
        }
        // A NaN acceleration is a stop too.
        let mut c = running(Model::ESeries, PROGRAM);
        let k = arm(&mut c);
        command(&mut c, CMD_SPEEDJ, k, [0.5; 6], f64::NAN);
        c.step();
        assert_eq!(
            (c.regs.out_int[IDX_STATE], c.arm.qd_rad_s()),
            (STATE_STOPPED, [0.0; 6])
        );
    }

    #[test]
    fn freedrive_from_motion_says_braking_until_the_arm_is_still() {
        let mut c = running(Model::ESeries, PROGRAM);
        let mut k = arm(&mut c);
        drive(
            &mut c,
            &mut k,
            CMD_SPEEDJ,
            [1.0, -1.0, 0.5, 0.0, 0.0, 0.0],
            40.0,
            50,
        );
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_SPEEDJ);
        let (mut braking_cycles, mut braking_still) = (0, 0);
        loop {
            command(&mut c, CMD_FREEDRIVE, k, [0.0; 6], 0.0);
            c.step();
            k += 1;
            let still = c.arm.qd_rad_s() == [0.0; 6];
            match c.regs.out_int[IDX_STATE] {
                STATE_BRAKING => {
                    // stopj returns on the cycle after the arm came to rest.
                    braking_still += u32::from(still);
                    assert!(
                        braking_still <= 1,
                        "braking reported with the arm still for {braking_still} cycles"
                    );
                    braking_cycles += 1;
                    assert!(braking_cycles < 1000, "braking never ends");
                }
                STATE_FREEDRIVE => {
                    assert!(
                        still,
                        "freedrive reported while the arm moves: {:?}",
                        c.arm.qd_rad_s()
                    );
                    break;
                }
                other => panic!("program state {other} on the way into freedrive"),
            }
        }
        // 1 rad/s at STOP_DECEL (4 rad/s²): a quarter of a second, 125 cycles of 2 ms.
        let expected = 1.0 / STOP_DECEL_RAD_S2 / 0.002;
        assert!(
            (braking_cycles as f64 - expected).abs() <= 3.0,
            "{braking_cycles} cycles braking, {expected} expected"
        );
        // From standstill, freedrive is at once.
        let mut c = running(Model::ESeries, PROGRAM);
        let k = arm(&mut c);
        command(&mut c, CMD_FREEDRIVE, k, [0.0; 6], 0.0);
        c.step();
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_FREEDRIVE);
    }

    /// Cycles from the last counter change to the watchdog stop of `script`.
    fn watchdog_cycles(script: &str) -> u64 {
        let mut c = running(Model::ESeries, script);
        let mut k = arm(&mut c);
        drive(&mut c, &mut k, CMD_SPEEDJ, [0.3; 6], 2.0, 100);
        let frozen_at = c.tick;
        while c.regs.out_int[IDX_STATE] != STATE_WATCHDOG_STOP {
            assert!(c.tick - frozen_at < 10_000, "no watchdog stop");
            c.step();
        }
        let cycles = c.tick - frozen_at;
        // It stops the arm and needs a re-arm: SPEEDJ with a live counter is not enough.
        drive(&mut c, &mut k, CMD_SPEEDJ, [0.3; 6], 2.0, 300);
        assert_eq!(
            (c.regs.out_int[IDX_STATE], c.arm.qd_rad_s()),
            (STATE_WATCHDOG_STOP, [0.0; 6])
        );
        command(&mut c, CMD_STOP, k, [0.0; 6], 2.0);
        c.step();
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_STOPPED);
        command(&mut c, CMD_SPEEDJ, k + 1, [0.3; 6], 2.0);
        c.step();
        assert_eq!(c.regs.out_int[IDX_STATE], STATE_SPEEDJ);
        assert!(
            c.take_messages()
                .iter()
                .any(|m| m.text.contains("Watchdog: counter unchanged for more than"))
        );
        cycles
    }

    #[test]
    fn the_watchdog_time_is_the_scripts() {
        let period = 1.0 / Model::ESeries.rtde_rate_hz();
        let cycles = watchdog_cycles(PROGRAM) as f64;
        // The first cycle that has seen the counter stale for more than WATCHDOG_S.
        assert!(
            (cycles * period - WATCHDOG_S).abs() <= 2.0 * period + 1e-9,
            "{cycles} cycles for {WATCHDOG_S} s"
        );
        let edited = PROGRAM.replace("WATCHDOG_S = 0.1\n", "WATCHDOG_S = 0.3\n");
        assert_eq!(script_constant(&edited, "WATCHDOG_S"), Some(0.3));
        let cycles = watchdog_cycles(&edited) as f64;
        assert!(
            (cycles * period - 0.3).abs() <= 2.0 * period + 1e-9,
            "{cycles} cycles for 0.3 s"
        );
    }

    #[test]
    fn a_new_upload_replaces_the_program_and_a_refused_one_runs_nothing() {
        let mut c = running(Model::ESeries, PROGRAM);
        let k = arm(&mut c);
        for i in 0..50 {
            command(&mut c, CMD_SPEEDJ, k + i, [0.5; 6], 10.0);
            c.step();
        }
        let e = c
            .load_script("def broken():\n  x = [1, 2\nend\n")
            .expect_err("refused");
        assert_eq!(e.line(), Some(3));
        assert!(!c.program_running());
        assert_eq!(
            c.output_value("runtime_state", VarType::Uint32),
            Value::Uint32(RUNTIME_STOPPED)
        );
        for _ in 0..100 {
            c.step();
        }
        assert_eq!(c.arm.qd_rad_s(), [0.0; 6], "nothing runs: the arm stopped");
        let texts: Vec<String> = c.take_messages().into_iter().map(|m| m.text).collect();
        assert!(
            texts.iter().any(|t| t.contains("stopped: a new program")),
            "{texts:?}"
        );
        assert!(
            texts
                .iter()
                .any(|t| t.starts_with("Program refused: line 3")),
            "{texts:?}"
        );
        c.load_script("def hello():\n  textmsg(\"hi \", 1 + 1)\nend\n")
            .expect("compiles");
        c.step();
        assert!(!c.program_running(), "finished");
        let texts: Vec<String> = c.take_messages().into_iter().map(|m| m.text).collect();
        assert!(
            texts.contains(&"hi 2".to_string())
                && texts.iter().any(|t| t.contains("hello finished")),
            "{texts:?}"
        );
    }

    #[test]
    fn a_runtime_error_stops_the_program_and_the_arm() {
        let mut c = running(
            Model::ESeries,
            "def moving():\n  i = 0\n  while i < 100:\n    speedj([0.5, 0, 0, 0, 0, 0], 10.0, 0.002)\n    i = i + 1\n  end\n  x = [1][i]\nend\n",
        );
        for _ in 0..100 {
            c.step();
        }
        assert!((c.arm.qd_rad_s()[0] - 0.5).abs() < 1e-12);
        c.step();
        assert!(!c.program_running());
        let texts: Vec<String> = c.take_messages().into_iter().map(|m| m.text).collect();
        assert!(
            texts
                .iter()
                .any(|t| t.contains("line 7: runtime error: [100]: index 100 out of range")),
            "{texts:?}"
        );
        for _ in 0..20 {
            c.step();
        }
        assert_eq!(c.arm.qd_rad_s(), [0.0; 6]);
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
        let mut bare = running(Model::Cb3, PROGRAM);
        let mut tool = Controller::new(Model::Cb3, Q0, 1.2, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0]);
        tool.log_to_stderr = false;
        tool.load_script(PROGRAM).expect("compiles");
        for c in [&mut bare, &mut tool] {
            let k = arm(c);
            for i in 0..100 {
                command(c, CMD_SPEEDJ, k + i, [0.0, 0.0, 0.0, 0.0, 0.5, 0.0], 40.0);
                c.step();
            }
        }
        let speed = |c: &Controller| {
            let v = c.tcp_speed_base;
            (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
        };
        assert!(
            (speed(&tool) - speed(&bare)).abs() > 0.04,
            "{} vs {}",
            speed(&tool),
            speed(&bare)
        );
    }

    /// The interpreter's cost per controller cycle on our program (run with `--ignored
    /// --nocapture`; a measurement, not a pass/fail test).
    #[test]
    #[ignore]
    fn cost_per_cycle_of_our_program() {
        let mut c = running(Model::ESeries, PROGRAM);
        let first = arm(&mut c);
        let n = 200_000;
        let t0 = std::time::Instant::now();
        for k in first..first + n {
            command(&mut c, CMD_SPEEDJ, k, [0.1, -0.1, 0.05, 0.0, 0.2, 0.0], 2.0);
            c.step();
        }
        let per = t0.elapsed().as_secs_f64() / n as f64;
        println!(
            "controller step with our program (speedj): {:.2} µs",
            per * 1e6
        );
        assert!(c.program_running());
    }
}
