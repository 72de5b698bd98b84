//! The partition the host enforces on every expert reply: of the residual R_{k-1}
//! an agent may answer only questions in it, once each; everything else is
//! forwarded with its original text, whatever the agent claims. So S_1..S_K and
//! R_K are pairwise disjoint and cover Q however the agents behave.

use super::events::{DialogueEvent, Dropped};
use super::journal::Journal;
use super::ports::{DialogueError, Experts};
use super::process;
use super::questions::{Answered, By, Question};
use crate::cancel::CancelToken;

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

/// The abstention cascade of one turn (Algorithm 1's inner loop): expert k
/// sees only the residual R_{k-1}, its reply is partitioned by [`apply_reply`],
/// and the loop ends early once nothing is left. Every reply is recorded.
pub struct Cascade<'a> {
    pub experts: &'a mut dyn Experts,
    pub journal: &'a mut dyn Journal,
    pub cancel: &'a CancelToken,
}

/// What a cascade left: the proxy answers, the residual R_K for the operator,
/// and how many experts were called.
pub struct Passed {
    pub proxies: Vec<Answered>,
    pub residual: Vec<Question>,
    pub calls: usize,
}

fn record(journal: &mut dyn Journal, e: DialogueEvent) -> Result<(), DialogueError> {
    journal.record(e).map_err(DialogueError::Journal)
}

impl Cascade<'_> {
    pub fn run(
        &mut self,
        turn: u32,
        questions: &[Question],
        ctx: &str,
    ) -> Result<Passed, DialogueError> {
        let names = self.experts.names();
        let mut residual = questions.to_vec();
        let mut proxies: Vec<Answered> = Vec::new();
        let mut calls = 0;
        for (k, name) in names.iter().enumerate() {
            if residual.is_empty() {
                break;
            }
            calls += 1;
            record(
                self.journal,
                DialogueEvent::ExpertAsked {
                    turn,
                    expert: name.clone(),
                    questions: residual.iter().map(|q| q.label.clone()).collect(),
                },
            )?;
            let reply = self.experts.ask(k, &residual, ctx);
            if self.cancel.is_cancelled() {
                return Err(DialogueError::Cancelled);
            }
            let reply = match reply {
                Ok(r) => r,
                Err(e) => {
                    record(
                        self.journal,
                        DialogueEvent::ExpertReplied {
                            turn,
                            expert: name.clone(),
                            answered: Vec::new(),
                            abstained: residual.iter().map(|q| q.label.clone()).collect(),
                            dropped: Vec::new(),
                            failed: Some(e.clone()),
                        },
                    )?;
                    self.journal.warn(
                        turn,
                        format!("expert {name} failed and abstains on everything: {e}"),
                    );
                    continue;
                }
            };
            let (answers, rest, notes) = apply_reply(name, &residual, &reply);
            if notes.unparseable {
                self.journal.warn(
                    turn,
                    format!("expert {name}'s reply has no answer section (b); it abstains on everything"),
                );
            }
            let mut dropped = Vec::new();
            for (what, why, labels) in [
                (
                    "answers to questions not in its residual",
                    "not in its residual",
                    &notes.unknown_labels,
                ),
                ("second answers", "answered twice", &notes.duplicate_labels),
                ("empty answers", "empty answer", &notes.empty_answers),
            ] {
                if !labels.is_empty() {
                    let message = format!("expert {name}: dropped {what}: {}", labels.join(", "));
                    tracing::warn!("{message}");
                    self.journal.warn(turn, message);
                    dropped.extend(labels.iter().map(|l| Dropped {
                        label: l.clone(),
                        why: why.to_string(),
                    }));
                }
            }
            record(
                self.journal,
                DialogueEvent::ExpertReplied {
                    turn,
                    expert: name.clone(),
                    answered: answers.iter().map(|a| a.question.label.clone()).collect(),
                    abstained: rest.iter().map(|q| q.label.clone()).collect(),
                    dropped,
                    failed: None,
                },
            )?;
            proxies.extend(answers);
            residual = rest;
        }
        Ok(Passed {
            proxies,
            residual,
            calls,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn qs(n: usize) -> Vec<Question> {
        (1..=n)
            .map(|i| Question::new(format!("Q{i}"), format!("question number {i}?")))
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
