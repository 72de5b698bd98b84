//! The tick engine: BehaviorTree.CPP 4.10 semantics on a flat arena of nodes.
//!
//! Nodes live in one `Vec` in depth-first pre-order (index = uid − 1), children as
//! index ranges into one shared list, per-node state in plain fields; a tick is a
//! recursive walk with no allocation. Every status change, leaf call, halt and
//! retry/repeat counter change is pushed to an event buffer the caller drains.

pub use crate::bt::blackboard;
mod actions;
mod build;
mod checkpoint;
pub mod clock;
mod controls;
mod decorators;
pub mod hooks;
pub mod leaf;
mod nodes;
mod resume;
mod scripted;

pub use build::{build_tree, BuildError, BuildOptions};
pub use checkpoint::{Checkpoint, NodeState, RestoreError, Stored, StoredEntry};
pub use clock::{Clock, ManualClock, SystemClock};
pub(crate) use controls::switch_matches;
pub use hooks::{HookKind, HookNote, HookPosition, HookVerdict, TickHooks};
pub use leaf::{Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec};
pub use resume::{same_kind, ResumeError, Resumed, Splice};

use crate::bt::Span;
use blackboard::Blackboard;
use serde::Serialize;
use std::time::Duration;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, serde::Deserialize)]
#[serde(rename_all = "SCREAMING_SNAKE_CASE")]
pub enum Status {
    #[default]
    Idle,
    Running,
    Success,
    Failure,
    Skipped,
}

impl Status {
    pub fn is_completed(self) -> bool {
        matches!(self, Status::Success | Status::Failure)
    }

    /// BT.CPP's isStatusActive: neither IDLE nor SKIPPED.
    pub fn is_active(self) -> bool {
        !matches!(self, Status::Idle | Status::Skipped)
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Status::Idle => "IDLE",
            Status::Running => "RUNNING",
            Status::Success => "SUCCESS",
            Status::Failure => "FAILURE",
            Status::Skipped => "SKIPPED",
        }
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CounterKind {
    /// RetryUntilSuccessful: failed attempts so far.
    Retry,
    /// Repeat: completed cycles so far.
    Repeat,
}

/// Retry attempt / repeat cycle progress of one node; `total` −1 means forever.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Counter {
    pub kind: CounterKind,
    pub done: i32,
    pub total: i32,
}

/// What the engine records as it ticks: compact (no names, no allocation),
/// read by [`Tree::describe`] into the [`NodeEvent`] that streams carry.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Event {
    /// A stored status changed (BT.CPP's state-change callback).
    Transition { uid: u32, from: Status, to: Status },
    /// A leaf was called: `started` for start(), else tick(); what it returned.
    LeafTick {
        uid: u32,
        started: bool,
        returns: Status,
    },
    /// A RUNNING node was halted.
    Halted { uid: u32 },
    /// A retry or repeat counter changed.
    Counter { uid: u32, counter: Counter },
    /// A node returned SKIPPED (its stored status does not change, so no transition).
    Skipped { uid: u32 },
    /// A node wrote (or unset) a blackboard entry: `slot` indexes the writes kept
    /// until the next drain.
    Write { uid: u32, slot: u32 },
}

/// A node as its path sees it.
pub struct PathStep<'a> {
    pub parent: Option<u32>,
    pub category: Category,
    pub id: &'a str,
    pub name: Option<&'a str>,
}

