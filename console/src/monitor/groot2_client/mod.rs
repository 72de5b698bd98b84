//! A Groot2 client (`attach`): asks any executor that runs BT.CPP's
//! `Groot2Publisher` (or the console's own server) for its tree, statuses,
//! transitions and blackboards, sets and removes its hooks, and turns what it
//! answers into the execution events a run of our own emits.
//!
//! Everything the executor sends is read under a bound checked before it is
//! stored (`groot2::zmtp`'s limits, the XML's size, 65,535 nodes, the
//! MessagePack's depth); its text is made printable before any view sees it;
//! every request has a deadline. Pure parsing here; the sockets are in
//! `wire.rs`, the polling thread and the [`RemoteExecutor`] in `attach.rs`.
//!
//! [`RemoteExecutor`]: crate::monitor::remote::RemoteExecutor

mod attach;
mod track;
pub mod wire;

pub use attach::{attach, snapshot, Attached, Feed, Options, Remote};

use crate::bt::engine::Status;
use crate::exec::NodeRow;
use crate::monitor::remote::{HookInfo, HookMode, HookPosition};

/// The protocol byte of every header.
pub const PROTOCOL_ID: u8 = 2;
/// A reply header: the request's 6 bytes, then the tree id.
pub const REPLY_HEADER: usize = 22;
/// The most nodes the protocol can address (u16 uids).
pub const MAX_NODES: usize = u16::MAX as usize;
/// The deepest MessagePack a blackboard dump may nest.
pub const MAX_DEPTH: usize = 64;
/// The longest text of the peer's shown in one field (a name, an error).
const MAX_TEXT: usize = 200;
/// The longest blackboard string kept whole.
const MAX_VALUE: usize = 4096;

pub mod letter {
    pub const FULLTREE: u8 = b'T';
    pub const STATUS: u8 = b'S';
    pub const BLACKBOARD: u8 = b'B';
    pub const HOOK_INSERT: u8 = b'I';
    pub const HOOK_REMOVE: u8 = b'R';
    pub const BREAKPOINT_REACHED: u8 = b'N';
    pub const BREAKPOINT_UNLOCK: u8 = b'U';
    pub const HOOKS_DUMP: u8 = b'D';
    pub const REMOVE_ALL_HOOKS: u8 = b'A';
    pub const TOGGLE_RECORDING: u8 = b'r';
    pub const GET_TRANSITIONS: u8 = b't';
}

/// What went wrong with the executor, each as one line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClientError {
    #[error("{0}")]
    Io(String),
    #[error("no reply within the request timeout")]
    Timeout,
    #[error("it broke ZeroMQ's protocol: {0}")]
    Zmtp(crate::monitor::groot2::zmtp::ZmtpError),
    #[error("it is not a Groot2 publisher's REP/PUB socket: {0}")]
    Handshake(String),
    #[error("{request} refused: {why}")]
    Refused { request: &'static str, why: String },
    #[error("a malformed reply to {request}: {why}")]
    Reply { request: &'static str, why: String },
    #[error("FULLTREE: {0}")]
    Tree(String),
    #[error("BLACKBOARD: malformed MessagePack: {0}")]
    MessagePack(String),
}

impl ClientError {
    /// The executor did not answer (or stopped speaking the protocol): the
    /// connection is dropped and made again.
    pub fn gone(&self) -> bool {
        matches!(
            self,
            ClientError::Io(_)
                | ClientError::Timeout
                | ClientError::Zmtp(_)
                | ClientError::Handshake(_)
        )
    }
}

impl ClientError {
    /// Nothing came back at all (no connection, or no reply in time): the
    /// executor is not answering, as opposed to answering wrongly.
    pub fn silent(&self) -> bool {
        matches!(self, ClientError::Io(_) | ClientError::Timeout)
    }
}

/// A request's name, for errors.
pub fn request_name(letter: u8) -> &'static str {
    match letter {
        letter::FULLTREE => "FULLTREE",
        letter::STATUS => "STATUS",
        letter::BLACKBOARD => "BLACKBOARD",
        letter::HOOK_INSERT => "HOOK_INSERT",
        letter::HOOK_REMOVE => "HOOK_REMOVE",
        letter::BREAKPOINT_UNLOCK => "BREAKPOINT_UNLOCK",
        letter::HOOKS_DUMP => "HOOKS_DUMP",
        letter::REMOVE_ALL_HOOKS => "REMOVE_ALL_HOOKS",
        letter::TOGGLE_RECORDING => "TOGGLE_RECORDING",
        letter::GET_TRANSITIONS => "GET_TRANSITIONS",
        _ => "a request",
    }
}

