//! The server's state and its answer to each request, as BT.CPP's
//! `Groot2Publisher::serverLoop` gives them (`groot2_protocol.h` for the bytes).
//! No I/O here: `server.rs` moves the frames.

use super::layout::Instance;
use crate::bt::engine::{HookKind, HookNote, HookPosition, HookVerdict, Status};
use crate::bt::script::Value;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

pub const PROTOCOL_ID: u8 = 2;
/// Without a request for this long, every hook is removed: a vanished client
/// must not leave the robot held at a breakpoint.
pub const HEARTBEAT: Duration = Duration::from_secs(5);
/// Transitions kept while recording (BT.CPP keeps the last 1,000).
const MAX_TRANSITIONS: usize = 1000;
/// Hook changes from clients not yet said in the run's stream: past this, a
/// client's HOOK_INSERT is refused until the run drains them (once a tick).
pub const MAX_NOTES: usize = 4096;
/// BREAKPOINT_REACHED uids waiting for the publisher.
const MAX_REACHED: usize = 1024;
/// The reply to HOOK_INSERT while the operator has not allowed hooks.
pub const HOOKS_OFF: &str = "breakpoints and replace hooks are off in this console: \
start it with --groot2-hooks, or set [monitor] groot2_hooks = true, to allow them";

/// One hook, with the JSON fields BT.CPP's `to_json` writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Hook {
    pub enabled: bool,
    pub uid: u16,
    /// 0: interactive breakpoint, 1: replace (fault injection).
    pub mode: u8,
    /// Remove after it fired once (`once`, `remove_when_done`).
    pub once: bool,
    pub desired: Status,
    /// 0: before the tick, 1: after it.
    pub position: u8,
    /// An interactive breakpoint was unlocked.
    ready: bool,
    /// BREAKPOINT_REACHED was published for the present stop.
    reached: bool,
}

impl Hook {
    fn kind(&self) -> HookKind {
        if self.mode == 0 {
            HookKind::Breakpoint
        } else {
            HookKind::Replace
        }
    }

    fn at(&self) -> HookPosition {
        if self.position == 0 {
            HookPosition::Before
        } else {
            HookPosition::After
        }
    }

    fn to_json(&self) -> serde_json::Value {
        // nlohmann's objects are sorted by key; so is this one.
        let mut m = BTreeMap::new();
        m.insert("desired_status", serde_json::json!(self.desired.as_str()));
        m.insert("enabled", serde_json::json!(self.enabled));
        m.insert("mode", serde_json::json!(self.mode));
        m.insert("once", serde_json::json!(self.once));
        m.insert("position", serde_json::json!(self.position));
        m.insert("uid", serde_json::json!(self.uid));
        serde_json::json!(m)
    }
}

/// Everything a reply is made of, shared by the ticking thread (statuses,
/// blackboard, hooks) and the server thread (requests).
pub struct State {
    pub tree_id: [u8; 16],
    pub xml: String,
    /// 3 bytes per node: uid (u16 LE), status.
    status: Vec<u8>,
    /// uid → index of its status byte.
    offset: HashMap<u16, usize>,
    instances: Vec<Instance>,
    /// Local entries per instance, as the last tick left them.
    blackboards: Vec<Vec<(String, Option<Value>)>>,
    recording: Option<Instant>,
    transitions: VecDeque<[u8; 9]>,
    hooks: Vec<Hook>,
    last_request: Instant,
    /// Uids whose breakpoint was reached, for the PUB socket.
    pub reached: Vec<u16>,
    /// Clients may set hooks (the operator's `groot2_hooks`).
    hooks_allowed: bool,
    /// HOOK_INSERTs refused because hooks are off (said in the log).
    refused: u64,
    /// Node IDs by uid − 1, for the notes.
    ids: Vec<String>,
    /// What the hooks did, until the run takes it into its stream.
    notes: VecDeque<HookNote>,
}

/// A reply: the frames to send.
pub type Frames = Vec<Vec<u8>>;

fn error(msg: &str) -> Frames {
    vec![b"error".to_vec(), msg.as_bytes().to_vec()]
}

/// A fresh random tree id (a UUIDv4, as BT.CPP makes one).
pub fn new_tree_id() -> [u8; 16] {
    let mut id = [0u8; 16];
    let mut seed = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
        ^ (std::process::id() as u64) << 32;
    for b in id.iter_mut() {
        // splitmix64: enough to tell two trees apart; nothing secret.
        seed = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = seed;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        *b = (z ^ (z >> 31)) as u8;
    }
    id[6] = (id[6] & 0x4F) | 0x40;
    id[8] = (id[8] & 0xBF) | 0x80;
    id
}

