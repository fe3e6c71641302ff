//! URScript's syntax tree and its recursive-descent parser: `def`, `while`, `if`/`elif`/`else`,
//! `global`/`local`, assignments (to a name or a list element), `return`, `break`,
//! `continue`, `halt`, and expressions with URScript's precedence (`or` < `xor` < `and` <
//! `not` < comparisons < `+ -` < `* / %` < unary `-` < calls and indexing). Threads and poses
//! are not part of this subset: they are refused by name, never skipped.

use super::ScriptError;
use super::lexer::{Tok, Token};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BinOp {
    Or,
    Xor,
    And,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
    Add,
    Sub,
    Mul,
    Div,
    Mod,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Expr {
    Int(i64),
    Float(f64),
    Bool(bool),
    Str(String),
    Var(String, u32),
    List(Vec<Expr>),
    Index(Box<Expr>, Box<Expr>, u32),
    Call(String, Vec<Expr>, u32),
    Bin(BinOp, Box<Expr>, Box<Expr>, u32),
    Not(Box<Expr>, u32),
    Neg(Box<Expr>, u32),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Stmt {
    Def(FuncDef),
    Assign {
        name: String,
        index: Option<Expr>,
        value: Expr,
        line: u32,
    },
    /// `global x [= e]` / `local x [= e]`.
    Declare {
        name: String,
        global: bool,
        value: Option<Expr>,
        line: u32,
    },
    Expr(Expr, u32),
    While {
        cond: Expr,
        body: Vec<Stmt>,
        line: u32,
    },
    If {
        arms: Vec<(Expr, Vec<Stmt>)>,
        otherwise: Vec<Stmt>,
        line: u32,
    },
    Return(Option<Expr>, u32),
    Break(u32),
    Continue(u32),
    Halt(u32),
}

#[derive(Debug, Clone, PartialEq)]
pub struct FuncDef {
    pub name: String,
    pub params: Vec<String>,
    pub body: Vec<Stmt>,
    pub line: u32,
    pub end_line: u32,
}

pub struct Parser {
    toks: Vec<Token>,
    pos: usize,
}

impl Parser {
    pub fn new(toks: Vec<Token>) -> Self {
        Self { toks, pos: 0 }
    }

    fn peek(&self) -> &Tok {
        self.toks.get(self.pos).map_or(&Tok::Eof, |t| &t.tok)
    }

    pub fn line(&self) -> u32 {
        self.toks
            .get(self.pos)
            .or(self.toks.last())
            .map_or(1, |t| t.line)
    }

    fn bump(&mut self) -> Tok {
        let t = self.peek().clone();
        if self.pos < self.toks.len() {
            self.pos += 1;
        }
        t
    }

    fn is(&self, sym: &str) -> bool {
        matches!(self.peek(), Tok::Sym(s) if *s == sym)
    }

    fn error(&self, expected: &str) -> ScriptError {
        ScriptError::syntax(self.line(), expected, &self.peek().describe())
    }

    fn expect(&mut self, sym: &str) -> Result<(), ScriptError> {
        if self.is(sym) {
            self.bump();
            Ok(())
        } else {
            Err(self.error(&format!("'{sym}'")))
        }
    }

    fn name(&mut self, what: &str) -> Result<String, ScriptError> {
        match self.peek() {
            Tok::Name(n) => {
                let n = n.clone();
                self.bump();
                Ok(n)
            }
            _ => Err(self.error(what)),
        }
    }

    pub fn skip_newlines(&mut self) {
        while *self.peek() == Tok::Newline {
            self.bump();
        }
    }

    pub fn at_eof(&self) -> bool {
        *self.peek() == Tok::Eof
    }

    pub fn at_def(&self) -> bool {
        self.is("def")
    }

    /// The end of a simple statement: a newline, or the end of the program.
    fn end_of_statement(&mut self) -> Result<(), ScriptError> {
        match self.peek() {
            Tok::Newline => {
                self.bump();
                Ok(())
            }
            Tok::Eof => Ok(()),
            _ => Err(self.error("the end of the line")),
        }
    }

    /// Statements up to (not including) one of `enders`.
    fn block(
        &mut self,
        enders: &[&str],
        opened_by: &str,
        opened_at: u32,
    ) -> Result<Vec<Stmt>, ScriptError> {
        let mut body = Vec::new();
        loop {
            self.skip_newlines();
            if enders.iter().any(|e| self.is(e)) {
                return Ok(body);
            }
            if self.at_eof() {
                return Err(ScriptError::syntax(
                    self.line(),
                    &format!("'end' closing the '{opened_by}' of line {opened_at}"),
                    "the end of the program",
                ));
            }
            body.push(self.statement()?);
        }
    }

    /// `:` then an optional newline.
    fn colon(&mut self) -> Result<(), ScriptError> {
        self.expect(":")?;
        self.skip_newlines();
        Ok(())
    }

    pub fn def(&mut self) -> Result<FuncDef, ScriptError> {
        let line = self.line();
        self.expect("def")?;
        let name = self.name("a function name after 'def'")?;
        self.expect("(")?;
        let mut params = Vec::new();
        if !self.is(")") {
            loop {
                params.push(self.name("a parameter name")?);
                if self.is(",") {
                    self.bump();
                } else {
                    break;
                }
            }
        }
        self.expect(")")?;
        self.colon()?;
        let body = self.block(&["end"], "def", line)?;
        let end_line = self.line();
        self.expect("end")?;
        self.end_of_statement()?;
        Ok(FuncDef {
            name,
            params,
            body,
            line,
            end_line,
        })
    }

    pub fn statement(&mut self) -> Result<Stmt, ScriptError> {
        let line = self.line();
        let stmt = match self.peek().clone() {
            Tok::Sym("def") => return Ok(Stmt::Def(self.def()?)),
            Tok::Sym("while") => {
                self.bump();
                let cond = self.expr()?;
                self.colon()?;
                let body = self.block(&["end"], "while", line)?;
                self.expect("end")?;
                Stmt::While { cond, body, line }
            }
            Tok::Sym("if") => {
                self.bump();
                let mut arms = Vec::new();
                let cond = self.expr()?;
                self.colon()?;
                arms.push((cond, self.block(&["elif", "else", "end"], "if", line)?));
                let mut otherwise = Vec::new();
                loop {
                    if self.is("elif") {
                        self.bump();
                        let cond = self.expr()?;
                        self.colon()?;
                        arms.push((cond, self.block(&["elif", "else", "end"], "if", line)?));
                    } else if self.is("else") {
                        self.bump();
                        self.colon()?;
                        otherwise = self.block(&["end"], "if", line)?;
                    } else {
                        self.expect("end")?;
                        break;
                    }
                }
                Stmt::If {
                    arms,
                    otherwise,
                    line,
                }
            }
            Tok::Sym(kw @ ("global" | "local")) => {
                self.bump();
                let name = self.name(&format!("a variable name after '{kw}'"))?;
                let value = if self.is("=") {
                    self.bump();
                    Some(self.expr()?)
                } else {
                    None
                };
                Stmt::Declare {
                    name,
                    global: kw == "global",
                    value,
                    line,
                }
            }
            Tok::Sym("return") => {
                self.bump();
                let value = if matches!(self.peek(), Tok::Newline | Tok::Eof) || self.is("end") {
                    None
                } else {
                    Some(self.expr()?)
                };
                Stmt::Return(value, line)
            }
            Tok::Sym("break") => {
                self.bump();
                Stmt::Break(line)
            }
            Tok::Sym("continue") => {
                self.bump();
                Stmt::Continue(line)
            }
            Tok::Sym("halt") => {
                self.bump();
                Stmt::Halt(line)
            }
            Tok::Sym(kw @ ("thread" | "run" | "join" | "kill" | "sec")) => {
                return Err(ScriptError::Unsupported {
                    line,
                    what: format!("'{kw}' (threads and secondary programs)"),
                });
            }
            _ => {
                let target = self.expr()?;
                if self.is("=") {
                    self.bump();
                    let value = self.expr()?;
                    match target {
                        Expr::Var(name, _) => Stmt::Assign {
                            name,
                            index: None,
                            value,
                            line,
                        },
                        Expr::Index(list, index, _) => match *list {
                            Expr::Var(name, _) => Stmt::Assign {
                                name,
                                index: Some(*index),
                                value,
                                line,
                            },
                            _ => {
                                return Err(ScriptError::syntax(
                                    line,
                                    "a variable or a variable's element before '='",
                                    "another expression",
                                ));
                            }
                        },
                        _ => {
                            return Err(ScriptError::syntax(
                                line,
                                "a variable or a variable's element before '='",
                                "another expression",
                            ));
                        }
                    }
                } else {
                    Stmt::Expr(target, line)
                }
            }
        };
        self.end_of_statement()?;
        Ok(stmt)
    }

    pub fn expr(&mut self) -> Result<Expr, ScriptError> {
        self.binary(0)
    }

    /// Binary operators by precedence level, lowest first; `not` sits between `and` and the
    /// comparisons.
    fn binary(&mut self, level: usize) -> Result<Expr, ScriptError> {
        const LEVELS: &[&[(&str, BinOp)]] = &[
            &[("or", BinOp::Or)],
            &[("xor", BinOp::Xor)],
            &[("and", BinOp::And)],
            &[
                ("==", BinOp::Eq),
                ("!=", BinOp::Ne),
                ("<", BinOp::Lt),
                ("<=", BinOp::Le),
                (">", BinOp::Gt),
                (">=", BinOp::Ge),
            ],
            &[("+", BinOp::Add), ("-", BinOp::Sub)],
            &[("*", BinOp::Mul), ("/", BinOp::Div), ("%", BinOp::Mod)],
        ];
        let Some(ops) = LEVELS.get(level) else {
            return self.unary();
        };
        // `and`'s operands may be negations; `not` binds looser than the comparisons.
        let mut left = if level == 2 {
            self.not()?
        } else {
            self.binary(level + 1)?
        };
        loop {
            let Some((_, op)) = ops.iter().find(|(s, _)| self.is(s)) else {
                return Ok(left);
            };
            let line = self.line();
            self.bump();
            let right = if level == 2 {
                self.not()?
            } else {
                self.binary(level + 1)?
            };
            left = Expr::Bin(*op, Box::new(left), Box::new(right), line);
            if level == 3 && ops.iter().any(|(s, _)| self.is(s)) {
                return Err(
                    self.error("the end of the comparison (comparisons do not chain: use 'and')")
                );
            }
        }
    }

    fn not(&mut self) -> Result<Expr, ScriptError> {
        if self.is("not") {
            let line = self.line();
            self.bump();
            return Ok(Expr::Not(Box::new(self.not()?), line));
        }
        self.binary(3)
    }

    fn unary(&mut self) -> Result<Expr, ScriptError> {
        if self.is("-") {
            let line = self.line();
            self.bump();
            return Ok(Expr::Neg(Box::new(self.unary()?), line));
        }
        if self.is("+") {
            self.bump();
            return self.unary();
        }
        self.postfix()
    }

    fn postfix(&mut self) -> Result<Expr, ScriptError> {
        let mut e = self.primary()?;
        while self.is("[") {
            let line = self.line();
            self.bump();
            let index = self.expr()?;
            self.expect("]")?;
            e = Expr::Index(Box::new(e), Box::new(index), line);
        }
        Ok(e)
    }

    fn list(&mut self, close: &str) -> Result<Vec<Expr>, ScriptError> {
        let mut items = Vec::new();
        if self.is(close) {
            self.bump();
            return Ok(items);
        }
        loop {
            items.push(self.expr()?);
            if self.is(",") {
                self.bump();
            } else {
                self.expect(close)?;
                return Ok(items);
            }
        }
    }

    fn primary(&mut self) -> Result<Expr, ScriptError> {
        let line = self.line();
        match self.peek().clone() {
            Tok::Int(v) => {
                self.bump();
                Ok(Expr::Int(v))
            }
            Tok::Float(v) => {
                self.bump();
                Ok(Expr::Float(v))
            }
            Tok::Str(s) => {
                self.bump();
                Ok(Expr::Str(s))
            }
            Tok::Sym("True") => {
                self.bump();
                Ok(Expr::Bool(true))
            }
            Tok::Sym("False") => {
                self.bump();
                Ok(Expr::Bool(false))
            }
            Tok::Sym("(") => {
                self.bump();
                let e = self.expr()?;
                self.expect(")")?;
                Ok(e)
            }
            Tok::Sym("[") => {
                self.bump();
                Ok(Expr::List(self.list("]")?))
            }
            Tok::Name(name) => {
                self.bump();
                if name == "p" && self.is("[") {
                    return Err(ScriptError::Unsupported {
                        line,
                        what: "pose literals p[...]".into(),
                    });
                }
                if self.is("(") {
                    self.bump();
                    Ok(Expr::Call(name, self.list(")")?, line))
                } else {
                    Ok(Expr::Var(name, line))
                }
            }
            _ => Err(self.error("an expression")),
        }
    }
}
