//! The operator port of a TUI session: the session's thread asks, the UI shows
//! the request and the operator's reply goes back. Nothing else crosses.

use crate::dialogue::events::ProxyAnswer;
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{Answered, Question};
use crate::session::operators::{
    RepairChoice, RepairReview, ResumeChoice, SessionOperator, StoppedRun, TreeReview,
};
use std::sync::mpsc;
use tokio::sync::mpsc::UnboundedSender;

#[derive(Debug, Clone)]
pub enum Request {
    Answers {
        turn: u32,
        questions: Vec<Question>,
    },
    Confirm {
        turn: u32,
        proxies: Vec<ProxyAnswer>,
    },
    /// The turn's inclusion questions, in one checklist.
    Include {
        turn: u32,
        questions: Vec<Question>,
    },
    /// The planner is done: keep the tree, or a note for another round; with
    /// its review (the estimate), run it or decline it in the same word.
    ReviewTree {
        turn: u32,
        review: Option<TreeReview>,
    },
    /// The tree before it runs, when it was not reviewed with its estimate
    /// (a resumed session whose review was recorded).
    AcceptTree(TreeReview),
    /// A run of the resumed session did not end: go on, run it again, or leave it.
    Restart(StoppedRun),
    /// A recovery round's repair: keep it, a note for another round, or stop.
    Repair(RepairReview),
}

#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// One answer given (question k); more may follow before `Answers`.
    Answer(usize, String),
    Answers(Vec<Option<String>>),
    Decisions(Vec<Decision>),
    Yes(bool),
    /// The operator's note for another round, or None to keep the tree.
    Note(Option<String>),
    Repair(RepairChoice),
    Resume(ResumeChoice),
    /// The operator quit or stopped: the session ends resumable.
    Gone,
}

pub type Pending = (Request, mpsc::SyncSender<Reply>);

pub struct TuiOperator {
    pub ui: UnboundedSender<Pending>,
    /// The operator's word on the reviewed tree, run (true) or decline, for
    /// the gate that asks next: (version, below the estimate, run).
    said: Option<(u32, bool, bool)>,
}

impl TuiOperator {
    pub fn new(ui: UnboundedSender<Pending>) -> TuiOperator {
        TuiOperator { ui, said: None }
    }

    fn ask(&self, r: Request) -> Result<Reply, String> {
        let (tx, rx) = mpsc::sync_channel(1);
        self.ui
            .send((r, tx))
            .map_err(|_| "the console's screen is gone".to_string())?;
        match rx.recv() {
            Ok(Reply::Gone) | Err(_) => Err("the operator left the console".into()),
            Ok(r) => Ok(r),
        }
    }
}

impl Operator for TuiOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        Ok(self
            .answer_batch(turn, std::slice::from_ref(q))?
            .pop()
            .flatten())
    }

    fn answer_batch(&mut self, turn: u32, qs: &[Question]) -> Result<Vec<Option<String>>, String> {
        self.answer_batch_live(turn, qs, &mut |_, _| Ok(()))
    }

    fn answer_batch_live(
        &mut self,
        turn: u32,
        qs: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        let (tx, rx) = mpsc::sync_channel(qs.len() + 1);
        self.ui
            .send((
                Request::Answers {
                    turn,
                    questions: qs.to_vec(),
                },
                tx,
            ))
            .map_err(|_| "the console's screen is gone".to_string())?;
        loop {
            match rx.recv() {
                // Each answer is recorded the moment the operator submits it.
                Ok(Reply::Answer(k, text)) => commit(k, &text)?,
                Ok(Reply::Answers(a)) => return Ok(a),
                Ok(Reply::Gone) | Err(_) => return Err("the operator left the console".into()),
                Ok(other) => return Err(format!("expected answers, got {other:?}")),
            }
        }
    }

    fn include_batch(&mut self, turn: u32, qs: &[Question]) -> Result<Vec<Option<String>>, String> {
        match self.ask(Request::Include {
            turn,
            questions: qs.to_vec(),
        })? {
            Reply::Answers(a) => Ok(a),
            other => Err(format!("expected the steps to keep, got {other:?}")),
        }
    }

    fn reviews_trees(&self) -> bool {
        true
    }

    fn review_tree(&mut self, turn: u32, _tree: &str) -> Result<Option<String>, String> {
        match self.ask(Request::ReviewTree { turn, review: None })? {
            Reply::Note(n) => Ok(n),
            other => Err(format!("expected a note or none, got {other:?}")),
        }
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        match self.ask(Request::Confirm {
            turn,
            proxies: proxies.iter().map(ProxyAnswer::from).collect(),
        })? {
            Reply::Decisions(d) => Ok(d),
            other => Err(format!("expected decisions, got {other:?}")),
        }
    }
}

impl SessionOperator for TuiOperator {
    fn merges_review(&self) -> bool {
        true
    }

    fn review_planned(
        &mut self,
        turn: u32,
        _tree: &str,
        review: &TreeReview,
    ) -> Result<Option<String>, String> {
        self.said = None;
        match self.ask(Request::ReviewTree {
            turn,
            review: Some(review.clone()),
        })? {
            Reply::Note(n) => Ok(n),
            Reply::Yes(run) => {
                self.said = Some((review.version, review.below_estimate, run));
                Ok(None)
            }
            other => Err(format!("expected run, decline or a note, got {other:?}")),
        }
    }

    fn accept_tree(&mut self, review: &TreeReview) -> Result<bool, String> {
        // Said on the review screen, of this version and knowing what the
        // gate knows (a word given above the estimate does not run it below).
        match self.said.take() {
            Some((v, below, run)) if v == review.version && (below || !review.below_estimate) => {
                return Ok(run)
            }
            _ => {}
        }
        match self.ask(Request::AcceptTree(review.clone()))? {
            Reply::Yes(y) => Ok(y),
            other => Err(format!("expected yes or no, got {other:?}")),
        }
    }

    fn resume_run(&mut self, run: &StoppedRun) -> Result<ResumeChoice, String> {
        match self.ask(Request::Restart(run.clone()))? {
            Reply::Resume(c) => Ok(c),
            other => Err(format!(
                "expected continue, restart or leave, got {other:?}"
            )),
        }
    }

    fn decide_repair(&mut self, review: &RepairReview) -> Result<RepairChoice, String> {
        match self.ask(Request::Repair(review.clone()))? {
            Reply::Repair(c) => Ok(c),
            other => Err(format!("expected keep, a note or stop, got {other:?}")),
        }
    }
}
