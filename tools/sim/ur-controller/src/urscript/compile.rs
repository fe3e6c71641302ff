//! From syntax tree to the small stack code [`super::interp`] runs: every name resolved to a
//! global or local slot by URScript's scoping rules, every call resolved to a function of the
//! program or a built-in with its argument count checked, each instruction tagged with its line.
//! An unknown function is found here, before anything runs, as a controller's compiler finds it.
//!
//! Scoping (URScript manual, "Scoping rules"): variables assigned in the program's own body are
//! globals; inside a function a variable is local unless declared `global`, and a free variable
//! (neither `global` nor `local`) is global when the program has a global of that name.

use std::collections::{HashMap, HashSet};

use super::ScriptError;
use super::interp::{Builtin, Value};
use super::parser::{BinOp, Expr, FuncDef, Stmt};

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Const(u32),
    LoadL(u32),
    StoreL(u32),
    LoadG(u32),
    StoreG(u32),
    /// Stack: index, value → list slot assigned.
    SetElemL(u32),
    SetElemG(u32),
    Bin(BinOp),
    Not,
    Neg,
    /// Fails unless the top is a boolean (the right operand of `and` / `or`).
    Truth,
    List(u32),
    Index,
    Jump(u32),
    /// Pops a boolean; jumps when false.
    JumpIfFalse(u32),
    /// `and`: the top is false → keep it and jump; else pop it.
    AndJump(u32),
    /// `or`: the top is true → keep it and jump; else pop it.
    OrJump(u32),
    Call(u32, u32),
    Builtin(Builtin, u32),
    Ret,
    Pop,
    Halt,
}

#[derive(Debug, Clone)]
pub struct Function {
    pub name: String,
    pub params: u32,
    /// Local slot names (parameters first).
    pub locals: Vec<String>,
    pub code: Vec<Op>,
    /// The source line of each instruction.
    pub lines: Vec<u32>,
}

/// A compiled program: function 0 is the program itself.
#[derive(Debug, Clone)]
pub struct Compiled {
    pub name: String,
    pub functions: Vec<Function>,
    pub globals: Vec<String>,
    pub consts: Vec<Value>,
}

/// Compiles the program `main` (its body may define functions).
pub fn compile(main: &FuncDef) -> Result<Compiled, ScriptError> {
    let mut defs: Vec<&FuncDef> = vec![main];
    collect_defs(&main.body, &mut defs);
    let mut function_index = HashMap::new();
    for (i, d) in defs.iter().enumerate() {
        if Builtin::by_name(&d.name).is_some() {
            return Err(ScriptError::Compile {
                line: d.line,
                message: format!(
                    "'{}' is a built-in function and cannot be redefined",
                    d.name
                ),
            });
        }
        if function_index.insert(d.name.clone(), i as u32).is_some() {
            return Err(ScriptError::Compile {
                line: d.line,
                message: format!("function '{}' is defined twice", d.name),
            });
        }
    }
    // Program globals: assigned in the program's body, or declared global anywhere.
    let mut globals: Vec<String> = Vec::new();
    let add_global = |n: &str, globals: &mut Vec<String>| {
        if !globals.iter().any(|g| g == n) {
            globals.push(n.to_string());
        }
    };
    for n in assigned(&main.body) {
        add_global(&n, &mut globals);
    }
    for d in &defs {
        for n in declared(&d.body, true) {
            add_global(&n, &mut globals);
        }
    }
    let mut out = Compiled {
        name: main.name.clone(),
        functions: Vec::new(),
        globals,
        consts: Vec::new(),
    };
    for (i, d) in defs.iter().enumerate() {
        let f = FnCompiler::new(d, i == 0, &function_index, &defs, &mut out).compile()?;
        out.functions.push(f);
    }
    Ok(out)
}

fn collect_defs<'a>(body: &'a [Stmt], out: &mut Vec<&'a FuncDef>) {
    for s in body {
        match s {
            Stmt::Def(d) => {
                out.push(d);
                collect_defs(&d.body, out);
            }
            Stmt::While { body, .. } => collect_defs(body, out),
            Stmt::If {
                arms, otherwise, ..
            } => {
                for (_, b) in arms {
                    collect_defs(b, out);
                }
                collect_defs(otherwise, out);
            }
            _ => {}
        }
    }
}

/// Walks the statements of one function body (not into nested defs).
fn walk<'a>(body: &'a [Stmt], f: &mut impl FnMut(&'a Stmt)) {
    for s in body {
        f(s);
        match s {
            Stmt::While { body, .. } => walk(body, f),
            Stmt::If {
                arms, otherwise, ..
            } => {
                for (_, b) in arms {
                    walk(b, f);
                }
                walk(otherwise, f);
            }
            _ => {}
        }
    }
}

/// Names assigned (or declared other than `local`) in a body.
fn assigned(body: &[Stmt]) -> Vec<String> {
    let mut names = Vec::new();
    walk(body, &mut |s| match s {
        Stmt::Assign {
            name, index: None, ..
        } => names.push(name.clone()),
        Stmt::Declare {
            name, global: true, ..
        } => names.push(name.clone()),
        _ => {}
    });
    names
}

