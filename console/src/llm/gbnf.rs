//! The planner's Lark grammars as GBNF, the grammar language llama.cpp's server
//! takes in a request's `grammar` field (`constraint = "grammar"`).
//!
//! The subset the planner writes (`dialogue/lark.rs`): one rule a line (`|`
//! continuation lines too), string literals, `/regex/` terminals of character
//! classes, literal characters and groups, `( )`, `[ ]`, `?`, `*`, `+`,
//! `{m,n}`. Anything else (`%import`, regex flags or anchors) is refused with
//! the line, never sent half-translated. The translation reads each token once,
//! with no recursion: its cost is the grammar's length.

use std::fmt::Write as _;

/// `lark` as GBNF: `start` becomes `root`, `_` in names `-`; or why not.
pub fn from_lark(lark: &str) -> Result<String, String> {
    let mut out = String::with_capacity(lark.len() * 2);
    for (n, rule) in rules(lark) {
        let at = |e: String| format!("grammar line {n}: {e}");
        let (name, body) = rule
            .split_once(':')
            .filter(|(name, _)| is_name(name.trim()))
            .ok_or_else(|| at(format!("not a rule `name: …`: {}", clip(&rule))))?;
        let _ = write!(out, "{} ::=", rule_name(name.trim()));
        expansion(body, &mut out).map_err(at)?;
        out.push('\n');
    }
    if out.is_empty() {
        return Err("the grammar has no rules".into());
    }
    Ok(out)
}

/// The rules with their first line's number: comments and blank lines
/// dropped, a line starting with `|` joined to the rule above.
fn rules(lark: &str) -> Vec<(usize, String)> {
    let mut rules: Vec<(usize, String)> = Vec::new();
    for (i, line) in lark.lines().enumerate() {
        let t = line.trim();
        if t.is_empty() || t.starts_with("//") {
            continue;
        }
        match rules.last_mut() {
            Some((_, r)) if t.starts_with('|') => {
                r.push(' ');
                r.push_str(t);
            }
            _ => rules.push((i + 1, t.to_string())),
        }
    }
    rules
}

