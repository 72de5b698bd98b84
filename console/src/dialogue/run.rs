//! Algorithm 1: draft, then per turn ask, let the cascade answer what it can, let
//! the operator confirm the proxy answers and answer the rest, update. Every
//! question and answer is recorded in the journal before anything uses it, and
//! answers already recorded are reused, so a resumed session asks nothing twice.

use super::cascade::{proxy_ratio, Cascade};
use super::events::{AnswerStatus, Asked, DialogueEvent, ProxyAnswer};
use super::journal::Journal;
use super::planner::{Planner, PlannerError};
pub use super::ports::{Decision, DialogueError, Experts, Operator};
use super::questions::{Allowed, Answered, By, Question};
use crate::cancel::CancelToken;

/// The question an operator's request for another round answers.
pub const REVISE: &str = "What should change in the tree?";
/// Its label (planner questions are Q1..Qn).
pub const REVISE_LABEL: &str = "R1";
/// Rounds the operator may ask for with a note in one session.
pub const MAX_REVISIONS: u32 = 20;

#[derive(Debug, Clone, Copy)]
pub struct Limits {
    pub max_turns: u32,
}

#[derive(Debug)]
pub enum Outcome {
    /// The planner has no more questions.
    Done {
        tree: String,
        rho: Option<f64>,
        turns: u32,
    },
    /// Operator questions nobody could answer now; the session can be resumed.
    NeedOperator { turn: u32, questions: Vec<Question> },
    /// The turn cap was hit with questions still coming; the last tree is kept.
    TurnCap {
        tree: String,
        rho: Option<f64>,
        turns: u32,
    },
}

pub struct Dialogue<'a> {
    pub planner: Planner<'a>,
    pub experts: &'a mut dyn Experts,
    pub operator: &'a mut dyn Operator,
    pub journal: &'a mut dyn Journal,
    pub instruction: &'a str,
    pub limits: Limits,
    pub cancel: CancelToken,
    /// Where the dialogue begins: a draft of the planner's (planning), or a
    /// tree given with its repairs (a recovery round's proposal); and the
    /// number of its first turn (a recovery round's turns are numbered apart
    /// from the planning's, so the journal tells them apart).
    pub start: Start,
}

#[derive(Debug, Clone, Default)]
pub enum Start {
    #[default]
    Draft,
    Given {
        tree: String,
        repairs: u32,
        first_turn: u32,
    },
}

/// Questions asked and answered by the operator over the session, for ρ.
#[derive(Default)]
struct Tally {
    asked: usize,
    by_operator: usize,
}

impl Tally {
    fn rho(&self) -> Option<f64> {
        proxy_ratio(self.asked, self.by_operator)
    }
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
    fn record(&mut self, e: DialogueEvent) -> Result<(), DialogueError> {
        self.journal.record(e).map_err(DialogueError::Journal)
    }

    fn check_cancel(&self) -> Result<(), DialogueError> {
        if self.cancel.is_cancelled() {
            Err(DialogueError::Cancelled)
        } else {
            Ok(())
        }
    }

    /// A planner call; a cancel during it wins over whatever error it ended in.
    fn planned<T>(&self, r: Result<T, PlannerError>) -> Result<T, DialogueError> {
        self.check_cancel()?;
        Ok(r?)
    }

    fn record_tree(&mut self, turn: u32, xml: &str, repairs: u32) -> Result<(), DialogueError> {
        let version = self
            .journal
            .tree_version(turn, xml)
            .map_err(DialogueError::Journal)?;
        self.record(DialogueEvent::Tree {
            turn,
            version,
            repairs,
            path: None,
            xml: xml.to_string(),
            rows: Default::default(),
        })
    }

    /// Generate or update, with each repair reported.
    fn tree_step(
        &mut self,
        turn: u32,
        step: impl FnOnce(
            &Planner<'_>,
            &mut dyn FnMut(u32, &[String]),
        ) -> Result<(String, u32), PlannerError>,
    ) -> Result<(String, u32), DialogueError> {
        let mut repairs: Vec<(u32, Vec<String>)> = Vec::new();
        let r = step(&self.planner, &mut |attempt, errors| {
            repairs.push((attempt, errors.to_vec()))
        });
        for (attempt, errors) in repairs {
            self.record(DialogueEvent::PlannerRepair {
                turn,
                attempt,
                errors,
            })?;
        }
        self.planned(r)
    }

