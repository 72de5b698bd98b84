//! One-line errors about a text file, for the console and plugins alike.

use std::borrow::Cow;
use std::ops::Range;

/// `s` with its control characters escaped (`\n`, `\t`, `\r`, else `\u{1b}`), so
/// that a name from a file or a server can neither break an error's one line
/// nor send the terminal an escape sequence.
pub fn printable(s: &str) -> Cow<'_, str> {
    if !s.chars().any(char::is_control) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() => out.extend(c.escape_unicode()),
            c => out.push(c),
        }
    }
    Cow::Owned(out)
}

/// `file:line:col: section.key: message` for an error at byte `span` of `text`
/// (a TOML file's error as toml reports it: its message and span). toml's own
/// rendering quotes the offending line over five lines, and may echo a value
/// that is a secret; this names the place instead.
pub fn error_at(text: &str, file: &str, span: Option<Range<usize>>, message: &str) -> String {
    let message = message.trim().replace(['\n', '\r'], " ");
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
    fn a_span_inside_a_character_is_not_a_panic() {
        let text = "a = \"é\"\n";
        let line = error_at(text, "f.toml", Some(6..7), "x");
        assert_eq!(line, "f.toml:1:6: a: x");
    }
}
