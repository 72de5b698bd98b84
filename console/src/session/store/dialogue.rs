//! The dialogue's tables: tree versions, the operator's answers and proxy
//! decisions.

use super::{AnswerRow, Store, StoreError};
use crate::dialogue::{AnswerStatus, Answered, By, Question};
use rusqlite::{params, OptionalExtension};

impl Store {
    /// The tree version recorded for (turn, xml), or the next free version.
    pub fn tree_version(&self, id: &str, turn: u32, xml: &str) -> Result<u32, StoreError> {
        let conn = self.c();
        let existing: Option<u32> = conn
            .query_row(
                "SELECT version FROM trees WHERE session = ?1 AND turn = ?2 AND xml = ?3",
                params![id, turn, xml],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.sql(e))?;
        match existing {
            Some(v) => Ok(v),
            None => conn
                .query_row(
                    "SELECT COALESCE(MAX(version), 0) + 1 FROM trees WHERE session = ?1",
                    params![id],
                    |r| r.get(0),
                )
                .map_err(|e| self.sql(e)),
        }
    }

    /// The operator's stored answer to this question, if any (resume asks nothing twice).
    pub fn operator_answer(
        &self,
        id: &str,
        turn: u32,
        q: &Question,
    ) -> Result<Option<String>, StoreError> {
        self.c()
            .query_row(
                "SELECT a.text FROM answers a JOIN questions q ON q.session = a.session AND q.turn = a.turn AND q.label = a.label
                 WHERE a.session = ?1 AND a.turn = ?2 AND a.label = ?3 AND a.by = 'operator' AND q.text = ?4",
                params![id, turn, q.label, q.text],
                |r| r.get(0),
            )
            .optional()
            .map_err(|e| self.sql(e))
    }

    /// The operator's stored decision on a proxy answer: its status and text.
    pub fn proxy_decision(
        &self,
        id: &str,
        turn: u32,
        a: &Answered,
    ) -> Result<Option<(AnswerStatus, String)>, StoreError> {
        let row: Option<(String, String)> = self
            .c()
            .query_row(
                "SELECT status, text FROM answers WHERE session = ?1 AND turn = ?2 AND label = ?3 AND by = ?4 AND status != 'proposed'",
                params![id, turn, a.question.label, a.by.as_str()],
                |r| Ok((r.get(0)?, r.get(1)?)),
            )
            .optional()
            .map_err(|e| self.sql(e))?;
        row.map(|(status, text)| match AnswerStatus::parse(&status) {
            Some(st) => Ok((st, text)),
            None => Err(StoreError::Other {
                file: self.file.clone(),
                message: format!("answer status `{status}` is not one this console writes"),
            }),
        })
        .transpose()
    }

    pub fn answers(&self, id: &str) -> Result<Vec<AnswerRow>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(
                "SELECT a.turn, a.label, q.text, a.by, a.text, a.status FROM answers a
                 JOIN questions q ON q.session = a.session AND q.turn = a.turn AND q.label = a.label
                 WHERE a.session = ?1 ORDER BY a.turn, a.label, a.at",
            )
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map(params![id], |r| {
                Ok(AnswerRow {
                    turn: r.get(0)?,
                    label: r.get(1)?,
                    question: r.get(2)?,
                    by: r.get(3)?,
                    text: r.get(4)?,
                    status: r.get(5)?,
                })
            })
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// A tree version; the same tree of the same turn again (a resumed session) keeps
    /// its version.
    pub fn trees(&self, id: &str) -> Result<Vec<(u32, u32, String, bool)>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(
                "SELECT version, turn, xml, valid FROM trees WHERE session = ?1 ORDER BY version",
            )
            .map_err(|e| self.sql(e))?;
        let rows = st
            .query_map(params![id], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
            })
            .map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }
}

impl By {
    pub fn parse(s: &str) -> By {
        if s == "operator" {
            By::Operator
        } else {
            By::Agent(s.to_string())
        }
    }
}
