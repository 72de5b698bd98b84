//! Algorithm 1: draft, then per turn ask, let the cascade answer what it can, let
//! the operator confirm the proxy answers and answer the rest, update. Every
//! question and answer is committed to the store before anything uses it, and
//! answers already in the store are reused, so a resumed session asks nothing twice.

use super::cascade::{apply_reply, proxy_ratio, Answered, By};
use super::planner::{Planner, PlannerError};
use super::questions::Question;
use crate::session::{Store, StoreError};
use serde::Serialize;

/// The operator's word on one proxy answer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Decision {
    Accept,
    Edit(String),
    /// The question goes to the operator instead.
    Reject,
}

pub trait Operator {
    /// The operator's answer, or None when none can be had now (headless without one).
    fn answer(&mut self, turn: u32, question: &Question) -> Result<Option<String>, String>;
    /// One decision per proxy answer, in order.
    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String>;
}

/// The experts in cascade order.
pub trait Experts {
    fn names(&self) -> Vec<String>;
    /// Expert `k`'s #Process reply to `residual`.
    fn ask(&mut self, k: usize, residual: &[Question], context: &str) -> Result<String, String>;
}

#[derive(Debug, Clone, Serialize)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
pub enum DialogueEvent {
    Tree {
        turn: u32,
        version: u32,
        repairs: u32,
        #[serde(skip)]
        xml: String,
    },
    Question {
        turn: u32,
        label: String,
        text: String,
    },
    Answer {
        turn: u32,
        label: String,
        by: String,
        text: String,
        status: String,
    },
    Turn {
        turn: u32,
        questions: usize,
        proxy: usize,
        rho: f64,
        expert_calls: usize,
    },
    Warning {
        turn: u32,
        message: String,
    },
}

#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub max_turns: u32,
}

#[derive(Debug)]
pub enum Outcome {
    /// The planner has no more questions.
    Done { tree: String, rho: f64, turns: u32 },
    /// Operator questions nobody could answer now; the session can be resumed.
    NeedOperator { turn: u32, questions: Vec<Question> },
    /// The turn cap was hit with questions still coming; the last tree is kept.
    TurnCap { tree: String, rho: f64, turns: u32 },
}

#[derive(Debug, thiserror::Error)]
pub enum DialogueError {
    #[error(transparent)]
    Planner(#[from] PlannerError),
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("operator: {0}")]
    Operator(String),
}

pub struct Dialogue<'a> {
    pub planner: Planner<'a>,
    pub experts: &'a mut dyn Experts,
    pub operator: &'a mut dyn Operator,
    pub store: &'a Store,
    pub session: &'a str,
    pub instruction: &'a str,
    pub limits: Limits,
}

fn context(instruction: &str, tree: &str, known: &[Answered]) -> String {
    let mut s = format!("Instruction: {instruction}\n\nCurrent tree:\n{tree}\n");
    if !known.is_empty() {
        s += "\nAnswers so far:\n";
        for a in known {
            s += &format!("- {} → {}\n", a.question.text, a.text);
        }
    }
    s
}