/// Text from the executor as a view may show it: printable, cut.
pub fn shown(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    crate::text::cut(&crate::text::printable(&s), MAX_TEXT).into_owned()
}

/// One answered request: the tree id of its header and its payload.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Reply {
    pub tree_id: [u8; 16],
    pub payload: Vec<u8>,
}

/// A reply's frames checked against its request: `["error", why]`, or the
/// header echoing `letter` and `id` then at most one payload.
pub fn reply(letter: u8, id: u32, frames: Vec<Vec<u8>>) -> Result<Reply, ClientError> {
    let request = request_name(letter);
    let bad = |why: String| ClientError::Reply { request, why };
    if frames.len() == 2 && frames[0] == b"error" {
        return Err(ClientError::Refused {
            request,
            why: shown(&frames[1]),
        });
    }
    let mut frames = frames.into_iter();
    let head = frames.next().ok_or_else(|| bad("no frames".into()))?;
    if head.len() != REPLY_HEADER {
        return Err(bad(format!(
            "a header of {} bytes, not {REPLY_HEADER}",
            head.len()
        )));
    }
    if head[0] != PROTOCOL_ID || head[1] != letter || head[2..6] != id.to_le_bytes() {
        return Err(bad(format!(
            "the header {:02x?} does not answer request {id}",
            &head[..6]
        )));
    }
    let payload = frames.next().unwrap_or_default();
    if frames.next().is_some() {
        return Err(bad("more than a header and a payload".into()));
    }
    let mut tree_id = [0u8; 16];
    tree_id.copy_from_slice(&head[6..]);
    Ok(Reply { tree_id, payload })
}

/// A STATUS buffer: (uid, code) per node, 3 bytes each.
pub fn statuses(buf: &[u8]) -> Result<Vec<(u16, u8)>, ClientError> {
    let bad = |why: String| ClientError::Reply {
        request: "STATUS",
        why,
    };
    if !buf.len().is_multiple_of(3) {
        return Err(bad(format!("{} bytes, not 3 per node", buf.len())));
    }
    if buf.len() / 3 > MAX_NODES {
        return Err(bad(format!(
            "{} nodes; the protocol addresses at most {MAX_NODES}",
            buf.len() / 3
        )));
    }
    Ok(buf
        .chunks_exact(3)
        .map(|c| (u16::from_le_bytes([c[0], c[1]]), c[2]))
        .collect())
}

/// A STATUS code: the node's status now and, when it went back to IDLE
/// (10 + its status before), what it was.
pub fn status_code(code: u8) -> Option<(Status, Option<Status>)> {
    let plain = |c: u8| {
        Some(match c {
            0 => Status::Idle,
            1 => Status::Running,
            2 => Status::Success,
            3 => Status::Failure,
            4 => Status::Skipped,
            _ => return None,
        })
    };
    match code {
        0..=4 => Some((plain(code)?, None)),
        10..=14 => Some((
            Status::Idle,
            plain(code - 10).filter(|s| *s != Status::Idle),
        )),
        _ => None,
    }
}

/// One recorded transition (GET_TRANSITIONS).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Recorded {
    /// µs since recording started.
    pub us: u64,
    pub uid: u16,
    pub status: u8,
}

