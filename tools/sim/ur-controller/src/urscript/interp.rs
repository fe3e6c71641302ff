//! Runs a compiled program on the controller's clock. [`Runner::step`] is one controller cycle:
//! it executes the program until the program consumes that cycle — `sync()`, one cycle of a
//! `speedj`, a cycle of `sleep`, a cycle of a `stopj` that is still braking — and returns what
//! the arm is asked to do in it; a wait that spans cycles (`sleep(t)` for ceil(t / steptime)
//! cycles, `speedj(qd, a, t)` likewise, `stopj(a)` until the arm is still) resumes there on
//! the next calls. A program that runs [`MAX_OPS_PER_STEP`] instructions without consuming a
//! cycle is stopped with a runtime error, as a controller stops an infinite loop.

use std::fmt;

use glide_ur10::{MAX_JOINT_ACCEL_RAD_S2, MAX_JOINT_SPEED_RAD_S};

use super::ScriptError;
use super::compile::{Compiled, Op};
use super::parser::BinOp;

/// Instructions a program may run within one controller cycle.
pub const MAX_OPS_PER_STEP: u32 = 100_000;
/// Registers per kind (RTDE's 0..47).
pub const REGISTER_COUNT: usize = 48;

#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// What a function without `return` gives; an error wherever a value is needed.
    Void,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    List(Vec<Value>),
}

impl Value {
    fn kind(&self) -> &'static str {
        match self {
            Value::Void => "nothing (a function without a return value)",
            Value::Bool(_) => "a boolean",
            Value::Int(_) => "an integer",
            Value::Float(_) => "a float",
            Value::Str(_) => "a string",
            Value::List(_) => "a list",
        }
    }

    fn number(&self) -> Option<f64> {
        match self {
            Value::Int(v) => Some(*v as f64),
            Value::Float(v) => Some(*v),
            _ => None,
        }
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Void => write!(f, "None"),
            Value::Bool(true) => write!(f, "True"),
            Value::Bool(false) => write!(f, "False"),
            Value::Int(v) => write!(f, "{v}"),
            Value::Float(v) => write!(f, "{v}"),
            Value::Str(s) => write!(f, "{s}"),
            Value::List(items) => {
                write!(f, "[")?;
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        write!(f, ", ")?;
                    }
                    write!(f, "{v}")?;
                }
                write!(f, "]")
            }
        }
    }
}

/// The controller's general-purpose registers, as RTDE and the program see them.
#[derive(Debug, Clone, PartialEq)]
pub struct Registers {
    pub in_int: [i32; REGISTER_COUNT],
    pub in_double: [f64; REGISTER_COUNT],
    /// Boolean registers 64..127 (RTDE's `input_bit_register_64..127`), bit 0 = register 64.
    pub in_bits: u64,
    pub out_int: [i32; REGISTER_COUNT],
    pub out_double: [f64; REGISTER_COUNT],
    pub out_bits: u64,
}

impl Default for Registers {
    fn default() -> Self {
        Self {
            in_int: [0; REGISTER_COUNT],
            in_double: [0.0; REGISTER_COUNT],
            in_bits: 0,
            out_int: [0; REGISTER_COUNT],
            out_double: [0.0; REGISTER_COUNT],
            out_bits: 0,
        }
    }
}

/// What the program asks of the arm for one controller cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Motion {
    /// `speedj`: ramp toward these joint speeds at this acceleration.
    Speed {
        qd_rad_s: [f64; 6],
        accel_rad_s2: f64,
    },
    /// `stopj`, or a finished motion: ramp to a standstill at this deceleration.
    Stop { accel_rad_s2: f64 },
    /// `freedrive_mode` in force: the arm goes where it is pushed.
    Freedrive,
}

/// What the program sees of the controller in one cycle.
pub struct Io<'a> {
    pub regs: &'a mut Registers,
    pub q_rad: [f64; 6],
    pub qd_rad_s: [f64; 6],
    pub steptime_s: f64,
    /// `textmsg` lines of this cycle.
    pub messages: &'a mut Vec<String>,
}

