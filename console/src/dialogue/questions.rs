//! Clarification questions, labelled Q1..Qn as the planner's AnalyzeUncertainty
//! step lists them, and their answers (who gave them, what they may be).

use super::answers;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Question {
    /// `Q1`, `Q2`, … (unique within a turn).
    pub label: String,
    pub text: String,
    /// What an answer may be, where the vocabulary says (steps mode).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed: Option<Allowed>,
}

impl Question {
    pub fn new(label: impl Into<String>, text: impl Into<String>) -> Question {
        Question {
            label: label.into(),
            text: text.into(),
            allowed: None,
        }
    }
}

/// Who answered a question.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum By {
    Agent(String),
    Operator,
}

impl By {
    pub fn as_str(&self) -> &str {
        match self {
            By::Agent(a) => a,
            By::Operator => "operator",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Answered {
    pub question: Question,
    pub by: By,
    pub text: String,
}

/// The answers a question admits: one of the vocabulary's words, or a whole
/// number in a range (a count, a wait in seconds, a port's number).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Allowed {
    Choice {
        choices: Vec<String>,
    },
    Count {
        max: u32,
    },
    Seconds {
        max: u32,
    },
    Number {
        min: u32,
        max: u32,
    },
    /// Whether the plan keeps a step of action `action` (an inclusion
    /// question, `include.<action>`): yes or no, with the planner's guess,
    /// which the operator's batch shows preselected.
    Include {
        action: String,
        guess: bool,
    },
}

/// The two answers an inclusion question takes.
static YES_NO: std::sync::LazyLock<[String; 2]> =
    std::sync::LazyLock::new(|| ["yes".to_string(), "no".to_string()]);

/// What an answer to an inclusion question says: its first word, "yes" (or
/// "include", "keep") or "no" ("exclude", "leave"); None for anything else.
pub fn included(answer: &str) -> Option<bool> {
    let first = answer
        .split(|c: char| !c.is_alphanumeric())
        .find(|w| !w.is_empty())?
        .to_ascii_lowercase();
    match first.as_str() {
        "yes" | "include" | "keep" | "needed" | "y" => Some(true),
        "no" | "exclude" | "leave" | "not" | "n" => Some(false),
        _ => None,
    }
}

impl Allowed {
    /// What the operator is shown under the question.
    pub fn hint(&self) -> String {
        match self {
            Allowed::Choice { choices } => format!("one of: {}", choices.join(", ")),
            Allowed::Count { max } => format!("a count from 0 to {max}"),
            Allowed::Seconds { max } => format!("seconds, from 1 to {max}"),
            Allowed::Number { min, max } => format!("a number from {min} to {max}"),
            Allowed::Include { guess, .. } => format!(
                "yes or no (the planner's guess: {})",
                if *guess { "yes" } else { "no" }
            ),
        }
    }

    /// The words a console offers to pick from.
    pub fn choices(&self) -> &[String] {
        match self {
            Allowed::Choice { choices } => choices,
            Allowed::Include { .. } => YES_NO.as_slice(),
            _ => &[],
        }
    }

    /// Whether `answer` gives a value this admits: it names one of the choices
    /// (as a word, `_` read as a space), or a number in range (digits or a
    /// number word). The refusal is one line.
    pub fn check(&self, answer: &str) -> Result<(), String> {
        let (min, max, what) = match self {
            Allowed::Choice { choices } => {
                return if choices.iter().any(|c| answers::names(answer, c)) {
                    Ok(())
                } else {
                    Err(format!("the answer names none of {}", choices.join(", ")))
                };
            }
            Allowed::Include { .. } => {
                return match included(answer) {
                    Some(_) => Ok(()),
                    None => Err("the answer is neither yes nor no".into()),
                };
            }
            Allowed::Count { max } => (0, *max, "a count"),
            Allowed::Seconds { max } => (1, *max, "a number of seconds"),
            Allowed::Number { min, max } => (*min, *max, "a number"),
        };
        let numbers = answers::numbers_named(answer);
        if numbers.is_empty() {
            return Err(format!(
                "the answer names no number; give {what} from {min} to {max}"
            ));
        }
        match numbers.iter().find(|n| !(min..=max).contains(*n)) {
            Some(n) => Err(format!("{n} is outside {min} to {max}")),
            None => Ok(()),
        }
    }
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
                out.push(Question::new(label, text));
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
    fn an_inclusion_answer_is_its_first_word() {
        let a = Allowed::Include {
            action: "AddLemonSlice".into(),
            guess: false,
        };
        assert_eq!(included("Yes: the recipe uses the lid."), Some(true));
        assert_eq!(included("No lemon, thanks."), Some(false));
        assert_eq!(included("Two sugar cubes."), None);
        assert!(a.check("no").is_ok());
        assert!(a.check("two").is_err());
        assert_eq!(a.choices(), ["yes", "no"]);
        assert!(a.hint().contains("guess: no"), "{}", a.hint());
    }

    #[test]
    fn labels_normalize() {
        assert_eq!(normalize_label("q07").as_deref(), Some("Q7"));
        assert_eq!(normalize_label("Quick"), None);
        assert_eq!(normalize_label("Q"), None);
    }
}
