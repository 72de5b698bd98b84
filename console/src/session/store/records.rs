//! The LLM exchanges, the execution's outcome lines, and the export of it all.

use super::{stored_json, Store, StoreError};
use crate::llm::Exchange;
use rusqlite::params;
use std::sync::Arc;

impl Store {
    pub fn exchange_recorder(
        self: Arc<Self>,
        session: String,
    ) -> impl Fn(&Exchange) -> Result<(), String> + Send + Sync + 'static {
        move |ex| {
            self.record_exchange(&session, ex)
                .map_err(|e| e.to_string())
        }
    }

    pub fn record_exchange(&self, id: &str, ex: &Exchange) -> Result<(), StoreError> {
        let request = serde_json::to_string(&ex.request).map_err(|e| StoreError::Other {
            file: self.file.clone(),
            message: e.to_string(),
        })?;
        let reply = serde_json::to_string(&ex.reply).map_err(|e| StoreError::Other {
            file: self.file.clone(),
            message: e.to_string(),
        })?;
        let (request, reply) = (stored_json(&request), stored_json(&reply));
        self.c()
            .execute(
                "INSERT INTO exchanges (session, seq, model, request, reply, latency_ms, prompt_tokens, completion_tokens)
                 VALUES (?1, (SELECT COALESCE(MAX(seq), 0) + 1 FROM exchanges WHERE session = ?1), ?2, ?3, ?4, ?5, ?6, ?7)",
                params![
                    id,
                    ex.model,
                    request,
                    reply,
                    ex.reply.latency_ms,
                    ex.reply.prompt_tokens.map(|v| v as i64),
                    ex.reply.completion_tokens.map(|v| v as i64)
                ],
            )
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    pub fn exchanges(&self, id: &str) -> Result<Vec<Exchange>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare("SELECT model, request, reply FROM exchanges WHERE session = ?1 ORDER BY seq")
            .map_err(|e| self.sql(e))?;
        let rows: Vec<(String, String, String)> = st
            .query_map(params![id], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .map_err(|e| self.sql(e))?
            .collect::<Result<_, _>>()
            .map_err(|e| self.sql(e))?;
        rows.into_iter()
            .map(|(model, rq, rp)| {
                let garbled = |e: serde_json::Error| StoreError::Other {
                    file: self.file.clone(),
                    message: format!("a recorded exchange is garbled: {e}"),
                };
                Ok(Exchange {
                    model,
                    request: serde_json::from_str(&rq).map_err(garbled)?,
                    reply: serde_json::from_str(&rp).map_err(garbled)?,
                })
            })
            .collect()
    }

    /// Node outcomes of an execution of this session's tree (`exec --session`).
    pub fn record_outcomes(
        &self,
        id: &str,
        lines: &[crate::exec::record::RecordLine],
    ) -> Result<(), StoreError> {
        self.session(id)?;
        let mut conn = self.c();
        let tx = conn.transaction().map_err(|e| self.sql(e))?;
        for l in lines {
            let json = serde_json::to_string(&l.outcome).map_err(|e| StoreError::Other {
                file: self.file.clone(),
                message: e.to_string(),
            })?;
            tx.execute(
                "INSERT INTO outcomes (session, run, seed, tree, uid, action_id, policy, success, outcome) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)",
                params![id, l.run, l.seed as i64, l.tree, l.outcome.uid, l.outcome.action_id, l.outcome.policy, l.outcome.success, json],
            )
            .map_err(|e| self.sql(e))?;
        }
        tx.commit().map_err(|e| self.sql(e))
    }

    pub fn outcomes(&self, id: &str) -> Result<Vec<crate::exec::record::RecordLine>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(
                "SELECT run, seed, tree, outcome FROM outcomes WHERE session = ?1 ORDER BY rowid",
            )
            .map_err(|e| self.sql(e))?;
        let rows: Vec<(String, i64, String, String)> = st
            .query_map(params![id], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))
            })
            .map_err(|e| self.sql(e))?
            .collect::<Result<_, _>>()
            .map_err(|e| self.sql(e))?;
        rows.into_iter()
            .map(|(run, seed, tree, json)| {
                Ok(crate::exec::record::RecordLine {
                    run,
                    seed: seed as u64,
                    tree,
                    outcome: serde_json::from_str(&json).map_err(|e| StoreError::Other {
                        file: self.file.clone(),
                        message: format!("a recorded outcome is garbled: {e}"),
                    })?,
                })
            })
            .collect()
    }

    /// Everything about one session, for `sessions export`.
    pub fn export(&self, id: &str) -> Result<serde_json::Value, StoreError> {
        let s = self.session(id)?;
        let trees: Vec<serde_json::Value> = self
            .trees(id)?
            .into_iter()
            .map(|(v, t, xml, valid)| serde_json::json!({"version": v, "turn": t, "valid": valid, "xml": xml}))
            .collect();
        let exchanges = self.exchanges(id)?;
        Ok(serde_json::json!({
            "session": s,
            "answers": self.answers(id)?,
            "trees": trees,
            "exchanges": exchanges,
            "outcomes": self.outcomes(id)?,
        }))
    }
}