/// One controller cycle's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Step {
    Motion(Motion),
    /// The program ended (its last `end`, or `halt`).
    Finished,
}

#[derive(Debug, Clone, Copy)]
enum Wait {
    /// Cycles still to consume after the current one, under `motion`.
    Steps { left: u64, motion: Motion },
    /// `stopj`: until the arm is still.
    Still { accel_rad_s2: f64 },
    /// `speedj` without a time: until the target speeds are reached.
    Reached { target: [f64; 6], accel_rad_s2: f64 },
}

/// What a built-in call does.
enum Flow {
    Value(Value),
    Wait(Wait),
}

macro_rules! builtins {
    ($($variant:ident $name:literal $lo:literal $hi:literal),* $(,)?) => {
        /// The built-in functions this controller knows (URScript's names).
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        pub enum Builtin { $($variant),* }
        impl Builtin {
            pub fn by_name(name: &str) -> Option<Builtin> {
                match name { $($name => Some(Builtin::$variant),)* _ => None }
            }
            pub fn name(self) -> &'static str {
                match self { $(Builtin::$variant => $name),* }
            }
            /// Fewest and most arguments.
            pub fn arity(self) -> (usize, usize) {
                match self { $(Builtin::$variant => ($lo, $hi)),* }
            }
        }
    };
}

builtins! {
    Textmsg "textmsg" 1 2,
    Sync "sync" 0 0,
    Sleep "sleep" 1 1,
    GetSteptime "get_steptime" 0 0,
    Speedj "speedj" 2 3,
    Stopj "stopj" 1 1,
    FreedriveMode "freedrive_mode" 0 0,
    EndFreedriveMode "end_freedrive_mode" 0 0,
    ReadInputInt "read_input_integer_register" 1 1,
    ReadInputFloat "read_input_float_register" 1 1,
    ReadInputBool "read_input_boolean_register" 1 1,
    WriteOutputInt "write_output_integer_register" 2 2,
    WriteOutputFloat "write_output_float_register" 2 2,
    WriteOutputBool "write_output_boolean_register" 2 2,
    GetActualJointPositions "get_actual_joint_positions" 0 0,
    GetActualJointSpeeds "get_actual_joint_speeds" 0 0,
    Norm "norm" 1 1,
    Sqrt "sqrt" 1 1,
    Pow "pow" 2 2,
    Floor "floor" 1 1,
    Ceil "ceil" 1 1,
    Length "length" 1 1,
    ToStr "to_str" 1 1,
    StrCat "str_cat" 2 2,
}

struct Frame {
    func: u32,
    pc: u32,
    locals: Vec<Option<Value>>,
}

/// A running program.
pub struct Runner {
    code: Compiled,
    globals: Vec<Option<Value>>,
    frames: Vec<Frame>,
    stack: Vec<Value>,
    wait: Option<Wait>,
    freedrive: bool,
    /// Deceleration of a finished motion: the last `speedj`'s acceleration.
    last_accel_rad_s2: f64,
    finished: bool,
}

impl Runner {
    pub fn new(code: Compiled) -> Self {
        let locals = code.functions.first().map_or(0, |f| f.locals.len());
        let globals = vec![None; code.globals.len()];
        Self {
            code,
            globals,
            frames: vec![Frame {
                func: 0,
                pc: 0,
                locals: vec![None; locals],
            }],
            stack: Vec::with_capacity(32),
            wait: None,
            freedrive: false,
            last_accel_rad_s2: MAX_JOINT_ACCEL_RAD_S2,
            finished: false,
        }
    }

    /// The program's name (its `def`).
    pub fn name(&self) -> &str {
        &self.code.name
    }

    pub fn in_freedrive(&self) -> bool {
        self.freedrive && !self.finished
    }

    /// With nothing asked for a cycle (`sync`, `sleep`), a finished motion ramps down at its
    /// own acceleration; freedrive stays freedrive.
    fn idle(&self) -> Motion {
        if self.freedrive {
            Motion::Freedrive
        } else {
            Motion::Stop {
                accel_rad_s2: self.last_accel_rad_s2,
            }
        }
    }

