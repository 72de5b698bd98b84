//! Recovery rounds: when a step of the running tree fails for good, the
//! planner proposes a replacement for that step from the failure's context,
//! the proposal goes through the same validation, questions, expert cascade
//! and operator as planning (a round of turns of its own, with ρ), the
//! operator keeps it, asks for another round with a note, or stops, and the
//! executor swaps it in where the run stood.

use super::event::SessionEvent;
use super::operators::SessionOperator;
use super::services::Services;
use crate::bt::Document;
use crate::exec::recovery::{FailureContext, Recovery, RecoveryDecision};
use std::collections::BTreeMap;
use std::time::Duration;

mod auto;
pub mod diff;
mod propose;
mod round_operator;

pub use auto::auto_refusal;

pub use super::config::{RecoveryMode, RecoverySettings};

/// Camera frames a repair prompt carries at most (a robot's cameras, before
/// and after), so a plugin's many frames do not make the request huge.
const MAX_IMAGES: usize = 8;
/// Rounds an operator may ask for with a note on one failure.
const MAX_NOTES: u32 = 3;
/// A recovery round's turns are numbered from this times the round (counted
/// from 1), apart from the planning's (which stay far below it).
pub const ROUND_TURNS: u32 = 1000;

#[cfg(test)]
#[test]
fn turns_and_decisions_read_as_the_operator_counts_them() {
    assert_eq!(turn_words(2), "turn 2");
    assert_eq!(turn_words(ROUND_TURNS), "repair round 1");
    assert_eq!(
        turn_words(2 * ROUND_TURNS + 2 * (ROUND_TURNS / (MAX_NOTES + 1))),
        "repair round 2, note 2"
    );
    assert_eq!(
        decision_words(1, "declined", 0, "console"),
        "repair round 1: no repair offered"
    );
    assert_eq!(
        decision_words(1, "declined", 5, "operator"),
        "repair round 1: tree v5 not kept (operator); the staff fallback runs"
    );
    assert!(decision_words(2, "accept", 4, "operator").starts_with("repair round 2: tree v4 kept"));
}

/// A repair round's decision in words, as every frontend says it
/// (`RECOVERY_DECIDED`'s `round` counts from 1, as the operator does).
pub fn decision_words(round: u32, decision: &str, version: u32, by: &str) -> String {
    match decision {
        "accept" => {
            format!("repair round {round}: tree v{version} kept ({by}); the run goes on with it")
        }
        "stop" => format!("repair round {round}: tree v{version} not kept ({by}); the run stops"),
        "edit" => format!("repair round {round}: tree v{version} sent back with a note ({by})"),
        // The operator's word kept no offered tree (a risky repair not
        // confirmed): the staff fallback runs.
        "declined" if version > 0 => format!(
            "repair round {round}: tree v{version} not kept ({by}); the staff fallback runs"
        ),
        _ => format!("repair round {round}: no repair offered"),
    }
}

/// A dialogue turn as the operator knows it: `turn 2` while planning,
/// `repair round 1` (`, note 2` after a note) for a repair's turns.
pub fn turn_words(turn: u32) -> String {
    if turn < ROUND_TURNS {
        return format!("turn {turn}");
    }
    let note = (turn % ROUND_TURNS) / (ROUND_TURNS / (MAX_NOTES + 1));
    match note {
        0 => format!("repair round {}", turn / ROUND_TURNS),
        n => format!("repair round {}, note {n}", turn / ROUND_TURNS),
    }
}

/// A recovery for one execution of a session: the runner's planner, experts
/// and store, and the session's operator.
pub(super) struct SessionRecovery<'r> {
    pub svc: &'r Services,
    pub operator: &'r mut dyn SessionOperator,
    pub settings: RecoverySettings,
    /// The running tree as a document (the last repair's once one was kept).
    pub doc: Document,
    /// Recovery rounds of the session before this run's.
    pub rounds_before: u32,
    pub repairs: u32,
    pub per_node: BTreeMap<String, u32>,
    pending: Option<FailureContext>,
    /// The outcome record the estimate's rates may come from.
    record: Option<std::path::PathBuf>,
}

