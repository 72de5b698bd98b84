use super::event::{Event, SessionEvent};
use crate::dialogue::{AnswerStatus, Answered, By, DialogueEvent, Question};
use crate::llm::Exchange;
use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("session store {file}: {source}{}", write_hint(source))]
    Sql {
        file: String,
        source: rusqlite::Error,
    },
    #[error("session store {file}: {message}")]
    Other { file: String, message: String },
    #[error("no session {0} in the store")]
    NoSession(String),
}

/// SQLite says "disk I/O error" when a write hits a file-size limit and
/// "database or disk is full" on ENOSPC; both mean nothing more can be stored.
fn write_hint(e: &rusqlite::Error) -> &'static str {
    use rusqlite::ffi;
    match e {
        rusqlite::Error::SqliteFailure(f, _)
            if f.code == rusqlite::ErrorCode::DiskFull
                || matches!(
                    f.extended_code,
                    ffi::SQLITE_IOERR_WRITE | ffi::SQLITE_IOERR_FSYNC | ffi::SQLITE_IOERR_TRUNCATE
                ) =>
        {
            " (a write failed: the disk is full or a file-size limit is reached)"
        }
        _ => "",
    }
}

/// `$XDG_DATA_HOME/moa-console/sessions.sqlite` (else `~/.local/share/...`).
pub fn default_path() -> PathBuf {
    crate::exec::record::default_path().with_file_name("sessions.sqlite")
}

