//! The operator of a recorded session (replay): its stored answers and batch
//! decisions.

use super::*;
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{AnswerStatus, Answered, Question};
use crate::session::store::Store;
use std::sync::Arc;

/// The operator of a recorded session: its stored answers and batch decisions.
pub struct RecordedOperator {
    pub store: Arc<Store>,
    pub session: String,
}

impl Operator for RecordedOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        self.store
            .operator_answer(&self.session, turn, q)
            .map_err(|e| e.to_string())
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        proxies
            .iter()
            .map(|p| {
                match self
                    .store
                    .proxy_decision(&self.session, turn, p)
                    .map_err(|e| e.to_string())?
                {
                    Some((AnswerStatus::Rejected, _)) => Ok(Decision::Reject),
                    Some((AnswerStatus::Edited, t)) => Ok(Decision::Edit(t)),
                    Some(_) => Ok(Decision::Accept),
                    None => Err(format!(
                        "the recording has no decision on {}'s answer to {} (turn {turn})",
                        p.by.as_str(),
                        p.question.label
                    )),
                }
            })
            .collect()
    }
}

impl SessionOperator for RecordedOperator {
    fn accept_tree(&mut self, _review: &TreeReview) -> Result<bool, String> {
        Err("a replayed session only plans; it does not run the robot".into())
    }

    fn resume_run(&mut self, _run: &StoppedRun) -> Result<ResumeChoice, String> {
        Ok(ResumeChoice::Leave)
    }

    fn decides_repairs(&self) -> bool {
        false
    }

    fn decide_repair(&mut self, _review: &RepairReview) -> Result<RepairChoice, String> {
        Err("a replayed session only plans; it does not run the robot".into())
    }
}