/// A GET_TRANSITIONS reply: 9 bytes each (u48 µs, u16 uid, u8 status).
pub fn transitions(buf: &[u8]) -> Result<Vec<Recorded>, ClientError> {
    if !buf.len().is_multiple_of(9) {
        return Err(ClientError::Reply {
            request: "GET_TRANSITIONS",
            why: format!("{} bytes, not 9 per transition", buf.len()),
        });
    }
    Ok(buf
        .chunks_exact(9)
        .map(|r| {
            let mut us = [0u8; 8];
            us[..6].copy_from_slice(&r[..6]);
            Recorded {
                us: u64::from_le_bytes(us),
                uid: u16::from_le_bytes([r[6], r[7]]),
                status: r[8],
            }
        })
        .collect())
}

/// A FULLTREE reply's node table, each node's text made printable.
pub fn node_table(xml: &[u8], executor: &str) -> Result<Vec<NodeRow>, ClientError> {
    if xml.len() > crate::monitor::btlog_read::MAX_XML as usize {
        return Err(ClientError::Tree(format!(
            "{} bytes of XML; at most {}",
            xml.len(),
            crate::monitor::btlog_read::MAX_XML
        )));
    }
    let xml = std::str::from_utf8(xml).map_err(|e| {
        ClientError::Tree(format!("the XML is not UTF-8 (byte {})", e.valid_up_to()))
    })?;
    let mut rows = crate::monitor::btlog_read::node_table(executor, xml, "its FULLTREE")
        .map_err(|e| ClientError::Tree(shown(e.to_string().as_bytes())))?;
    if rows.len() > MAX_NODES {
        return Err(ClientError::Tree(format!(
            "{} nodes; the protocol addresses at most {MAX_NODES}",
            rows.len()
        )));
    }
    for r in &mut rows {
        r.id = shown(r.id.as_bytes());
        r.name = r.name.as_deref().map(|n| shown(n.as_bytes()));
    }
    Ok(rows)
}

/// The main tree's ID in a FULLTREE's XML: the `<BehaviorTree>` whose
/// `_fullpath` is empty (else the first), made printable; the instance name
/// BLACKBOARD asks the main tree's blackboard by.
pub fn main_tree(xml: &[u8]) -> Option<String> {
    let xml = std::str::from_utf8(xml).ok()?;
    let doc = crate::bt::parse_document(xml, "FULLTREE").ok()?;
    let empty = |t: &&crate::bt::TreeDef| {
        t.attrs
            .iter()
            .any(|a| a.key == "_fullpath" && a.value.is_empty())
    };
    let main = doc.trees.iter().find(empty).or(doc.trees.first())?;
    main.id.as_deref().map(|id| shown(id.as_bytes()))
}

/// A BLACKBOARD reply: MessagePack of `{instance: {key: value}}`, as JSON.
pub fn blackboard(bytes: &[u8]) -> Result<serde_json::Value, ClientError> {
    let mut rd = bytes;
    let value = rmpv::decode::read_value_with_max_depth(&mut rd, MAX_DEPTH)
        .map_err(|e| ClientError::MessagePack(shown(e.to_string().as_bytes())))?;
    if !rd.is_empty() {
        return Err(ClientError::MessagePack(format!(
            "{} bytes after the value",
            rd.len()
        )));
    }
    Ok(to_json(value))
}