    fn line(&self) -> u32 {
        self.frames
            .last()
            .and_then(|f| {
                self.code
                    .functions
                    .get(f.func as usize)
                    .and_then(|func| func.lines.get(f.pc.saturating_sub(1) as usize))
            })
            .copied()
            .unwrap_or(0)
    }

    fn fail(&self, message: impl Into<String>) -> ScriptError {
        ScriptError::Runtime {
            line: self.line(),
            message: message.into(),
        }
    }

    fn pop(&mut self) -> Result<Value, ScriptError> {
        self.stack
            .pop()
            .ok_or_else(|| self.fail("internal: empty stack"))
    }

    /// One controller cycle; an error has stopped the program.
    pub fn step(&mut self, io: &mut Io) -> Result<Step, ScriptError> {
        if self.finished {
            return Ok(Step::Finished);
        }
        match self.wait {
            Some(Wait::Steps { left, motion }) => {
                self.wait = if left > 1 {
                    Some(Wait::Steps {
                        left: left - 1,
                        motion,
                    })
                } else {
                    None
                };
                return Ok(Step::Motion(motion));
            }
            Some(Wait::Still { accel_rad_s2 }) => {
                if io.qd_rad_s.iter().any(|v| *v != 0.0) {
                    return Ok(Step::Motion(Motion::Stop { accel_rad_s2 }));
                }
                self.wait = None;
            }
            Some(Wait::Reached {
                target,
                accel_rad_s2,
            }) => {
                let reached = io.qd_rad_s.iter().zip(&target).all(|(v, t)| {
                    (v - t.clamp(-MAX_JOINT_SPEED_RAD_S, MAX_JOINT_SPEED_RAD_S)).abs() < 1e-12
                });
                if !reached {
                    return Ok(Step::Motion(Motion::Speed {
                        qd_rad_s: target,
                        accel_rad_s2,
                    }));
                }
                self.wait = None;
            }
            None => {}
        }
        let result = self.run(io);
        if result.is_err() || matches!(result, Ok(Step::Finished)) {
            self.finished = true;
        }
        result
    }

