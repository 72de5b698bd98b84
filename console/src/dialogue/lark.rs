//! The Lark grammars the planner hands the embedded model (llguidance's
//! dialect): the one way a text becomes a literal of them.

use std::fmt::Write as _;

/// `s` as a Lark string literal, matching exactly `s`. llguidance reads a
/// literal as a JSON string, so a quote, a backslash and every control
/// character (a newline included, which may not stand in it raw) are escaped.
pub fn lark_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if c.is_control() && (c as u32) < 0x80 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Feeds `text` byte by byte (a one-byte-per-token vocabulary) through
/// `grammar`: whether the grammar admits it whole.
#[cfg(test)]
pub(crate) fn accepts(grammar: &str, text: &str) -> bool {
    let env = toktrie::ApproximateTokEnv::single_byte_env();
    let factory = llguidance::ParserFactory::new_simple(&env).unwrap();
    let parser = factory.create_parser(llguidance::api::TopLevelGrammar::from_lark(grammar.into()));
    let mut m = llguidance::Matcher::new(parser);
    assert!(m.get_error().is_none(), "{:?}\n{grammar}", m.get_error());
    for b in text.bytes() {
        if m.consume_token(b as u32).is_err() {
            return false;
        }
    }
    m.is_accepting().unwrap_or(false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_literal_with_a_newline_a_quote_and_a_backslash_matches_itself_only() {
        let s = "say \"hi\"\nC:\\path\tdone\u{7f}é";
        let g = format!("start: {}\n", lark_str(s));
        assert!(accepts(&g, s), "{g}");
        assert!(!accepts(&g, "say \"hi\"\\nC:\\path\tdone\u{7f}é"), "{g}");
        assert!(!accepts(&g, "say \\\"hi\\\"\nC:\\path\tdone\u{7f}é"), "{g}");
        assert!(!accepts(&g, "say \"hi\"\nC:\\path\tdone"), "{g}");
    }

    #[test]
    fn a_plain_word_is_quoted_as_it_is() {
        assert_eq!(lark_str("PickUp_2"), "\"PickUp_2\"");
        assert_eq!(lark_str(" count="), "\" count=\"");
    }
}
