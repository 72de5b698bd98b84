//! What the dialogue needs of a store: a place to record its events before it
//! goes on, and the answers and decisions already recorded, so a resumed session
//! asks nothing twice. The session layer backs it with SQLite; `MemoryJournal`
//! keeps it in memory (tests, replays).

use super::events::{AnswerStatus, DialogueEvent};
use super::questions::{Answered, Question};

pub trait Journal {
    /// Records `event`; returns once it is durable (an error stops the dialogue).
    fn record(&mut self, event: DialogueEvent) -> Result<(), String>;
    /// A warning for the operator (not part of the dialogue's record).
    fn warn(&mut self, turn: u32, message: String);
    /// The operator's recorded answer to `question` in `turn`.
    fn operator_answer(&self, turn: u32, question: &Question) -> Result<Option<String>, String>;
    /// The recorded decision on a proxy answer (not `Proposed`), with its final text.
    fn proxy_decision(
        &self,
        turn: u32,
        proxy: &Answered,
    ) -> Result<Option<(AnswerStatus, String)>, String>;
    /// The version of `xml` if it was recorded for `turn`, else the next free one.
    fn tree_version(&self, turn: u32, xml: &str) -> Result<u32, String>;
}

/// A journal in memory: every event kept in order, lookups answered from them.
#[derive(Debug, Default, Clone)]
pub struct MemoryJournal {
    pub events: Vec<DialogueEvent>,
    pub warnings: Vec<(u32, String)>,
}

impl MemoryJournal {
    /// A journal that already holds `events` (a killed session's record).
    pub fn with(events: Vec<DialogueEvent>) -> MemoryJournal {
        MemoryJournal {
            events,
            warnings: Vec::new(),
        }
    }
}

impl MemoryJournal {
    /// The latest answer to `label` in `turn` by `by` whose status `keep` accepts.
    fn last_answer(
        &self,
        turn: u32,
        label: &str,
        by: &str,
        keep: impl Fn(AnswerStatus) -> bool,
    ) -> Option<(AnswerStatus, String)> {
        self.events.iter().rev().find_map(|e| match e {
            DialogueEvent::Answer {
                turn: t,
                label: l,
                by: b,
                text,
                status,
            } if *t == turn && l == label && b == by && keep(*status) => {
                Some((*status, text.clone()))
            }
            _ => None,
        })
    }
}

impl Journal for MemoryJournal {
    fn record(&mut self, event: DialogueEvent) -> Result<(), String> {
        self.events.push(event);
        Ok(())
    }

    fn warn(&mut self, turn: u32, message: String) {
        self.warnings.push((turn, message));
    }

    fn operator_answer(&self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        let asked_same = self.events.iter().any(|e| {
            matches!(e, DialogueEvent::Question { turn: t, label, text, .. }
                if *t == turn && *label == q.label && *text == q.text)
        });
        Ok(self
            .last_answer(turn, &q.label, "operator", |s| s == AnswerStatus::Given)
            .filter(|_| asked_same)
            .map(|(_, text)| text))
    }

    fn proxy_decision(
        &self,
        turn: u32,
        p: &Answered,
    ) -> Result<Option<(AnswerStatus, String)>, String> {
        Ok(
            self.last_answer(turn, &p.question.label, p.by.as_str(), |s| {
                s != AnswerStatus::Proposed
            }),
        )
    }

    fn tree_version(&self, turn: u32, xml: &str) -> Result<u32, String> {
        let mut max = 0;
        for e in &self.events {
            if let DialogueEvent::Tree {
                turn: t,
                version,
                xml: x,
                ..
            } = e
            {
                if *t == turn && x == xml {
                    return Ok(*version);
                }
                max = max.max(*version);
            }
        }
        Ok(max + 1)
    }
}
