//! Text helpers every room uses, in a leaf that imports nothing of the crate:
//! "did you mean" for a name that is close to a known one, and the plugin
//! API's helpers for text from outside (printable, cut to a length, numbers as
//! a person reads them).

pub use moa_plugin_api::diagnostics::{cut, is_unsafe_char, number, printable, terminal};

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
}