    /// Executes until the program consumes this cycle or ends.
    fn run(&mut self, io: &mut Io) -> Result<Step, ScriptError> {
        for _ in 0..MAX_OPS_PER_STEP {
            let Some(frame) = self.frames.last_mut() else {
                return Ok(Step::Finished);
            };
            let Some(func) = self.code.functions.get(frame.func as usize) else {
                return Err(self.fail("internal: no such function"));
            };
            let Some(&op) = func.code.get(frame.pc as usize) else {
                return Err(self.fail("internal: ran off the end of a function"));
            };
            frame.pc += 1;
            match op {
                Op::Const(i) => {
                    let v = self
                        .code
                        .consts
                        .get(i as usize)
                        .cloned()
                        .ok_or_else(|| self.fail("internal: no such constant"))?;
                    self.stack.push(v);
                }
                Op::LoadL(i) => {
                    let v = frame.locals.get(i as usize).cloned().flatten();
                    let v = match v {
                        Some(v) => v,
                        None => {
                            let name = func.locals.get(i as usize).cloned().unwrap_or_default();
                            return Err(self
                                .fail(format!("variable '{name}' is read before it is assigned")));
                        }
                    };
                    self.stack.push(v);
                }
                Op::LoadG(i) => match self.globals.get(i as usize).cloned().flatten() {
                    Some(v) => self.stack.push(v),
                    None => {
                        let name = self
                            .code
                            .globals
                            .get(i as usize)
                            .cloned()
                            .unwrap_or_default();
                        return Err(
                            self.fail(format!("variable '{name}' is read before it is assigned"))
                        );
                    }
                },
                Op::StoreL(i) => {
                    let v = self.pop()?;
                    self.check_value(&v)?;
                    if let Some(slot) = self
                        .frames
                        .last_mut()
                        .and_then(|f| f.locals.get_mut(i as usize))
                    {
                        *slot = Some(v);
                    }
                }
                Op::StoreG(i) => {
                    let v = self.pop()?;
                    self.check_value(&v)?;
                    if let Some(slot) = self.globals.get_mut(i as usize) {
                        *slot = Some(v);
                    }
                }
                Op::SetElemL(i) | Op::SetElemG(i) => {
                    let v = self.pop()?;
                    let index = self.pop()?;
                    self.check_value(&v)?;
                    let line = self.line();
                    let name_and_slot = match op {
                        Op::SetElemL(_) => {
                            let name = self
                                .code
                                .functions
                                .get(self.frames.last().map_or(0, |f| f.func as usize))
                                .and_then(|f| f.locals.get(i as usize))
                                .cloned();
                            (
                                name,
                                self.frames
                                    .last_mut()
                                    .and_then(|f| f.locals.get_mut(i as usize)),
                            )
                        }
                        _ => (
                            self.code.globals.get(i as usize).cloned(),
                            self.globals.get_mut(i as usize),
                        ),
                    };
                    let (name, slot) = name_and_slot;
                    let name = name.unwrap_or_default();
                    match slot {
                        Some(Some(Value::List(items))) => {
                            let len = items.len();
                            let at = list_index(&index, len).map_err(|m| ScriptError::Runtime {
                                line,
                                message: format!("{name}[{index}]: {m}"),
                            })?;
                            if let Some(item) = items.get_mut(at) {
                                *item = v;
                            }
                        }
                        Some(Some(other)) => {
                            return Err(ScriptError::Runtime {
                                line,
                                message: format!(
                                    "{name}[{index}] = ...: '{name}' is {}, not a list",
                                    other.kind()
                                ),
                            });
                        }
                        _ => {
                            return Err(ScriptError::Runtime {
                                line,
                                message: format!("variable '{name}' is read before it is assigned"),
                            });
                        }
                    }
                }
                Op::Bin(b) => {
                    let r = self.pop()?;
                    let l = self.pop()?;
                    let v = binary(b, &l, &r).map_err(|m| self.fail(m))?;
                    self.stack.push(v);
                }
                Op::Not => match self.pop()? {
                    Value::Bool(b) => self.stack.push(Value::Bool(!b)),
                    other => {
                        return Err(
                            self.fail(format!("'not' needs a boolean, found {}", other.kind()))
                        );
                    }
                },
                Op::Neg => match self.pop()? {
                    Value::Int(v) => self.stack.push(Value::Int(
                        v.checked_neg()
                            .ok_or_else(|| self.fail("integer overflow in '-'"))?,
                    )),
                    Value::Float(v) => self.stack.push(Value::Float(-v)),
                    other => {
                        return Err(
                            self.fail(format!("'-' needs a number, found {}", other.kind()))
                        );
                    }
                },
                Op::Truth => match self.stack.last() {
                    Some(Value::Bool(_)) => {}
                    Some(other) => {
                        return Err(self.fail(format!(
                            "'and' / 'or' need booleans, found {}",
                            other.kind()
                        )));
                    }
                    None => return Err(self.fail("internal: empty stack")),
                },
                Op::List(n) => {
                    let n = n as usize;
                    let at = self
                        .stack
                        .len()
                        .checked_sub(n)
                        .ok_or_else(|| self.fail("internal: empty stack"))?;
                    let items = self.stack.split_off(at);
                    for v in &items {
                        self.check_value(v)?;
                    }
                    self.stack.push(Value::List(items));
                }
                Op::Index => {
                    let index = self.pop()?;
                    let list = self.pop()?;
                    let v = match list {
                        Value::List(mut items) => {
                            let at = list_index(&index, items.len())
                                .map_err(|m| self.fail(format!("[{index}]: {m}")))?;
                            items.swap_remove(at)
                        }
                        other => {
                            return Err(self.fail(format!(
                                "[{index}]: indexing needs a list, found {}",
                                other.kind()
                            )));
                        }
                    };
                    self.stack.push(v);
                }
                Op::Jump(t) => self.set_pc(t),
                Op::JumpIfFalse(t) => match self.pop()? {
                    Value::Bool(true) => {}
                    Value::Bool(false) => self.set_pc(t),
                    other => {
                        return Err(self.fail(format!(
                            "a condition must be a boolean, found {} ({other})",
                            other.kind()
                        )));
                    }
                },
                Op::AndJump(t) | Op::OrJump(t) => {
                    let jump_on = matches!(op, Op::OrJump(_));
                    match self.stack.last() {
                        Some(Value::Bool(b)) if *b == jump_on => self.set_pc(t),
                        Some(Value::Bool(_)) => {
                            self.stack.pop();
                        }
                        Some(other) => {
                            return Err(self.fail(format!(
                                "'and' / 'or' need booleans, found {}",
                                other.kind()
                            )));
                        }
                        None => return Err(self.fail("internal: empty stack")),
                    }
                }
                Op::Call(f, argc) => {
                    if self.frames.len() >= 64 {
                        return Err(self.fail("calls nested more than 64 deep"));
                    }
                    let n_locals = self
                        .code
                        .functions
                        .get(f as usize)
                        .map_or(0, |f| f.locals.len());
                    let at = self
                        .stack
                        .len()
                        .checked_sub(argc as usize)
                        .ok_or_else(|| self.fail("internal: empty stack"))?;
                    let mut locals: Vec<Option<Value>> = self.stack.drain(at..).map(Some).collect();
                    locals.resize(n_locals.max(locals.len()), None);
                    self.frames.push(Frame {
                        func: f,
                        pc: 0,
                        locals,
                    });
                }
                Op::Builtin(b, argc) => {
                    let at = self
                        .stack
                        .len()
                        .checked_sub(argc as usize)
                        .ok_or_else(|| self.fail("internal: empty stack"))?;
                    let flow = call_builtin(
                        b,
                        self.stack.get(at..).unwrap_or(&[]),
                        io,
                        &mut self.freedrive,
                    )
                    .map_err(|m| self.fail(format!("{}(): {m}", b.name())))?;
                    self.stack.truncate(at);
                    match flow {
                        Flow::Value(v) => self.stack.push(v),
                        Flow::Wait(w) => {
                            self.stack.push(Value::Void);
                            if let Some(step) = self.begin_wait(w, io) {
                                return Ok(Step::Motion(step));
                            }
                        }
                    }
                }
                Op::Ret => {
                    let v = self.pop()?;
                    self.frames.pop();
                    if self.frames.is_empty() {
                        return Ok(Step::Finished);
                    }
                    self.stack.push(v);
                }
                Op::Pop => {
                    self.stack.pop();
                }
                Op::Halt => return Ok(Step::Finished),
            }
        }
        Err(self.fail(format!(
            "infinite loop detected: {MAX_OPS_PER_STEP} instructions without consuming a controller cycle (a loop needs sync(), sleep() or a motion)"
        )))
    }

