//! A URScript interpreter for the subset our robot program and small user programs use, so the
//! simulator runs the very text device-io uploads ([`lexer`] → [`parser`] → [`compile`] →
//! [`interp`]). What it refuses is refused with the line and what was expected, never skipped.
//!
//! Upload rules of the secondary interface (port 30002), as far as the simulator models them:
//! a text that begins with `def` is one program, `def name(): … end`, and nothing but blank
//! lines and comments may follow its `end`; any other text is taken line by line as separate
//! top-level statements (so a comment before the `def` turns the program into lines, and its
//! `def` line alone is then a syntax error). Compile errors — syntax, an unknown function, a
//! wrong argument count — refuse the whole upload before anything runs.

pub mod compile;
pub mod interp;
pub mod lexer;
pub mod parser;

pub use compile::Compiled;
pub use interp::{Io, MAX_OPS_PER_STEP, Motion, Registers, Runner, Step, Value};

use lexer::{Tok, Token};
use parser::{FuncDef, Parser};

/// Why a script was refused or stopped; every variant names its line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScriptError {
    #[error("line {line}: syntax error: expected {expected}, found {found}")]
    Syntax {
        line: u32,
        expected: String,
        found: String,
    },
    #[error("line {line}: unknown function '{name}'")]
    UnknownFunction { line: u32, name: String },
    #[error("line {line}: {what} not supported by this controller simulator")]
    Unsupported { line: u32, what: String },
    #[error("line {line}: compile error: {message}")]
    Compile { line: u32, message: String },
    #[error("line {line}: runtime error: {message}")]
    Runtime { line: u32, message: String },
}

impl ScriptError {
    pub fn syntax(line: u32, expected: &str, found: &str) -> Self {
        ScriptError::Syntax {
            line,
            expected: expected.into(),
            found: found.into(),
        }
    }

    pub fn line(&self) -> Option<u32> {
        match self {
            ScriptError::Syntax { line, .. }
            | ScriptError::UnknownFunction { line, .. }
            | ScriptError::Unsupported { line, .. }
            | ScriptError::Compile { line, .. }
            | ScriptError::Runtime { line, .. } => Some(*line),
        }
    }
}

/// Compiles an uploaded text by the upload rules above.
pub fn load(text: &str) -> Result<Compiled, ScriptError> {
    let tokens = lexer::lex(text)?;
    // Decided on the text, not the tokens: a comment line before the `def` makes it lines. The
    // stricter reading of the secondary interface, so a program that passes here passes there.
    let first_line = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("");
    let starts_with_def = first_line
        .strip_prefix("def")
        .is_some_and(|rest| rest.starts_with([' ', '\t']));
    let main = if starts_with_def {
        one_program(tokens)?
    } else {
        separate_lines(tokens)?
    };
    compile::compile(&main)
}

fn one_program(tokens: Vec<Token>) -> Result<FuncDef, ScriptError> {
    let mut p = Parser::new(tokens);
    p.skip_newlines();
    let def = p.def()?;
    p.skip_newlines();
    if !p.at_eof() {
        return Err(ScriptError::Compile {
            line: p.line(),
            message: format!(
                "statement after the 'end' (line {}) of program '{}': the secondary interface runs one program, 'def name(): ... end', with nothing after it",
                def.end_line, def.name
            ),
        });
    }
    Ok(def)
}