    pub fn run(&mut self) -> Result<Outcome, DialogueError> {
        self.check_cancel()?;
        let instruction = self.instruction;
        let (first, (mut tree, repairs)) = match std::mem::take(&mut self.start) {
            Start::Draft => (0, self.tree_step(0, |p, on| p.generate(instruction, on))?),
            Start::Given {
                tree,
                repairs,
                first_turn,
            } => (first_turn, (tree, repairs)),
        };
        self.record_tree(first, &tree, repairs)?;
        let mut known: Vec<Answered> = Vec::new();
        let mut tally = Tally::default();
        // The turn cap counts the planner's question turns; a round the operator
        // asked for with a note is not one of them (its own cap is MAX_REVISIONS).
        let (mut turn, mut question_turns, mut revisions) = (first, 0u32, 0u32);
        while question_turns < self.limits.max_turns {
            turn += 1;
            let questions = self.questions(turn, &tree, &known)?;
            let answered = if questions.is_empty() {
                let Some(note) = self.review(turn, &tree, revisions)? else {
                    return Ok(Outcome::Done {
                        tree,
                        rho: tally.rho(),
                        turns: question_turns,
                    });
                };
                revisions += 1;
                note
            } else {
                question_turns += 1;
                match self.question_turn(turn, &questions, &tree, &known, &mut tally)? {
                    Ok(accepted) => accepted,
                    Err(missing) => {
                        return Ok(Outcome::NeedOperator {
                            turn,
                            questions: missing,
                        })
                    }
                }
            };
            let current = tree.clone();
            let (updated, repairs) =
                self.tree_step(turn, |p, on| p.update(instruction, &current, &answered, on))?;
            tree = updated;
            self.record_tree(turn, &tree, repairs)?;
            known.extend(answered);
        }
        Ok(Outcome::TurnCap {
            tree,
            rho: tally.rho(),
            turns: self.limits.max_turns,
        })
    }

    /// The planner's questions on the tree, capped (the cap said in a warning).
    fn questions(
        &mut self,
        turn: u32,
        tree: &str,
        known: &[Answered],
    ) -> Result<Vec<Question>, DialogueError> {
        let analyzed = self.planner.analyze(self.instruction, tree, known);
        let (questions, asked_for) = self.planned(analyzed)?;
        if asked_for > questions.len() {
            self.journal.warn(
                turn,
                format!(
                    "the planner asked {asked_for} questions; the question cap (planner.max_questions) keeps the first {}",
                    questions.len()
                ),
            );
        }
        Ok(questions)
    }

    /// The planner is done; the operator may still ask for another round with
    /// a note (recorded as their answer to REVISE, so a resumed session replays
    /// it instead of asking). The note as an answer, or None to keep the tree.
    fn review(
        &mut self,
        turn: u32,
        tree: &str,
        revisions: u32,
    ) -> Result<Option<Vec<Answered>>, DialogueError> {
        let revise = Question::new(REVISE_LABEL, REVISE);
        let note = match self
            .journal
            .operator_answer(turn, &revise)
            .map_err(DialogueError::Journal)?
        {
            Some(n) => Some(n),
            None => {
                let n = self.operator.review_tree(turn, tree);
                self.check_cancel()?;
                let n = n.map_err(DialogueError::Operator)?;
                if n.is_none() && self.operator.reviews_trees() {
                    // "Keep it", recorded as an empty note: asked once.
                    self.record_review(turn, &revise, "")?;
                }
                n
            }
        };
        let Some(note) = note.filter(|n| !n.trim().is_empty()) else {
            return Ok(None);
        };
        if revisions == MAX_REVISIONS {
            self.journal.warn(
                turn,
                format!("{MAX_REVISIONS} rounds asked for with a note: the tree is kept as it is"),
            );
            return Ok(None);
        }
        self.record_review(turn, &revise, &note)?;
        // Not a planner question: ρ counts only those.
        Ok(Some(vec![Answered {
            question: revise,
            by: By::Operator,
            text: note,
        }]))
    }

    /// The operator's word on the planned tree, as their answer to REVISE:
    /// a note for another round, or empty to keep it.
    fn record_review(
        &mut self,
        turn: u32,
        revise: &Question,
        text: &str,
    ) -> Result<(), DialogueError> {
        self.record(DialogueEvent::Question {
            turn,
            label: revise.label.clone(),
            text: revise.text.clone(),
            allowed: None,
        })?;
        self.record(DialogueEvent::Answer {
            turn,
            label: revise.label.clone(),
            by: By::Operator.as_str().to_string(),
            text: text.to_string(),
            status: AnswerStatus::Given,
        })
    }