#[derive(Debug, Clone, Serialize)]
pub struct SessionRow {
    pub id: String,
    pub created: String,
    pub instruction: String,
    pub status: String,
    pub rho: Option<f64>,
    pub tree_path: Option<String>,
    /// The session config file it last ran with (resume from the console).
    pub config_path: Option<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct AnswerRow {
    pub turn: u32,
    pub label: String,
    pub question: String,
    pub by: String,
    pub text: String,
    /// proposed, confirmed, edited, rejected (proxy answers); given (operator).
    pub status: String,
}

/// One connection behind a mutex: the LLM recorder writes from plugin threads.
pub struct Store {
    conn: Mutex<Connection>,
    file: String,
}

const SESSION_COLUMNS: &str = "id, created, instruction, status, rho, tree_path, config_path";

fn session_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<SessionRow> {
    Ok(SessionRow {
        id: r.get(0)?,
        created: r.get(1)?,
        instruction: r.get(2)?,
        status: r.get(3)?,
        rho: r.get(4)?,
        tree_path: r.get(5)?,
        config_path: r.get(6)?,
    })
}

const SCHEMA: &str = "
CREATE TABLE IF NOT EXISTS sessions (
    id TEXT PRIMARY KEY, created TEXT NOT NULL, instruction TEXT NOT NULL,
    config TEXT NOT NULL, status TEXT NOT NULL, rho REAL, tree_path TEXT);
CREATE TABLE IF NOT EXISTS turns (
    session TEXT NOT NULL, turn INTEGER NOT NULL, questions INTEGER NOT NULL,
    proxy INTEGER NOT NULL, rho REAL NOT NULL, PRIMARY KEY (session, turn));
CREATE TABLE IF NOT EXISTS questions (
    session TEXT NOT NULL, turn INTEGER NOT NULL, label TEXT NOT NULL, text TEXT NOT NULL,
    PRIMARY KEY (session, turn, label));
CREATE TABLE IF NOT EXISTS answers (
    session TEXT NOT NULL, turn INTEGER NOT NULL, label TEXT NOT NULL, by TEXT NOT NULL,
    text TEXT NOT NULL, status TEXT NOT NULL, at TEXT NOT NULL,
    PRIMARY KEY (session, turn, label, by));
CREATE TABLE IF NOT EXISTS trees (
    session TEXT NOT NULL, version INTEGER NOT NULL, turn INTEGER NOT NULL, xml TEXT NOT NULL,
    valid INTEGER NOT NULL, PRIMARY KEY (session, version));
CREATE TABLE IF NOT EXISTS outcomes (
    session TEXT NOT NULL, run TEXT NOT NULL, seed INTEGER NOT NULL, tree TEXT NOT NULL,
    uid INTEGER NOT NULL, action_id TEXT NOT NULL, policy TEXT NOT NULL, success INTEGER NOT NULL,
    outcome TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS events (
    session TEXT NOT NULL, stream INTEGER NOT NULL, seq INTEGER NOT NULL, event TEXT NOT NULL,
    json TEXT NOT NULL, PRIMARY KEY (session, stream, seq));
CREATE TABLE IF NOT EXISTS recordings (
    session TEXT NOT NULL, run INTEGER NOT NULL, seed INTEGER NOT NULL, kind TEXT NOT NULL,
    path TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS exchanges (
    session TEXT NOT NULL, seq INTEGER NOT NULL, model TEXT NOT NULL, request TEXT NOT NULL,
    reply TEXT NOT NULL, latency_ms REAL NOT NULL, prompt_tokens INTEGER,
    completion_tokens INTEGER, PRIMARY KEY (session, seq));
";

fn now() -> String {
    // Seconds since the epoch: sortable, no time-zone crate needed.
    let d = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    format!("{}.{:03}", d.as_secs(), d.subsec_millis())
}

impl Store {
    /// For reading only (`sessions list`, `show`, `export`): None when there is no
    /// store yet, which is then not created; nothing is written.
    pub fn open_read_only(path: &Path) -> Result<Option<Store>, StoreError> {
        if !path.exists() {
            return Ok(None);
        }
        let file = path.display().to_string();
        let conn = Connection::open_with_flags(
            path,
            rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|source| StoreError::Sql {
            file: file.clone(),
            source,
        })?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(|source| StoreError::Sql {
                file: file.clone(),
                source,
            })?;
        Ok(Some(Store {
            conn: Mutex::new(conn),
            file,
        }))
    }

    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let file = path.display().to_string();
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| StoreError::Other {
                file: file.clone(),
                message: match dir.ancestors().find(|a| a.is_file()) {
                    Some(f) => format!(
                        "cannot create its folder {}: {} is a file, not a folder",
                        dir.display(),
                        f.display()
                    ),
                    None => format!("cannot create its folder {}: {e}", dir.display()),
                },
            })?;
        }
        let sql = |source| StoreError::Sql {
            file: file.clone(),
            source,
        };
        let conn = Connection::open(path).map_err(sql)?;
        // Answers, prompts and replies are the operator's only (SQLite gives its
        // -wal and -shm files the database's mode).
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600)).map_err(
                |e| StoreError::Other {
                    file: file.clone(),
                    message: e.to_string(),
                },
            )?;
        }
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(sql)?;
        // Every statement is its own transaction, synced: a killed console loses nothing
        // it has acknowledged.
        conn.pragma_update(None, "synchronous", "FULL")
            .map_err(sql)?;
        conn.busy_timeout(std::time::Duration::from_secs(5))
            .map_err(sql)?;
        conn.execute_batch(SCHEMA).map_err(sql)?;
        // Stores written before the console recorded config paths gain the column.
        let has_path: bool = conn
            .prepare("SELECT 1 FROM pragma_table_info('sessions') WHERE name = 'config_path'")
            .and_then(|mut st| st.exists([]))
            .map_err(sql)?;
        if !has_path {
            conn.execute_batch("ALTER TABLE sessions ADD COLUMN config_path TEXT")
                .map_err(sql)?;
        }
        // And those written before they recorded a run's options.
        let has_options: bool = conn
            .prepare("SELECT 1 FROM pragma_table_info('sessions') WHERE name = 'run_options'")
            .and_then(|mut st| st.exists([]))
            .map_err(sql)?;
        if !has_options {
            conn.execute_batch("ALTER TABLE sessions ADD COLUMN run_options TEXT")
                .map_err(sql)?;
        }
        Ok(Store {
            conn: Mutex::new(conn),
            file,
        })
    }

    fn c(&self) -> MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn sql(&self, source: rusqlite::Error) -> StoreError {
        StoreError::Sql {
            file: self.file.clone(),
            source,
        }
    }

    pub fn create_session(&self, instruction: &str, config: &str) -> Result<String, StoreError> {
        let id = format!(
            "s{}-{:04x}",
            now().replace('.', ""),
            std::process::id() as u16 ^ rand_suffix()
        );
        self.c()
            .execute(
                "INSERT INTO sessions (id, created, instruction, config, status) VALUES (?1, ?2, ?3, ?4, 'planning')",
                params![id, now(), instruction, config],
            )
            .map_err(|e| self.sql(e))?;
        Ok(id)
    }

    pub fn session(&self, id: &str) -> Result<SessionRow, StoreError> {
        self.c()
            .query_row(
                &format!("SELECT {SESSION_COLUMNS} FROM sessions WHERE id = ?1"),
                params![id],
                session_row,
            )
            .optional()
            .map_err(|e| self.sql(e))?
            .ok_or_else(|| StoreError::NoSession(id.into()))
    }

    pub fn sessions(&self) -> Result<Vec<SessionRow>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(&format!(
                "SELECT {SESSION_COLUMNS} FROM sessions ORDER BY created"
            ))
            .map_err(|e| self.sql(e))?;
        let rows = st.query_map([], session_row).map_err(|e| self.sql(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sql(e))
    }

    /// The config file the session runs with (absolute), for resuming it later.
    pub fn set_config_path(&self, id: &str, path: &Path) -> Result<(), StoreError> {
        let path = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        self.c()
            .execute(
                "UPDATE sessions SET config_path = ?2 WHERE id = ?1",
                params![id, path.display().to_string()],
            )
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    /// How the session's first `run` ran (JSON: its output folder, runs,
    /// seed, clock, outcome record and monitors), kept for every resume.
    pub fn set_run_options(&self, id: &str, json: &str) -> Result<(), StoreError> {
        self.c()
            .execute(
                "UPDATE sessions SET run_options = ?2 WHERE id = ?1 AND run_options IS NULL",
                params![id, json],
            )
            .map_err(|e| self.sql(e))?;
        Ok(())
    }

    pub fn run_options(&self, id: &str) -> Result<Option<String>, StoreError> {
        self.c()
            .query_row(
                "SELECT run_options FROM sessions WHERE id = ?1",
                params![id],
                |r| r.get(0),
            )
            .optional()
            .map(Option::flatten)
            .map_err(|e| self.sql(e))
    }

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

fn rand_suffix() -> u16 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(0);
    h.finish() as u16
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

/// JSON as the store keeps it: the session's secrets redacted (a server that
/// echoes a key), the characters a terminal acts on escaped (as JSON escapes,
/// so the value is the same), so what `sessions export` prints is safe as it is.
fn stored_json(json: &str) -> String {
    crate::secrets::for_terminal(json).into_owned()
}
