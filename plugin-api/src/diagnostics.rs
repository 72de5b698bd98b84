//! One-line errors about a text file, for the console and plugins alike.

use std::borrow::Cow;
use std::ops::Range;

/// Whether `c` may not reach a terminal as it is: a control character (C0, DEL
/// and C1, which start escape sequences), or one that reorders or hides text
/// (bidi embeddings, overrides and isolates, zero-width marks, line separators).
pub fn is_unsafe_char(c: char) -> bool {
    c.is_control()
        || matches!(
            c,
            '\u{061C}'
                | '\u{200B}'..='\u{200F}'
                | '\u{2028}'..='\u{202E}'
                | '\u{2060}'..='\u{2069}'
                | '\u{FEFF}'
        )
}

/// `s` with its control characters escaped (`\n`, `\t`, `\r`, else `\u{1b}`), so
/// that a name from a file or a server can neither break an error's one line
/// nor send the terminal an escape sequence. Bidi and zero-width characters are
/// escaped too, so what is shown is what is there.
pub fn printable(s: &str) -> Cow<'_, str> {
    escape(s)
}

/// As [`printable`], but line breaks and tabs are kept: for text that may span
/// lines (a report, a tree), written to a terminal. The escapes are JSON's
/// (`\u001b`), so JSON text stays the same JSON value through it (serde_json
/// escapes C0 itself; the rest can only stand inside its strings).
pub fn terminal(s: &str) -> Cow<'_, str> {
    if !s
        .chars()
        .any(|c| is_unsafe_char(c) && c != '\n' && c != '\t')
    {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        if is_unsafe_char(c) && c != '\n' && c != '\t' {
            out.push_str(&format!("\\u{:04x}", c as u32));
        } else {
            out.push(c);
        }
    }
    Cow::Owned(out)
}

fn escape(s: &str) -> Cow<'_, str> {
    if !s.chars().any(is_unsafe_char) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if is_unsafe_char(c) => out.extend(c.escape_unicode()),
            c => out.push(c),
        }
    }
    Cow::Owned(out)
}

/// A number as a person wrote it in a config: `1e-300` and `1e20` in
/// scientific form (Rust's `{}` writes them out in full, 300 digits), the rest
/// as usual.
pub fn number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e15).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// `s` cut to at most `max` bytes (at a character boundary), with how long it
/// was: a 15 MB reason is not one line on a terminal.
pub fn cut(s: &str, max: usize) -> Cow<'_, str> {
    if s.len() <= max {
        return Cow::Borrowed(s);
    }
    let mut at = max;
    while !s.is_char_boundary(at) {
        at -= 1;
    }
    Cow::Owned(format!("{}… ({} bytes in all)", &s[..at], s.len()))
}

/// Closest known names to `name` (Damerau–Levenshtein ≤ 1/3 of the length, at least 2),
/// best first, at most three.
pub fn suggestions<'a>(name: &str, known: impl IntoIterator<Item = &'a str>) -> Vec<&'a str> {
    let limit = (name.chars().count() / 3).max(2);
    let lower = name.to_lowercase();
    let mut scored: Vec<(usize, &str)> = known
        .into_iter()
        .filter(|k| *k != name && k.len().abs_diff(name.len()) <= limit)
        .map(|k| (strsim::damerau_levenshtein(&lower, &k.to_lowercase()), k))
        .filter(|(d, _)| *d <= limit)
        .collect();
    scored.sort();
    scored.dedup_by(|a, b| a.1 == b.1);
    // A near miss hides the far ones.
    let best = scored.first().map(|s| s.0).unwrap_or(0);
    scored
        .into_iter()
        .take_while(|(d, _)| *d <= best + 1)
        .take(3)
        .map(|(_, k)| k)
        .collect()
}

/// " (did you mean X?)" or " (did you mean X or Y?)", empty when nothing is close.
pub fn did_you_mean<'a>(name: &str, known: impl IntoIterator<Item = &'a str>) -> String {
    let s = suggestions(name, known);
    match s.as_slice() {
        [] => String::new(),
        [one] => format!(" (did you mean {one}?)"),
        many => format!(" (did you mean {}?)", many.join(" or ")),
    }
}

/// serde's "unknown field `X`, expected one of `a`, `b`, …" (or variant)
/// with a close name put first: "unknown field `X` (did you mean a?)"; the
/// list of every name is kept only when none is close.
pub fn with_did_you_mean(message: &str) -> String {
    for what in ["unknown field `", "unknown variant `"] {
        let Some(at) = message.rfind(what) else {
            continue;
        };
        let rest = &message[at + what.len()..];
        let Some((name, expected)) = rest.split_once('`') else {
            continue;
        };
        // The names serde lists, each between backticks.
        let known: Vec<&str> = expected.split('`').skip(1).step_by(2).collect();
        let hint = did_you_mean(name, known);
        if !hint.is_empty() {
            return format!("{}{what}{name}`{hint}", &message[..at]);
        }
    }
    message.to_string()
}

