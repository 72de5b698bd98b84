//! What an answer names: one of a question's choices (as a whole word, `_` read
//! as a space), or numbers (digits or number words). Shared by the questions'
//! checks and the steps planner's reading of answers.

/// Counts as words, by value (index 0 is "no").
pub const NUMBER_WORDS: [&str; 13] = [
    "no", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
    "twelve",
];

/// A number as written: digits, or a number word (as a model writes a count
/// under `steps::value_grammar`).
pub fn count_value(s: &str) -> Option<u32> {
    let t = s.trim().to_ascii_lowercase();
    match t.as_str() {
        "none" | "zero" => Some(0),
        _ => match t.parse::<u32>() {
            Ok(n) => Some(n),
            Err(_) => NUMBER_WORDS.iter().position(|w| *w == t).map(|n| n as u32),
        },
    }
}

/// The numbers an answer names (digits or number words), in order.
pub fn numbers_named(answer: &str) -> Vec<u32> {
    answer
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| !w.is_empty())
        .filter_map(count_value)
        .collect()
}

/// Whether `answer` names the word `choice`, either written with a space for
/// its `_` ("Lime juice") or as it is (`lime_juice`, picked from the choices).
pub fn names(answer: &str, choice: &str) -> bool {
    mentioned(&answer.replace('_', " "), choice).is_some()
}

/// The numbers up to `max` an answer's text names, as written, each once.
pub fn numbers_in(answer: &str, max: u32) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for w in answer.split(|c: char| !c.is_ascii_alphanumeric()) {
        let known = count_value(w).is_some_and(|n| n <= max);
        if !w.is_empty() && known && !out.iter().any(|o| o == w) {
            out.push(w.to_string());
        }
    }
    out
}

/// Where `answer` names the word `choice` (its `_` read as a space), as a whole
/// word, ignoring case.
pub fn mentioned(answer: &str, choice: &str) -> Option<usize> {
    let text = answer.to_ascii_lowercase();
    let phrase = choice.to_ascii_lowercase().replace('_', " ");
    let bytes = text.as_bytes();
    let boundary = |i: usize| i >= bytes.len() || !bytes[i].is_ascii_alphanumeric();
    let mut from = 0;
    while let Some(k) = text[from..].find(&phrase) {
        let at = from + k;
        let end = at + phrase.len();
        if (at == 0 || boundary(at - 1)) && boundary(end) {
            return Some(at);
        }
        from = at + 1;
    }
    None
}

/// The choice a value written as `surface` stands for ("Lime juice" → lime_juice).
pub fn choice_of<'c>(choices: &'c [String], surface: &str) -> Option<&'c str> {
    let norm = |x: &str| x.trim().to_ascii_lowercase().replace('_', " ");
    choices
        .iter()
        .find(|c| norm(c) == norm(surface))
        .map(String::as_str)
}