/// Each line on its own, run one after the other as one anonymous program.
fn separate_lines(tokens: Vec<Token>) -> Result<FuncDef, ScriptError> {
    let mut body = Vec::new();
    let mut line_tokens: Vec<Token> = Vec::new();
    let last_line = tokens.last().map_or(1, |t| t.line);
    for t in tokens {
        match t.tok {
            Tok::Newline | Tok::Eof => {
                if line_tokens.is_empty() {
                    continue;
                }
                let line = t.line;
                line_tokens.push(Token {
                    tok: Tok::Eof,
                    line,
                });
                let mut p = Parser::new(std::mem::take(&mut line_tokens));
                body.push(p.statement()?);
            }
            _ => line_tokens.push(t),
        }
    }
    Ok(FuncDef {
        name: "<statements>".into(),
        params: Vec::new(),
        body,
        line: 1,
        end_line: last_line,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `text` for at most `cycles` controller cycles of 2 ms with an arm that obeys at
    /// once; returns the textmsg lines, the registers, and how it ended.
    fn run(
        text: &str,
        regs: &mut Registers,
        cycles: usize,
    ) -> (Vec<String>, Result<usize, ScriptError>) {
        let mut runner = Runner::new(load(text).expect("compiles"));
        let mut messages = Vec::new();
        let mut qd = [0.0; 6];
        for k in 0..cycles {
            let mut io = Io {
                regs,
                q_rad: [0.0; 6],
                qd_rad_s: qd,
                steptime_s: 0.002,
                messages: &mut messages,
            };
            match runner.step(&mut io) {
                Ok(Step::Finished) => return (messages, Ok(k)),
                Ok(Step::Motion(Motion::Speed { qd_rad_s, .. })) => qd = qd_rad_s,
                Ok(Step::Motion(_)) => qd = [0.0; 6],
                Err(e) => return (messages, Err(e)),
            }
        }
        (messages, Ok(cycles))
    }

    fn say(program_body: &str) -> Vec<String> {
        let (m, end) = run(
            &format!("def t():\n{program_body}\nend\n"),
            &mut Registers::default(),
            100,
        );
        end.expect("runs");
        m
    }

    #[test]
    fn operator_precedence() {
        assert_eq!(say("textmsg(1 + 2 * 3 - 4 / 2)"), ["5"]);
        assert_eq!(say("textmsg(-2 * 3 + 7 % 4)"), ["-3"]);
        assert_eq!(say("textmsg((1 + 2) * 3)"), ["9"]);
        assert_eq!(say("textmsg(not 1 == 2 and 2 < 3 or False)"), ["True"]);
        assert_eq!(say("textmsg(True or False and False)"), ["True"]);
        assert_eq!(say("textmsg(True xor True)"), ["False"]);
        assert_eq!(
            say("x = 0.0 / 1.0\nnan = 1e308 * 10.0 - 1e308 * 10.0\ntextmsg(nan != nan, x == x)"),
            ["TrueTrue"]
        );
    }

    #[test]
    fn elif_chains_take_the_first_true_arm() {
        let body = "i = 0\nwhile i < 4:\n  if i == 0:\n    textmsg(\"zero\")\n  elif i == 1:\n    textmsg(\"one\")\n  elif i < 3:\n    textmsg(\"small\")\n  else:\n    textmsg(\"big\")\n  end\n  i = i + 1\nend";
        assert_eq!(say(body), ["zero", "one", "small", "big"]);
    }

    #[test]
    fn lists_index_assign_and_bounds() {
        assert_eq!(
            say("a = [1, 2.5, True]\na[0] = 7\ntextmsg(a, a[1])\ntextmsg(length(a))"),
            ["[7, 2.5, True]2.5", "3"]
        );
        let (_, end) = run(
            "def t():\n  a = [1, 2]\n  x = a[2]\nend\n",
            &mut Registers::default(),
            10,
        );
        let e = end.expect_err("out of range");
        assert_eq!(e.line(), Some(3));
        assert!(
            e.to_string()
                .contains("index 2 out of range for a list of length 2"),
            "{e}"
        );
    }

    #[test]
    fn locals_shadow_nothing_and_globals_are_shared() {
        let text = "def t():\n  g = 1\n  def bump():\n    g = g + 1\n  end\n  def own():\n    local g = 100\n    return g\n  end\n  def make():\n    fresh = 5\n    return fresh\n  end\n  bump()\n  bump()\n  textmsg(g, own())\n  textmsg(make())\nend\n";
        let (m, end) = run(text, &mut Registers::default(), 10);
        end.expect("runs");
        assert_eq!(m, ["3100", "5"]);
        // A function's own variable is not the program's.
        let text = "def t():\n  def f():\n    y = 1\n  end\n  f()\n  textmsg(y)\nend\n";
        let (_, end) = run(text, &mut Registers::default(), 10);
        let e = end.expect_err("y is f's");
        assert!(
            e.to_string().contains("line 6")
                && e.to_string().contains("'y' is read before it is assigned"),
            "{e}"
        );
    }

    #[test]
    fn sync_and_sleep_consume_controller_cycles() {
        let text = "def t():\n  n = 0\n  while n < 10:\n    n = n + 1\n    write_output_integer_register(0, n)\n    sync()\n  end\n  sleep(0.01)\n  write_output_integer_register(1, 1)\nend\n";
        let mut regs = Registers::default();
        let (_, end) = run(text, &mut regs, 3);
        assert_eq!(end, Ok(3));
        assert_eq!(regs.out_int[0], 3, "one loop turn per cycle");
        let mut regs = Registers::default();
        let (_, end) = run(text, &mut regs, 100);
        // 10 syncs + 5 cycles of sleep, then it ends in the 16th call.
        assert_eq!(end, Ok(15));
        assert_eq!((regs.out_int[0], regs.out_int[1]), (10, 1));
    }

    #[test]
    fn speedj_and_stopj_drive_the_arm_and_registers_are_read() {
        let text = "def t():\n  a = read_input_float_register(2)\n  speedj([a, 0, 0, 0, 0, 0], 10.0, 0.006)\n  stopj(4.0)\n  textmsg(\"still\")\nend\n";
        let mut regs = Registers::default();
        regs.in_double[2] = 0.5;
        let mut runner = Runner::new(load(text).expect("compiles"));
        let mut messages = Vec::new();
        let mut motions = Vec::new();
        let mut qd = [0.0; 6];
        for _ in 0..10 {
            let mut io = Io {
                regs: &mut regs,
                q_rad: [0.0; 6],
                qd_rad_s: qd,
                steptime_s: 0.002,
                messages: &mut messages,
            };
            let step = runner.step(&mut io).expect("runs");
            motions.push(step);
            // An arm that reaches the speed asked in the first cycle and stops in the second.
            qd = match step {
                Step::Motion(Motion::Speed { qd_rad_s, .. }) => qd_rad_s,
                Step::Motion(Motion::Stop { .. }) if qd[0] == 0.5 => [0.1, 0.0, 0.0, 0.0, 0.0, 0.0],
                _ => [0.0; 6],
            };
        }
        let speed = Step::Motion(Motion::Speed {
            qd_rad_s: [0.5, 0.0, 0.0, 0.0, 0.0, 0.0],
            accel_rad_s2: 10.0,
        });
        let stop = Step::Motion(Motion::Stop { accel_rad_s2: 4.0 });
        assert_eq!(
            &motions[..6],
            &[speed, speed, speed, stop, stop, Step::Finished]
        );
        assert_eq!(messages, ["still"]);
    }

    #[test]
    fn a_loop_without_a_cycle_is_stopped() {
        let (_, end) = run(
            "def t():\n  x = 0\n  while True:\n    x = x + 1\n  end\nend\n",
            &mut Registers::default(),
            5,
        );
        let e = end.expect_err("infinite loop");
        assert!(
            e.to_string().contains("infinite loop")
                && e.line().is_some_and(|l| (3..=4).contains(&l)),
            "{e}"
        );
    }

    #[test]
    fn errors_name_their_line() {
        let cases = [
            ("def t():\n  x = (1 + \nend\n", 3, "expected an expression"),
            (
                "def t():\n  if x == 1\n    sync()\n  end\nend\n",
                2,
                "expected ':'",
            ),
            (
                "def t():\n  sync()\n  foo(1)\nend\n",
                3,
                "unknown function 'foo'",
            ),
            (
                "def t():\n  while True:\n    sync()\nend\n",
                4,
                "'end' closing the 'def' of line 1",
            ),
            (
                "def t():\n  speedj([0,0,0,0,0,0])\nend\n",
                2,
                "speedj() takes 2 to 3 argument(s), found 1",
            ),
            (
                "def t():\n  sync()\nend\nt()\n",
                4,
                "statement after the 'end' (line 3)",
            ),
            (
                "# a comment first\ndef t():\n  sync()\nend\n",
                2,
                "'end' closing the 'def' of line 2",
            ),
            ("def t():\n  thread w():\n  end\nend\n", 2, "'thread'"),
            ("def t():\n  a = 1 < 2 < 3\nend\n", 2, "do not chain"),
        ];
        for (text, line, needle) in cases {
            let e = load(text).expect_err(text);
            assert_eq!(e.line(), Some(line), "{text}: {e}");
            assert!(e.to_string().contains(needle), "{text}: {e}");
        }
        let runtime = [
            (
                "def t():\n  x = 1\n  y = x + True\nend\n",
                3,
                "'+' cannot combine an integer and a boolean",
            ),
            (
                "def t():\n  if 1:\n    sync()\n  end\nend\n",
                2,
                "a condition must be a boolean",
            ),
            (
                "def t():\n  sync()\n  textmsg(z)\nend\n",
                3,
                "'z' is read before it is assigned",
            ),
            (
                "def t():\n  write_output_integer_register(48, 1)\nend\n",
                2,
                "out of range",
            ),
        ];
        for (text, line, needle) in runtime {
            let (_, end) = run(text, &mut Registers::default(), 10);
            let e = end.expect_err(text);
            assert_eq!(e.line(), Some(line), "{text}: {e}");
            assert!(e.to_string().contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn lines_without_a_def_run_one_after_the_other() {
        let (m, end) = run(
            "textmsg(\"a\")\n# nothing\nx = 2\ntextmsg(x * 2)\n",
            &mut Registers::default(),
            10,
        );
        end.expect("runs");
        assert_eq!(m, ["a", "4"]);
    }
}