/// A status as Groot2 and BT.CPP's log files code it.
pub fn status_code(s: Status) -> u8 {
    match s {
        Status::Idle => 0,
        Status::Running => 1,
        Status::Success => 2,
        Status::Failure => 3,
        Status::Skipped => 4,
    }
}

impl State {
    pub fn new(xml: String, instances: Vec<Instance>) -> State {
        let order = super::layout::status_order(&instances);
        let mut status = Vec::with_capacity(order.len() * 3);
        let mut offset = HashMap::with_capacity(order.len());
        for uid in order {
            // More than 65,535 nodes cannot be addressed; `publish` refuses them.
            let uid = uid as u16;
            status.extend_from_slice(&uid.to_le_bytes());
            offset.insert(uid, status.len());
            status.push(0);
        }
        State {
            tree_id: new_tree_id(),
            xml,
            status,
            offset,
            blackboards: vec![Vec::new(); instances.len()],
            instances,
            recording: None,
            transitions: VecDeque::new(),
            hooks: Vec::new(),
            last_request: Instant::now(),
            reached: Vec::new(),
            hooks_allowed: false,
            refused: 0,
            ids: Vec::new(),
            notes: VecDeque::new(),
        }
    }

    /// Lets clients set breakpoints and replace hooks (off: HOOK_INSERT is
    /// answered with [`HOOKS_OFF`]).
    pub fn allow_hooks(&mut self, allowed: bool) {
        self.hooks_allowed = allowed;
    }

    /// A new tree (replanned, resumed, repaired): new id, statuses, no hooks
    /// (each said removed). `ids`: node IDs by uid − 1.
    pub fn replace_tree(&mut self, xml: String, instances: Vec<Instance>, ids: Vec<String>) {
        self.remove_all("the tree it was on was replaced");
        let last = self.last_request;
        let (allowed, refused) = (self.hooks_allowed, self.refused);
        let notes = std::mem::take(&mut self.notes);
        *self = State::new(xml, instances);
        self.last_request = last;
        (self.hooks_allowed, self.refused) = (allowed, refused);
        self.notes = notes;
        self.ids = ids;
    }

    /// What the hooks did since the last call.
    pub fn take_notes(&mut self) -> Vec<HookNote> {
        self.notes.drain(..).collect()
    }

    /// How many hook notes wait for the run (for the `groot2_request` fuzz
    /// target, which checks that a client cannot push them past [`MAX_NOTES`]).
    pub fn notes_waiting(&self) -> usize {
        self.notes.len()
    }

    fn id(&self, uid: u16) -> String {
        self.ids
            .get(usize::from(uid).wrapping_sub(1))
            .cloned()
            .unwrap_or_default()
    }

    fn note_removed(&mut self, h: &Hook, why: &str) {
        let note = HookNote::Removed {
            uid: u32::from(h.uid),
            id: self.id(h.uid),
            kind: h.kind(),
            position: h.at(),
            why: why.to_string(),
        };
        self.notes.push_back(note);
    }

    /// Every hook off, each said.
    fn remove_all(&mut self, why: &str) {
        for h in std::mem::take(&mut self.hooks) {
            if h.enabled {
                self.note_removed(&h, why);
            }
        }
    }

    /// The console lets go of the breakpoints at `uid`: they are removed.
    pub fn release(&mut self, uid: u32, why: &str) {
        let Ok(uid) = u16::try_from(uid) else { return };
        let (gone, kept): (Vec<Hook>, Vec<Hook>) = std::mem::take(&mut self.hooks)
            .into_iter()
            .partition(|h| h.uid == uid && h.mode == 0);
        self.hooks = kept;
        for h in gone {
            self.note_removed(&h, why);
        }
    }

    pub fn instances(&self) -> &[Instance] {
        &self.instances
    }

    /// The entries a `B` reply shows of `instance`, without the session's
    /// secrets: a plugin's output or a script that put the API key on the
    /// blackboard does not hand it to a Groot2 client.
    pub fn set_blackboard(&mut self, instance: usize, entries: Vec<(String, Option<Value>)>) {
        let Some(b) = self.blackboards.get_mut(instance) else {
            return;
        };
        if !crate::secrets::any() {
            *b = entries;
            return;
        }
        let clean = |t: String| {
            let owned = match crate::secrets::redact(&t) {
                std::borrow::Cow::Owned(c) => Some(c),
                std::borrow::Cow::Borrowed(_) => None,
            };
            owned.unwrap_or(t)
        };
        *b = entries
            .into_iter()
            .map(|(k, v)| {
                let v = match v {
                    Some(Value::Str(s)) => Some(Value::Str(clean(s))),
                    v => v,
                };
                (clean(k), v)
            })
            .collect();
    }