fn is_name(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// GBNF names are letters, digits and `-`; its start rule is `root`.
fn rule_name(lark: &str) -> String {
    match lark {
        "start" => "root".into(),
        "root" => "root-rule".into(),
        n => n.replace('_', "-"),
    }
}

fn clip(s: &str) -> String {
    super::excerpt(s, 60)
}

/// One rule's right-hand side, token by token.
fn expansion(body: &str, out: &mut String) -> Result<(), String> {
    let mut chars = body.chars().peekable();
    let mut depth = 0usize;
    // What closes each open bracket: `)` for `(`, `)?` for Lark's `[`.
    let mut closers: Vec<&str> = Vec::new();
    while let Some(c) = chars.next() {
        match c {
            c if c.is_whitespace() => {}
            '"' => {
                let mut lit = String::from('"');
                let mut escaped = false;
                loop {
                    let c = chars.next().ok_or("a string literal is not closed")?;
                    lit.push(c);
                    if escaped {
                        escaped = false;
                    } else if c == '\\' {
                        escaped = true;
                    } else if c == '"' {
                        break;
                    }
                }
                if chars.peek() == Some(&'i') {
                    return Err("case-insensitive literals (\"…\"i) have no GBNF form".into());
                }
                let text: String = serde_json::from_str(&lit)
                    .map_err(|e| format!("the literal {} does not read: {e}", clip(&lit)))?;
                let _ = write!(out, " {}", literal(&text));
            }
            '/' => {
                let mut re = String::new();
                loop {
                    let c = chars.next().ok_or("a /regex/ is not closed")?;
                    match c {
                        '\\' => {
                            re.push(c);
                            re.push(chars.next().ok_or("a /regex/ is not closed")?);
                        }
                        '/' => break,
                        c => re.push(c),
                    }
                }
                if chars.peek().is_some_and(|c| c.is_ascii_alphabetic()) {
                    return Err(format!("/{}/ has flags, which GBNF has not", clip(&re)));
                }
                let _ = write!(out, " ({})", regex(&re)?);
            }
            '(' | '[' => {
                depth += 1;
                closers.push(if c == '(' { ")" } else { ")?" });
                out.push_str(" (");
            }
            ')' | ']' => {
                let closer = closers.pop().ok_or("a bracket closes that never opened")?;
                if (c == ')') != (closer == ")") {
                    return Err("brackets do not match".into());
                }
                depth -= 1;
                out.push_str(closer);
            }
            '|' => out.push_str(" |"),
            '?' | '*' | '+' => out.push(c),
            c if c.is_ascii_alphabetic() || c == '_' => {
                let mut name = String::from(c);
                while let Some(&c) = chars.peek() {
                    if !(c.is_ascii_alphanumeric() || c == '_') {
                        break;
                    }
                    name.push(c);
                    chars.next();
                }
                let _ = write!(out, " {}", rule_name(&name));
            }
            c => return Err(format!("`{c}` has no GBNF form here")),
        }
    }
    if depth > 0 {
        return Err("a bracket is not closed".into());
    }
    Ok(())
}

/// `text` as a GBNF string literal: quotes, backslashes and control
/// characters escaped, the rest as it is (GBNF reads UTF-8).
fn literal(text: &str) -> String {
    let mut s = String::with_capacity(text.len() + 2);
    s.push('"');
    for c in text.chars() {
        match c {
            '"' => s.push_str("\\\""),
            '\\' => s.push_str("\\\\"),
            '\n' => s.push_str("\\n"),
            '\r' => s.push_str("\\r"),
            '\t' => s.push_str("\\t"),
            c if c.is_control() => {
                let _ = write!(s, "\\u{:04X}", c as u32);
            }
            c => s.push(c),
        }
    }
    s.push('"');
    s
}

/// A class shorthand's members, as they stand inside `[…]`.
fn shorthand(c: char) -> Option<&'static str> {
    match c {
        'd' => Some("0-9"),
        'w' => Some("a-zA-Z0-9_"),
        's' => Some(" \\t\\n\\r"),
        _ => None,
    }
}