impl Dialogue<'_> {
    pub fn run(&mut self, emit: &mut dyn FnMut(DialogueEvent)) -> Result<Outcome, DialogueError> {
        let (mut tree, repairs) = self.planner.generate(self.instruction)?;
        let version = self.store.record_tree(self.session, 0, &tree, true)?;
        emit(DialogueEvent::Tree {
            turn: 0,
            version,
            repairs,
            xml: tree.clone(),
        });
        let mut known: Vec<Answered> = Vec::new();
        let (mut asked, mut by_operator) = (0usize, 0usize);
        let names = self.experts.names();
        for turn in 1..=self.limits.max_turns {
            let (questions, asked_for) = self.planner.analyze(self.instruction, &tree, &known)?;
            if asked_for > questions.len() {
                emit(DialogueEvent::Warning {
                    turn,
                    message: format!(
                        "the planner asked {asked_for} questions; the question cap (planner.max_questions) keeps the first {}",
                        questions.len()
                    ),
                });
            }
            if questions.is_empty() {
                return Ok(Outcome::Done {
                    tree,
                    rho: proxy_ratio(asked, by_operator),
                    turns: turn - 1,
                });
            }
            self.store
                .record_questions(self.session, turn, &questions)?;
            for q in &questions {
                emit(DialogueEvent::Question {
                    turn,
                    label: q.label.clone(),
                    text: q.text.clone(),
                });
            }
            // The cascade: each expert sees only the residual; early exit when empty.
            let ctx = context(self.instruction, &tree, &known);
            let mut residual = questions.clone();
            let mut proxies: Vec<Answered> = Vec::new();
            let mut calls = 0;
            for (k, name) in names.iter().enumerate() {
                if residual.is_empty() {
                    break;
                }
                calls += 1;
                let reply = match self.experts.ask(k, &residual, &ctx) {
                    Ok(r) => r,
                    Err(e) => {
                        emit(DialogueEvent::Warning {
                            turn,
                            message: format!(
                                "expert {name} failed and abstains on everything: {e}"
                            ),
                        });
                        continue;
                    }
                };
                let (answers, rest, notes) = apply_reply(name, &residual, &reply);
                if notes.unparseable {
                    emit(DialogueEvent::Warning {
                        turn,
                        message: format!("expert {name}'s reply has no answer section (b); it abstains on everything"),
                    });
                }
                for (what, labels) in [
                    (
                        "answers to questions not in its residual",
                        &notes.unknown_labels,
                    ),
                    ("second answers", &notes.duplicate_labels),
                    ("empty answers", &notes.empty_answers),
                ] {
                    if !labels.is_empty() {
                        let message =
                            format!("expert {name}: dropped {what}: {}", labels.join(", "));
                        tracing::warn!("{message}");
                        emit(DialogueEvent::Warning { turn, message });
                    }
                }
                for a in &answers {
                    self.store
                        .record_answer(self.session, turn, a, "proposed")?;
                }
                proxies.extend(answers);
                residual = rest;
            }
            // Batch confirmation: decisions already stored are reused.
            let mut decisions: Vec<Option<Decision>> = Vec::with_capacity(proxies.len());
            for p in &proxies {
                decisions.push(self.store.proxy_decision(self.session, turn, p)?.map(
                    |(status, text)| match status.as_str() {
                        "rejected" => Decision::Reject,
                        "edited" => Decision::Edit(text),
                        _ => Decision::Accept,
                    },
                ));
            }
            let open: Vec<Answered> = proxies
                .iter()
                .zip(&decisions)
                .filter(|(_, d)| d.is_none())
                .map(|(p, _)| p.clone())
                .collect();
            if !open.is_empty() {
                let fresh = self
                    .operator
                    .confirm(turn, &open)
                    .map_err(DialogueError::Operator)?;
                if fresh.len() != open.len() {
                    return Err(DialogueError::Operator(format!(
                        "{} decisions for {} proxy answers",
                        fresh.len(),
                        open.len()
                    )));
                }
                let mut fresh = fresh.into_iter();
                for d in decisions.iter_mut().filter(|d| d.is_none()) {
                    *d = fresh.next();
                }
            }
            let mut accepted: Vec<Answered> = Vec::new();
            for (p, d) in proxies.iter().zip(decisions) {
                let (status, text) = match d.unwrap_or(Decision::Accept) {
                    Decision::Accept => ("confirmed", p.text.clone()),
                    Decision::Edit(t) => ("edited", t),
                    Decision::Reject => ("rejected", p.text.clone()),
                };
                let a = Answered {
                    text: text.clone(),
                    ..p.clone()
                };
                self.store.record_answer(self.session, turn, &a, status)?;
                emit(DialogueEvent::Answer {
                    turn,
                    label: p.question.label.clone(),
                    by: p.by.as_str().to_string(),
                    text,
                    status: status.into(),
                });
                if status == "rejected" {
                    residual.push(p.question.clone());
                } else {
                    accepted.push(a);
                }
            }
            residual.sort_by_key(|q| questions.iter().position(|x| x == q));
            // The operator, terminal fallback: stored answers first.
            let mut missing = Vec::new();
            for q in &residual {
                let text = match self.store.operator_answer(self.session, turn, q)? {
                    Some(t) => Some(t),
                    None => self
                        .operator
                        .answer(turn, q)
                        .map_err(DialogueError::Operator)?,
                };
                let Some(text) = text.filter(|t| !t.trim().is_empty()) else {
                    missing.push(q.clone());
                    continue;
                };
                let a = Answered {
                    question: q.clone(),
                    by: By::Operator,
                    text: text.clone(),
                };
                self.store.record_answer(self.session, turn, &a, "given")?;
                emit(DialogueEvent::Answer {
                    turn,
                    label: q.label.clone(),
                    by: "operator".into(),
                    text,
                    status: "given".into(),
                });
                accepted.push(a);
            }
            if !missing.is_empty() {
                return Ok(Outcome::NeedOperator {
                    turn,
                    questions: missing,
                });
            }
            let rho = proxy_ratio(questions.len(), residual.len());
            asked += questions.len();
            by_operator += residual.len();
            self.store.record_turn(
                self.session,
                turn,
                questions.len(),
                questions.len() - residual.len(),
                rho,
            )?;
            emit(DialogueEvent::Turn {
                turn,
                questions: questions.len(),
                proxy: questions.len() - residual.len(),
                rho,
                expert_calls: calls,
            });
            accepted.sort_by_key(|a| questions.iter().position(|x| *x == a.question));
            let (updated, repairs) = self.planner.update(self.instruction, &tree, &accepted)?;
            tree = updated;
            let version = self.store.record_tree(self.session, turn, &tree, true)?;
            emit(DialogueEvent::Tree {
                turn,
                version,
                repairs,
                xml: tree.clone(),
            });
            known.extend(accepted);
        }
        Ok(Outcome::TurnCap {
            tree,
            rho: proxy_ratio(asked, by_operator),
            turns: self.limits.max_turns,
        })
    }
}