/// BT.CPP's path of a node in any node table (the engine's, or a stream's
/// `RUN_STARTED` rows): `Name` or `ID::uid`, with each SubTree above it as a
/// segment (`Go::3/Move::4`). At most `limit` steps up, so a malformed table
/// cannot loop.
pub fn path_in<'a>(uid: u32, limit: usize, node: impl Fn(u32) -> Option<PathStep<'a>>) -> String {
    let Some(first) = node(uid) else {
        return String::new();
    };
    // A node named as its ID gets the uid too (BT.CPP's createNodeFromXML); a
    // SubTree's segment is its name whenever it has one.
    let segment = |u: u32, s: &PathStep<'_>| match s.name {
        Some(n) if n != s.id || s.category == Category::SubTree => n.to_string(),
        _ => format!("{}::{u}", s.id),
    };
    let mut parts = vec![segment(uid, &first)];
    let mut up = first.parent;
    for _ in 0..limit {
        let Some((u, p)) = up.and_then(|u| node(u).map(|p| (u, p))) else {
            break;
        };
        if p.category == Category::SubTree {
            parts.push(segment(u, &p));
        }
        up = p.parent;
    }
    parts.reverse();
    parts.join("/")
}

/// How a leaf was called.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Call {
    Start,
    Tick,
}

/// An engine event as every stream carries it (`bt run`, `exec`, the session
/// store, the TUI): the event with its node's ID, and a leaf call's instance
/// name, so that a reader needs no tree. One shape, written and read by serde.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize, strum::VariantNames)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
#[strum(serialize_all = "SCREAMING_SNAKE_CASE")]
pub enum NodeEvent {
    Transition {
        uid: u32,
        id: String,
        from: Status,
        to: Status,
    },
    LeafTick {
        uid: u32,
        id: String,
        name: Option<String>,
        call: Call,
        returns: Status,
    },
    Halted {
        uid: u32,
        id: String,
    },
    Counter {
        uid: u32,
        id: String,
        #[serde(flatten)]
        counter: Counter,
    },
    /// The node returned SKIPPED to its parent; its stored status stays as it was.
    Skipped {
        uid: u32,
        id: String,
    },
    /// A blackboard entry written by the node (a script, SetBlackboard, an output
    /// port); `value` is its string form, absent when the entry was unset or left
    /// empty. `key` is where it landed: SubTree remaps followed.
    BlackboardWrite {
        uid: u32,
        id: String,
        key: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        value: Option<String>,
    },
}

impl NodeEvent {
    pub fn uid(&self) -> u32 {
        match self {
            NodeEvent::Transition { uid, .. }
            | NodeEvent::LeafTick { uid, .. }
            | NodeEvent::Halted { uid, .. }
            | NodeEvent::Counter { uid, .. }
            | NodeEvent::Skipped { uid, .. }
            | NodeEvent::BlackboardWrite { uid, .. } => *uid,
        }
    }