    fn set_pc(&mut self, t: u32) {
        if let Some(f) = self.frames.last_mut() {
            f.pc = t;
        }
    }

    /// Starts a wait; the motion of this cycle, or None when it is already over (a `stopj`
    /// of a still arm).
    fn begin_wait(&mut self, w: Wait, io: &Io) -> Option<Motion> {
        match w {
            Wait::Steps { left, motion } => {
                if let Motion::Speed { accel_rad_s2, .. } = motion {
                    self.last_accel_rad_s2 = accel_rad_s2;
                }
                let motion = if matches!(motion, Motion::Stop { .. }) {
                    self.idle()
                } else {
                    motion
                };
                if left > 1 {
                    self.wait = Some(Wait::Steps {
                        left: left - 1,
                        motion,
                    });
                }
                Some(motion)
            }
            Wait::Still { accel_rad_s2 } => {
                if io.qd_rad_s.iter().all(|v| *v == 0.0) {
                    return None;
                }
                self.last_accel_rad_s2 = accel_rad_s2;
                self.wait = Some(w);
                Some(Motion::Stop { accel_rad_s2 })
            }
            Wait::Reached {
                target,
                accel_rad_s2,
            } => {
                self.last_accel_rad_s2 = accel_rad_s2;
                self.wait = Some(w);
                Some(Motion::Speed {
                    qd_rad_s: target,
                    accel_rad_s2,
                })
            }
        }
    }

