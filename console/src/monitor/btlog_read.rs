//! BT.CPP's log files read back: `FileLogger2`'s `.btlog` and `SqliteLogger`'s
//! `.db3`/`.btdb`, whoever wrote them (BT.CPP, behaviortreepy, our own
//! `--btlog`/`--btdb`), as the execution events `exec --json` emits: a
//! `RUN_STARTED` with the node table of the file's tree XML, a `TRANSITION` per
//! recorded status change at its time, a `RUN_ENDED`. A database gives one run
//! per session. Everything the file declares is checked against a bound before
//! anything is allocated for it; each error is one line naming the file and where.

use super::btlog::LogError;
use crate::bt::engine::{Category, NodeEvent, Status};
use crate::bt::{Document, ExplicitTag, Node, NodeForm};
use crate::exec::{ExecEvent, LoopStats, NodeRow, Stamped};
use std::collections::{HashMap, HashSet};
use std::io::Read;
use std::path::Path;

/// The most tree XML a file may declare (BT.CPP's own trees are kilobytes).
pub const MAX_XML: u64 = 16 << 20;
/// The most transitions one file may hold (all sessions of a database).
pub const MAX_TRANSITIONS: u64 = 2_000_000;
/// The most sessions (trees) of one database.
pub const MAX_SESSIONS: u64 = 10_000;

const MAGIC: &[u8] = b"BTCPP4-FileLogger2";
/// Magic, protocol byte, XML length.
const HEAD: u64 = MAGIC.len() as u64 + 1 + 4;
const RECORD: u64 = 9;

fn err(path: &Path, why: impl std::fmt::Display) -> LogError {
    LogError::File {
        path: path.display().to_string(),
        why: why.to_string(),
    }
}

/// The file's runs as execution events, by its extension: `.btlog`, or `.db3`
/// and `.btdb`.
pub fn read(path: &Path) -> Result<Vec<Stamped>, LogError> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("btlog") => read_btlog(path),
        Some("db3" | "btdb") => read_btdb(path),
        _ => Err(err(path, "not a BT.CPP log (.btlog, .db3 or .btdb)")),
    }
}

/// A tree read from a log's XML: its node table and each uid's row.
struct LogTree {
    rows: Vec<NodeRow>,
    index: HashMap<u32, usize>,
}

/// What became of one run's transitions so far: each node's last status.
struct Run<'a> {
    tree: &'a LogTree,
    last: Vec<Status>,
    out: Vec<Stamped>,
    t: f64,
}

