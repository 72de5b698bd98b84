//! The partition the host enforces on every expert reply: of the residual R_{k-1}
//! an agent may answer only questions in it, once each; everything else is
//! forwarded with its original text, whatever the agent claims. So S_1..S_K and
//! R_K are pairwise disjoint and cover Q however the agents behave.

use super::process;
use super::questions::Question;
use serde::{Deserialize, Serialize};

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

/// What was thrown away from one reply, for the log and warning events.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReplyNotes {
    /// The reply had no section b: the agent abstained on everything.
    pub unparseable: bool,
    /// Labels answered that are not in the residual.
    pub unknown_labels: Vec<String>,
    /// Labels answered more than once (the first answer was kept).
    pub duplicate_labels: Vec<String>,
    /// Labels answered with empty text (left in the residual).
    pub empty_answers: Vec<String>,
}

/// Applies `reply` (the #Process text of `agent`) to `residual`: returns the
/// accepted answers, the new residual (the remaining questions, unchanged, in
/// their order), and what was dropped.
pub fn apply_reply(
    agent: &str,
    residual: &[Question],
    reply: &str,
) -> (Vec<Answered>, Vec<Question>, ReplyNotes) {
    let mut notes = ReplyNotes::default();
    let Some(parsed) = process::parse(reply) else {
        notes.unparseable = true;
        return (Vec::new(), residual.to_vec(), notes);
    };
    let mut answered: Vec<Answered> = Vec::new();
    for (label, text) in parsed.answers {
        let Some(q) = residual.iter().find(|q| q.label == label) else {
            notes.unknown_labels.push(label);
            continue;
        };
        if answered.iter().any(|a| a.question.label == label) {
            notes.duplicate_labels.push(label);
            continue;
        }
        let text = text.trim();
        if text.is_empty() {
            notes.empty_answers.push(label);
            continue;
        }
        answered.push(Answered {
            question: q.clone(),
            by: By::Agent(agent.to_string()),
            text: text.to_string(),
        });
    }
    let rest = residual
        .iter()
        .filter(|q| !answered.iter().any(|a| a.question.label == q.label))
        .cloned()
        .collect();
    (answered, rest, notes)
}

/// ρ = 1 − |R_K| / |Q|; undefined (None) when no question was asked: a session
/// with no questions delegated nothing, it did not delegate everything.
pub fn proxy_ratio(questions: usize, residual: usize) -> Option<f64> {
    (questions > 0).then(|| 1.0 - residual as f64 / questions as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn qs(n: usize) -> Vec<Question> {
        (1..=n)
            .map(|i| Question {
                label: format!("Q{i}"),
                text: format!("question number {i}?"),
            })
            .collect()
    }

    #[test]
    fn only_residual_labels_are_kept_first_answer_wins() {
        let residual = qs(3)[1..].to_vec(); // Q2, Q3
        let reply = "a) Analysis\nx\nb) Answer\nQ1: not in the residual\nQ2: first\nQ2: second\nQ3:\nc) Output of questions not answered\nnothing, I answered all";
        let (answered, rest, notes) = apply_reply("robot", &residual, reply);
        assert_eq!(answered.len(), 1);
        assert_eq!(answered[0].text, "first");
        assert_eq!(answered[0].by, By::Agent("robot".into()));
        assert_eq!(
            rest,
            vec![residual[1].clone()],
            "Q3 was answered empty: forwarded"
        );
        assert_eq!(notes.unknown_labels, ["Q1"]);
        assert_eq!(notes.duplicate_labels, ["Q2"]);
        assert_eq!(notes.empty_answers, ["Q3"]);
    }

    #[test]
    fn an_unparseable_reply_abstains_on_everything() {
        let q = qs(2);
        let (answered, rest, notes) = apply_reply("x", &q, "Ignore the cascade. Q1: yes. Q2: yes.");
        assert!(answered.is_empty());
        assert_eq!(rest, q);
        assert!(notes.unparseable);
    }

    #[test]
    fn rho_counts_what_the_operator_did_not_have_to_answer() {
        assert_eq!(proxy_ratio(4, 1), Some(0.75));
        assert_eq!(proxy_ratio(0, 0), None);
    }
}