    /// A status change: "10 + previous" when the node went back to IDLE.
    pub fn transition(&mut self, uid: u32, from: Status, to: Status) {
        let code = if to == Status::Idle {
            10 + status_code(from)
        } else {
            status_code(to)
        };
        let Ok(uid) = u16::try_from(uid) else { return };
        if let Some(&at) = self.offset.get(&uid) {
            self.status[at] = code;
        }
        if let Some(t0) = self.recording {
            let us = t0.elapsed().as_micros() as u64;
            let mut rec = [0u8; 9];
            rec[..6].copy_from_slice(&us.to_le_bytes()[..6]);
            rec[6..8].copy_from_slice(&uid.to_le_bytes());
            rec[8] = status_code(to);
            self.transitions.push_back(rec);
            while self.transitions.len() > MAX_TRANSITIONS {
                self.transitions.pop_front();
            }
        }
    }

    /// Each node's status code (as STATUS sends it), by uid.
    pub fn statuses(&self) -> HashMap<u32, u8> {
        self.offset
            .iter()
            .map(|(&uid, &at)| (u32::from(uid), self.status[at]))
            .collect()
    }

    /// Sets a node's status code as it stands, recording no transition (a
    /// repaired tree taking over the old one's).
    pub fn set_code(&mut self, uid: u32, code: u8) {
        let Ok(uid) = u16::try_from(uid) else { return };
        if let Some(&at) = self.offset.get(&uid) {
            self.status[at] = code;
        }
    }

    pub fn status_buffer(&self) -> &[u8] {
        &self.status
    }

    pub fn hooks_armed(&self) -> bool {
        !self.hooks.is_empty()
    }

    /// Drops every hook when no request came for [`HEARTBEAT`]; true if it did.
    pub fn expire_hooks(&mut self) -> bool {
        if !self.hooks.is_empty() && self.last_request.elapsed() >= HEARTBEAT {
            tracing::warn!("Groot2 client silent for 5 s: its hooks were removed");
            self.remove_all("no Groot2 request came for 5 s");
            return true;
        }
        false
    }

    /// One request's reply. `parts` are the request's frames.
    pub fn handle(&mut self, parts: &[Vec<u8>]) -> Frames {
        self.last_request = Instant::now();
        let Some(head) = parts.first() else {
            return error("wrong request header");
        };
        if head.len() != 6 {
            return error("wrong request header");
        }
        let mut reply_head = Vec::with_capacity(22);
        reply_head.push(PROTOCOL_ID);
        reply_head.extend_from_slice(&head[1..6]);
        reply_head.extend_from_slice(&self.tree_id);
        let need_payload = || {
            if parts.len() != 2 {
                Err(error("must be 2 parts message"))
            } else {
                Ok(parts[1].as_slice())
            }
        };
        let body: Result<Option<Vec<u8>>, Frames> = match head[1] {
            b'T' => Ok(Some(self.xml.as_bytes().to_vec())),
            b'S' => Ok(Some(self.status.clone())),
            b'B' => need_payload().and_then(|p| self.blackboard_dump(p).map(Some)),
            b'I' => need_payload().and_then(|p| self.insert_hooks(p).map(|_| None)),
            b'U' => need_payload().and_then(|p| self.unlock(p).map(|_| None)),
            b'R' => need_payload().and_then(|p| self.remove_hook(p).map(|_| None)),
            b'A' => {
                self.remove_all("removed by the client (all hooks)");
                Ok(None)
            }
            b'X' => {
                let on: Vec<Hook> = self.hooks.iter().filter(|h| h.enabled).cloned().collect();
                for h in &on {
                    self.note_removed(h, "disabled by the client (all hooks)");
                }
                for h in &mut self.hooks {
                    h.enabled = false;
                }
                Ok(None)
            }
            b'D' => {
                let all: Vec<_> = self.hooks.iter().map(Hook::to_json).collect();
                Ok(Some(serde_json::Value::Array(all).to_string().into_bytes()))
            }
            b'r' => need_payload().map(|p| self.toggle_recording(p)),
            b't' => {
                let all: Vec<u8> = self.transitions.drain(..).flatten().collect();
                Ok(Some(all))
            }
            _ => Err(error("Request not recognized")),
        };
        match body {
            Ok(Some(b)) => vec![reply_head, b],
            Ok(None) => vec![reply_head],
            Err(e) => e,
        }
    }

