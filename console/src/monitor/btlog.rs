//! BT.CPP's log files, written as its loggers write them: `FileLogger2`'s
//! `.btlog` (Groot2 replays these) and `SqliteLogger`'s `.db3`/`.btdb`. Each
//! file is written by a thread of its own; the control loop only queues the
//! transitions.

use super::groot2::layout::{self, Snapshot};
use super::groot2::protocol::status_code;
use crate::bt::engine::{NodeEvent, Status, Tree};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::Document;
use crate::exec::{ExecEvent, Observer, RunItem};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{SystemTime, UNIX_EPOCH};

#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {why}")]
    File { path: String, why: String },
}

fn file_error(path: &Path, why: impl std::fmt::Display) -> LogError {
    LogError::File {
        path: path.display().to_string(),
        why: why.to_string(),
    }
}

fn now_us() -> i64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as i64)
}

/// One status change as the loggers see it: (µs since the epoch, uid, from, to).
type Change = (i64, u16, Status, Status);

/// Moves a run's transitions to a writer thread.
struct Queue {
    tx: Option<mpsc::Sender<Change>>,
    writer: Option<JoinHandle<()>>,
}

impl Queue {
    fn push(&self, item: &RunItem) {
        let RunItem::Exec(s) = item else { return };
        if let ExecEvent::Node(NodeEvent::Transition { uid, from, to, .. }) = &s.event {
            if let (Some(tx), Ok(uid)) = (&self.tx, u16::try_from(*uid)) {
                let _ = tx.send((now_us(), uid, *from, *to));
            }
        }
    }

    fn finish(&mut self) {
        // Closing the channel ends the writer after it wrote what is queued.
        self.tx = None;
        if let Some(w) = self.writer.take() {
            let _ = w.join();
        }
    }
}

impl Drop for Queue {
    fn drop(&mut self) {
        self.finish();
    }
}

/// `FileLogger2`: "BTCPP4-FileLogger2", protocol 1, the tree XML with its
/// length, the first timestamp, then 9 bytes per transition.
pub struct FileLogger2(Queue);

impl FileLogger2 {
    /// Goes on in `name.repairN.btlog` after each repair of the run (a file
    /// holds one tree), with the repaired tree's XML; `registered` as for the
    /// first file's snapshot.
    pub fn with_repairs(
        path: &Path,
        snapshot: &Snapshot,
        registered: Option<KnownLeaves>,
    ) -> Result<Relogged<FileLogger2>, LogError> {
        Ok(Relogged {
            log: FileLogger2::create(path, snapshot)?,
            path: path.to_path_buf(),
            registered,
            repairs: 0,
        })
    }

    pub fn create(path: &Path, snapshot: &Snapshot) -> Result<FileLogger2, LogError> {
        if path.extension().and_then(|e| e.to_str()) != Some("btlog") {
            return Err(file_error(
                path,
                "the file extension must be .btlog (Groot2 opens only those)",
            ));
        }
        let xml = &snapshot.xml;
        let file = std::fs::File::create(path).map_err(|e| file_error(path, e))?;
        let mut out = std::io::BufWriter::new(file);
        let first = now_us();
        let head = (|| {
            out.write_all(b"BTCPP4-FileLogger2")?;
            out.write_all(&[1])?;
            out.write_all(&(xml.len() as i32).to_le_bytes())?;
            out.write_all(xml.as_bytes())?;
            out.write_all(&first.to_le_bytes())?;
            out.flush()
        })();
        head.map_err(|e| file_error(path, e))?;
        let (tx, rx) = mpsc::channel::<Change>();
        let shown = path.display().to_string();
        let writer = std::thread::Builder::new()
            .name("btlog".into())
            .spawn(move || {
                for (t, uid, _, to) in rx {
                    let mut rec = [0u8; 9];
                    rec[..6].copy_from_slice(&((t - first).max(0) as u64).to_le_bytes()[..6]);
                    rec[6..8].copy_from_slice(&uid.to_le_bytes());
                    rec[8] = status_code(to);
                    if let Err(e) = out.write_all(&rec) {
                        tracing::error!("{shown}: {e}; the log stops here");
                        return;
                    }
                }
                if let Err(e) = out.flush() {
                    tracing::error!("{shown}: {e}");
                }
            })
            .map_err(|e| file_error(path, e))?;
        Ok(FileLogger2(Queue {
            tx: Some(tx),
            writer: Some(writer),
        }))
    }
}

impl Observer for FileLogger2 {
    fn item(&mut self, item: &RunItem) {
        self.0.push(item);
    }
    fn finished(&mut self) {
        self.0.finish();
    }
}

/// A log that starts again with the repaired tree when a repair swaps it in:
/// a new `.btlog` file, or a new session of the same `.btdb`.
pub struct Relogged<L> {
    log: L,
    path: PathBuf,
    registered: Option<KnownLeaves>,
    repairs: u32,
}

impl<L: Observer> Relogged<L> {
    fn swap(
        &mut self,
        doc: &Document,
        tree: &Tree,
        open: impl FnOnce(&Path, &Snapshot) -> Result<L, LogError>,
    ) {
        self.log.finished();
        self.repairs += 1;
        let snapshot = Snapshot::of(doc, tree, self.registered.as_ref());
        match open(&self.path, &snapshot) {
            Ok(log) => self.log = log,
            Err(e) => tracing::error!("{e}; the log of the repaired tree is not written"),
        }
    }
}

impl Observer for Relogged<FileLogger2> {
    fn item(&mut self, item: &RunItem) {
        self.log.item(item);
    }
    fn finished(&mut self) {
        self.log.finished();
    }
    fn swapped(&mut self, doc: &Document, tree: &Tree) {
        let n = self.repairs + 1;
        self.swap(doc, tree, |p, s| {
            FileLogger2::create(&super::settings::after_repair(p, n), s)
        });
    }
}

