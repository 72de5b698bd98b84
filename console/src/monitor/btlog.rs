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

/// Why a log file cannot be opened at `path` as asked: a symbolic link never
/// (a log written through one lands where the link points), a file already
/// there only when `existing_ok` (`--btlog-overwrite`, `--btdb-append`).
pub fn refused(path: &Path, existing_ok: bool) -> Option<LogError> {
    let meta = std::fs::symlink_metadata(path).ok()?;
    if meta.file_type().is_symlink() {
        return Some(file_error(
            path,
            "a symbolic link; a log is not written through one",
        ));
    }
    match (existing_ok, meta.is_file()) {
        (true, true) => None,
        (true, false) => Some(file_error(path, "not a regular file")),
        (false, _) => Some(file_error(path, already_there(path))),
    }
}

/// The flag that lets a log file that is already there be used.
fn already_there(path: &Path) -> &'static str {
    match path.extension().and_then(|e| e.to_str()) {
        Some("btlog") => {
            "already exists; --btlog-overwrite (or [monitor] btlog_overwrite = true) replaces it"
        }
        _ => "already exists; --btdb-append (or [monitor] btdb_append = true) adds to it",
    }
}

/// Opens `path` for writing without following a symbolic link: a new file, or
/// with `overwrite` a regular file already there, emptied.
fn open_log(path: &Path, overwrite: bool) -> Result<std::fs::File, LogError> {
    use std::os::unix::fs::OpenOptionsExt;
    let mut o = std::fs::OpenOptions::new();
    o.write(true).custom_flags(libc::O_NOFOLLOW);
    if overwrite {
        o.create(true);
    } else {
        o.create_new(true);
    }
    let file = o.open(path).map_err(|e| {
        // Said as `refused` says it (O_NOFOLLOW's ELOOP, O_EXCL's EEXIST).
        refused(path, overwrite).unwrap_or_else(|| file_error(path, e))
    })?;
    if overwrite {
        let meta = file.metadata().map_err(|e| file_error(path, e))?;
        if !meta.is_file() {
            return Err(file_error(path, "not a regular file"));
        }
        file.set_len(0).map_err(|e| file_error(path, e))?;
    }
    Ok(file)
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
    /// With `overwrite`, each file that is already there is replaced, else it
    /// is refused.
    pub fn with_repairs(
        path: &Path,
        snapshot: &Snapshot,
        registered: Option<KnownLeaves>,
        overwrite: bool,
    ) -> Result<Relogged<FileLogger2>, LogError> {
        Ok(Relogged {
            log: FileLogger2::open(path, snapshot, overwrite)?,
            path: path.to_path_buf(),
            registered,
            repairs: 0,
            again: overwrite,
        })
    }

    /// A new file: one already at `path` (or a symbolic link) is refused.
    pub fn create(path: &Path, snapshot: &Snapshot) -> Result<FileLogger2, LogError> {
        FileLogger2::open(path, snapshot, false)
    }

    /// As `create`; with `overwrite`, a regular file already there is replaced.
    pub fn open(
        path: &Path,
        snapshot: &Snapshot,
        overwrite: bool,
    ) -> Result<FileLogger2, LogError> {
        if path.extension().and_then(|e| e.to_str()) != Some("btlog") {
            return Err(file_error(
                path,
                "the file extension must be .btlog (Groot2 opens only those)",
            ));
        }
        let xml = &snapshot.xml;
        let file = open_log(path, overwrite)?;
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
    /// A `.btlog` of a repair may replace one already there.
    again: bool,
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
    fn swapped(&mut self, doc: &Document, tree: &Tree, _carried: &[(u32, u32)]) {
        let n = self.repairs + 1;
        let overwrite = self.again;
        self.swap(doc, tree, |p, s| {
            FileLogger2::open(&super::settings::after_repair(p, n), s, overwrite)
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
    fn swapped(&mut self, doc: &Document, tree: &Tree, _carried: &[(u32, u32)]) {
        self.swap(doc, tree, |p, s| SqliteLogger::create(p, tree, s, true));
    }
}

/// BT.CPP's `SqliteLogger` tables, as its constructor creates them.
pub(super) const SCHEMA: [&str; 3] = [
    "CREATE TABLE IF NOT EXISTS Transitions (timestamp  INTEGER PRIMARY KEY NOT NULL, session_id INTEGER NOT NULL, node_uid   INTEGER NOT NULL, duration   INTEGER, state      INTEGER NOT NULL,extra_data VARCHAR );",
    "CREATE TABLE IF NOT EXISTS Nodes (session_id INTEGER NOT NULL, fullpath   VARCHAR, node_uid   INTEGER NOT NULL );",
    "CREATE TABLE IF NOT EXISTS Definitions (session_id INTEGER PRIMARY KEY AUTOINCREMENT, date       TEXT NOT NULL,xml_tree   TEXT NOT NULL);",
];

/// `SqliteLogger`: one `Definitions` row (the tree XML) and its `Nodes` per
/// run, `Transitions` with strictly increasing µs timestamps and the time each
/// node spent RUNNING. Each run (and each repaired tree) is a new session of
/// the same file.
pub struct SqliteLogger(Queue);

impl SqliteLogger {
    /// Appends a session with the repaired tree after each repair of the run;
    /// `append` as for [`SqliteLogger::create`].
    pub fn with_repairs(
        path: &Path,
        tree: &Tree,
        snapshot: &Snapshot,
        registered: Option<KnownLeaves>,
        append: bool,
    ) -> Result<Relogged<SqliteLogger>, LogError> {
        Ok(Relogged {
            log: SqliteLogger::create(path, tree, snapshot, append)?,
            path: path.to_path_buf(),
            registered,
            repairs: 0,
            again: true,
        })
    }

    /// A new database at `path`, or with `append` a session added to the one
    /// there. A symbolic link is refused, and a file already there without
    /// `append`.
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
        if !append {
            // Made here, so SQLite opens a file no one else had.
            drop(open_log(path, false)?);
        } else if let Some(e) = refused(path, true) {
            return Err(e);
        }
        // No URI names (`file:…?mode=…`), and never through a symbolic link.
        let flags = rusqlite::OpenFlags::SQLITE_OPEN_READ_WRITE
            | rusqlite::OpenFlags::SQLITE_OPEN_CREATE
            | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX
            | rusqlite::OpenFlags::SQLITE_OPEN_NOFOLLOW;
        let db =
            rusqlite::Connection::open_with_flags(path, flags).map_err(|e| file_error(path, e))?;
        let setup = || -> rusqlite::Result<i64> {
            for sql in SCHEMA {
                db.execute_batch(sql)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn snapshot() -> (Tree, Snapshot) {
        let doc = crate::bt::parse_document(
            r#"<root BTCPP_format="4"><BehaviorTree ID="T"><AlwaysSuccess/></BehaviorTree></root>"#,
            "t.xml",
        )
        .unwrap();
        let mut f = crate::bt::dry_run::ScriptedFactory::default();
        let (tree, _) = crate::bt::engine::build_tree(&doc, &mut f, Default::default()).unwrap();
        let snapshot = Snapshot::of(&doc, &tree, None);
        (tree, snapshot)
    }

    #[test]
    fn a_log_is_never_written_through_a_symbolic_link() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("notes.txt");
        std::fs::write(&target, b"keep me").unwrap();
        let (tree, snap) = snapshot();
        for name in ["run.btlog", "runs.db3"] {
            let link = dir.path().join(name);
            std::os::unix::fs::symlink(&target, &link).unwrap();
            let errors = if name.ends_with("btlog") {
                vec![
                    FileLogger2::open(&link, &snap, false).err(),
                    FileLogger2::open(&link, &snap, true).err(),
                ]
            } else {
                vec![
                    SqliteLogger::create(&link, &tree, &snap, false).err(),
                    SqliteLogger::create(&link, &tree, &snap, true).err(),
                ]
            };
            for e in errors {
                let e = e.expect("refused").to_string();
                assert_eq!(
                    e,
                    format!(
                        "{}: a symbolic link; a log is not written through one",
                        link.display()
                    )
                );
            }
        }
        assert_eq!(std::fs::read(&target).unwrap(), b"keep me");
    }

    #[test]
    fn a_file_already_there_is_refused_unless_told_to_replace_or_add_to_it() {
        let dir = tempfile::tempdir().unwrap();
        let (tree, snap) = snapshot();
        let btlog = dir.path().join("run.btlog");
        std::fs::write(&btlog, b"someone else's").unwrap();
        let e = FileLogger2::create(&btlog, &snap).err().expect("refused");
        assert!(
            e.to_string().contains("already exists; --btlog-overwrite"),
            "{e}"
        );
        assert_eq!(std::fs::read(&btlog).unwrap(), b"someone else's");
        let mut log = FileLogger2::open(&btlog, &snap, true).expect("replaced");
        log.finished();
        assert!(std::fs::read(&btlog)
            .unwrap()
            .starts_with(b"BTCPP4-FileLogger2\x01"));

        let btdb = dir.path().join("runs.db3");
        let mut first = SqliteLogger::create(&btdb, &tree, &snap, false).expect("new");
        first.finished();
        let e = SqliteLogger::create(&btdb, &tree, &snap, false)
            .err()
            .expect("refused");
        assert!(
            e.to_string().contains("already exists; --btdb-append"),
            "{e}"
        );
        let mut second = SqliteLogger::create(&btdb, &tree, &snap, true).expect("added to");
        second.finished();
        let db = rusqlite::Connection::open(&btdb).unwrap();
        let sessions: i64 = db
            .query_row("SELECT COUNT(*) FROM Definitions", [], |r| r.get(0))
            .unwrap();
        assert_eq!(sessions, 2, "the refused open left the database as it was");
    }
}