/// A Lark regex as a GBNF sequence: classes, literal characters, groups,
/// alternatives and quantifiers; anchors, back-references and look-arounds
/// are refused.
fn regex(re: &str) -> Result<String, String> {
    let refuse = |what: &str| Err(format!("/{}/: {what} has no GBNF form", clip(re)));
    let mut out = String::new();
    let mut chars = re.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '[' => {
                out.push_str(" [");
                let mut first = true;
                loop {
                    let c = chars.next().ok_or("a [class] is not closed")?;
                    match c {
                        ']' if !first => break,
                        // First in a class it is a member, which GBNF escapes.
                        ']' => out.push_str("\\]"),
                        '\\' => {
                            let e = chars.next().ok_or("a [class] is not closed")?;
                            match shorthand(e) {
                                Some(members) => out.push_str(members),
                                None if "nrt\\]^-[".contains(e) => {
                                    out.push('\\');
                                    out.push(e);
                                }
                                None if e.is_ascii_punctuation() || e == ' ' => out.push(e),
                                None => return refuse(&format!("\\{e}")),
                            }
                        }
                        c => out.push(c),
                    }
                    first = c == '^' && first;
                }
                out.push(']');
            }
            '\\' => {
                let e = chars.next().ok_or("a /regex/ ends in a backslash")?;
                match (shorthand(e), e) {
                    (Some(members), _) => {
                        let _ = write!(out, " [{members}]");
                    }
                    (None, 'n') => out.push_str(" \"\\n\""),
                    (None, 't') => out.push_str(" \"\\t\""),
                    (None, 'r') => out.push_str(" \"\\r\""),
                    (None, e) if e.is_ascii_punctuation() || e == ' ' => {
                        let _ = write!(out, " {}", literal(&e.to_string()));
                    }
                    (None, e) => return refuse(&format!("\\{e}")),
                }
            }
            '(' => {
                if chars.peek() == Some(&'?') {
                    chars.next();
                    if chars.next() != Some(':') {
                        return refuse("a (?…) group other than (?:…)");
                    }
                }
                out.push_str(" (");
            }
            ')' => out.push(')'),
            '|' => out.push_str(" |"),
            '?' | '*' | '+' => out.push(c),
            '{' => {
                let mut q = String::from('{');
                loop {
                    let c = chars.next().ok_or("a {m,n} is not closed")?;
                    if !(c.is_ascii_digit() || c == ',' || c == '}') {
                        return refuse(&format!("`{c}` in a {{m,n}}"));
                    }
                    q.push(c);
                    if c == '}' {
                        break;
                    }
                }
                out.push_str(&q);
            }
            '.' => out.push_str(" [^\\n]"),
            '^' | '$' => return refuse("an anchor"),
            c => {
                let _ = write!(out, " {}", literal(&c.to_string()));
            }
        }
    }
    Ok(out.trim_start().to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planners_forms_translate() {
        assert_eq!(
            from_lark("start: \"yes\" | \"no\"\n").unwrap(),
            "root ::= \"yes\" | \"no\"\n"
        );
        let g = from_lark(
            "start: l1\nl1: \"1. \" step \"\\n\" l2?\nstep: a0 | wait\na0: \"Put\" (\" x\" COUNT)?\n\
             wait: \"Wait \" SECONDS\nCOUNT: /[1-9][0-9]?/\nSECONDS: /[1-9][0-9]{0,2}/\n",
        )
        .unwrap();
        assert_eq!(
            g,
            "root ::= l1\nl1 ::= \"1. \" step \"\\n\" l2?\nstep ::= a0 | wait\n\
             a0 ::= \"Put\" ( \" x\" COUNT)?\nwait ::= \"Wait \" SECONDS\n\
             COUNT ::= ([1-9] [0-9]?)\nSECONDS ::= ([1-9] [0-9]{0,2})\n"
        );
    }

    #[test]
    fn literals_keep_their_text_and_names_their_rules() {
        // A quote, a backslash, a newline, a control character, non-ASCII.
        let g = from_lark("start: \"a\\\"b\\\\c\\n\\u0001é\" _tail\n_tail: [\"x\"]\n").unwrap();
        assert_eq!(
            g,
            "root ::= \"a\\\"b\\\\c\\n\\u0001é\" -tail\n-tail ::= ( \"x\")?\n"
        );
        // A rule named root does not become the start rule.
        assert_eq!(
            from_lark("start: root\nroot: \"r\"\n").unwrap(),
            "root ::= root-rule\nroot-rule ::= \"r\"\n"
        );
        let g = from_lark("start: \"a\"\n    | \"b\"\n// a comment\n").unwrap();
        assert_eq!(g, "root ::= \"a\" | \"b\"\n");
    }

    #[test]
    fn regexes_become_classes_literals_and_groups() {
        assert_eq!(
            regex("[A-Za-z][A-Za-z ,']{4,80}").unwrap(),
            "[A-Za-z] [A-Za-z ,']{4,80}"
        );
        assert_eq!(
            regex("\\d+\\.(?:5|0)").unwrap(),
            "[0-9]+ \".\" ( \"5\" | \"0\")"
        );
        assert_eq!(regex("[^\\]x]a.").unwrap(), "[^\\]x] \"a\" [^\\n]");
    }

    #[test]
    fn what_gbnf_cannot_say_is_refused_with_its_line() {
        for (lark, why) in [
            ("start: \"a\"\n%import common.WS\n", "line 2: not a rule"),
            ("start: /a/i\n", "has flags"),
            ("start: /^a/\n", "an anchor"),
            ("start: /(?=a)/\n", "(?…) group"),
            ("start: (\"a\"\n", "not closed"),
            ("start: \"a\")\n", "never opened"),
            ("start: (\"a\"]\n", "do not match"),
            ("start: \"a\n", "not closed"),
            ("start: \"a\"i\n", "case-insensitive"),
            ("start: /\\bx/\n", "\\b"),
            ("start: \"a\" ~ 3\n", "`~`"),
            ("", "no rules"),
        ] {
            let e = from_lark(lark).unwrap_err();
            assert!(e.contains(why), "{lark:?}: {e}");
        }
    }
}
