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