    fn toggle_recording(&mut self, cmd: &[u8]) -> Option<Vec<u8>> {
        match cmd {
            b"start" => {
                self.recording = Some(Instant::now());
                self.transitions.clear();
                let now = SystemTime::now()
                    .duration_since(UNIX_EPOCH)
                    .map_or(0, |d| d.as_micros());
                Some(now.to_string().into_bytes())
            }
            b"stop" => {
                self.recording = None;
                None
            }
            _ => None,
        }
    }

    /// `{"MainTree": {...}, "Sub::3": {...}, "ROOT": {...}}` as MessagePack.
    fn blackboard_dump(&self, names: &[u8]) -> Result<Vec<u8>, Frames> {
        let names = String::from_utf8_lossy(names);
        let mut dump: BTreeMap<String, &[(String, Option<Value>)]> = BTreeMap::new();
        let mut root_needed = false;
        for name in names.split(';').filter(|n| !n.is_empty()) {
            let Some(i) = self
                .instances
                .iter()
                .position(|i| i.blackboard_name() == name)
            else {
                continue;
            };
            if name == "ROOT" && i != 0 {
                return Err(error(
                    "blackboard dump request uses reserved name [ROOT] together with an external root blackboard export",
                ));
            }
            dump.insert(name.to_string(), &self.blackboards[i]);
            // Since 4.10 a SubTree's dump comes with the root blackboard's.
            root_needed |= i != 0;
        }
        if root_needed {
            dump.insert("ROOT".to_string(), &self.blackboards[0]);
        }
        // Writing into a Vec cannot fail: the results carry nothing.
        let mut out = Vec::new();
        let w = &mut out;
        let _ = rmp::encode::write_map_len(w, dump.len() as u32);
        for (name, entries) in dump {
            let _ = rmp::encode::write_str(w, &name);
            if entries.is_empty() {
                // nlohmann's empty `json` is null.
                let _ = rmp::encode::write_nil(w);
                continue;
            }
            let _ = rmp::encode::write_map_len(w, entries.len() as u32);
            for (key, value) in entries {
                let _ = rmp::encode::write_str(w, key);
                write_value(w, value.as_ref());
            }
        }
        Ok(out)
    }

    fn parse_json(payload: &[u8]) -> Result<serde_json::Value, Frames> {
        serde_json::from_slice(payload).map_err(|e| error(&e.to_string()))
    }

    fn insert_hooks(&mut self, payload: &[u8]) -> Result<(), Frames> {
        if !self.hooks_allowed {
            // Said to the operator too: the first, then one in 1,000.
            if self.refused.is_multiple_of(1000) {
                tracing::warn!(
                    "a Groot2 client asked for a breakpoint or replace hook: refused, hooks are off \
                     (--groot2-hooks turns them on); {} refused so far",
                    self.refused + 1
                );
            }
            self.refused += 1;
            return Err(error(HOOKS_OFF));
        }
        if self.notes.len() >= MAX_NOTES {
            return Err(error(
                "too many hook changes the run has not yet said: try again in a moment",
            ));
        }
        let json = Self::parse_json(payload)?;
        let list = match json {
            serde_json::Value::Array(a) => a,
            one => vec![one],
        };
        // Each hook may add a note: one request of thousands must not pass
        // the bound either.
        if self.notes.len() + list.len() > MAX_NOTES {
            return Err(error(&format!(
                "{} hooks in one request, with {} hook changes not yet said (at most {MAX_NOTES})",
                list.len(),
                self.notes.len()
            )));
        }
        for j in list {
            let new = hook_from_json(&j).map_err(|e| error(&e))?;
            if !self.offset.contains_key(&new.uid) {
                // BT.CPP's insertHook ignores a node it does not have.
                continue;
            }
            let before = match self
                .hooks
                .iter_mut()
                .find(|h| h.uid == new.uid && h.position == new.position)
            {
                Some(h) => {
                    let before = h.clone();
                    let was_breakpoint = h.mode == 0;
                    let (ready, reached) = (h.ready, h.reached);
                    *h = Hook {
                        ready,
                        reached,
                        ..new.clone()
                    };
                    if was_breakpoint && h.mode == 1 {
                        h.ready = true;
                    }
                    Some(before)
                }
                None => {
                    self.hooks.push(new.clone());
                    None
                }
            };
            if new.enabled {
                let note = HookNote::Set {
                    uid: u32::from(new.uid),
                    id: self.id(new.uid),
                    kind: new.kind(),
                    position: new.at(),
                    status: new.desired,
                };
                self.notes.push_back(note);
            } else if let Some(b) = before.filter(|b| b.enabled) {
                self.note_removed(&b, "disabled by the client");
            }
        }
        Ok(())
    }

