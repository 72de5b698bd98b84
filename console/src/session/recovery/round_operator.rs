//! The session's operator as a recovery round's dialogue sees it.

use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{Answered, Question};
use crate::session::operators::SessionOperator;
use std::time::{Duration, Instant};

/// The session's operator for a recovery round: its answers and
/// confirmations; its word on the proposal comes after the round
/// (`decide_repair`), so the round's review only carries a note given there.
pub(super) struct RoundOperator<'o> {
    pub inner: &'o mut dyn SessionOperator,
    pub note: Option<String>,
    /// Time spent waiting for the operator, which the round's budget leaves out.
    pub waited: &'o mut Duration,
}

impl RoundOperator<'_> {
    fn timed<T>(&mut self, ask: impl FnOnce(&mut dyn SessionOperator) -> T) -> T {
        let t0 = Instant::now();
        let r = ask(&mut *self.inner);
        *self.waited += t0.elapsed();
        r
    }
}

impl Operator for RoundOperator<'_> {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        self.timed(|o| o.answer(turn, q))
    }
    fn answer_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.timed(|o| o.answer_batch(turn, questions))
    }
    fn answer_batch_live(
        &mut self,
        turn: u32,
        questions: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        self.timed(|o| o.answer_batch_live(turn, questions, commit))
    }
    fn review_tree(&mut self, _turn: u32, _tree: &str) -> Result<Option<String>, String> {
        Ok(self.note.take())
    }
    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        self.timed(|o| o.confirm(turn, proxies))
    }
}