/// Names declared `global` (`want_global`) or `local` in a body.
fn declared(body: &[Stmt], want_global: bool) -> HashSet<String> {
    let mut names = HashSet::new();
    walk(body, &mut |s| {
        if let Stmt::Declare { name, global, .. } = s
            && *global == want_global
        {
            names.insert(name.clone());
        }
    });
    names
}

enum Slot {
    Local(u32),
    Global(u32),
}

struct FnCompiler<'a> {
    def: &'a FuncDef,
    is_main: bool,
    functions: &'a HashMap<String, u32>,
    defs: &'a [&'a FuncDef],
    out: &'a mut Compiled,
    local_decl: HashSet<String>,
    locals: Vec<String>,
    code: Vec<Op>,
    lines: Vec<u32>,
    /// Open loops: where `continue` goes, and the `break` jumps to patch.
    loops: Vec<(u32, Vec<usize>)>,
}

impl<'a> FnCompiler<'a> {
    fn new(
        def: &'a FuncDef,
        is_main: bool,
        functions: &'a HashMap<String, u32>,
        defs: &'a [&'a FuncDef],
        out: &'a mut Compiled,
    ) -> Self {
        Self {
            def,
            is_main,
            functions,
            defs,
            out,
            local_decl: declared(&def.body, false),
            locals: def.params.clone(),
            code: Vec::new(),
            lines: Vec::new(),
            loops: Vec::new(),
        }
    }

    fn compile(mut self) -> Result<Function, ScriptError> {
        let body = &self.def.body;
        self.block(body)?;
        let end = self.def.end_line;
        let void = self.constant(Value::Void);
        self.emit(Op::Const(void), end);
        self.emit(Op::Ret, end);
        Ok(Function {
            name: self.def.name.clone(),
            params: self.def.params.len() as u32,
            locals: self.locals,
            code: self.code,
            lines: self.lines,
        })
    }

    fn emit(&mut self, op: Op, line: u32) -> usize {
        self.code.push(op);
        self.lines.push(line);
        self.code.len() - 1
    }

    fn here(&self) -> u32 {
        self.code.len() as u32
    }

    fn patch(&mut self, at: usize, target: u32) {
        if let Some(op) = self.code.get_mut(at) {
            *op = match *op {
                Op::Jump(_) => Op::Jump(target),
                Op::JumpIfFalse(_) => Op::JumpIfFalse(target),
                Op::AndJump(_) => Op::AndJump(target),
                Op::OrJump(_) => Op::OrJump(target),
                other => other,
            };
        }
    }

    fn constant(&mut self, v: Value) -> u32 {
        if let Some(i) = self
            .out
            .consts
            .iter()
            .position(|c| *c == v && !matches!(c, Value::Float(f) if f.is_nan()))
        {
            return i as u32;
        }
        self.out.consts.push(v);
        (self.out.consts.len() - 1) as u32
    }

    fn global(&self, name: &str) -> Option<u32> {
        self.out
            .globals
            .iter()
            .position(|g| g == name)
            .map(|i| i as u32)
    }

    fn local(&mut self, name: &str) -> u32 {
        if let Some(i) = self.locals.iter().position(|l| l == name) {
            return i as u32;
        }
        self.locals.push(name.to_string());
        (self.locals.len() - 1) as u32
    }

    fn slot(&mut self, name: &str) -> Slot {
        let is_param = self.def.params.iter().any(|p| p == name);
        let forced_local = !self.is_main && (is_param || self.local_decl.contains(name));
        if !forced_local && let Some(g) = self.global(name) {
            return Slot::Global(g);
        }
        Slot::Local(self.local(name))
    }

    fn block(&mut self, body: &[Stmt]) -> Result<(), ScriptError> {
        for s in body {
            self.stmt(s)?;
        }
        Ok(())
    }

    fn store(&mut self, name: &str, line: u32) {
        match self.slot(name) {
            Slot::Local(i) => self.emit(Op::StoreL(i), line),
            Slot::Global(i) => self.emit(Op::StoreG(i), line),
        };
    }

    fn stmt(&mut self, s: &Stmt) -> Result<(), ScriptError> {
        match s {
            Stmt::Def(_) => {}
            Stmt::Assign {
                name,
                index: None,
                value,
                line,
            } => {
                self.expr(value)?;
                self.store(name, *line);
            }
            Stmt::Assign {
                name,
                index: Some(index),
                value,
                line,
            } => {
                self.expr(index)?;
                self.expr(value)?;
                match self.slot(name) {
                    Slot::Local(i) => self.emit(Op::SetElemL(i), *line),
                    Slot::Global(i) => self.emit(Op::SetElemG(i), *line),
                };
            }
            Stmt::Declare {
                name,
                global,
                value,
                line,
            } => {
                if !global {
                    self.local(name);
                }
                if let Some(v) = value {
                    self.expr(v)?;
                    self.store(name, *line);
                }
            }
            Stmt::Expr(e, line) => {
                self.expr(e)?;
                self.emit(Op::Pop, *line);
            }
            Stmt::While { cond, body, line } => {
                let top = self.here();
                self.expr(cond)?;
                let exit = self.emit(Op::JumpIfFalse(0), *line);
                self.loops.push((top, Vec::new()));
                self.block(body)?;
                self.emit(Op::Jump(top), *line);
                let end = self.here();
                self.patch(exit, end);
                if let Some((_, breaks)) = self.loops.pop() {
                    for b in breaks {
                        self.patch(b, end);
                    }
                }
            }
            Stmt::If {
                arms,
                otherwise,
                line,
            } => {
                let mut to_end = Vec::new();
                for (cond, body) in arms {
                    self.expr(cond)?;
                    let skip = self.emit(Op::JumpIfFalse(0), *line);
                    self.block(body)?;
                    to_end.push(self.emit(Op::Jump(0), *line));
                    let next = self.here();
                    self.patch(skip, next);
                }
                self.block(otherwise)?;
                let end = self.here();
                for j in to_end {
                    self.patch(j, end);
                }
            }
            Stmt::Return(value, line) => {
                match value {
                    Some(v) => self.expr(v)?,
                    None => {
                        let void = self.constant(Value::Void);
                        self.emit(Op::Const(void), *line);
                    }
                }
                self.emit(Op::Ret, *line);
            }
            Stmt::Break(line) | Stmt::Continue(line) => {
                let is_break = matches!(s, Stmt::Break(_));
                let Some(&(top, _)) = self.loops.last() else {
                    let what = if is_break { "break" } else { "continue" };
                    return Err(ScriptError::Compile {
                        line: *line,
                        message: format!("'{what}' outside a loop"),
                    });
                };
                if is_break {
                    let at = self.emit(Op::Jump(0), *line);
                    if let Some((_, breaks)) = self.loops.last_mut() {
                        breaks.push(at);
                    }
                } else {
                    self.emit(Op::Jump(top), *line);
                }
            }
            Stmt::Halt(line) => {
                self.emit(Op::Halt, *line);
            }
        }
        Ok(())
    }

    fn expr(&mut self, e: &Expr) -> Result<(), ScriptError> {
        match e {
            Expr::Int(v) => self.push_const(Value::Int(*v)),
            Expr::Float(v) => self.push_const(Value::Float(*v)),
            Expr::Bool(v) => self.push_const(Value::Bool(*v)),
            Expr::Str(s) => self.push_const(Value::Str(s.clone())),
            Expr::Var(name, line) => {
                match self.slot(name) {
                    Slot::Local(i) => self.emit(Op::LoadL(i), *line),
                    Slot::Global(i) => self.emit(Op::LoadG(i), *line),
                };
            }
            Expr::List(items) => {
                for i in items {
                    self.expr(i)?;
                }
                let line = self.lines.last().copied().unwrap_or(self.def.line);
                self.emit(Op::List(items.len() as u32), line);
            }
            Expr::Index(list, index, line) => {
                self.expr(list)?;
                self.expr(index)?;
                self.emit(Op::Index, *line);
            }
            Expr::Call(name, args, line) => {
                for a in args {
                    self.expr(a)?;
                }
                let argc = args.len();
                if let Some(&f) = self.functions.get(name) {
                    let wanted = self.defs.get(f as usize).map_or(0, |d| d.params.len());
                    if argc != wanted {
                        return Err(ScriptError::Compile {
                            line: *line,
                            message: format!("{name}() takes {wanted} argument(s), found {argc}"),
                        });
                    }
                    self.emit(Op::Call(f, argc as u32), *line);
                } else if let Some(b) = Builtin::by_name(name) {
                    let (lo, hi) = b.arity();
                    if argc < lo || argc > hi {
                        let wanted = if lo == hi {
                            lo.to_string()
                        } else {
                            format!("{lo} to {hi}")
                        };
                        return Err(ScriptError::Compile {
                            line: *line,
                            message: format!("{name}() takes {wanted} argument(s), found {argc}"),
                        });
                    }
                    self.emit(Op::Builtin(b, argc as u32), *line);
                } else {
                    return Err(ScriptError::UnknownFunction {
                        line: *line,
                        name: name.clone(),
                    });
                }
            }
            Expr::Bin(op @ (BinOp::And | BinOp::Or), l, r, line) => {
                self.expr(l)?;
                let jump = self.emit(
                    if *op == BinOp::And {
                        Op::AndJump(0)
                    } else {
                        Op::OrJump(0)
                    },
                    *line,
                );
                self.expr(r)?;
                self.emit(Op::Truth, *line);
                let end = self.here();
                self.patch(jump, end);
            }
            Expr::Bin(op, l, r, line) => {
                self.expr(l)?;
                self.expr(r)?;
                self.emit(Op::Bin(*op), *line);
            }
            Expr::Not(x, line) => {
                self.expr(x)?;
                self.emit(Op::Not, *line);
            }
            Expr::Neg(x, line) => {
                self.expr(x)?;
                self.emit(Op::Neg, *line);
            }
        }
        Ok(())
    }

    fn push_const(&mut self, v: Value) {
        let line = self.lines.last().copied().unwrap_or(self.def.line);
        let c = self.constant(v);
        self.emit(Op::Const(c), line);
    }
}