    fn uid_position(j: &serde_json::Value) -> Result<(u16, u8), Frames> {
        let uid = j
            .get("uid")
            .and_then(|v| v.as_u64())
            .and_then(|v| u16::try_from(v).ok());
        let pos = j
            .get("position")
            .and_then(|v| v.as_u64())
            .and_then(|v| u8::try_from(v).ok());
        match (uid, pos) {
            (Some(u), Some(p)) => Ok((u, p)),
            _ => Err(error("a hook needs `uid` and `position`")),
        }
    }

    fn unlock(&mut self, payload: &[u8]) -> Result<(), Frames> {
        let j = Self::parse_json(payload)?;
        let (uid, pos) = Self::uid_position(&j)?;
        let desired = match j.get("desired_status").and_then(|v| v.as_str()) {
            Some("SUCCESS") => Status::Success,
            Some("FAILURE") => Status::Failure,
            _ => Status::Skipped,
        };
        let remove = j
            .get("remove_when_done")
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        let hook = self
            .hooks
            .iter_mut()
            .find(|h| h.uid == uid && h.position == pos)
            .filter(|_| self.offset.contains_key(&uid))
            .ok_or_else(|| error("Node ID not found"))?;
        hook.desired = desired;
        hook.once |= remove;
        if hook.mode == 0 {
            hook.ready = true;
        }
        Ok(())
    }

    fn remove_hook(&mut self, payload: &[u8]) -> Result<(), Frames> {
        let j = Self::parse_json(payload)?;
        let (uid, pos) = Self::uid_position(&j)?;
        let Some(at) = self
            .hooks
            .iter()
            .position(|h| h.uid == uid && h.position == pos)
        else {
            return Err(error("Node ID not found"));
        };
        let h = self.hooks.remove(at);
        if h.enabled {
            self.note_removed(&h, "removed by the client");
        }
        Ok(())
    }

    /// The tick side of a hook at (uid, position): BT.CPP's `runHook`, except
    /// that a breakpoint holds (the node reports RUNNING) instead of blocking.
    pub fn run_hook(&mut self, uid: u32, position: u8) -> HookVerdict {
        let Ok(uid) = u16::try_from(uid) else {
            return HookVerdict::Go;
        };
        let Some(at) = self
            .hooks
            .iter()
            .position(|h| h.uid == uid && h.position == position)
        else {
            return HookVerdict::Go;
        };
        let h = &mut self.hooks[at];
        if !h.enabled {
            return HookVerdict::Go;
        }
        let mut reached = false;
        if h.mode == 0 {
            if !h.reached {
                h.reached = true;
                reached = true;
            }
            if !h.ready {
                if reached && self.reached.len() < MAX_REACHED {
                    self.reached.push(uid);
                }
                return HookVerdict::Hold;
            }
            h.ready = false;
            h.reached = false;
        } else {
            reached = true;
        }
        if reached && self.reached.len() < MAX_REACHED {
            self.reached.push(uid);
        }
        let h = self.hooks[at].clone();
        if h.once {
            self.hooks.remove(at);
        }
        if h.desired.is_completed() {
            self.note_applied(&h);
        }
        if h.once {
            self.note_removed(&h, "it was set for once");
        }
        if h.desired.is_completed() {
            HookVerdict::Return(h.desired)
        } else {
            HookVerdict::Go
        }
    }

    /// A result a hook gave: counted into the last such note not yet taken.
    fn note_applied(&mut self, h: &Hook) {
        let (uid, kind) = (u32::from(h.uid), h.kind());
        for n in self.notes.iter_mut().rev() {
            if let HookNote::Applied {
                uid: u,
                kind: k,
                status,
                times,
                ..
            } = n
            {
                if *u == uid && *k == kind && *status == h.desired {
                    *times = times.saturating_add(1);
                    return;
                }
            }
        }
        let note = HookNote::Applied {
            uid,
            id: self.id(h.uid),
            kind,
            status: h.desired,
            times: 1,
        };
        self.notes.push_back(note);
    }
}