/// `file:line:col: section.key: message` for an error at byte `span` of `text`
/// (a TOML file's error as toml reports it: its message and span). toml's own
/// rendering quotes the offending line over five lines, and may echo a value
/// that is a secret; this names the place instead.
pub fn error_at(text: &str, file: &str, span: Option<Range<usize>>, message: &str) -> String {
    let message = with_did_you_mean(&message.trim().replace(['\n', '\r'], " "));
    let Some(span) = span else {
        return format!("{file}: {message}");
    };
    let mut at = span.start.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let before = &text[..at];
    let line_no = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = before[line_start..].chars().count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("");
    // The key on that line, when the error points past its `=`, under the last
    // [section] above it.
    let key = line
        .split_once('=')
        .filter(|(k, _)| line_start + k.len() < at)
        .map(|(k, _)| k.trim().trim_matches('"').to_string());
    let section = before[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_string());
    let path = match (section, key) {
        (Some(s), Some(k)) => format!("{s}.{k}: "),
        (None, Some(k)) => format!("{k}: "),
        _ => String::new(),
    };
    let path: String = path.chars().filter(|c| !c.is_control()).collect();
    format!("{file}:{line_no}:{col}: {path}{message}")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A typo in a key is told the key it is close to (as `bt check` does for
    /// node names); with none close, every key serde knows is listed.
    #[test]
    fn an_unknown_key_or_variant_close_to_a_known_one_gets_a_did_you_mean() {
        assert_eq!(
            with_did_you_mean(
                "unknown field `default_polcy`, expected one of `plugin_dirs`, `default_policy`, `default_checker`"
            ),
            "unknown field `default_polcy` (did you mean default_policy?)"
        );
        assert_eq!(
            with_did_you_mean("unknown variant `stpo`, expected `accept` or `stop`"),
            "unknown variant `stpo` (did you mean stop?)"
        );
        let far = "unknown field `zzzzzzzz`, expected `plugin_dirs` or `seed`";
        assert_eq!(with_did_you_mean(far), far);
        assert_eq!(
            with_did_you_mean("invalid type: integer"),
            "invalid type: integer"
        );
        assert_eq!(with_did_you_mean("unknown field `x"), "unknown field `x");
    }

    #[test]
    fn names_line_column_and_key_under_its_section() {
        let text = "[facts]\nid = 3\n";
        assert_eq!(
            error_at(
                text,
                "f.toml",
                Some(13..14),
                "invalid type: integer `3`, expected a string"
            ),
            "f.toml:2:6: facts.id: invalid type: integer `3`, expected a string"
        );
        assert_eq!(
            error_at(text, "f.toml", None, "bad\nthing"),
            "f.toml: bad thing"
        );
    }

    #[test]
    fn control_characters_are_escaped_and_plain_text_borrowed() {
        assert!(matches!(printable("plain – text"), Cow::Borrowed(_)));
        assert_eq!(printable("plan\ner\x1b[2J\t"), "plan\\ner\\u{1b}[2J\\t");
    }

    #[test]
    fn terminal_text_keeps_its_lines_and_loses_every_escape() {
        let hostile = "ok\n\x1b]52;c;aGk=\x07 \u{9b}2J \u{202e}txt.exe\u{2066}";
        let t = terminal(hostile);
        assert_eq!(
            t,
            "ok\n\\u001b]52;c;aGk=\\u0007 \\u009b2J \\u202etxt.exe\\u2066"
        );
        assert!(!t.chars().any(|c| c != '\n' && is_unsafe_char(c)));
        assert!(!printable(hostile).contains('\n'));
        assert!(matches!(terminal("two\nlines\tand – é"), Cow::Borrowed(_)));
    }

    #[test]
    fn json_keeps_its_value_with_c1_and_bidi_escaped() {
        let v = serde_json::json!({"q": "a\u{9b}b\u{202e}c\u{7f}"});
        let text = serde_json::to_string(&v).unwrap();
        let safe = terminal(&text);
        assert!(safe.is_ascii(), "{safe}");
        let back: serde_json::Value = serde_json::from_str(&safe).unwrap();
        assert_eq!(back, v);
    }

    #[test]
    fn numbers_far_from_one_are_shown_as_written() {
        assert_eq!(number(1e-300), "1e-300");
        assert_eq!(number(1e20), "1e20");
        assert_eq!(number(-2.5), "-2.5");
        assert_eq!(number(0.001), "0.001");
        assert_eq!(number(f64::NAN), "NaN");
    }

    #[test]
    fn long_text_is_cut_at_a_character_with_its_length() {
        assert_eq!(cut("short", 10), "short");
        let long = "é".repeat(10);
        assert_eq!(cut(&long, 5), "éé… (20 bytes in all)");
    }

    #[test]
    fn a_span_inside_a_character_is_not_a_panic() {
        let text = "a = \"é\"\n";
        let line = error_at(text, "f.toml", Some(6..7), "x");
        assert_eq!(line, "f.toml:1:6: a: x");
    }
}
