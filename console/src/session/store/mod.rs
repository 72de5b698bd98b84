//! The session store: one SQLite file (WAL) of sessions, their event streams,
//! the dialogue's questions and answers, trees, LLM exchanges and run records,
//! opened by every command and resumed from after any stop.

use rusqlite::{params, Connection, OptionalExtension};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

mod dialogue;
mod events;
mod records;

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
    /// A store an older build wrote (`user_version` 0), opened read-only so
    /// it is not migrated: its recovery rounds are counted up as they are read.
    rounds_from_zero: bool,
}

/// `PRAGMA user_version` of a store whose recovery events (`RECOVERY_DECIDED`,
/// `ACCEPT_REPAIR`) count rounds from 1; a store at 0 was written by a build
/// that counted them from 0, and is migrated when opened for writing.
const ROUNDS_FROM_ONE: i64 = 1;
/// The events that carry a recovery round.
const ROUND_EVENTS: &str = "('RECOVERY_DECIDED', 'ACCEPT_REPAIR')";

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
        let version: i64 = conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(|source| StoreError::Sql {
                file: file.clone(),
                source,
            })?;
        Ok(Some(Store {
            conn: Mutex::new(conn),
            file,
            rounds_from_zero: version < ROUNDS_FROM_ONE,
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
        rounds_from_one(&conn, &file)?;
        Ok(Store {
            conn: Mutex::new(conn),
            file,
            rounds_from_zero: false,
        })
    }

    pub(super) fn c(&self) -> MutexGuard<'_, Connection> {
        self.conn.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(super) fn sql(&self, source: rusqlite::Error) -> StoreError {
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

    /// Every session, newest first (as the browser and `sessions list` show them).
    pub fn sessions(&self) -> Result<Vec<SessionRow>, StoreError> {
        let conn = self.c();
        let mut st = conn
            .prepare(&format!(
                "SELECT {SESSION_COLUMNS} FROM sessions ORDER BY CAST(created AS REAL) DESC, rowid DESC"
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
}

/// A store an older build wrote counted recovery rounds from 0 in its
/// events: they are counted from 1 once, in one transaction with the marker
/// (`user_version`), so a resumed session finds its recorded words by the
/// round the stream and the screens name.
fn rounds_from_one(conn: &Connection, file: &str) -> Result<(), StoreError> {
    let sql = |source| StoreError::Sql {
        file: file.to_string(),
        source,
    };
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .map_err(sql)?;
    if version >= ROUNDS_FROM_ONE {
        return Ok(());
    }
    let tx = conn.unchecked_transaction().map_err(sql)?;
    let rows: Vec<(i64, String)> = {
        let mut st = tx
            .prepare(&format!(
                "SELECT rowid, json FROM events WHERE event IN {ROUND_EVENTS}"
            ))
            .map_err(sql)?;
        let rows = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
            .map_err(sql)?;
        rows.collect::<Result<_, _>>().map_err(sql)?
    };
    for (rowid, json) in rows {
        let Some(counted) = round_counted_up(&json) else {
            continue;
        };
        tx.execute(
            "UPDATE events SET json = ?2 WHERE rowid = ?1",
            params![rowid, counted],
        )
        .map_err(sql)?;
    }
    tx.pragma_update(None, "user_version", ROUNDS_FROM_ONE)
        .map_err(sql)?;
    tx.commit().map_err(sql)
}

/// A recorded recovery event with its `round` one higher (None when it has
/// none to count up).
fn round_counted_up(json: &str) -> Option<String> {
    let mut v: serde_json::Value = serde_json::from_str(json).ok()?;
    let kind = v.get("event")?.as_str()?;
    if !ROUND_EVENTS.contains(&format!("'{kind}'")) {
        return None;
    }
    let round = v.get("round")?.as_u64()?;
    v["round"] = serde_json::Value::from(round.saturating_add(1));
    Some(stored_json(&v.to_string()))
}

fn rand_suffix() -> u16 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(0);
    h.finish() as u16
}

/// JSON as the store keeps it: the session's secrets redacted (a server that
/// echoes a key), the characters a terminal acts on escaped (as JSON escapes,
/// so the value is the same), so what `sessions export` prints is safe as it is.
fn stored_json(json: &str) -> String {
    crate::secrets::for_terminal(json).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::event::{Event, SessionEvent};

    /// A session of a store an older build wrote: its `RECOVERY_DECIDED`
    /// counted from 0, no `user_version`.
    fn old_store(path: &Path) -> String {
        let store = Store::open(path).unwrap();
        let id = store.create_session("Make a smoothie", "").unwrap();
        let conn = store.c();
        for (seq, round) in [(1, 0), (2, 1)] {
            conn.execute(
                "INSERT INTO events (session, stream, seq, event, json) VALUES (?1, 1, ?2, 'RECOVERY_DECIDED', ?3)",
                params![
                    id,
                    seq,
                    format!("{{\"event\":\"RECOVERY_DECIDED\",\"round\":{round},\"decision\":\"accept\",\"version\":{},\"by\":\"operator\"}}", seq + 3)
                ],
            )
            .unwrap();
        }
        conn.pragma_update(None, "user_version", 0).unwrap();
        id
    }

    fn rounds(store: &Store, id: &str) -> Vec<u32> {
        store
            .events(id)
            .unwrap()
            .into_iter()
            .filter_map(|e| match e {
                Event::Session(SessionEvent::RecoveryDecided { round, .. }) => Some(round),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn an_older_builds_rounds_from_zero_are_read_from_one_migrated_once() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sessions.sqlite");
        let id = old_store(&path);
        // Read-only: counted up as read, the file untouched.
        let ro = Store::open_read_only(&path).unwrap().unwrap();
        assert_eq!(rounds(&ro, &id), [1, 2]);
        drop(ro);
        // Opened for writing: migrated, and only once.
        for _ in 0..2 {
            let store = Store::open(&path).unwrap();
            assert_eq!(rounds(&store, &id), [1, 2]);
        }
        let ro = Store::open_read_only(&path).unwrap().unwrap();
        assert_eq!(rounds(&ro, &id), [1, 2]);
        // A new store is marked from the start: what it records stays as is.
        let fresh = Store::open(&dir.path().join("new.sqlite")).unwrap();
        let id = fresh.create_session("Make a smoothie", "").unwrap();
        let e = Event::Session(SessionEvent::RecoveryDecided {
            round: 1,
            decision: "accept".into(),
            version: 4,
            by: "operator".into(),
            why: None,
        });
        fresh.write_events(&id, 1, &[(1, &e)]).unwrap();
        drop(fresh);
        let fresh = Store::open(&dir.path().join("new.sqlite")).unwrap();
        assert_eq!(rounds(&fresh, &id), [1]);
    }
}
