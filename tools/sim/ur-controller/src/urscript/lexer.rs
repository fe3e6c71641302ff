//! URScript's tokens: names, keywords, numbers, strings, operators, and the newlines that end
//! statements (inside brackets a newline continues the expression). `#` starts a comment to the
//! end of the line. Every token carries its line, so every later error can name it.

use super::ScriptError;

#[derive(Debug, Clone, PartialEq)]
pub enum Tok {
    Name(String),
    Int(i64),
    Float(f64),
    Str(String),
    /// Keywords and operators, as written.
    Sym(&'static str),
    Newline,
    Eof,
}

impl Tok {
    /// How the token reads in an error message.
    pub fn describe(&self) -> String {
        match self {
            Tok::Name(n) => format!("'{n}'"),
            Tok::Int(v) => format!("'{v}'"),
            Tok::Float(v) => format!("'{v}'"),
            Tok::Str(s) => format!("the string \"{s}\""),
            Tok::Sym(s) => format!("'{s}'"),
            Tok::Newline => "the end of the line".into(),
            Tok::Eof => "the end of the program".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Token {
    pub tok: Tok,
    pub line: u32,
}

pub const KEYWORDS: &[&str] = &[
    "def", "end", "while", "if", "elif", "else", "global", "local", "return", "break", "continue",
    "halt", "True", "False", "and", "or", "xor", "not", "thread", "run", "join", "kill", "sec",
];

/// Two-character operators first, so `<=` is not read as `<` then `=`.
const OPERATORS: &[&str] = &[
    "==", "!=", "<=", ">=", "(", ")", "[", "]", ",", ":", "=", "<", ">", "+", "-", "*", "/", "%",
];

/// Splits `text` into tokens, ending with [`Tok::Eof`].
pub fn lex(text: &str) -> Result<Vec<Token>, ScriptError> {
    let bytes = text.as_bytes();
    let mut out = Vec::new();
    let mut i = 0usize;
    let mut line = 1u32;
    // Brackets open: a newline inside them does not end the statement.
    let mut depth = 0i32;
    while let Some(&c) = bytes.get(i) {
        match c {
            b'\n' => {
                if depth == 0
                    && !matches!(
                        out.last(),
                        Some(Token {
                            tok: Tok::Newline,
                            ..
                        }) | None
                    )
                {
                    out.push(Token {
                        tok: Tok::Newline,
                        line,
                    });
                }
                line += 1;
                i += 1;
            }
            b' ' | b'\t' | b'\r' => i += 1,
            b'#' => {
                while bytes.get(i).is_some_and(|b| *b != b'\n') {
                    i += 1;
                }
            }
            b'"' | b'\'' => {
                let quote = c;
                let start = i + 1;
                let mut j = start;
                while bytes.get(j).is_some_and(|b| *b != quote && *b != b'\n') {
                    j += 1;
                }
                if bytes.get(j) != Some(&quote) {
                    return Err(ScriptError::syntax(
                        line,
                        "the closing quote of the string",
                        "the end of the line",
                    ));
                }
                let s = text.get(start..j).unwrap_or("").to_string();
                out.push(Token {
                    tok: Tok::Str(s),
                    line,
                });
                i = j + 1;
            }
            b'0'..=b'9' | b'.' if c != b'.' || bytes.get(i + 1).is_some_and(u8::is_ascii_digit) => {
                let start = i;
                let mut is_float = false;
                while bytes.get(i).is_some_and(u8::is_ascii_digit) {
                    i += 1;
                }
                if bytes.get(i) == Some(&b'.') {
                    is_float = true;
                    i += 1;
                    while bytes.get(i).is_some_and(u8::is_ascii_digit) {
                        i += 1;
                    }
                }
                if matches!(bytes.get(i), Some(b'e' | b'E')) {
                    let mut j = i + 1;
                    if matches!(bytes.get(j), Some(b'+' | b'-')) {
                        j += 1;
                    }
                    if bytes.get(j).is_some_and(u8::is_ascii_digit) {
                        is_float = true;
                        i = j;
                        while bytes.get(i).is_some_and(u8::is_ascii_digit) {
                            i += 1;
                        }
                    }
                }
                let s = text.get(start..i).unwrap_or("");
                let tok = if is_float {
                    Tok::Float(
                        s.parse().map_err(|_| {
                            ScriptError::syntax(line, "a number", &format!("'{s}'"))
                        })?,
                    )
                } else {
                    Tok::Int(s.parse().map_err(|_| {
                        ScriptError::syntax(line, "an integer within ±9.2e18", &format!("'{s}'"))
                    })?)
                };
                out.push(Token { tok, line });
            }
            c if c.is_ascii_alphabetic() || c == b'_' => {
                let start = i;
                while bytes
                    .get(i)
                    .is_some_and(|b| b.is_ascii_alphanumeric() || *b == b'_')
                {
                    i += 1;
                }
                let s = text.get(start..i).unwrap_or("");
                let tok = match KEYWORDS.iter().find(|k| **k == s) {
                    Some(k) => Tok::Sym(k),
                    None => Tok::Name(s.to_string()),
                };
                out.push(Token { tok, line });
            }
            _ => {
                let rest = text.get(i..).unwrap_or("");
                let Some(op) = OPERATORS.iter().find(|op| rest.starts_with(**op)) else {
                    let shown: String = rest.chars().take(1).collect();
                    return Err(ScriptError::syntax(
                        line,
                        "a name, a number, a string or an operator",
                        &format!("'{shown}'"),
                    ));
                };
                match *op {
                    "(" | "[" => depth += 1,
                    ")" | "]" => depth -= 1,
                    _ => {}
                }
                out.push(Token {
                    tok: Tok::Sym(op),
                    line,
                });
                i += op.len();
            }
        }
    }
    if !matches!(
        out.last(),
        Some(Token {
            tok: Tok::Newline,
            ..
        }) | None
    ) {
        out.push(Token {
            tok: Tok::Newline,
            line,
        });
    }
    // The end of the program is reported at its last line, not the empty one after it.
    let last = out.last().map_or(line, |t| t.line);
    out.push(Token {
        tok: Tok::Eof,
        line: last,
    });
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn toks(s: &str) -> Vec<Tok> {
        lex(s).expect("lexes").into_iter().map(|t| t.tok).collect()
    }

    #[test]
    fn numbers_names_operators_and_comments() {
        assert_eq!(
            toks("x = 1.5e2 + 3 # note\ny<=.5"),
            vec![
                Tok::Name("x".into()),
                Tok::Sym("="),
                Tok::Float(150.0),
                Tok::Sym("+"),
                Tok::Int(3),
                Tok::Newline,
                Tok::Name("y".into()),
                Tok::Sym("<="),
                Tok::Float(0.5),
                Tok::Newline,
                Tok::Eof
            ]
        );
    }

    #[test]
    fn a_newline_inside_brackets_continues_the_line() {
        let t = lex("a = [1,\n 2]\nb").expect("lexes");
        assert_eq!(t.iter().filter(|t| t.tok == Tok::Newline).count(), 2);
        assert_eq!(t.last().map(|t| t.line), Some(3));
    }

    #[test]
    fn bad_characters_and_open_strings_name_the_line() {
        let e = lex("a = 1\nb = $").expect_err("refused");
        assert_eq!(e.line(), Some(2));
        assert!(e.to_string().contains("'$'"), "{e}");
        let e = lex("textmsg(\"open)\n").expect_err("refused");
        assert!(
            e.to_string().contains("line 1") && e.to_string().contains("closing quote"),
            "{e}"
        );
    }
}
