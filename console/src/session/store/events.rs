//! The event log: one stream per process, each batch in one transaction with
//! the dialogue tables it feeds.

use super::{now, stored_json, Store, StoreError};
use crate::dialogue::{AnswerStatus, DialogueEvent};
use crate::session::event::{Event, SessionEvent};
use rusqlite::{params, OptionalExtension};

impl Store {
    /// A new stream of `id`'s events (one per process that works on the session).
    pub fn new_stream(&self, id: &str) -> Result<u32, StoreError> {
        self.c()
            .query_row(
                "SELECT COALESCE(MAX(stream), 0) + 1 FROM events WHERE session = ?1",
                params![id],
                |r| r.get(0),
            )
            .map_err(|e| self.sql(e))
    }

    /// Records a batch of the session's events in one transaction: each in the
    /// event log, and the dialogue's questions, answers, trees and turns and the
    /// session's status in their tables. Re-recording what a resumed session
    /// re-emits changes nothing (a decision is never overwritten by "proposed").
    pub fn write_events(
        &self,
        id: &str,
        stream: u32,
        events: &[(u64, &Event)],
    ) -> Result<(), StoreError> {
        let mut conn = self.c();
        let tx = conn.transaction().map_err(|e| self.sql(e))?;
        let at = now();
        for (seq, e) in events {
            // One serialisation gives both the name and the line.
            let v = serde_json::to_value(e).map_err(|err| StoreError::Other {
                file: self.file.clone(),
                message: format!("an event did not serialise: {err}"),
            })?;
            let name = v["event"].as_str().unwrap_or_default().to_string();
            tx.execute(
                "INSERT OR REPLACE INTO events (session, stream, seq, event, json) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![id, stream, *seq as i64, name, stored_json(&v.to_string())],
            )
            .map_err(|e| self.sql(e))?;
            match e {
                Event::Dialogue(d) => apply_dialogue(&tx, id, d, &at),
                Event::Session(SessionEvent::SessionStatus {
                    status, rho, tree, ..
                }) => tx
                    .execute(
                        "UPDATE sessions SET status = ?2, rho = COALESCE(?3, rho), tree_path = COALESCE(?4, tree_path) WHERE id = ?1",
                        params![id, status.as_str(), rho, tree],
                    )
                    .map(drop),
                Event::Session(SessionEvent::Recording {
                    run,
                    seed,
                    kind,
                    path,
                }) => tx
                    .execute(
                        "INSERT INTO recordings (session, run, seed, kind, path) VALUES (?1, ?2, ?3, ?4, ?5)",
                        params![id, run, *seed as i64, kind, path],
                    )
                    .map(drop),
                _ => Ok(()),
            }
            .map_err(|e| self.sql(e))?;
        }
        tx.commit().map_err(|e| self.sql(e))
    }

    /// The files each run of the session was recorded in: (run, seed, kind, path).
    pub fn recordings(&self, id: &str) -> Result<Vec<(u32, u64, String, String)>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(
                "SELECT run, seed, kind, path FROM recordings WHERE session = ?1 ORDER BY rowid",
            )
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map(params![id], |r| {
                Ok((r.get(0)?, r.get::<_, i64>(1)? as u64, r.get(2)?, r.get(3)?))
            })
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// The session's recorded events, stream by stream, in order.
    pub fn events(&self, id: &str) -> Result<Vec<Event>, StoreError> {
        self.session(id)?;
        let conn = self.c();
        let mut st = conn
            .prepare("SELECT json FROM events WHERE session = ?1 ORDER BY stream, seq")
            .map_err(|e| self.sql(e))?;
        let rows: Vec<String> = st
            .query_map(params![id], |r| r.get(0))
            .map_err(|e| self.sql(e))?
            .collect::<Result<_, _>>()
            .map_err(|e| self.sql(e))?;
        rows.iter()
            .enumerate()
            .map(|(k, j)| {
                // An older build's store, read without migrating it.
                let counted = self
                    .rounds_from_zero
                    .then(|| super::round_counted_up(j))
                    .flatten();
                let j = counted.as_deref().unwrap_or(j);
                Event::from_json_line(j).map_err(|e| StoreError::Other {
                    file: self.file.clone(),
                    message: format!("event {} of session {id}: {e}", k + 1),
                })
            })
            .collect()
    }

    /// Whether the session's last run did not end: it started and no run
    /// ended after it, or the operator stopped it.
    pub fn execution_interrupted(&self, id: &str) -> Result<bool, StoreError> {
        let last: Option<(String, String)> = self
            .c()
            .query_row(
                "SELECT event, json FROM events WHERE session = ?1 AND event IN ('RUN_STARTED', 'RUN_ENDED') ORDER BY stream DESC, seq DESC LIMIT 1",
                params![id],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(|e| self.sql(e))?;
        Ok(match last {
            Some((event, _)) if event == "RUN_STARTED" => true,
            // A run the operator stopped did not end either.
            Some((_, json)) => {
                serde_json::from_str::<serde_json::Value>(&json).is_ok_and(|v| v["stopped"] == true)
            }
            None => false,
        })
    }
}

fn apply_dialogue(
    tx: &rusqlite::Transaction<'_>,
    id: &str,
    e: &DialogueEvent,
    at: &str,
) -> rusqlite::Result<()> {
    let answer = |turn: u32, label: &str, by: &str, text: &str, status: AnswerStatus| {
        // "proposed" never overwrites a decision (a resumed session re-proposes).
        let verb = if status == AnswerStatus::Proposed {
            "INSERT OR IGNORE"
        } else {
            "INSERT OR REPLACE"
        };
        tx.execute(
            &format!("{verb} INTO answers (session, turn, label, by, text, status, at) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)"),
            params![id, turn, label, by, text, status.as_str(), at],
        )
        .map(drop)
    };
    match e {
        DialogueEvent::Question {
            turn, label, text, ..
        } => tx
            .execute(
                "INSERT OR IGNORE INTO questions (session, turn, label, text) VALUES (?1, ?2, ?3, ?4)",
                params![id, turn, label, text],
            )
            .map(drop),
        DialogueEvent::Proposed { turn, answers } => {
            for a in answers {
                answer(*turn, &a.label, &a.by, &a.text, AnswerStatus::Proposed)?;
            }
            Ok(())
        }
        DialogueEvent::Answer {
            turn,
            label,
            by,
            text,
            status,
        } => answer(*turn, label, by, text, *status),
        DialogueEvent::Tree {
            turn, version, xml, ..
        } => tx
            .execute(
                "INSERT OR IGNORE INTO trees (session, version, turn, xml, valid) VALUES (?1, ?2, ?3, ?4, 1)",
                params![id, version, turn, xml],
            )
            .map(drop),
        DialogueEvent::Turn {
            turn,
            questions,
            proxy,
            rho,
            ..
        } => tx
            .execute(
                "INSERT OR REPLACE INTO turns (session, turn, questions, proxy, rho) VALUES (?1, ?2, ?3, ?4, ?5)",
                params![id, turn, *questions as i64, *proxy as i64, rho],
            )
            .map(drop),
        _ => Ok(()),
    }
}
