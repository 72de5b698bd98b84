//! Clarification questions, labelled Q1..Qn as the planner's AnalyzeUncertainty
//! step lists them.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Question {
    /// `Q1`, `Q2`, … (unique within a turn).
    pub label: String,
    pub text: String,
}

/// `Q12`, `q12`, `Q 12` → `Q12`; anything else → None.
pub fn normalize_label(s: &str) -> Option<String> {
    let s = s.trim();
    let rest = s.strip_prefix(['Q', 'q'])?.trim_start();
    if rest.is_empty() || rest.len() > 6 || !rest.chars().all(|c| c.is_ascii_digit()) {
        return None;
    }
    let n: u32 = rest.parse().ok()?;
    Some(format!("Q{n}"))
}

/// Splits a line like `Q3: text`, `**Q3.** text`, `- [Q3] text`, `3. text` into
/// its label and text.
pub fn split_labelled(line: &str) -> Option<(String, String)> {
    let t = line
        .trim()
        .trim_start_matches(['-', '*', '•', '>', ' ', '\t'])
        .trim_start();
    let t = t.trim_start_matches(['[', '(', '*']);
    let end = t
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == ' '))
        .unwrap_or(t.len());
    // The label is the leading Q-number (possibly followed by a space before the separator).
    let head = &t[..end];
    let (label, consumed) = {
        let mut best = None;
        for cut in (1..=head.len()).rev() {
            if let Some(l) = normalize_label(&head[..cut]) {
                best = Some((l, cut));
                break;
            }
        }
        best?
    };
    let rest = t[consumed..]
        .trim_start_matches([']', ')', '*', ':', '.', '-', '–', ' ', '\t'])
        .trim();
    Some((label, rest.to_string()))
}

/// The questions in a planner reply: one per labelled line, in order, first of
/// each label kept. `NONE` (or nothing labelled) means no questions.
pub fn parse_questions(reply: &str) -> Vec<Question> {
    let mut out: Vec<Question> = Vec::new();
    for line in reply.lines() {
        if let Some((label, text)) = split_labelled(line) {
            if !text.is_empty() && !out.iter().any(|q| q.label == label) {
                out.push(Question { label, text });
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labelled_lines_in_the_usual_shapes() {
        let reply = "Here are my questions:\nQ1: How many strawberries?\n- **Q2.** Which blender?\n[Q3] Lid or not?\nQ1: duplicate\nq 4 - Speed?\nnot a question";
        let qs = parse_questions(reply);
        let labels: Vec<&str> = qs.iter().map(|q| q.label.as_str()).collect();
        assert_eq!(labels, ["Q1", "Q2", "Q3", "Q4"]);
        assert_eq!(qs[0].text, "How many strawberries?");
        assert_eq!(qs[1].text, "Which blender?");
        assert_eq!(qs[3].text, "Speed?");
        assert!(parse_questions("NONE").is_empty());
    }

    #[test]
    fn labels_normalize() {
        assert_eq!(normalize_label("q07").as_deref(), Some("Q7"));
        assert_eq!(normalize_label("Quick"), None);
        assert_eq!(normalize_label("Q"), None);
    }
}