    /// One turn of questions: recorded, passed down the cascade, the proxy
    /// answers confirmed, the rest answered by the operator. The accepted
    /// answers in question order, or the questions still missing an answer.
    fn question_turn(
        &mut self,
        turn: u32,
        questions: &[Question],
        tree: &str,
        known: &[Answered],
        tally: &mut Tally,
    ) -> Result<Result<Vec<Answered>, Vec<Question>>, DialogueError> {
        for q in questions {
            self.record(DialogueEvent::Question {
                turn,
                label: q.label.clone(),
                text: q.text.clone(),
                allowed: q.allowed.clone(),
            })?;
        }
        let ctx = context(self.instruction, tree, known);
        let passed = Cascade {
            experts: &mut *self.experts,
            journal: &mut *self.journal,
            cancel: &self.cancel,
        }
        .run(turn, questions, &ctx)?;
        let mut residual = passed.residual;
        let mut accepted = self.confirm_proxies(turn, &passed.proxies, &mut residual)?;
        residual.sort_by_key(|q| questions.iter().position(|x| x == q));
        let missing = self.ask_operator(turn, &residual, &mut accepted)?;
        if !missing.is_empty() {
            return Ok(Err(missing));
        }
        // The turn has questions (an empty turn is a review), so ρ is defined.
        let rho = 1.0 - residual.len() as f64 / questions.len() as f64;
        tally.asked += questions.len();
        tally.by_operator += residual.len();
        self.record(DialogueEvent::Turn {
            turn,
            questions: questions.len(),
            proxy: questions.len() - residual.len(),
            rho,
            expert_calls: passed.calls,
        })?;
        accepted.sort_by_key(|a| questions.iter().position(|x| *x == a.question));
        Ok(Ok(accepted))
    }

