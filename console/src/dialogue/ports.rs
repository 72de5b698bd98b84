//! The dialogue's ports: what Algorithm 1 asks of the world around it, as
//! traits (the operator, the experts) and the error it ends in. The journal it
//! records into is `journal.rs`'s; the algorithm itself is `run.rs`.

use super::planner::PlannerError;
use super::questions::{Answered, Question};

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
    /// All questions of a turn at once (a console shows them together); one
    /// answer or None per question, in order. Scripts answer one by one.
    fn answer_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        questions.iter().map(|q| self.answer(turn, q)).collect()
    }
    /// As `answer_batch`, for an operator who answers one question after another
    /// (a console): `commit(k, text)` records the answer to `questions[k]` the
    /// moment it is given, so a crash loses at most the one being typed.
    fn answer_batch_live(
        &mut self,
        turn: u32,
        questions: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        let _ = commit;
        self.answer_batch(turn, questions)
    }
    /// The turn's inclusion questions (`Allowed::Include`: does the task need
    /// this step?) in one prompt, each with the planner's guess preselected,
    /// so the operator toggles what is wrong and accepts the rest at once:
    /// "yes", "no" or None per question, in order. Asked at most once a turn.
    /// Default: as `answer_batch`.
    fn include_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.answer_batch(turn, questions)
    }
    /// The planner has no more questions: the operator's note to ask it for
    /// another round ("the kiwi is out; use two bananas"), or None to keep the tree.
    fn review_tree(&mut self, turn: u32, tree: &str) -> Result<Option<String>, String> {
        let _ = (turn, tree);
        Ok(None)
    }
    /// Whether `review_tree` asks someone (the operator console): then their
    /// word to keep the tree is recorded too, and a resume does not ask again.
    fn reviews_trees(&self) -> bool {
        false
    }
    /// One decision per proxy answer, in order.
    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String>;
}

/// The experts in cascade order.
pub trait Experts {
    fn names(&self) -> Vec<String>;
    /// Expert `k`'s #Process reply to `residual`.
    fn ask(&mut self, k: usize, residual: &[Question], context: &str) -> Result<String, String>;
}

#[derive(Debug, thiserror::Error)]
pub enum DialogueError {
    #[error(transparent)]
    Planner(#[from] PlannerError),
    /// The journal could not record (its message names the store).
    #[error("{0}")]
    Journal(String),
    #[error("operator: {0}")]
    Operator(String),
    #[error("stopped by the operator; resume the session to go on")]
    Cancelled,
}
