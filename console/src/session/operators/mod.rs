//! Operators without a screen: an answers file, JSON lines on stdin, and a
//! recorded session's answers (replay). Each also gives its word on the tree
//! before it runs, and on restarting an execution that was interrupted.

use crate::dialogue::run::{Decision, Operator};

mod file;
mod recorded;
mod stdin;

pub use file::{AnswersFile, FileOperator, RecoveryAnswers, RecoveryWord, RunAnswers};
pub use recorded::RecordedOperator;
pub use stdin::{StdinOperator, MAX_LINE_BYTES};

/// What the operator is asked before the robot moves.
#[derive(Debug, Clone)]
pub struct TreeReview {
    pub version: u32,
    pub path: String,
    /// End-to-end estimate, when success rates are known.
    pub estimate: Option<f64>,
    /// The estimate is below `exec.min_estimate`: accepting means running anyway.
    pub below_estimate: bool,
}

/// What the operator is shown when a recovery round proposes a repair.
#[derive(Debug, Clone)]
pub struct RepairReview {
    pub round: u32,
    /// What failed, how often, why (one line).
    pub failure: String,
    /// The failed step's path in the running tree.
    pub path: String,
    /// The failed step's subtree and its proposed replacement, as XML lines.
    pub old: Vec<String>,
    pub new: Vec<String>,
    /// Horizon estimates of the running tree and of the repaired one.
    pub estimate_old: Option<f64>,
    pub estimate_new: Option<f64>,
    /// The repaired tree's version and file.
    pub version: u32,
    pub tree: String,
    /// Why keeping it takes a second, explicit word (it lowers the estimate,
    /// or grows the step past its bound: `session::recovery::diff::caution`):
    /// the TUI's `K`, `accept_risky` on stdin and in an answers file. None
    /// when a plain keep keeps it.
    pub caution: Option<String>,
}

/// The operator's word on a repair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RepairChoice {
    /// Swap it in and go on.
    Keep,
    /// Another round, with this note for the planner.
    Note(String),
    /// Stop the run.
    Stop,
    /// Not kept, and why (a risky repair given a plain keep from an answers
    /// file): the staff fallback runs, as for a repair not offered.
    Decline(String),
}

/// A run of the session that did not end (stopped, or the process ended), as
/// the operator is asked about it when the session is resumed.
#[derive(Debug, Clone, PartialEq)]
pub struct StoppedRun {
    pub session: String,
    /// What was done, one line ("stopped at 10.8 s in PutOneStrawberryInBlender,
    /// cycle 2 of 2; verified so far: IsStrawberryInBlender ×1").
    pub summary: String,
    /// Why it cannot go on from where it stopped (only a restart can run it).
    pub cannot_continue: Option<String>,
    /// The tree it ran: its version and node rows.
    pub tree: Option<(u32, crate::bt::TreeRows)>,
}

/// The operator's word on a run that did not end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResumeChoice {
    /// Go on from where it stopped: finished steps stay done.
    Continue,
    /// Run the tree again from its first step.
    Restart,
    /// Neither: the session stays as it is, resumable.
    Leave,
}

impl ResumeChoice {
    pub fn as_str(self) -> &'static str {
        match self {
            ResumeChoice::Continue => "continue",
            ResumeChoice::Restart => "restart",
            ResumeChoice::Leave => "leave",
        }
    }
}

/// The operator of a whole session (`run`): the dialogue's operator, plus its
/// word on the tree, on re-running an interrupted execution and on a repair.
pub trait SessionOperator: Operator {
    fn accept_tree(&mut self, review: &TreeReview) -> Result<bool, String>;
    /// Whether this operator gives one word on the planned tree: kept and
    /// run, or a note for another round, on one screen with its estimate (the
    /// console). The session then estimates the tree before the review and
    /// calls `review_planned` instead of `review_tree`.
    fn merges_review(&self) -> bool {
        false
    }
    /// The planner is done: `review` is the tree with its estimate (already
    /// in the stream as `ESTIMATE`). A note for another round, or None to keep
    /// the tree; whether it runs is the operator's next word, `accept_tree`.
    fn review_planned(
        &mut self,
        turn: u32,
        tree: &str,
        review: &TreeReview,
    ) -> Result<Option<String>, String> {
        let _ = review;
        self.review_tree(turn, tree)
    }
    /// A run of the session did not end: go on from its stop, run it again
    /// from the first step, or leave it?
    fn resume_run(&mut self, run: &StoppedRun) -> Result<ResumeChoice, String>;
    /// Whether this operator gives a word on repairs (an answers file
    /// without `[recovery]` does not: the staff fallback runs).
    fn decides_repairs(&self) -> bool {
        true
    }
    /// A recovery round's repair: keep it, another round with a note, or stop.
    fn decide_repair(&mut self, review: &RepairReview) -> Result<RepairChoice, String>;
}

pub fn decision(s: &str) -> Result<Decision, String> {
    match s.trim() {
        "accept" => Ok(Decision::Accept),
        "reject" => Ok(Decision::Reject),
        other => match other.strip_prefix("edit:") {
            Some(t) => Ok(Decision::Edit(t.trim().to_string())),
            None => Err(format!(
                "proxy decision `{other}`: use accept, reject or \"edit: new text\""
            )),
        },
    }
}

#[cfg(test)]
mod tests;