    /// Values a variable may hold (no `Void`).
    fn check_value(&self, v: &Value) -> Result<(), ScriptError> {
        if matches!(v, Value::Void) {
            Err(self.fail("a function without a return value used as a value"))
        } else {
            Ok(())
        }
    }
}

/// A list index in range.
fn list_index(index: &Value, len: usize) -> Result<usize, String> {
    match index {
        Value::Int(i) if *i >= 0 && (*i as u64) < len as u64 => Ok(*i as usize),
        Value::Int(i) => Err(format!("index {i} out of range for a list of length {len}")),
        other => Err(format!(
            "an index must be an integer, found {}",
            other.kind()
        )),
    }
}

fn binary(op: BinOp, l: &Value, r: &Value) -> Result<Value, String> {
    use BinOp::*;
    let sym = match op {
        Or => "or",
        Xor => "xor",
        And => "and",
        Eq => "==",
        Ne => "!=",
        Lt => "<",
        Le => "<=",
        Gt => ">",
        Ge => ">=",
        Add => "+",
        Sub => "-",
        Mul => "*",
        Div => "/",
        Mod => "%",
    };
    let mismatch = || format!("'{sym}' cannot combine {} and {}", l.kind(), r.kind());
    match op {
        Or | And | Xor => match (l, r) {
            (Value::Bool(a), Value::Bool(b)) => Ok(Value::Bool(match op {
                Or => *a || *b,
                And => *a && *b,
                _ => a != b,
            })),
            _ => Err(mismatch()),
        },
        Eq | Ne => {
            let eq = equal(l, r).ok_or_else(mismatch)?;
            Ok(Value::Bool(if op == Eq { eq } else { !eq }))
        }
        Lt | Le | Gt | Ge => {
            let (a, b) = match (l, r) {
                (Value::Int(a), Value::Int(b)) => return Ok(Value::Bool(compare(op, a, b))),
                _ => (
                    l.number().ok_or_else(mismatch)?,
                    r.number().ok_or_else(mismatch)?,
                ),
            };
            Ok(Value::Bool(compare(op, &a, &b)))
        }
        Add | Sub | Mul | Mod => match (l, r) {
            (Value::Int(a), Value::Int(b)) => {
                let v = match op {
                    Add => a.checked_add(*b),
                    Sub => a.checked_sub(*b),
                    Mul => a.checked_mul(*b),
                    _ if *b == 0 => return Err("'%' by zero".into()),
                    _ => a.checked_rem_euclid(*b),
                };
                v.map(Value::Int)
                    .ok_or_else(|| format!("integer overflow in '{sym}'"))
            }
            _ => {
                let (a, b) = (
                    l.number().ok_or_else(mismatch)?,
                    r.number().ok_or_else(mismatch)?,
                );
                if op == Mod {
                    return Err(mismatch());
                }
                Ok(Value::Float(match op {
                    Add => a + b,
                    Sub => a - b,
                    _ => a * b,
                }))
            }
        },
        Div => {
            let (a, b) = (
                l.number().ok_or_else(mismatch)?,
                r.number().ok_or_else(mismatch)?,
            );
            if b == 0.0 {
                return Err("division by zero".into());
            }
            Ok(Value::Float(a / b))
        }
    }
}

fn compare<T: PartialOrd>(op: BinOp, a: &T, b: &T) -> bool {
    match op {
        BinOp::Lt => a < b,
        BinOp::Le => a <= b,
        BinOp::Gt => a > b,
        _ => a >= b,
    }
}

/// `==` of two values: numbers by value (so NaN == NaN is false), lists element by element;
/// None when the kinds cannot be compared.
fn equal(l: &Value, r: &Value) -> Option<bool> {
    match (l, r) {
        (Value::Int(a), Value::Int(b)) => Some(a == b),
        (Value::Bool(a), Value::Bool(b)) => Some(a == b),
        (Value::Str(a), Value::Str(b)) => Some(a == b),
        (Value::List(a), Value::List(b)) => {
            if a.len() != b.len() {
                return Some(false);
            }
            let mut all = true;
            for (x, y) in a.iter().zip(b) {
                all &= equal(x, y)?;
            }
            Some(all)
        }
        _ => Some(l.number()? == r.number()?),
    }
}