/// MessagePack as JSON: text printable and cut at `MAX_VALUE`, keys as text, binary as an array of bytes, a
/// non-finite float as null (the depth is the decoder's bound).
fn to_json(v: rmpv::Value) -> serde_json::Value {
    use rmpv::Value as M;
    use serde_json::Value as J;
    match v {
        M::Nil => J::Null,
        M::Boolean(b) => J::Bool(b),
        M::Integer(i) => i
            .as_i64()
            .map(J::from)
            .or_else(|| i.as_u64().map(J::from))
            .unwrap_or(J::Null),
        M::F32(f) => serde_json::Number::from_f64(f64::from(f)).map_or(J::Null, J::Number),
        M::F64(f) => serde_json::Number::from_f64(f).map_or(J::Null, J::Number),
        M::String(s) => J::String(match s.into_str() {
            Some(s) => crate::text::cut(&crate::text::printable(&s), MAX_VALUE).into_owned(),
            None => "(not UTF-8)".into(),
        }),
        M::Binary(b) => J::Array(b.into_iter().map(J::from).collect()),
        M::Array(a) => J::Array(a.into_iter().map(to_json).collect()),
        M::Map(m) => J::Object(
            m.into_iter()
                .map(|(k, v)| {
                    let key = match k {
                        M::String(s) => shown(s.as_bytes()),
                        other => other.to_string(),
                    };
                    (key, to_json(v))
                })
                .collect(),
        ),
        M::Ext(_, b) => J::Array(b.into_iter().map(J::from).collect()),
    }
}

fn position_code(p: HookPosition) -> u8 {
    match p {
        HookPosition::Before => 0,
        HookPosition::After => 1,
    }
}

fn status_name(s: Status) -> &'static str {
    match s {
        Status::Success => "SUCCESS",
        Status::Failure => "FAILURE",
        _ => "SKIPPED",
    }
}

/// HOOK_INSERT's JSON for one hook.
pub fn hook_json(uid: u16, position: HookPosition, mode: HookMode) -> String {
    let (mode, desired) = match mode {
        HookMode::Breakpoint => (0, "SKIPPED"),
        HookMode::Replace(s) => (1, status_name(s)),
    };
    serde_json::json!({
        "enabled": true, "uid": uid, "mode": mode, "once": false,
        "desired_status": desired, "position": position_code(position),
    })
    .to_string()
}

/// HOOK_REMOVE's JSON.
pub fn remove_json(uid: u16, position: HookPosition) -> String {
    serde_json::json!({"uid": uid, "position": position_code(position)}).to_string()
}

/// BREAKPOINT_UNLOCK's JSON: go on with the node's own tick (SKIPPED is
/// no result), keeping the hook.
pub fn unlock_json(uid: u16, position: HookPosition) -> String {
    serde_json::json!({
        "uid": uid, "position": position_code(position),
        "desired_status": "SKIPPED", "remove_when_done": false,
    })
    .to_string()
}

/// A HOOKS_DUMP reply (a JSON array of hooks); a hook it cannot read is an
/// error naming it.
pub fn hooks(text: &[u8]) -> Result<Vec<HookInfo>, ClientError> {
    let bad = |why: String| ClientError::Reply {
        request: "HOOKS_DUMP",
        why,
    };
    let v: serde_json::Value =
        serde_json::from_slice(text).map_err(|e| bad(format!("not JSON: {e}")))?;
    let all = v.as_array().ok_or_else(|| bad("not a JSON array".into()))?;
    let mut out = Vec::with_capacity(all.len().min(MAX_NODES));
    for (k, h) in all.iter().enumerate() {
        let field = |name: &str| h.get(name);
        let uid = field("uid")
            .and_then(serde_json::Value::as_u64)
            .and_then(|u| u16::try_from(u).ok())
            .ok_or_else(|| bad(format!("hook {k}: no uid (0-65535)")))?;
        let position = match field("position").and_then(serde_json::Value::as_u64) {
            Some(1) => HookPosition::After,
            _ => HookPosition::Before,
        };
        let desired = match field("desired_status").and_then(serde_json::Value::as_str) {
            Some("SUCCESS") => Status::Success,
            Some("FAILURE") => Status::Failure,
            _ => Status::Skipped,
        };
        let mode = match field("mode").and_then(serde_json::Value::as_u64) {
            Some(1) => HookMode::Replace(desired),
            _ => HookMode::Breakpoint,
        };
        let flag = |name: &str| field(name).and_then(serde_json::Value::as_bool) == Some(true);
        out.push(HookInfo {
            uid,
            position,
            mode,
            enabled: flag("enabled"),
            once: flag("once"),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests;