    /// The ID of the node it happened to.
    pub fn id(&self) -> &str {
        match self {
            NodeEvent::Transition { id, .. }
            | NodeEvent::LeafTick { id, .. }
            | NodeEvent::Halted { id, .. }
            | NodeEvent::Counter { id, .. }
            | NodeEvent::Skipped { id, .. }
            | NodeEvent::BlackboardWrite { id, .. } => id,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Category {
    Control,
    Decorator,
    Action,
    Condition,
    SubTree,
}

/// Static facts about one node, for views and events.
#[derive(Debug, Clone, Serialize)]
pub struct NodeInfo {
    pub uid: u32,
    /// Registration ID (`Sequence`, `PutOneStrawberryInBlender`, the tree ID of a SubTree).
    pub id: String,
    /// The tag as written when it differs from the ID (`Action` of
    /// `<Action ID="Pick"/>`): one of the five explicit tags, so static.
    pub tag: Option<&'static str>,
    pub name: Option<String>,
    pub category: Category,
    pub parent: Option<u32>,
    pub children: Vec<u32>,
    pub depth: u32,
    pub span: Span,
    /// Port attributes as written.
    pub ports: Vec<(String, String)>,
}

impl NodeInfo {
    pub fn display_name(&self) -> &str {
        self.name.as_deref().unwrap_or(&self.id)
    }

    pub fn port(&self, key: &str) -> Option<&str> {
        self.ports
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    /// A Repeat's `num_cycles` as written, when it is a number (not a
    /// blackboard value).
    pub fn literal_cycles(&self) -> Option<u32> {
        literal_cycles(&self.id, self.port("num_cycles"))
    }
}

/// The cycles a node with ID `id` and `num_cycles` port `value` repeats its
/// child: a Repeat's literal count, none for a blackboard value or another node.
pub fn literal_cycles(id: &str, value: Option<&str>) -> Option<u32> {
    value
        .filter(|_| id == "Repeat")
        .and_then(|v| v.trim().parse::<u32>().ok())
}

/// An error raised while ticking (BT.CPP throws these from tick()).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{file}:{span}: node '{path}' [{id}]: {message}")]
pub struct TickError {
    pub file: String,
    pub span: Span,
    pub uid: u32,
    pub path: String,
    pub id: String,
    pub message: String,
}

/// A [`TickError`] inside the engine: boxed, so that every node's result is 16
/// bytes instead of 120 (the error is rare).
pub(crate) type Fault = Box<TickError>;

/// A port value: a literal parsed at build time, or a blackboard key read per tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Param<T> {
    Lit(T),
    /// Index into `Tree::keys`.
    Key(u32),
}

#[derive(Debug, Clone, Copy)]
pub(crate) enum Tag {
    Sequence {
        memory: bool,
        asynch: bool,
    },
    ReactiveSequence,
    Fallback {
        asynch: bool,
    },
    ReactiveFallback,
    Parallel {
        success: Param<i32>,
        failure: Param<i32>,
    },
    ParallelAll {
        max_failures: Param<i32>,
    },
    IfThenElse,
    WhileDoElse,
    /// `variable` and the cases are string params: `Lit` indexes `Tree::strings`.
    Switch {
        cases: u8,
        variable: Option<Param<u32>>,
        case_base: u32,
    },
    Inverter,
    ForceSuccess,
    ForceFailure,
    Repeat {
        cycles: Param<i32>,
    },
    Retry {
        attempts: Param<i32>,
    },
    KeepRunningUntilFailure,
    RunOnce {
        then_skip: Param<bool>,
    },
    Delay {
        msec: Param<u32>,
    },
    Timeout {
        msec: Param<u32>,
    },
    SubTree,
    AlwaysSuccess,
    AlwaysFailure,
    Sleep {
        msec: Param<u32>,
    },
    Leaf {
        slot: u32,
        condition: bool,
    },
    /// `code` indexes `Tree::scripts`; [`NO_SCRIPT`] for an empty `code` (a no-op).
    Script {
        code: u32,
    },
    ScriptCondition {
        code: u32,
    },
    /// `value` indexes `Tree::strings` (the attribute as written).
    SetBlackboard {
        value: u32,
        key: Param<u32>,
    },
    UnsetBlackboard {
        key: Param<u32>,
    },
    Precondition {
        code: u32,
        otherwise: Param<u32>,
    },
    /// WasEntryUpdated; `entry` indexes `Tree::keys`.
    WasEntryUpdated {
        entry: u32,
    },
    /// SkipUnlessUpdated (SKIPPED) and WaitValueUpdate (RUNNING).
    EntryUpdated {
        entry: u32,
        if_not: Status,
    },
    /// TryCatch (4.10): the children but the last as a Sequence; on a failure the
    /// last child (the catch) runs, then the node fails.
    TryCatch {
        catch_on_halt: Param<bool>,
    },
    /// LoopInt / LoopBool / LoopDouble / LoopString; `slot` indexes `Tree::loops`.
    Loop {
        slot: u32,
    },
}

impl Tag {
    /// A BT.CPP DecoratorNode (SubTree is one): one child, reset when it completes.
    pub(crate) fn is_decorator(&self) -> bool {
        matches!(
            self,
            Tag::Inverter
                | Tag::ForceSuccess
                | Tag::ForceFailure
                | Tag::Repeat { .. }
                | Tag::Retry { .. }
                | Tag::KeepRunningUntilFailure
                | Tag::RunOnce { .. }
                | Tag::Delay { .. }
                | Tag::Timeout { .. }
                | Tag::SubTree
                | Tag::Precondition { .. }
                | Tag::EntryUpdated { .. }
                | Tag::Loop { .. }
        )
    }
}

/// `Tag::Script` / `Tag::ScriptCondition` with an empty `code`.
pub(crate) const NO_SCRIPT: u32 = u32::MAX;

/// A node's pre- and post-condition scripts (indices into `Tree::scripts`), in
/// BT.CPP's order: `_failureIf`, `_successIf`, `_skipIf`, `_while`, then
/// `_onSuccess`, `_onFailure`, `_post`, `_onHalted`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Conditions {
    pub pre: [Option<u32>; 4],
    pub post: [Option<u32>; 4],
}

/// Mutable per-node state; each kind uses the fields it needs.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct State {
    pub idx: u32,
    pub skipped: u32,
    pub count: i32,
    pub running_child: i32,
    pub succ: u32,
    pub fail: u32,
    pub started: bool,
    pub done: bool,
    pub flag: bool,
    pub returned: Status,
    pub t0: Duration,
    /// The entry sequence number last seen (WasEntryUpdated and friends).
    pub seq: u64,
    /// A plugin leaf restored RUNNING from a checkpoint: its instance is new,
    /// so its next tick is a start (its parents see the run they had).
    pub fresh: bool,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct NodeRt {
    pub status: Status,
    pub tag: Tag,
    pub first: u32,
    pub len: u32,
    pub scope: u32,
    /// 1 + index into `Tree::conditions`, 0 for a node without scripts.
    pub cond: u32,
}

/// A built tree, ready to tick.
pub struct Tree {
    pub(crate) file: String,
    /// What a tick reads of every node, small so that a big tree's walk stays in cache.
    pub(crate) nodes: Vec<NodeRt>,
    /// Per-node state, indexed like `nodes`, read only by the nodes that keep some.
    pub(crate) states: Vec<State>,
    pub(crate) infos: Vec<NodeInfo>,
    pub(crate) child_ids: Vec<u32>,
    /// Parallel / ParallelAll completion flags, indexed like `child_ids`.
    pub(crate) completed: Vec<bool>,
    pub(crate) leaves: Vec<Box<dyn Leaf>>,
    pub(crate) keys: Vec<String>,
    pub(crate) strings: Vec<String>,
    pub(crate) switch_cases: Vec<Option<Param<u32>>>,
    pub(crate) scripts: Vec<crate::bt::script::Script>,
    /// Where each script's names live, cached (one per script).
    pub(crate) sites: Vec<blackboard::Site>,
    /// Registered scripting enums.
    pub(crate) enums: rustc_hash::FxHashMap<String, i64>,
    pub(crate) loops: Vec<scripted::LoopRt>,
    pub(crate) conditions: Vec<Conditions>,
    /// Blackboard writes the events since the last drain refer to.
    pub(crate) written: Vec<(u32, blackboard::Write)>,
    /// An error raised by an `_onHalted` script while halting, returned by the next tick.
    pub(crate) halt_error: Option<Fault>,
    pub(crate) blackboard: Blackboard,
    pub(crate) clock: Box<dyn Clock>,
    pub(crate) events: Vec<Event>,
    pub(crate) recording: bool,
    pub(crate) wakeup: bool,
    pub(crate) ticks: u64,
    /// A monitor's breakpoints and fault injection (Groot2), if one is attached.
    pub(crate) hooks: Option<std::sync::Arc<dyn TickHooks>>,
    /// The node a breakpoint held during the last tick.
    pub(crate) held: Option<u32>,
    /// Set by a pre-tick hold for `exec`: report RUNNING, keep the stored status.
    pub(crate) holding: bool,
    /// Results a post-tick breakpoint keeps until it is unlocked: (uid, status).
    pub(crate) parked: Vec<(u32, Status)>,
}

impl Tree {
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    pub fn file(&self) -> &str {
        &self.file
    }

    /// Static facts of every node, index = uid − 1.
    pub fn infos(&self) -> &[NodeInfo] {
        &self.infos
    }

    pub fn info(&self, uid: u32) -> Option<&NodeInfo> {
        self.infos.get((uid as usize).wrapping_sub(1))
    }

    /// BT.CPP's full path of a node: `Sequence::1`, `Go::3/Move::4` (the names of
    /// enclosing SubTrees, then the node's `name`, or `ID::uid` without one).
    /// Computed on demand, so building a big tree allocates no paths.
    /// `e` as streams carry it: with its node's ID (and a leaf's name).
    pub fn describe(&self, e: &Event) -> NodeEvent {
        let info = |uid: u32| self.info(uid);
        let id = |uid: u32| info(uid).map(|i| i.id.clone()).unwrap_or_default();
        match *e {
            Event::Transition { uid, from, to } => NodeEvent::Transition {
                uid,
                id: id(uid),
                from,
                to,
            },
            Event::LeafTick {
                uid,
                started,
                returns,
            } => NodeEvent::LeafTick {
                uid,
                id: id(uid),
                name: info(uid).and_then(|i| i.name.clone()),
                call: if started { Call::Start } else { Call::Tick },
                returns,
            },
            Event::Halted { uid } => NodeEvent::Halted { uid, id: id(uid) },
            Event::Counter { uid, counter } => NodeEvent::Counter {
                uid,
                id: id(uid),
                counter,
            },
            Event::Skipped { uid } => NodeEvent::Skipped { uid, id: id(uid) },
            Event::Write { uid, slot } => {
                let w = self.written.get(slot as usize).map(|(_, w)| w);
                NodeEvent::BlackboardWrite {
                    uid,
                    id: id(uid),
                    key: w.map(|w| w.key.to_string()).unwrap_or_default(),
                    value: w.and_then(|w| w.value.as_ref().map(|v| v.to_string())),
                }
            }
        }
    }

    pub fn path(&self, uid: u32) -> String {
        path_in(uid, self.len(), |u| {
            self.info(u).map(|i| PathStep {
                parent: i.parent,
                category: i.category,
                id: &i.id,
                name: i.name.as_deref(),
            })
        })
    }

    pub fn status(&self, uid: u32) -> Option<Status> {
        self.nodes
            .get((uid as usize).wrapping_sub(1))
            .map(|n| n.status)
    }

    /// Retry attempt / repeat cycle of a RetryUntilSuccessful or Repeat node.
    pub fn counter(&self, uid: u32) -> Option<Counter> {
        let i = (uid as usize).checked_sub(1)?;
        let n = self.nodes.get(i)?;
        let (kind, p) = match n.tag {
            Tag::Retry { attempts } => (CounterKind::Retry, attempts),
            Tag::Repeat { cycles } => (CounterKind::Repeat, cycles),
            _ => return None,
        };
        let total = self.int_param(i, p, "").unwrap_or(0);
        Some(Counter {
            kind,
            done: self.states[i].count,
            total,
        })
    }

    pub fn blackboard(&self) -> &Blackboard {
        &self.blackboard
    }

    pub fn blackboard_mut(&mut self) -> &mut Blackboard {
        &mut self.blackboard
    }

    /// BT.CPP's `registerScriptingEnum`: names scripts read as these numbers
    /// (before any blackboard entry of that name).
    pub fn set_enums(&mut self, enums: impl IntoIterator<Item = (String, i64)>) {
        self.enums = enums.into_iter().collect();
    }

    /// Turn event recording off (benchmarks of the bare engine) or on (the default).
    pub fn set_recording(&mut self, on: bool) {
        self.recording = on;
        self.blackboard.logging = on;
        self.blackboard.log = Vec::new();
    }

    /// Events since the last drain, in the order they happened.
    pub fn drain_events(&mut self) -> std::vec::Drain<'_, Event> {
        self.events.drain(..)
    }

    /// Root ticks so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Whether a node asked to be ticked again at once (BT.CPP's wake-up signal).
    pub fn wakeup_requested(&self) -> bool {
        self.wakeup
    }

    /// BT.CPP `tickExactlyOnce()`: one root tick; a completed root is reset to IDLE.
    pub fn tick_exactly_once(&mut self) -> Result<Status, TickError> {
        self.begin_tick().map_err(|e| *e)?;
        let s = self.exec(0).map_err(|e| *e)?;
        if s.is_completed() {
            self.reset_status(0);
        }
        Ok(s)
    }

    /// BT.CPP `tickOnce()`: one tick, repeated at once while the tree is RUNNING
    /// and some node emitted the wake-up signal.
    pub fn tick_once(&mut self) -> Result<Status, TickError> {
        self.begin_tick().map_err(|e| *e)?;
        let mut s = self.exec(0).map_err(|e| *e)?;
        while s == Status::Running && self.wakeup {
            self.wakeup = false;
            s = self.exec(0).map_err(|e| *e)?;
        }
        if s.is_completed() {
            self.reset_status(0);
        }
        Ok(s)
    }

    fn begin_tick(&mut self) -> Result<(), Fault> {
        self.ticks += 1;
        self.wakeup = false;
        self.held = None;
        if self.events.is_empty() {
            self.written.clear();
            self.blackboard.log_drained();
        }
        // Writes made from outside the tree (the session's config) are not a node's.
        self.blackboard.log.clear();
        match self.halt_error.take() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Moves the blackboard's write log into the event buffer, as writes of `uid`.
    #[inline]
    pub(crate) fn collect_writes(&mut self, i: usize) {
        if !self.blackboard.log.is_empty() {
            self.move_writes(i);
        }
    }

    // Out of line: most nodes write nothing.
    #[inline(never)]
    fn move_writes(&mut self, i: usize) {
        for w in self.blackboard.log.drain(..) {
            let slot = self.written.len() as u32;
            self.written.push((i as u32 + 1, w));
            self.events.push(Event::Write {
                uid: i as u32 + 1,
                slot,
            });
        }
    }

    /// The final value of every root blackboard entry (empty entries as `None`).
    pub fn root_entries(&self) -> Vec<(String, Option<String>)> {
        self.blackboard
            .entries(0)
            .into_iter()
            .map(|(k, e)| (k.to_string(), e.value.as_ref().map(|v| v.to_string())))
            .collect()
    }

    /// The entries of the blackboard node `uid` works on that live there (a
    /// SubTree's own, not its parent's remapped ones), sorted by key.
    pub fn local_entries(&self, uid: u32) -> Vec<(String, Option<crate::bt::script::Value>)> {
        let Some(n) = self.nodes.get(uid.wrapping_sub(1) as usize) else {
            return Vec::new();
        };
        self.blackboard
            .entries(n.scope as usize)
            .into_iter()
            .map(|(k, e)| (k.to_string(), e.value.clone()))
            .collect()
    }

    /// BT.CPP `haltTree()`: halt the root, then every node, then reset the root.
    /// Only RUNNING leaves see halt().
    pub fn halt_tree(&mut self) {
        if self.nodes.is_empty() {
            return;
        }
        self.halt_node(0);
        for i in 0..self.nodes.len() {
            self.halt_node(i);
        }
        self.reset_status(0);
    }

    // ---- status bookkeeping shared by every node kind ----

    #[inline(always)]
    pub(crate) fn set_status(&mut self, i: usize, s: Status) {
        let n = &mut self.nodes[i];
        if n.status != s {
            if self.recording {
                self.events.push(Event::Transition {
                    uid: i as u32 + 1,
                    from: n.status,
                    to: s,
                });
            }
            n.status = s;
        }
    }

    #[inline]
    pub(crate) fn reset_status(&mut self, i: usize) {
        self.set_status(i, Status::Idle);
    }

    #[inline]
    pub(crate) fn child(&self, i: usize, k: u32) -> usize {
        let n = &self.nodes[i];
        self.child_ids[(n.first + k) as usize] as usize
    }

    /// BT.CPP haltChild/resetChild: halt it if RUNNING, then reset it to IDLE.
    #[inline(always)]
    pub(crate) fn reset_child_at(&mut self, i: usize, k: u32) {
        let c = self.child(i, k);
        self.reset_node(c);
    }

    #[inline(always)]
    fn reset_node(&mut self, c: usize) {
        if self.nodes[c].status == Status::Running {
            self.halt_node(c);
        }
        self.reset_status(c);
    }

    pub(crate) fn reset_children(&mut self, i: usize) {
        let n = &self.nodes[i];
        for k in n.first as usize..(n.first + n.len) as usize {
            self.reset_node(self.child_ids[k] as usize);
        }
    }

    pub(crate) fn err(&self, i: usize, message: impl Into<String>) -> Fault {
        let info = &self.infos[i];
        Box::new(TickError {
            file: self.file.clone(),
            span: info.span,
            uid: info.uid,
            path: self.path(info.uid),
            id: info.id.clone(),
            message: message.into(),
        })
    }

    pub(crate) fn counter_event(&mut self, i: usize, kind: CounterKind, total: i32) {
        if self.recording {
            let counter = Counter {
                kind,
                done: self.states[i].count,
                total,
            };
            self.events.push(Event::Counter {
                uid: i as u32 + 1,
                counter,
            });
        }
    }

    fn read_key(&self, i: usize, key: u32, port: &str) -> Result<std::borrow::Cow<'_, str>, Fault> {
        let key = &self.keys[key as usize];
        self.blackboard
            .get(self.nodes[i].scope as usize, key)
            .ok_or_else(|| {
                self.err(
                    i,
                    format!("Missing parameter [{port}]: blackboard entry '{key}' is not set"),
                )
            })
    }

    pub(crate) fn int_param(&self, i: usize, p: Param<i32>, port: &str) -> Result<i32, Fault> {
        match p {
            Param::Lit(v) => Ok(v),
            Param::Key(k) => {
                let v = self.read_key(i, k, port)?;
                crate::bt::schema::parse_int(v.trim())
                    .and_then(|v| i32::try_from(v).ok())
                    .ok_or_else(|| {
                        self.err(
                            i,
                            format!("port {port}: \"{v}\" can not be converted to int"),
                        )
                    })
            }
        }
    }

    pub(crate) fn uint_param(&self, i: usize, p: Param<u32>, port: &str) -> Result<u32, Fault> {
        match p {
            Param::Lit(v) => Ok(v),
            Param::Key(k) => {
                let v = self.read_key(i, k, port)?;
                crate::bt::schema::parse_int(v.trim())
                    .and_then(|v| u32::try_from(v).ok())
                    .ok_or_else(|| {
                        self.err(
                            i,
                            format!("port {port}: \"{v}\" can not be converted to unsigned int"),
                        )
                    })
            }
        }
    }

    pub(crate) fn bool_param(&self, i: usize, p: Param<bool>, port: &str) -> Result<bool, Fault> {
        match p {
            Param::Lit(v) => Ok(v),
            Param::Key(k) => {
                let v = self.read_key(i, k, port)?;
                crate::bt::schema::parse_bool(v.trim()).ok_or_else(|| {
                    self.err(
                        i,
                        format!("port {port}: \"{v}\" can not be converted to bool"),
                    )
                })
            }
        }
    }

    /// A string port; `None` when it names a blackboard entry that is not set.
    pub(crate) fn str_param(&self, i: usize, p: Param<u32>) -> Option<std::borrow::Cow<'_, str>> {
        match p {
            Param::Lit(s) => Some(std::borrow::Cow::Borrowed(&self.strings[s as usize])),
            Param::Key(k) => self
                .blackboard
                .get(self.nodes[i].scope as usize, &self.keys[k as usize]),
        }
    }

    pub(crate) fn now(&self) -> Duration {
        self.clock.now()
    }
}