fn number(v: &Value, what: &str) -> Result<f64, String> {
    v.number()
        .ok_or_else(|| format!("{what} must be a number, found {}", v.kind()))
}

fn register(v: &Value) -> Result<usize, String> {
    match v {
        Value::Int(i) if (0..REGISTER_COUNT as i64).contains(i) => Ok(*i as usize),
        Value::Int(i) => Err(format!(
            "register address {i} out of range 0..{}",
            REGISTER_COUNT - 1
        )),
        other => Err(format!(
            "the register address must be an integer, found {}",
            other.kind()
        )),
    }
}

/// A boolean register address: the general-purpose ones are 64..127; the bit in
/// [`Registers::in_bits`] / `out_bits`.
fn bit_register(v: &Value) -> Result<u32, String> {
    match v {
        Value::Int(i) if (64..128).contains(i) => Ok((*i - 64) as u32),
        Value::Int(i) => Err(format!("boolean register address {i} out of range 64..127")),
        other => Err(format!(
            "the register address must be an integer, found {}",
            other.kind()
        )),
    }
}

fn six(v: &Value, what: &str) -> Result<[f64; 6], String> {
    match v {
        Value::List(items) if items.len() == 6 => {
            let mut out = [0.0; 6];
            for (o, i) in out.iter_mut().zip(items) {
                *o = number(i, what)?;
            }
            Ok(out)
        }
        other => Err(format!("{what} must be a list of 6 numbers, found {other}")),
    }
}

fn arg(args: &[Value], i: usize) -> Result<&Value, String> {
    args.get(i)
        .ok_or_else(|| format!("argument {} missing", i + 1))
}

/// Cycles a wait of `t_s` takes: ceil(t / steptime), at least one.
fn cycles(t_s: f64, steptime_s: f64) -> Result<u64, String> {
    if !t_s.is_finite() || t_s < 0.0 {
        return Err(format!(
            "the time must be a finite number ≥ 0 s, found {t_s}"
        ));
    }
    Ok(((t_s / steptime_s) - 1e-9).ceil().clamp(1.0, 1e12) as u64)
}

