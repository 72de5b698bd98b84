//! Tokens of BT.CPP 4.10's script language (`src/script_tokenizer.cpp`): numbers
//! (decimal, hex, reals with exponent), single-quoted strings, identifiers (an
//! `@` may start one: the root blackboard), and the one- and two-character operators.

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Tok {
    Int,
    Real,
    Str,
    Bool,
    Ident,
    /// A malformed number or an unterminated string.
    Error,
    DotDot,
    AmpAmp,
    PipePipe,
    EqEq,
    BangEq,
    LessEq,
    GreaterEq,
    ColonEq,
    PlusEq,
    MinusEq,
    StarEq,
    SlashEq,
    Plus,
    Minus,
    Star,
    Slash,
    Amp,
    Pipe,
    Caret,
    Tilde,
    Bang,
    Less,
    Greater,
    Eq,
    Question,
    Colon,
    LParen,
    RParen,
    Semicolon,
    /// Any other character (BT.CPP's `Error` from `matchSingleCharOp`).
    Unknown,
    End,
}

/// A token: its kind and the byte range of its text in the source (a string's
/// range excludes the quotes).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Token {
    pub tok: Tok,
    pub start: usize,
    pub end: usize,
    /// Where the token begins, quotes included.
    pub pos: usize,
}

fn ident_start(c: u8) -> bool {
    c.is_ascii_alphabetic() || c == b'_' || c == b'@'
}

fn ident_char(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

pub(crate) fn tokenize(src: &str) -> Vec<Token> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        let c = b[i];
        if matches!(c, b' ' | b'\t' | b'\n' | b'\r') {
            i += 1;
            continue;
        }
        let start = i;
        let push = |out: &mut Vec<Token>, tok, s, e| {
            out.push(Token {
                tok,
                start: s,
                end: e,
                pos: start,
            })
        };
        if c == b'\'' {
            i += 1;
            while i < b.len() && b[i] != b'\'' {
                i += 1;
            }
            if i < b.len() {
                push(&mut out, Tok::Str, start + 1, i);
                i += 1;
            } else {
                push(&mut out, Tok::Error, start, i);
            }
            continue;
        }
        if c.is_ascii_digit() {
            let tok = if c == b'0' && matches!(b.get(i + 1), Some(b'x' | b'X')) {
                hex(b, &mut i)
            } else {
                decimal(b, &mut i)
            };
            push(&mut out, tok, start, i);
            continue;
        }
        if ident_start(c) {
            i += 1;
            while i < b.len() && ident_char(b[i]) {
                i += 1;
            }
            let text = &src[start..i];
            let tok = if text == "true" || text == "false" {
                Tok::Bool
            } else {
                Tok::Ident
            };
            push(&mut out, tok, start, i);
            continue;
        }
        if let Some(tok) = b.get(i + 1).and_then(|&n| two_char(c, n)) {
            i += 2;
            push(&mut out, tok, start, i);
            continue;
        }
        // A multi-byte character is one unknown token, not a split UTF-8 sequence.
        let width = src[i..].chars().next().map_or(1, char::len_utf8);
        i += width;
        push(&mut out, one_char(c), start, i);
    }
    out.push(Token {
        tok: Tok::End,
        start: b.len(),
        end: b.len(),
        pos: b.len(),
    });
    out
}

fn skip_garbage(b: &[u8], i: &mut usize) {
    while *i < b.len() && (ident_char(b[*i]) || b[*i] == b'.') {
        *i += 1;
    }
}

fn hex(b: &[u8], i: &mut usize) -> Tok {
    *i += 2;
    let mut bad = false;
    if *i >= b.len() || !b[*i].is_ascii_hexdigit() {
        bad = true;
    } else {
        while *i < b.len() && b[*i].is_ascii_hexdigit() {
            *i += 1;
        }
    }
    if *i < b.len() && (b[*i] == b'.' || ident_char(b[*i])) {
        bad = true;
        skip_garbage(b, i);
    }
    if bad {
        Tok::Error
    } else {
        Tok::Int
    }
}

fn decimal(b: &[u8], i: &mut usize) -> Tok {
    let digits = |i: &mut usize| {
        while *i < b.len() && b[*i].is_ascii_digit() {
            *i += 1;
        }
    };
    digits(i);
    let mut real = false;
    if *i < b.len() && b[*i] == b'.' {
        match b.get(*i + 1) {
            // `65..x` is the integer 65, then `..`
            Some(b'.') => {}
            Some(d) if d.is_ascii_digit() => {
                real = true;
                *i += 1;
                digits(i);
            }
            _ => {
                *i += 1;
                skip_garbage(b, i);
                return Tok::Error;
            }
        }
    }
    if *i < b.len() && (b[*i] == b'e' || b[*i] == b'E') {
        real = true;
        *i += 1;
        if *i < b.len() && (b[*i] == b'+' || b[*i] == b'-') {
            *i += 1;
        }
        if *i >= b.len() || !b[*i].is_ascii_digit() {
            return Tok::Error;
        }
        digits(i);
    }
    if *i < b.len() && ident_start(b[*i]) {
        while *i < b.len() && ident_char(b[*i]) {
            *i += 1;
        }
        return Tok::Error;
    }
    if real {
        Tok::Real
    } else {
        Tok::Int
    }
}

fn two_char(c: u8, n: u8) -> Option<Tok> {
    Some(match (c, n) {
        (b'.', b'.') => Tok::DotDot,
        (b'&', b'&') => Tok::AmpAmp,
        (b'|', b'|') => Tok::PipePipe,
        (b'=', b'=') => Tok::EqEq,
        (b'!', b'=') => Tok::BangEq,
        (b'<', b'=') => Tok::LessEq,
        (b'>', b'=') => Tok::GreaterEq,
        (b':', b'=') => Tok::ColonEq,
        (b'+', b'=') => Tok::PlusEq,
        (b'-', b'=') => Tok::MinusEq,
        (b'*', b'=') => Tok::StarEq,
        (b'/', b'=') => Tok::SlashEq,
        _ => return None,
    })
}

fn one_char(c: u8) -> Tok {
    match c {
        b'+' => Tok::Plus,
        b'-' => Tok::Minus,
        b'*' => Tok::Star,
        b'/' => Tok::Slash,
        b'&' => Tok::Amp,
        b'|' => Tok::Pipe,
        b'^' => Tok::Caret,
        b'~' => Tok::Tilde,
        b'!' => Tok::Bang,
        b'<' => Tok::Less,
        b'>' => Tok::Greater,
        b'=' => Tok::Eq,
        b'?' => Tok::Question,
        b':' => Tok::Colon,
        b'(' => Tok::LParen,
        b')' => Tok::RParen,
        b';' => Tok::Semicolon,
        _ => Tok::Unknown,
    }
}
