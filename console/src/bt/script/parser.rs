//! BT.CPP 4.10's Pratt parser (`src/script_parser.cpp`) into a flat expression
//! arena: binding powers, chained comparisons, the non-associative ternary and
//! assignments, statements separated by optional `;`.

use super::lexer::{tokenize, Tok, Token};
use super::value::Value;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum UnOp {
    Negate,
    Complement,
    Not,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum BinOp {
    Plus,
    Minus,
    Times,
    Div,
    Concat,
    BitAnd,
    BitOr,
    BitXor,
    And,
    Or,
}

impl BinOp {
    pub fn as_str(self) -> &'static str {
        match self {
            BinOp::Plus => "+",
            BinOp::Minus => "-",
            BinOp::Times => "*",
            BinOp::Div => "/",
            BinOp::Concat => "..",
            BinOp::BitAnd => "&",
            BinOp::BitOr => "|",
            BinOp::BitXor => "^",
            BinOp::And => "&&",
            BinOp::Or => "||",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum CmpOp {
    Eq,
    Ne,
    Lt,
    Gt,
    Le,
    Ge,
}

impl CmpOp {
    pub fn as_str(self) -> &'static str {
        match self {
            CmpOp::Eq => "==",
            CmpOp::Ne => "!=",
            CmpOp::Lt => "<",
            CmpOp::Gt => ">",
            CmpOp::Le => "<=",
            CmpOp::Ge => ">=",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum AssignOp {
    Create,
    Existing,
    Plus,
    Minus,
    Times,
    Div,
}

impl AssignOp {
    pub fn as_str(self) -> &'static str {
        match self {
            AssignOp::Create => ":=",
            AssignOp::Existing => "=",
            AssignOp::Plus => "+=",
            AssignOp::Minus => "-=",
            AssignOp::Times => "*=",
            AssignOp::Div => "/=",
        }
    }
}

/// One expression; children are indices into [`Program::exprs`].
#[derive(Debug, Clone)]
pub(crate) enum Expr {
    Lit(Value),
    /// Index into [`Program::names`].
    Name(u32),
    Unary(UnOp, u32),
    Binary(BinOp, u32, u32),
    /// `first`, then `len` (operator, operand) pairs from [`Program::chain`] at `at`.
    Compare {
        first: u32,
        at: u32,
        len: u32,
    },
    If(u32, u32, u32),
    Assign(AssignOp, u32, u32),
}

#[derive(Debug, Clone, Default)]
pub(crate) struct Program {
    pub exprs: Vec<Expr>,
    pub chain: Vec<(CmpOp, u32)>,
    pub names: Vec<String>,
    pub statements: Vec<u32>,
}

/// A syntax error: byte offset in the script and BT.CPP's message.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SyntaxError {
    pub offset: usize,
    pub message: String,
}

/// How deep parentheses and prefix operators may nest: input decides the
/// parser's recursion, so it is bounded.
pub const MAX_NESTING: u32 = 64;
/// How deep an expression tree may be: evaluation recurses over it.
pub const MAX_DEPTH: u32 = 256;

const ASSIGN_BP: i32 = 2;
const TERNARY_BP: i32 = 4;
const COMPARISON_BP: i32 = 10;
const PREFIX_BP: i32 = 20;

fn left_bp(t: Tok) -> i32 {
    match t {
        Tok::ColonEq | Tok::Eq | Tok::PlusEq | Tok::MinusEq | Tok::StarEq | Tok::SlashEq => {
            ASSIGN_BP
        }
        Tok::Question => TERNARY_BP,
        Tok::PipePipe => 6,
        Tok::AmpAmp => 8,
        Tok::EqEq | Tok::BangEq | Tok::Less | Tok::Greater | Tok::LessEq | Tok::GreaterEq => {
            COMPARISON_BP
        }
        Tok::Pipe | Tok::Caret => 12,
        Tok::Amp => 14,
        Tok::Plus | Tok::Minus | Tok::DotDot => 16,
        Tok::Star | Tok::Slash => 18,
        _ => -1,
    }
}

fn comparison(t: Tok) -> Option<CmpOp> {
    Some(match t {
        Tok::EqEq => CmpOp::Eq,
        Tok::BangEq => CmpOp::Ne,
        Tok::Less => CmpOp::Lt,
        Tok::Greater => CmpOp::Gt,
        Tok::LessEq => CmpOp::Le,
        Tok::GreaterEq => CmpOp::Ge,
        _ => return None,
    })
}

fn assignment(t: Tok) -> Option<AssignOp> {
    Some(match t {
        Tok::ColonEq => AssignOp::Create,
        Tok::Eq => AssignOp::Existing,
        Tok::PlusEq => AssignOp::Plus,
        Tok::MinusEq => AssignOp::Minus,
        Tok::StarEq => AssignOp::Times,
        Tok::SlashEq => AssignOp::Div,
        _ => return None,
    })
}

fn binary(t: Tok) -> Option<BinOp> {
    Some(match t {
        Tok::Plus => BinOp::Plus,
        Tok::Minus => BinOp::Minus,
        Tok::Star => BinOp::Times,
        Tok::Slash => BinOp::Div,
        Tok::DotDot => BinOp::Concat,
        Tok::Amp => BinOp::BitAnd,
        Tok::Pipe => BinOp::BitOr,
        Tok::Caret => BinOp::BitXor,
        Tok::AmpAmp => BinOp::And,
        Tok::PipePipe => BinOp::Or,
        _ => return None,
    })
}

struct Parser<'s> {
    src: &'s str,
    tokens: Vec<Token>,
    at: usize,
    depth: u32,
    /// Height of each expression in `prog.exprs`.
    heights: Vec<u32>,
    prog: Program,
}

type P<T> = Result<T, SyntaxError>;

impl Parser<'_> {
    fn peek(&self) -> Token {
        self.tokens[self.at]
    }

    fn advance(&mut self) -> Token {
        let t = self.tokens[self.at];
        if t.tok != Tok::End {
            self.at += 1;
        }
        t
    }

    fn text(&self, t: Token) -> &str {
        &self.src[t.start..t.end]
    }

    fn fail<T>(&self, t: Token, message: String) -> P<T> {
        Err(SyntaxError {
            offset: t.pos,
            message,
        })
    }

    /// Adds an expression; refused when its tree would be deeper than
    /// [`MAX_DEPTH`] (a long `a + b + c …` chain is deep without nesting).
    fn push(&mut self, e: Expr) -> P<u32> {
        let d = |k: &u32| self.heights[*k as usize];
        let height = 1 + match &e {
            Expr::Lit(_) | Expr::Name(_) => 0,
            Expr::Unary(_, a) => d(a),
            Expr::Binary(_, a, b) | Expr::Assign(_, a, b) => d(a).max(d(b)),
            Expr::If(a, b, c) => d(a).max(d(b)).max(d(c)),
            Expr::Compare { first, at, len } => self.prog.chain
                [*at as usize..(*at + *len) as usize]
                .iter()
                .map(|(_, k)| d(k))
                .fold(d(first), u32::max),
        };
        if height > MAX_DEPTH {
            let t = self.peek();
            return self.fail(
                t,
                format!("the script's expression is deeper than {MAX_DEPTH} operations"),
            );
        }
        self.heights.push(height);
        self.prog.exprs.push(e);
        Ok(self.prog.exprs.len() as u32 - 1)
    }

    fn all(&mut self) -> P<()> {
        while self.peek().tok != Tok::End {
            let e = self.expr(0)?;
            self.prog.statements.push(e);
            while self.peek().tok == Tok::Semicolon {
                self.advance();
            }
        }
        Ok(())
    }

    fn nested(&mut self, min_bp: i32) -> P<u32> {
        if self.depth >= MAX_NESTING {
            let t = self.peek();
            return self.fail(
                t,
                format!("the script nests deeper than {MAX_NESTING} levels"),
            );
        }
        self.depth += 1;
        let r = self.expr(min_bp);
        self.depth -= 1;
        r
    }

    fn prefix(&mut self) -> P<u32> {
        let t = self.peek();
        let unary = match t.tok {
            Tok::Minus => Some(UnOp::Negate),
            Tok::Tilde => Some(UnOp::Complement),
            Tok::Bang => Some(UnOp::Not),
            _ => None,
        };
        if let Some(op) = unary {
            self.advance();
            let operand = self.nested(PREFIX_BP)?;
            return self.push(Expr::Unary(op, operand));
        }
        match t.tok {
            Tok::LParen => {
                self.advance();
                let e = self.nested(0)?;
                if self.peek().tok != Tok::RParen {
                    let got = self.peek();
                    return self.fail(
                        got,
                        format!(
                            "Parse error at position {}: expected ')' (got '{}')",
                            got.pos,
                            self.text(got)
                        ),
                    );
                }
                self.advance();
                Ok(e)
            }
            Tok::Bool => {
                self.advance();
                let v = if self.text(t) == "true" { 1.0 } else { 0.0 };
                self.push(Expr::Lit(Value::Real(v)))
            }
            Tok::Int => {
                self.advance();
                let text = self.text(t);
                let v = match text.strip_prefix("0x").or_else(|| text.strip_prefix("0X")) {
                    Some(hex) => i64::from_str_radix(hex, 16),
                    None => text.parse(),
                };
                // 4.10 ignores from_chars' range error and reads 0; 4.8.2 refuses
                // the literal. A silent 0 would decide a loop count, so refuse.
                let Ok(v) = v else {
                    return self.fail(t, format!("integer overflow: {text} is beyond int64"));
                };
                self.push(Expr::Lit(Value::Int(v)))
            }
            Tok::Real => {
                self.advance();
                let text = self.text(t);
                let v: f64 = text.parse().unwrap_or(0.0);
                // 4.10's convertFromString<double>: from_chars is out of range when the
                // value overflows, or underflows to zero from a non-zero mantissa.
                let mantissa = text.split(['e', 'E']).next().unwrap_or(text);
                let underflow = v == 0.0 && mantissa.bytes().any(|c| matches!(c, b'1'..=b'9'));
                if v.is_infinite() || underflow {
                    return self.fail(t, format!("Can't convert string [{text}] to double"));
                }
                self.push(Expr::Lit(Value::Real(v)))
            }
            Tok::Str => {
                self.advance();
                let s = self.text(t).to_string();
                self.push(Expr::Lit(Value::Str(s)))
            }
            Tok::Ident => {
                self.advance();
                let name = self.text(t).to_string();
                let k = match self.prog.names.iter().position(|n| *n == name) {
                    Some(k) => k,
                    None => {
                        self.prog.names.push(name);
                        self.prog.names.len() - 1
                    }
                };
                self.push(Expr::Name(k as u32))
            }
            Tok::Error | Tok::Unknown => {
                let what = &self.src[t.pos..t.end.max(t.pos)];
                self.fail(t, format!("Invalid token '{what}' at position {}", t.pos))
            }
            _ => self.fail(
                t,
                format!(
                    "Expected operand at position {} (got '{}')",
                    t.pos,
                    self.text(t)
                ),
            ),
        }
    }

    fn expr(&mut self, min_bp: i32) -> P<u32> {
        let mut left = self.prefix()?;
        loop {
            let t = self.peek();
            let lbp = left_bp(t.tok);
            if lbp < 0 || lbp < min_bp {
                break;
            }
            if let Some(op) = assignment(t.tok) {
                self.advance();
                let right = self.nested(0)?;
                left = self.push(Expr::Assign(op, left, right))?;
                break;
            }
            if t.tok == Tok::Question {
                self.advance();
                let then = self.nested(0)?;
                if self.peek().tok != Tok::Colon {
                    let got = self.peek();
                    return self.fail(
                        got,
                        format!(
                            "Parse error at position {}: expected ':' in ternary expression (got '{}')",
                            got.pos,
                            self.text(got)
                        ),
                    );
                }
                self.advance();
                let otherwise = self.nested(TERNARY_BP)?;
                left = self.push(Expr::If(left, then, otherwise))?;
                break;
            }
            if comparison(t.tok).is_some() {
                let mut pairs = Vec::new();
                while let Some(op) = comparison(self.peek().tok) {
                    self.advance();
                    pairs.push((op, self.nested(COMPARISON_BP + 1)?));
                }
                let at = self.prog.chain.len() as u32;
                let len = pairs.len() as u32;
                self.prog.chain.extend(pairs);
                left = self.push(Expr::Compare {
                    first: left,
                    at,
                    len,
                })?;
                continue;
            }
            let Some(op) = binary(t.tok) else { break };
            self.advance();
            let right = self.nested(lbp + 1)?;
            left = self.push(Expr::Binary(op, left, right))?;
        }
        Ok(left)
    }
}

/// Parses a whole script; an empty one is BT.CPP's "Empty Script" error.
pub(crate) fn parse(src: &str) -> Result<Program, SyntaxError> {
    let mut p = Parser {
        src,
        tokens: tokenize(src),
        at: 0,
        depth: 0,
        heights: Vec::new(),
        prog: Program::default(),
    };
    p.all()?;
    if p.prog.statements.is_empty() {
        return Err(SyntaxError {
            offset: 0,
            message: "Empty Script".into(),
        });
    }
    Ok(p.prog)
}