fn call_builtin(
    b: Builtin,
    args: &[Value],
    io: &mut Io,
    freedrive: &mut bool,
) -> Result<Flow, String> {
    let v = |x: Value| Ok(Flow::Value(x));
    match b {
        Builtin::Textmsg => {
            let mut text = arg(args, 0)?.to_string();
            if let Some(s) = args.get(1) {
                text.push_str(&s.to_string());
            }
            io.messages.push(text);
            v(Value::Void)
        }
        Builtin::Sync => Ok(Flow::Wait(Wait::Steps {
            left: 1,
            motion: Motion::Stop { accel_rad_s2: 0.0 },
        })),
        Builtin::Sleep => {
            let n = cycles(number(arg(args, 0)?, "t")?, io.steptime_s)?;
            Ok(Flow::Wait(Wait::Steps {
                left: n,
                motion: Motion::Stop { accel_rad_s2: 0.0 },
            }))
        }
        Builtin::GetSteptime => v(Value::Float(io.steptime_s)),
        Builtin::Speedj => {
            let qd_rad_s = six(arg(args, 0)?, "qd")?;
            let accel_rad_s2 = number(arg(args, 1)?, "a")?;
            match args.get(2) {
                Some(t) => {
                    let n = cycles(number(t, "t")?, io.steptime_s)?;
                    Ok(Flow::Wait(Wait::Steps {
                        left: n,
                        motion: Motion::Speed {
                            qd_rad_s,
                            accel_rad_s2,
                        },
                    }))
                }
                None => Ok(Flow::Wait(Wait::Reached {
                    target: qd_rad_s,
                    accel_rad_s2,
                })),
            }
        }
        Builtin::Stopj => Ok(Flow::Wait(Wait::Still {
            accel_rad_s2: number(arg(args, 0)?, "a")?,
        })),
        Builtin::FreedriveMode => {
            *freedrive = true;
            v(Value::Void)
        }
        Builtin::EndFreedriveMode => {
            *freedrive = false;
            v(Value::Void)
        }
        Builtin::ReadInputInt => v(Value::Int(
            io.regs
                .in_int
                .get(register(arg(args, 0)?)?)
                .copied()
                .map_or(0, i64::from),
        )),
        Builtin::ReadInputFloat => v(Value::Float(
            io.regs
                .in_double
                .get(register(arg(args, 0)?)?)
                .copied()
                .unwrap_or(0.0),
        )),
        Builtin::ReadInputBool => {
            let bit = bit_register(arg(args, 0)?)?;
            v(Value::Bool(io.regs.in_bits & (1u64 << bit) != 0))
        }
        Builtin::WriteOutputInt => {
            let r = register(arg(args, 0)?)?;
            let value = match arg(args, 1)? {
                Value::Int(i) => i32::try_from(*i)
                    .map_err(|_| format!("{i} does not fit a 32-bit integer register"))?,
                other => {
                    return Err(format!(
                        "the value must be an integer, found {}",
                        other.kind()
                    ));
                }
            };
            if let Some(slot) = io.regs.out_int.get_mut(r) {
                *slot = value;
            }
            v(Value::Void)
        }
        Builtin::WriteOutputFloat => {
            let r = register(arg(args, 0)?)?;
            let value = number(arg(args, 1)?, "the value")?;
            if let Some(slot) = io.regs.out_double.get_mut(r) {
                *slot = value;
            }
            v(Value::Void)
        }
        Builtin::WriteOutputBool => {
            let bit = 1u64 << bit_register(arg(args, 0)?)?;
            let Value::Bool(b) = arg(args, 1)? else {
                return Err(format!(
                    "the value must be a boolean, found {}",
                    arg(args, 1)?.kind()
                ));
            };
            if *b {
                io.regs.out_bits |= bit;
            } else {
                io.regs.out_bits &= !bit;
            }
            v(Value::Void)
        }
        Builtin::GetActualJointPositions => v(Value::List(
            io.q_rad.iter().map(|x| Value::Float(*x)).collect(),
        )),
        Builtin::GetActualJointSpeeds => v(Value::List(
            io.qd_rad_s.iter().map(|x| Value::Float(*x)).collect(),
        )),
        Builtin::Norm => match arg(args, 0)? {
            Value::Int(i) => v(Value::Int(i.checked_abs().ok_or("integer overflow")?)),
            Value::Float(f) => v(Value::Float(f.abs())),
            Value::List(items) => {
                let mut sum = 0.0;
                for i in items {
                    sum += number(i, "each element")?.powi(2);
                }
                v(Value::Float(sum.sqrt()))
            }
            other => Err(format!("needs a number or a list, found {}", other.kind())),
        },
        Builtin::Sqrt => {
            let x = number(arg(args, 0)?, "the argument")?;
            if x < 0.0 {
                return Err(format!("the argument must be ≥ 0, found {x}"));
            }
            v(Value::Float(x.sqrt()))
        }
        Builtin::Pow => v(Value::Float(
            number(arg(args, 0)?, "the base")?.powf(number(arg(args, 1)?, "the exponent")?),
        )),
        Builtin::Floor | Builtin::Ceil => {
            let x = number(arg(args, 0)?, "the argument")?;
            let r = if b == Builtin::Floor {
                x.floor()
            } else {
                x.ceil()
            };
            if !r.is_finite() || r.abs() > 9.0e18 {
                return Err(format!("{x} has no integer {}", b.name()));
            }
            v(Value::Int(r as i64))
        }
        Builtin::Length => match arg(args, 0)? {
            Value::List(items) => v(Value::Int(items.len() as i64)),
            Value::Str(s) => v(Value::Int(s.chars().count() as i64)),
            other => Err(format!("needs a list or a string, found {}", other.kind())),
        },
        Builtin::ToStr => v(Value::Str(arg(args, 0)?.to_string())),
        Builtin::StrCat => v(Value::Str(format!("{}{}", arg(args, 0)?, arg(args, 1)?))),
    }
}