impl<'r> SessionRecovery<'r> {
    pub fn new(
        svc: &'r Services,
        operator: &'r mut dyn SessionOperator,
        doc: Document,
        rounds_before: u32,
        record: Option<std::path::PathBuf>,
    ) -> Self {
        SessionRecovery {
            svc,
            operator,
            settings: svc.config.recovery.clone(),
            doc,
            rounds_before,
            repairs: 0,
            per_node: BTreeMap::new(),
            pending: None,
            record,
        }
    }

    /// Rounds this run began (kept or not).
    pub fn rounds(&self) -> u32 {
        self.repairs
    }

    fn warn(&self, message: String) {
        tracing::info!("recovery: {message}");
        self.svc.bus.emit(super::Event::warning(None, message));
    }

    fn decided(&self, round: u32, decision: &str, version: u32, by: &str, why: Option<String>) {
        let event = SessionEvent::RecoveryDecided {
            round,
            decision: decision.to_string(),
            version,
            by: by.to_string(),
            why,
        };
        if let Err(e) = self.svc.durable(event) {
            tracing::error!("recovery: {e}");
        }
    }

    /// The whole round: proposal, questions, the operator's word.
    fn round(&mut self, failure: FailureContext) -> RecoveryDecision {
        // Counted from 1, as the operator and the stream count them; `begin`
        // has counted this run's round already.
        let round = self.rounds_before + self.repairs.max(1);
        match self.propose(round, &failure) {
            Ok(d) => d,
            // Stopped meanwhile: the run stops, as the operator asked.
            Err(_) if self.svc.cancel.is_cancelled() => {
                let why = "the session was stopped during the round".to_string();
                self.decided(round, "stop", 0, "operator", Some(why));
                RecoveryDecision::Stop
            }
            Err(why) => {
                // The reason is said once, in RECOVERY_DECIDED.
                self.decided(round, "declined", 0, "console", Some(why));
                RecoveryDecision::Decline {
                    why: "no repair was kept".into(),
                }
            }
        }
    }
}

impl Recovery for SessionRecovery<'_> {
    fn begin(&mut self, failure: &FailureContext, _tree_file: &str) -> bool {
        if self.settings.mode == RecoveryMode::Off {
            return false;
        }
        let next = self.rounds_before + self.repairs + 1;
        if self.settings.mode == RecoveryMode::Ask
            && !self.operator.decides_repairs()
            && self.svc.recorded_repair_words(next).is_empty()
        {
            self.warn(format!(
                "{}: no repair is asked for (the answers file has no [recovery] decision): the staff fallback runs",
                failure.summary()
            ));
            return false;
        }
        if self.repairs >= self.settings.max_repairs {
            self.warn(format!(
                "{}: no repair (recovery.max_repairs = {} this run): the staff fallback runs",
                failure.summary(),
                self.settings.max_repairs
            ));
            return false;
        }
        let node = failure
            .failed_action
            .clone()
            .unwrap_or_else(|| failure.path.clone());
        let done = self.per_node.get(&node).copied().unwrap_or(0);
        if done >= self.settings.max_per_node {
            self.warn(format!(
                "{}: no repair ({node} was repaired {done} time{} already, recovery.max_per_node = {}): the staff fallback runs",
                failure.summary(),
                if done == 1 { "" } else { "s" },
                self.settings.max_per_node
            ));
            return false;
        }
        *self.per_node.entry(node).or_default() += 1;
        self.repairs += 1;
        self.pending = Some(failure.clone());
        true
    }

    fn poll(&mut self, _wait: Duration) -> Option<RecoveryDecision> {
        let failure = self.pending.take()?;
        Some(self.round(failure))
    }
}

#[cfg(test)]
mod tests;