impl<'a> Run<'a> {
    fn start(tree: &'a LogTree, file: &Path, robot: &str) -> Run<'a> {
        let started = ExecEvent::RunStarted {
            tree: file.display().to_string(),
            seed: 0,
            robot: robot.to_string(),
            rate_hz: 0.0,
            time_scale: 1.0,
            nodes: tree.rows.clone(),
            version: 0,
            continues: None,
        };
        Run {
            tree,
            last: vec![Status::Idle; tree.rows.len()],
            out: vec![Stamped {
                t: 0.0,
                event: started,
            }],
            t: 0.0,
        }
    }

    /// One recorded change; `at` says where it is in the file when it is wrong.
    fn push(&mut self, t: f64, uid: i64, code: i64, at: &dyn Fn() -> String) -> Result<(), String> {
        let Some(&i) = u32::try_from(uid)
            .ok()
            .and_then(|u| self.tree.index.get(&u))
        else {
            return Err(format!("{}: uid {uid} is not in the tree", at()));
        };
        let Some(to) = status(code) else {
            return Err(format!(
                "{}: status {code} is not a BT.CPP status (0-4)",
                at()
            ));
        };
        let row = &self.tree.rows[i];
        let from = std::mem::replace(&mut self.last[i], to);
        self.t = t.max(self.t);
        self.out.push(Stamped {
            t: self.t,
            event: ExecEvent::Node(NodeEvent::Transition {
                uid: row.uid,
                id: row.id.clone(),
                from,
                to,
            }),
        });
        Ok(())
    }

    /// The run's end: what its root last returned (IDLE when it never did).
    fn end(mut self) -> Vec<Stamped> {
        let root = self.tree.rows.iter().position(|r| r.parent.is_none());
        let status = root.map_or(Status::Idle, |i| {
            let mut status = Status::Idle;
            for s in &self.out {
                if let ExecEvent::Node(NodeEvent::Transition { uid, to, .. }) = &s.event {
                    if *uid == self.tree.rows[i].uid && *to != Status::Idle {
                        status = *to;
                    }
                }
            }
            status
        });
        self.out.push(Stamped {
            t: self.t,
            event: ExecEvent::RunEnded {
                status,
                stopped: false,
                ticks: 0,
                sim_time_s: self.t,
                wall_time_s: self.t,
                loop_stats: LoopStats::default(),
            },
        });
        self.out
    }
}

/// BT.CPP's status codes (`groot2_protocol.h`, the loggers).
fn status(code: i64) -> Option<Status> {
    Some(match code {
        0 => Status::Idle,
        1 => Status::Running,
        2 => Status::Success,
        3 => Status::Failure,
        4 => Status::Skipped,
        _ => return None,
    })
}

/// `FileLogger2`: magic, protocol 1, u32 XML length, the XML, the first
/// timestamp (µs, u64), then 9-byte records (u48 µs offset, u16 uid, u8 status).
fn read_btlog(path: &Path) -> Result<Vec<Stamped>, LogError> {
    let mut file = std::fs::File::open(path).map_err(|e| err(path, e))?;
    let size = file.metadata().map_err(|e| err(path, e))?.len();
    let mut head = [0u8; HEAD as usize];
    file.read_exact(&mut head).map_err(|_| {
        err(
            path,
            format!("{size} bytes: shorter than a FileLogger2 header ({HEAD} bytes)"),
        )
    })?;
    if &head[..MAGIC.len()] != MAGIC {
        return Err(err(
            path,
            "byte 0: not a FileLogger2 log (no \"BTCPP4-FileLogger2\")",
        ));
    }
    let protocol = head[MAGIC.len()];
    if protocol != 1 {
        return Err(err(
            path,
            format!("byte {}: protocol {protocol}; only 1 is known", MAGIC.len()),
        ));
    }
    let at = MAGIC.len() as u64 + 1;
    let n = u32::from_le_bytes(head[at as usize..].try_into().expect("4 bytes")) as u64;
    if n > MAX_XML {
        return Err(err(
            path,
            format!("byte {at}: the tree XML declares {n} bytes; at most {MAX_XML}"),
        ));
    }
    if HEAD + n + 8 > size {
        return Err(err(path, format!("byte {at}: the tree XML declares {n} bytes, the file ends before it and the first timestamp ({size} bytes)")));
    }
    let mut xml = vec![0u8; n as usize];
    file.read_exact(&mut xml).map_err(|e| err(path, e))?;
    let xml = String::from_utf8(xml).map_err(|e| {
        err(
            path,
            format!(
                "byte {}: the tree XML is not UTF-8 ({e})",
                HEAD + e.utf8_error().valid_up_to() as u64
            ),
        )
    })?;
    let tree = log_tree(path, &xml, &format!("the tree XML at byte {HEAD}"))?;
    let mut first = [0u8; 8];
    file.read_exact(&mut first).map_err(|e| err(path, e))?;
    let start = HEAD + n + 8;
    let rest = size - start;
    if rest / RECORD > MAX_TRANSITIONS {
        return Err(err(
            path,
            format!(
                "byte {start}: {} transitions; at most {MAX_TRANSITIONS}",
                rest / RECORD
            ),
        ));
    }
    if !rest.is_multiple_of(RECORD) {
        let cut = start + rest / RECORD * RECORD;
        return Err(err(
            path,
            format!(
                "byte {cut}: truncated: a transition of {} bytes, not {RECORD}",
                rest % RECORD
            ),
        ));
    }
    let mut records = Vec::with_capacity(rest as usize);
    file.take(rest)
        .read_to_end(&mut records)
        .map_err(|e| err(path, e))?;
    if records.len() as u64 != rest {
        return Err(err(
            path,
            format!(
                "byte {}: the file changed while it was read",
                start + records.len() as u64
            ),
        ));
    }
    let mut run = Run::start(&tree, path, "BT.CPP's FileLogger2");
    for (k, r) in records.chunks_exact(RECORD as usize).enumerate() {
        let mut us = [0u8; 8];
        us[..6].copy_from_slice(&r[..6]);
        let t = u64::from_le_bytes(us) as f64 / 1e6;
        let uid = u16::from_le_bytes([r[6], r[7]]) as i64;
        let at = || format!("byte {}: transition {}", start + k as u64 * RECORD, k + 1);
        run.push(t, uid, r[8] as i64, &at)
            .map_err(|why| err(path, why))?;
    }
    Ok(run.end())
}

/// `SqliteLogger`: each `Definitions` row a run (its tree XML), its
/// `Transitions` in timestamp order, times from its first one.
fn read_btdb(path: &Path) -> Result<Vec<Stamped>, LogError> {
    if !path.is_file() {
        return Err(err(path, "no such file"));
    }
    let flags =
        rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY | rusqlite::OpenFlags::SQLITE_OPEN_NO_MUTEX;
    let db = rusqlite::Connection::open_with_flags(path, flags).map_err(|e| err(path, e))?;
    let sql = |e: rusqlite::Error| err(path, format!("not a SqliteLogger database: {e}"));
    let count = |q: &str| -> Result<u64, LogError> {
        db.query_row(q, [], |r| r.get::<_, i64>(0))
            .map(|n| n.max(0) as u64)
            .map_err(sql)
    };
    let sessions = count("SELECT COUNT(*) FROM Definitions")?;
    if sessions > MAX_SESSIONS {
        return Err(err(
            path,
            format!("table Definitions: {sessions} sessions; at most {MAX_SESSIONS}"),
        ));
    }
    let transitions = count("SELECT COUNT(*) FROM Transitions")?;
    if transitions > MAX_TRANSITIONS {
        return Err(err(
            path,
            format!("table Transitions: {transitions} rows; at most {MAX_TRANSITIONS}"),
        ));
    }
    let mut defs = db
        .prepare("SELECT session_id, length(CAST(xml_tree AS BLOB)) FROM Definitions ORDER BY session_id")
        .map_err(sql)?;
    let ids: Vec<(i64, i64)> = defs
        .query_map([], |r| {
            Ok((r.get(0)?, r.get::<_, Option<i64>>(1)?.unwrap_or(0)))
        })
        .map_err(sql)?
        .collect::<Result<_, _>>()
        .map_err(sql)?;
    let mut out = Vec::new();
    for (session, len) in ids {
        if len as u64 > MAX_XML {
            return Err(err(path, format!("Definitions session_id {session}: the tree XML has {len} bytes; at most {MAX_XML}")));
        }
        out.extend(session_run(&db, path, session)?);
    }
    if out.is_empty() {
        return Err(err(path, "table Definitions is empty: no run to replay"));
    }
    Ok(out)
}

/// One session of a database as a run.
fn session_run(
    db: &rusqlite::Connection,
    path: &Path,
    session: i64,
) -> Result<Vec<Stamped>, LogError> {
    let at_row = |why: String| err(path, format!("Definitions session_id {session}: {why}"));
    let xml: String = db
        .query_row(
            "SELECT xml_tree FROM Definitions WHERE session_id = ?",
            [session],
            |r| r.get(0),
        )
        .map_err(|e| at_row(e.to_string()))?;
    let tree = log_tree(path, &xml, &format!("the tree XML of session_id {session}"))?;
    let mut stmt = db
        .prepare("SELECT timestamp, node_uid, state FROM Transitions WHERE session_id = ? ORDER BY timestamp")
        .map_err(|e| at_row(e.to_string()))?;
    let mut rows = stmt.query([session]).map_err(|e| at_row(e.to_string()))?;
    let mut run = Run::start(&tree, path, "BT.CPP's SqliteLogger");
    let mut first = None;
    while let Some(r) = rows.next().map_err(|e| at_row(e.to_string()))? {
        let got = (|| {
            Ok::<_, rusqlite::Error>((
                r.get::<_, i64>(0)?,
                r.get::<_, i64>(1)?,
                r.get::<_, i64>(2)?,
            ))
        })();
        let (ts, uid, state) =
            got.map_err(|e| err(path, format!("Transitions of session_id {session}: {e}")))?;
        let t0 = *first.get_or_insert(ts);
        let t = ts.saturating_sub(t0).max(0) as f64 / 1e6;
        let at = || format!("Transitions row timestamp {ts} (session_id {session})");
        run.push(t, uid, state, &at).map_err(|why| err(path, why))?;
    }
    Ok(run.end())
}

/// The node table of a log's tree XML (`WriteTreeToXML` with `_uid`s): the
/// main tree is the one whose `_fullpath` is empty, each SubTree's children
/// the tree that carries its `_fullpath`.
fn log_tree(path: &Path, xml: &str, what: &str) -> Result<LogTree, LogError> {
    let rows = node_table(&path.display().to_string(), xml, what)?;
    let index = rows.iter().enumerate().map(|(i, r)| (r.uid, i)).collect();
    Ok(LogTree { rows, index })
}

/// The node table of a tree XML as BT.CPP writes it with `_uid`s
/// (`WriteTreeToXML`: a log's header, a Groot2 FULLTREE reply), uid order;
/// `place` and `what` name it in an error.
pub fn node_table(place: &str, xml: &str, what: &str) -> Result<Vec<NodeRow>, LogError> {
    let file = format!("{place} ({what})");
    let doc = crate::bt::parse_document(xml, &file).map_err(|e| LogError::File {
        path: file.clone(),
        why: e
            .to_string()
            .strip_prefix(&format!("{file}:"))
            .unwrap_or_default()
            .trim()
            .to_string(),
    })?;
    let bad = |why: String| LogError::File {
        path: place.to_string(),
        why: format!("{what}: {why}"),
    };
    let fullpath = |attrs: &[crate::bt::Attr]| {
        attrs
            .iter()
            .find(|a| a.key == "_fullpath")
            .map(|a| a.value.clone())
    };
    let by_path: HashMap<String, &Node> = doc
        .trees
        .iter()
        .filter_map(|t| Some((fullpath(&t.attrs)?, t.root()?)))
        .collect();
    let main = by_path
        .get("")
        .copied()
        .or_else(|| doc.trees.first().and_then(|t| t.root()))
        .ok_or_else(|| bad("no <BehaviorTree> with a node".into()))?;
    let mut rows = Vec::new();
    let mut used = HashSet::new();
    // Depth-first with a stack of its own: a hostile file cannot recurse deep.
    let mut stack: Vec<(&Node, Option<u32>)> = vec![(main, None)];
    while let Some((node, parent)) = stack.pop() {
        let uid = node.attr_value("_uid").ok_or_else(|| {
            bad(format!(
                "line {}: <{}> has no _uid",
                node.span.line,
                node.tag()
            ))
        })?;
        let uid: u32 = uid
            .parse::<u16>()
            .map_err(|_| {
                bad(format!(
                    "line {}: _uid \"{uid}\" is not a uid (0-65535)",
                    node.span.line
                ))
            })?
            .into();
        let row = node_row(&doc, node, uid, parent);
        rows.push(row);
        let mut children: Vec<&Node> = node.children.iter().collect();
        if matches!(node.form, NodeForm::Explicit(ExplicitTag::SubTree)) {
            if let Some(p) = node.attr_value("_fullpath") {
                // Each tree once: a SubTree that names its own path again is not followed.
                if let (Some(root), true) = (by_path.get(p), used.insert(p.to_string())) {
                    children.push(root);
                }
            }
        }
        stack.extend(children.into_iter().rev().map(|c| (c, Some(uid))));
    }
    rows.sort_by_key(|r| r.uid);
    if let Some(w) = rows.windows(2).find(|w| w[0].uid == w[1].uid) {
        return Err(bad(format!("_uid {} is given to two nodes", w[0].uid)));
    }
    Ok(rows)
}

/// A node as the stream's table has it: its category from the tag, else from
/// the file's `<TreeNodesModel>`, else BT.CPP's built-ins, else its children.
fn node_row(doc: &Document, node: &Node, uid: u32, parent: Option<u32>) -> NodeRow {
    let explicit = |t: ExplicitTag| match t {
        ExplicitTag::Action => Category::Action,
        ExplicitTag::Condition => Category::Condition,
        ExplicitTag::Control => Category::Control,
        ExplicitTag::Decorator => Category::Decorator,
        ExplicitTag::SubTree => Category::SubTree,
    };
    let kind = match node.form {
        NodeForm::Explicit(t) => explicit(t),
        NodeForm::Compact => match doc.model_entry(&node.id) {
            Some(m) => explicit(m.kind),
            None => match crate::bt::schema::builtin(&node.id).map(|b| b.category) {
                Some(crate::bt::schema::Category::Control) => Category::Control,
                Some(crate::bt::schema::Category::Decorator) => Category::Decorator,
                Some(crate::bt::schema::Category::Leaf(_)) => Category::Action,
                None => match node.children.len() {
                    0 => Category::Action,
                    1 => Category::Decorator,
                    _ => Category::Control,
                },
            },
        },
    };
    // BT.CPP writes a node's name even when it is its ID.
    let name = node
        .attr_value("name")
        .filter(|n| *n != node.id)
        .map(str::to_string);
    NodeRow {
        uid,
        parent,
        kind,
        id: node.id.clone(),
        name,
        line: node.span.line,
        num_cycles: crate::bt::engine::literal_cycles(&node.id, node.attr_value("num_cycles")),
    }
}

#[cfg(test)]
#[path = "btlog_read_tests.rs"]
mod tests;