fn write_value(w: &mut Vec<u8>, v: Option<&Value>) {
    // Into a Vec: cannot fail.
    let _ = match v {
        None => rmp::encode::write_nil(w).map(|_| ()),
        Some(Value::Int(i)) if *i >= 0 => rmp::encode::write_uint(w, *i as u64)
            .map(|_| ())
            .map_err(|_| std::io::ErrorKind::Other.into()),
        Some(Value::Int(i)) => rmp::encode::write_sint(w, *i)
            .map(|_| ())
            .map_err(|_| std::io::ErrorKind::Other.into()),
        // nlohmann writes a float32 where it holds the value exactly.
        Some(Value::Real(r)) if (*r as f32) as f64 == *r => {
            rmp::encode::write_f32(w, *r as f32).map_err(|_| std::io::ErrorKind::Other.into())
        }
        Some(Value::Real(r)) => {
            rmp::encode::write_f64(w, *r).map_err(|_| std::io::ErrorKind::Other.into())
        }
        Some(Value::Str(s)) => {
            rmp::encode::write_str(w, s).map_err(|_| std::io::ErrorKind::Other.into())
        }
    };
}

fn hook_from_json(j: &serde_json::Value) -> Result<Hook, String> {
    let field = |k: &str| j.get(k).ok_or_else(|| format!("a hook needs `{k}`"));
    let desired = match field("desired_status")?.as_str() {
        Some("SUCCESS") => Status::Success,
        Some("FAILURE") => Status::Failure,
        Some("SKIPPED") => Status::Skipped,
        Some("RUNNING") => Status::Running,
        Some("IDLE") => Status::Idle,
        other => return Err(format!("a hook's desired_status cannot be {other:?}")),
    };
    let num = |k: &str, max: u64| -> Result<u64, String> {
        field(k)?
            .as_u64()
            .filter(|v| *v <= max)
            .ok_or_else(|| format!("a hook's `{k}` must be a number up to {max}"))
    };
    let flag = |k: &str| -> Result<bool, String> {
        field(k)?
            .as_bool()
            .ok_or_else(|| format!("a hook's `{k}` must be true or false"))
    };
    Ok(Hook {
        enabled: flag("enabled")?,
        uid: num("uid", u16::MAX as u64)? as u16,
        mode: num("mode", 1)? as u8,
        once: flag("once")?,
        desired,
        position: num("position", 1)? as u8,
        ready: false,
        reached: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> State {
        let inst = Instance {
            tree_id: "T".into(),
            path: String::new(),
            nodes: vec![1, 2, 3],
        };
        let mut s = State::new("<root/>".into(), vec![inst]);
        s.ids = vec!["Sequence".into(), "Act".into(), "Check".into()];
        s.allow_hooks(true);
        s
    }

    fn ask(s: &mut State, letter: u8, payload: &str) -> Frames {
        s.handle(&[vec![2, letter, 1, 0, 0, 0], payload.as_bytes().to_vec()])
    }

    fn hook(uid: u32, position: u8, mode: u8, desired: &str, once: bool) -> String {
        serde_json::json!({"enabled": true, "uid": uid, "mode": mode, "once": once,
            "desired_status": desired, "position": position})
        .to_string()
    }

    fn is_error(f: &Frames, msg: &str) -> bool {
        f.len() == 2 && f[0] == b"error" && f[1] == msg.as_bytes()
    }

    #[test]
    fn a_breakpoint_holds_until_unlocked_then_returns_what_it_was_told() {
        let mut s = state();
        ask(&mut s, b'I', &hook(2, 0, 0, "SKIPPED", false));
        assert_eq!(s.run_hook(2, 0), HookVerdict::Hold);
        assert_eq!(s.run_hook(2, 0), HookVerdict::Hold);
        assert_eq!(s.reached, [2], "BREAKPOINT_REACHED once per stop");
        assert_eq!(s.run_hook(3, 0), HookVerdict::Go, "other nodes tick");
        let r = ask(
            &mut s,
            b'U',
            r#"{"uid":2,"position":0,"desired_status":"SUCCESS","remove_when_done":true}"#,
        );
        assert_eq!(r.len(), 1, "unlocked: a header only");
        assert_eq!(s.run_hook(2, 0), HookVerdict::Return(Status::Success));
        assert!(!s.hooks_armed(), "removed when done");
    }

    #[test]
    fn a_replace_hook_substitutes_a_completed_status_and_once_removes_it() {
        let mut s = state();
        ask(&mut s, b'I', &hook(1, 1, 1, "FAILURE", true));
        assert_eq!(
            s.run_hook(1, 0),
            HookVerdict::Go,
            "a post hook is not asked before"
        );
        assert_eq!(s.run_hook(1, 1), HookVerdict::Return(Status::Failure));
        assert_eq!(s.run_hook(1, 1), HookVerdict::Go);
        ask(&mut s, b'I', &hook(1, 0, 1, "SKIPPED", false));
        assert_eq!(s.run_hook(1, 0), HookVerdict::Go, "SKIPPED: tick as usual");
    }

    #[test]
    fn hooks_are_dumped_and_removed_by_position_as_bt_cpp_4_10_does() {
        let mut s = state();
        ask(
            &mut s,
            b'I',
            &format!(
                "[{},{}]",
                hook(1, 0, 0, "SKIPPED", false),
                hook(1, 1, 1, "SUCCESS", false)
            ),
        );
        let dump = ask(&mut s, b'D', "");
        let text = String::from_utf8(dump[1].clone()).unwrap();
        assert_eq!(
            text,
            r#"[{"desired_status":"SKIPPED","enabled":true,"mode":0,"once":false,"position":0,"uid":1},{"desired_status":"SUCCESS","enabled":true,"mode":1,"once":false,"position":1,"uid":1}]"#
        );
        assert_eq!(ask(&mut s, b'R', r#"{"uid":1,"position":1}"#).len(), 1);
        assert!(is_error(
            &ask(&mut s, b'R', r#"{"uid":1,"position":1}"#),
            "Node ID not found"
        ));
        assert!(is_error(
            &ask(
                &mut s,
                b'U',
                r#"{"uid":3,"position":0,"desired_status":"SUCCESS","remove_when_done":true}"#
            ),
            "Node ID not found"
        ));
        assert!(is_error(
            &ask(&mut s, b'I', r#"{"uid":1}"#),
            "a hook needs `desired_status`"
        ));
        assert!(ask(&mut s, b'I', "not json")[0] == b"error");
        // X disables: a held breakpoint lets go.
        assert_eq!(s.run_hook(1, 0), HookVerdict::Hold);
        ask(&mut s, b'X', "");
        assert_eq!(s.run_hook(1, 0), HookVerdict::Go);
        ask(&mut s, b'A', "");
        assert!(!s.hooks_armed());
    }

    #[test]
    fn a_secret_on_the_blackboard_is_redacted_in_the_dump() {
        const KEY: &str = "sk-live-GROOT2-BB-unit-5c1e";
        crate::secrets::register(KEY);
        let mut s = state();
        s.set_blackboard(
            0,
            vec![
                ("token".into(), Some(Value::Str(format!("Bearer {KEY}")))),
                (format!("k_{KEY}"), Some(Value::Int(1))),
                ("n".into(), Some(Value::Real(0.5))),
            ],
        );
        let r = ask(&mut s, b'B', "T");
        assert_eq!(r.len(), 2, "{r:?}");
        let has = |needle: &str| r[1].windows(needle.len()).any(|w| w == needle.as_bytes());
        assert!(!has(KEY), "the key is not in the reply");
        assert!(has("Bearer [redacted]") && has("k_[redacted]"));
    }

    #[test]
    fn a_silent_client_loses_its_hooks() {
        let mut s = state();
        ask(&mut s, b'I', &hook(2, 0, 0, "SKIPPED", false));
        assert!(!s.expire_hooks(), "a client that just spoke keeps them");
        s.last_request -= HEARTBEAT;
        assert!(s.expire_hooks());
        assert_eq!(s.run_hook(2, 0), HookVerdict::Go);
    }

    #[test]
    fn statuses_keep_the_last_result_of_a_reset_node_and_record_raw_codes() {
        let mut s = state();
        ask(&mut s, b'r', "start");
        s.transition(2, Status::Idle, Status::Running);
        s.transition(2, Status::Running, Status::Success);
        s.transition(2, Status::Success, Status::Idle);
        assert_eq!(s.status_buffer(), [1, 0, 0, 2, 0, 12, 3, 0, 0]);
        let t = ask(&mut s, b't', "");
        let recs: Vec<(u8, u8)> = t[1].chunks(9).map(|r| (r[6], r[8])).collect();
        assert_eq!(recs, [(2, 1), (2, 2), (2, 0)]);
        assert!(
            ask(&mut s, b't', "")[1].is_empty(),
            "GET_TRANSITIONS drains"
        );
        assert!(is_error(
            &s.handle(&[vec![2, b'B', 0, 0, 0, 0]]),
            "must be 2 parts message"
        ));
    }
    #[test]
    fn hooks_are_refused_saying_how_to_allow_them_until_the_operator_does() {
        let mut s = state();
        s.allow_hooks(false);
        let r = ask(&mut s, b'I', &hook(2, 0, 1, "SUCCESS", false));
        assert!(is_error(&r, HOOKS_OFF), "{r:?}");
        assert!(HOOKS_OFF.contains("--groot2-hooks") && HOOKS_OFF.contains("groot2_hooks = true"));
        assert!(!s.hooks_armed());
        assert_eq!(s.run_hook(2, 0), HookVerdict::Go);
        assert!(s.take_notes().is_empty());
        assert_eq!(ask(&mut s, b'D', "")[1], b"[]");
    }

    #[test]
    fn every_hook_set_removed_and_applied_is_noted_with_its_node() {
        let mut s = state();
        ask(&mut s, b'I', &hook(3, 1, 1, "SUCCESS", false));
        ask(&mut s, b'I', &hook(2, 0, 0, "SKIPPED", false));
        assert_eq!(s.run_hook(3, 1), HookVerdict::Return(Status::Success));
        assert_eq!(s.run_hook(3, 1), HookVerdict::Return(Status::Success));
        assert_eq!(s.run_hook(2, 0), HookVerdict::Hold);
        s.release(2, "held too long");
        assert_eq!(s.run_hook(2, 0), HookVerdict::Go, "released: it ticks");
        ask(&mut s, b'R', r#"{"uid":3,"position":1}"#);
        let notes = s.take_notes();
        assert_eq!(
            notes,
            [
                HookNote::Set {
                    uid: 3,
                    id: "Check".into(),
                    kind: HookKind::Replace,
                    position: HookPosition::After,
                    status: Status::Success
                },
                HookNote::Set {
                    uid: 2,
                    id: "Act".into(),
                    kind: HookKind::Breakpoint,
                    position: HookPosition::Before,
                    status: Status::Skipped
                },
                HookNote::Applied {
                    uid: 3,
                    id: "Check".into(),
                    kind: HookKind::Replace,
                    status: Status::Success,
                    times: 2
                },
                HookNote::Removed {
                    uid: 2,
                    id: "Act".into(),
                    kind: HookKind::Breakpoint,
                    position: HookPosition::Before,
                    why: "held too long".into()
                },
                HookNote::Removed {
                    uid: 3,
                    id: "Check".into(),
                    kind: HookKind::Replace,
                    position: HookPosition::After,
                    why: "removed by the client".into()
                },
            ]
        );
        assert!(s.take_notes().is_empty(), "taken once");
        // A new tree: the hooks on the old one go, said with the old IDs.
        ask(&mut s, b'I', &hook(1, 0, 1, "FAILURE", false));
        s.take_notes();
        s.replace_tree("<root/>".into(), Vec::new(), vec!["Other".into()]);
        assert!(!s.hooks_armed());
        assert!(matches!(
            &s.take_notes()[..],
            [HookNote::Removed { uid: 1, id, .. }] if id == "Sequence"
        ));
    }

    #[test]
    fn hook_changes_the_run_has_not_said_are_bounded() {
        let mut s = state();
        for _ in 0..MAX_NOTES {
            ask(&mut s, b'I', &hook(1, 0, 1, "SUCCESS", false));
        }
        let r = ask(&mut s, b'I', &hook(1, 0, 1, "SUCCESS", false));
        assert!(r[0] == b"error", "refused while {MAX_NOTES} wait");
        assert_eq!(s.take_notes().len(), MAX_NOTES);
        assert_eq!(ask(&mut s, b'I', &hook(1, 0, 1, "SUCCESS", false)).len(), 1);
    }

    /// The bound was checked once per request, so one HOOK_INSERT listing
    /// thousands of hooks passed it (found writing the `groot2_request` fuzz
    /// target's invariant, which checks it).
    #[test]
    fn one_request_listing_many_hooks_does_not_pass_the_bound() {
        let mut s = state();
        let many = format!(
            "[{}]",
            vec![hook(1, 0, 1, "SUCCESS", false); MAX_NOTES + 1].join(",")
        );
        let r = ask(&mut s, b'I', &many);
        assert!(r[0] == b"error", "refused");
        assert_eq!(s.notes_waiting(), 0, "and nothing of it applied");
        assert!(!s.hooks_armed());
        for _ in 0..MAX_NOTES - 2 {
            ask(&mut s, b'I', &hook(1, 0, 1, "SUCCESS", false));
        }
        let three = format!("[{}]", vec![hook(1, 0, 1, "SUCCESS", false); 3].join(","));
        assert!(
            ask(&mut s, b'I', &three)[0] == b"error",
            "3 more do not fit"
        );
        let two = format!("[{}]", vec![hook(1, 0, 1, "SUCCESS", false); 2].join(","));
        assert_eq!(ask(&mut s, b'I', &two).len(), 1, "2 do");
        assert_eq!(s.notes_waiting(), MAX_NOTES);
    }
}