impl Observer for Relogged<SqliteLogger> {
    fn item(&mut self, item: &RunItem) {
        self.log.item(item);
    }
    fn finished(&mut self) {
        self.log.finished();
    }
    fn swapped(&mut self, doc: &Document, tree: &Tree) {
        self.swap(doc, tree, |p, s| SqliteLogger::create(p, tree, s, true));
    }
}

/// BT.CPP's `SqliteLogger` tables, as its constructor creates them.
const SCHEMA: [&str; 3] = [
    "CREATE TABLE IF NOT EXISTS Transitions (timestamp  INTEGER PRIMARY KEY NOT NULL, session_id INTEGER NOT NULL, node_uid   INTEGER NOT NULL, duration   INTEGER, state      INTEGER NOT NULL,extra_data VARCHAR );",
    "CREATE TABLE IF NOT EXISTS Nodes (session_id INTEGER NOT NULL, fullpath   VARCHAR, node_uid   INTEGER NOT NULL );",
    "CREATE TABLE IF NOT EXISTS Definitions (session_id INTEGER PRIMARY KEY AUTOINCREMENT, date       TEXT NOT NULL,xml_tree   TEXT NOT NULL);",
];

/// `SqliteLogger`: one `Definitions` row (the tree XML) and its `Nodes` per
/// run, `Transitions` with strictly increasing µs timestamps and the time each
/// node spent RUNNING. Runs append to the same file unless `append` is false.
pub struct SqliteLogger(Queue);

impl SqliteLogger {
    /// Appends a session with the repaired tree after each repair of the run.
    pub fn with_repairs(
        path: &Path,
        tree: &Tree,
        snapshot: &Snapshot,
        registered: Option<KnownLeaves>,
    ) -> Result<Relogged<SqliteLogger>, LogError> {
        Ok(Relogged {
            log: SqliteLogger::create(path, tree, snapshot, true)?,
            path: path.to_path_buf(),
            registered,
            repairs: 0,
        })
    }

    pub fn create(
        path: &Path,
        tree: &Tree,
        snapshot: &Snapshot,
        append: bool,
    ) -> Result<SqliteLogger, LogError> {
        let ext = path.extension().and_then(|e| e.to_str());
        if !matches!(ext, Some("db3" | "btdb")) {
            return Err(file_error(path, "the file extension must be .db3 or .btdb"));
        }
        let xml = &snapshot.xml;
        let db = rusqlite::Connection::open(path).map_err(|e| file_error(path, e))?;
        let setup = || -> rusqlite::Result<i64> {
            for sql in SCHEMA {
                db.execute_batch(sql)?;
            }
            if !append {
                db.execute_batch(
                    "DELETE from Transitions; DELETE from Definitions; DELETE from Nodes;",
                )?;
            }
            db.execute(
                "INSERT into Definitions (date, xml_tree) VALUES (datetime('now','localtime'),?);",
                [xml],
            )?;
            let session: i64 = db.query_row(
                "SELECT MAX(session_id) FROM Definitions LIMIT 1;",
                [],
                |r| r.get(0),
            )?;
            let tx = db.unchecked_transaction()?;
            for uid in layout::status_order(&snapshot.instances) {
                tx.execute(
                    "INSERT INTO Nodes VALUES (?, ?, ?)",
                    rusqlite::params![session, tree.path(uid), uid],
                )?;
            }
            tx.commit()?;
            Ok(session)
        };
        let session = setup().map_err(|e| file_error(path, e))?;
        let (tx, rx) = mpsc::channel::<Change>();
        let shown: PathBuf = path.to_path_buf();
        let writer = std::thread::Builder::new()
            .name("btdb".into())
            .spawn(move || {
                if let Err(e) = write_transitions(&db, session, rx) {
                    tracing::error!("{}: {e}; the log stops here", shown.display());
                }
                let _ = db.execute_batch("PRAGMA optimize;");
            })
            .map_err(|e| file_error(path, e))?;
        Ok(SqliteLogger(Queue {
            tx: Some(tx),
            writer: Some(writer),
        }))
    }
}

/// Writes what arrives, a transaction per batch that is waiting.
fn write_transitions(
    db: &rusqlite::Connection,
    session: i64,
    rx: mpsc::Receiver<Change>,
) -> rusqlite::Result<()> {
    let mut last = i64::MIN;
    let mut started: std::collections::HashMap<u16, i64> = std::collections::HashMap::new();
    while let Ok(first) = rx.recv() {
        let tx = db.unchecked_transaction()?;
        let mut stmt = tx.prepare_cached("INSERT INTO Transitions VALUES (?, ?, ?, ?, ?, ?)")?;
        for (t, uid, from, to) in std::iter::once(first).chain(rx.try_iter()) {
            // BT.CPP's timestamps are a primary key: strictly increasing.
            last = t.max(last.saturating_add(1));
            let mut duration = 0;
            if from == Status::Idle && to == Status::Running {
                started.insert(uid, last);
            }
            if from == Status::Running && to != Status::Running {
                duration = last - started.get(&uid).copied().unwrap_or(0);
            }
            stmt.execute(rusqlite::params![
                last,
                session,
                uid,
                duration,
                status_code(to),
                ""
            ])?;
        }
        drop(stmt);
        tx.commit()?;
    }
    Ok(())
}

impl Observer for SqliteLogger {
    fn item(&mut self, item: &RunItem) {
        self.0.push(item);
    }
    fn finished(&mut self) {
        self.0.finish();
    }
}