    /// Batch confirmation of the proxy answers (decisions already recorded are
    /// reused); a rejected one goes back to `residual`. The answers kept.
    fn confirm_proxies(
        &mut self,
        turn: u32,
        proxies: &[Answered],
        residual: &mut Vec<Question>,
    ) -> Result<Vec<Answered>, DialogueError> {
        if !proxies.is_empty() {
            self.record(DialogueEvent::Proposed {
                turn,
                answers: proxies.iter().map(ProxyAnswer::from).collect(),
            })?;
        }
        let mut decisions: Vec<Option<Decision>> = Vec::with_capacity(proxies.len());
        for p in proxies {
            let d = self
                .journal
                .proxy_decision(turn, p)
                .map_err(DialogueError::Journal)?;
            decisions.push(d.map(|(status, text)| match status {
                AnswerStatus::Rejected => Decision::Reject,
                AnswerStatus::Edited => Decision::Edit(text),
                _ => Decision::Accept,
            }));
        }
        let open: Vec<Answered> = proxies
            .iter()
            .zip(&decisions)
            .filter(|(_, d)| d.is_none())
            .map(|(p, _)| p.clone())
            .collect();
        if !open.is_empty() {
            let fresh = self.operator.confirm(turn, &open);
            self.check_cancel()?;
            let fresh = fresh.map_err(DialogueError::Operator)?;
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
                Decision::Accept => (AnswerStatus::Confirmed, p.text.clone()),
                Decision::Edit(t) => (AnswerStatus::Edited, t),
                Decision::Reject => (AnswerStatus::Rejected, p.text.clone()),
            };
            self.record(DialogueEvent::Answer {
                turn,
                label: p.question.label.clone(),
                by: p.by.as_str().to_string(),
                text: text.clone(),
                status,
            })?;
            if status == AnswerStatus::Rejected {
                residual.push(p.question.clone());
            } else {
                accepted.push(Answered { text, ..p.clone() });
            }
        }
        Ok(accepted)
    }

    /// The operator, terminal fallback: recorded answers first, then the rest
    /// of the turn's residual as one batch (its inclusion questions as one
    /// prompt of their own); answers go to `accepted`. The questions still
    /// without an answer.
    fn ask_operator(
        &mut self,
        turn: u32,
        residual: &[Question],
        accepted: &mut Vec<Answered>,
    ) -> Result<Vec<Question>, DialogueError> {
        let mut answers: Vec<Option<String>> = Vec::with_capacity(residual.len());
        // Answers committed live during this turn (not recorded twice); a
        // resumed session's stored answers are recorded again, so that its
        // stream shows them.
        let mut recorded: Vec<bool> = Vec::with_capacity(residual.len());
        for q in residual {
            let a = self
                .journal
                .operator_answer(turn, q)
                .map_err(DialogueError::Journal)?;
            recorded.push(false);
            answers.push(a);
        }
        let pending: Vec<Question> = residual
            .iter()
            .zip(&answers)
            .filter(|(_, a)| a.is_none())
            .map(|(q, _)| q.clone())
            .collect();
        if !pending.is_empty() {
            self.record(DialogueEvent::OperatorPending {
                turn,
                questions: pending.iter().map(Asked::from).collect(),
            })?;
            let fresh = self.fresh_answers(turn, &pending)?;
            let mut fresh = fresh.into_iter();
            for (a, already) in answers.iter_mut().zip(recorded.iter_mut()) {
                if a.is_none() {
                    if let Some((text, c)) = fresh.next() {
                        *a = text;
                        *already = c;
                    }
                }
            }
        }
        let mut missing = Vec::new();
        for ((q, text), already) in residual.iter().zip(answers).zip(recorded) {
            let Some(text) = text.filter(|t| !t.trim().is_empty()) else {
                missing.push(q.clone());
                continue;
            };
            if already {
                accepted.push(Answered {
                    question: q.clone(),
                    by: By::Operator,
                    text,
                });
                continue;
            }
            self.record(DialogueEvent::Answer {
                turn,
                label: q.label.clone(),
                by: By::Operator.as_str().to_string(),
                text: text.clone(),
                status: AnswerStatus::Given,
            })?;
            accepted.push(Answered {
                question: q.clone(),
                by: By::Operator,
                text,
            });
        }
        Ok(missing)
    }

    /// The operator's answers to `pending`, in order, each with whether it was
    /// recorded already: the inclusion questions in one prompt, then the others
    /// in one batch, answers given one by one recorded as they come.
    fn fresh_answers(
        &mut self,
        turn: u32,
        pending: &[Question],
    ) -> Result<Vec<(Option<String>, bool)>, DialogueError> {
        let is_step = |q: &Question| matches!(q.allowed, Some(Allowed::Include { .. }));
        let (steps, rest): (Vec<&Question>, Vec<&Question>) =
            pending.iter().partition(|q| is_step(q));
        let steps: Vec<Question> = steps.into_iter().cloned().collect();
        let rest: Vec<Question> = rest.into_iter().cloned().collect();
        let mut chosen = Vec::new();
        if !steps.is_empty() {
            let got = self.operator.include_batch(turn, &steps);
            self.check_cancel()?;
            chosen = got.map_err(DialogueError::Operator)?;
            if chosen.len() != steps.len() {
                return Err(DialogueError::Operator(format!(
                    "{} answers for {} inclusion questions",
                    chosen.len(),
                    steps.len()
                )));
            }
        }
        let mut committed = vec![false; rest.len()];
        let mut given = Vec::new();
        if !rest.is_empty() {
            let fresh = {
                let journal = &mut *self.journal;
                let mut commit = |k: usize, text: &str| -> Result<(), String> {
                    let q = rest.get(k).ok_or_else(|| format!("no question {k}"))?;
                    if text.trim().is_empty() {
                        return Ok(());
                    }
                    journal.record(DialogueEvent::Answer {
                        turn,
                        label: q.label.clone(),
                        by: By::Operator.as_str().to_string(),
                        text: text.to_string(),
                        status: AnswerStatus::Given,
                    })?;
                    committed[k] = true;
                    Ok(())
                };
                self.operator.answer_batch_live(turn, &rest, &mut commit)
            };
            self.check_cancel()?;
            given = fresh.map_err(DialogueError::Operator)?;
            if given.len() != rest.len() {
                return Err(DialogueError::Operator(format!(
                    "{} answers for {} questions",
                    given.len(),
                    rest.len()
                )));
            }
        }
        let mut chosen = chosen.into_iter();
        let mut given = given.into_iter().zip(committed);
        Ok(pending
            .iter()
            .map(|q| {
                if is_step(q) {
                    (chosen.next().flatten(), false)
                } else {
                    given.next().unwrap_or((None, false))
                }
            })
            .collect())
    }
}
