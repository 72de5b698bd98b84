//! A running tree's state at a step boundary, for going on with it in another
//! process: every node's status and run state (sequence positions, retry and
//! repeat counts, timers), the Parallel completion flags, the Loop queues and
//! the blackboard. Restored onto the same tree built anew, the run goes on
//! where it stood; a leaf served by a plugin that was RUNNING starts again
//! (nothing of a plugin's own state outlives its instance), every other node
//! keeps what it had.

use super::scripted::LoopQueue;
use super::{Category, Event, State, Status, Tag, Tree};
use crate::bt::script::Value;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use std::collections::{BTreeSet, VecDeque};
use std::time::Duration;

/// The state of a tree, as `Tree::checkpoint` takes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The tree it was taken of: its node count and a digest of every node's
    /// ID, parent and kind. It restores onto that tree only.
    pub nodes: u32,
    pub shape: String,
    /// Nodes not as built, uid order.
    pub states: Vec<NodeState>,
    /// Parallel children that completed (indices into the child table).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub completed: Vec<u32>,
    /// Loop nodes working through a queue: uid and what is left of it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub loops: Vec<(u32, Vec<Stored>)>,
    /// Every blackboard entry, per scope.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub entries: Vec<StoredEntry>,
}

/// A node's status and run state; the fields at their built value are left out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeState {
    pub uid: u32,
    pub status: Status,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub idx: u32,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub skipped: u32,
    #[serde(default, skip_serializing_if = "is_zero_i")]
    pub count: i32,
    #[serde(default = "minus_one", skip_serializing_if = "is_minus_one")]
    pub running_child: i32,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub succ: u32,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub fail: u32,
    #[serde(default, skip_serializing_if = "is_false")]
    pub started: bool,
    #[serde(default, skip_serializing_if = "is_false")]
    pub done: bool,
    #[serde(default, skip_serializing_if = "is_false")]
    pub flag: bool,
    #[serde(default, skip_serializing_if = "is_idle")]
    pub returned: Status,
    /// A timer's start on the run's clock, nanoseconds.
    #[serde(default, skip_serializing_if = "is_zero_u")]
    pub t0_ns: u64,
    #[serde(default, skip_serializing_if = "is_zero_u")]
    pub seq: u64,
}

/// A blackboard value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Stored {
    Int(i64),
    Real(f64),
    Str(String),
}

/// One blackboard entry of one scope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StoredEntry {
    pub scope: usize,
    pub key: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<Stored>,
    #[serde(default, skip_serializing_if = "is_zero_u")]
    pub seq: u64,
    #[serde(default, skip_serializing_if = "is_false")]
    pub scripted: bool,
    #[serde(default, skip_serializing_if = "is_false")]
    pub retyped: bool,
    /// The value's type is its own, not the one a port declared (the declared
    /// type itself comes with the tree, built anew).
    #[serde(default, skip_serializing_if = "is_false")]
    pub own_type: bool,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RestoreError {
    #[error("the checkpoint is of another tree ({theirs} nodes, shape {shape}; this one has {ours} nodes, shape {our_shape})")]
    OtherTree {
        theirs: u32,
        shape: String,
        ours: u32,
        our_shape: String,
    },
    #[error("the checkpoint names node {0}, which the tree does not have")]
    NoNode(u32),
    #[error("the checkpoint names blackboard scope {0}, which the tree does not have")]
    NoScope(usize),
    #[error("the checkpoint's Parallel flag {0} is outside the tree's child table")]
    NoChild(u32),
    #[error("the checkpoint's loop at node {0} is not a Loop node")]
    NoLoop(u32),
    #[error("the checkpoint's blackboard is past its bounds: {0}")]
    TooLarge(String),
}

fn is_zero(v: &u32) -> bool {
    *v == 0
}
fn is_zero_i(v: &i32) -> bool {
    *v == 0
}
fn is_zero_u(v: &u64) -> bool {
    *v == 0
}
fn is_false(v: &bool) -> bool {
    !*v
}
fn is_idle(s: &Status) -> bool {
    *s == Status::Idle
}
fn minus_one() -> i32 {
    -1
}
fn is_minus_one(v: &i32) -> bool {
    *v == -1
}

/// A node's run state as the tree builds it.
const BUILT: State = State {
    idx: 0,
    skipped: 0,
    count: 0,
    running_child: -1,
    succ: 0,
    fail: 0,
    started: false,
    done: false,
    flag: false,
    returned: Status::Idle,
    t0: Duration::ZERO,
    seq: 0,
    fresh: false,
};

impl From<&Value> for Stored {
    fn from(v: &Value) -> Stored {
        match v {
            Value::Int(i) => Stored::Int(*i),
            Value::Real(r) => Stored::Real(*r),
            Value::Str(s) => Stored::Str(s.clone()),
        }
    }
}

impl From<&Stored> for Value {
    fn from(v: &Stored) -> Value {
        match v {
            Stored::Int(i) => Value::Int(*i),
            Stored::Real(r) => Value::Real(*r),
            Stored::Str(s) => Value::Str(s.clone()),
        }
    }
}

impl NodeState {
    fn of(uid: u32, status: Status, st: &State) -> NodeState {
        NodeState {
            uid,
            status,
            idx: st.idx,
            skipped: st.skipped,
            count: st.count,
            running_child: st.running_child,
            succ: st.succ,
            fail: st.fail,
            started: st.started,
            done: st.done,
            flag: st.flag,
            returned: st.returned,
            t0_ns: u64::try_from(st.t0.as_nanos()).unwrap_or(u64::MAX),
            seq: st.seq,
        }
    }

    fn state(&self) -> State {
        State {
            idx: self.idx,
            skipped: self.skipped,
            count: self.count,
            running_child: self.running_child,
            succ: self.succ,
            fail: self.fail,
            started: self.started,
            done: self.done,
            flag: self.flag,
            returned: self.returned,
            t0: Duration::from_nanos(self.t0_ns),
            seq: self.seq,
            fresh: false,
        }
    }
}

impl Tree {
    /// A digest of the tree's shape: every node's ID, parent and kind.
    pub fn shape(&self) -> String {
        let mut h = sha2::Sha256::new();
        for i in &self.infos {
            h.update(i.id.as_bytes());
            h.update([0]);
            h.update(i.parent.unwrap_or(0).to_le_bytes());
            h.update([i.category as u8]);
        }
        h.finalize()[..8]
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    }

    /// Whether `uid` is a leaf served by a plugin (an action or condition of
    /// the session's bindings), not one of the engine's own nodes.
    pub fn is_plugin_leaf(&self, uid: u32) -> bool {
        let i = (uid as usize).wrapping_sub(1);
        self.nodes
            .get(i)
            .is_some_and(|n| matches!(n.tag, Tag::Leaf { .. }))
    }

    /// The tree's state now.
    pub fn checkpoint(&self) -> Checkpoint {
        let states = self
            .nodes
            .iter()
            .zip(&self.states)
            .enumerate()
            .filter(|(_, (n, st))| n.status != Status::Idle || !same_state(st, &BUILT))
            .map(|(i, (n, st))| NodeState::of(i as u32 + 1, n.status, st))
            .collect();
        let completed = self
            .completed
            .iter()
            .enumerate()
            .filter(|(_, c)| **c)
            .map(|(i, _)| i as u32)
            .collect();
        let loops = self
            .nodes
            .iter()
            .enumerate()
            .filter_map(|(i, n)| match n.tag {
                Tag::Loop { slot } => self.loops.get(slot as usize).and_then(|l| {
                    l.items
                        .as_ref()
                        .map(|q| (i as u32 + 1, q.iter().map(Stored::from).collect()))
                }),
                _ => None,
            })
            .collect();
        let entries = (0..self.blackboard.scope_count())
            .flat_map(|scope| {
                self.blackboard
                    .entries(scope)
                    .into_iter()
                    .map(move |(key, e)| StoredEntry {
                        scope,
                        key: key.to_string(),
                        value: e.value.as_ref().map(Stored::from),
                        seq: e.seq,
                        scripted: e.scripted,
                        retyped: e.retyped,
                        own_type: e.own_type,
                    })
            })
            .collect();
        Checkpoint {
            nodes: self.nodes.len() as u32,
            shape: self.shape(),
            states,
            completed,
            loops,
            entries,
        }
    }

    /// Puts `cp`'s state on this tree (built anew from the same document):
    /// changes nothing when it is another tree's. A plugin leaf that was
    /// RUNNING stays RUNNING to its parents, and its new instance is started
    /// at its next tick (its action begins afresh); their uids are returned. When recording, the restored statuses and
    /// counters are queued as events (from IDLE), so every watcher of the run
    /// sees where it stands.
    ///
    /// `done` are the plugin actions that completed after the checkpoint was
    /// taken (recorded as they ended): each is restored with that status, as
    /// if it had just returned it, so that it is not done again.
    pub fn restore(
        &mut self,
        cp: &Checkpoint,
        done: &[(u32, Status)],
    ) -> Result<Vec<u32>, RestoreError> {
        self.check_restorable(cp, done)?;
        let restarted = self.restore_states(cp, done);
        self.restore_queues_and_entries(cp);
        if self.recording {
            self.queue_restored_events();
        }
        Ok(restarted)
    }

    /// The checkpoint fits this tree (its nodes, completion flags, loops and
    /// scopes), checked whole before anything changes.
    fn check_restorable(
        &self,
        cp: &Checkpoint,
        done: &[(u32, Status)],
    ) -> Result<(), RestoreError> {
        let (ours, our_shape) = (self.nodes.len() as u32, self.shape());
        if cp.nodes != ours || cp.shape != our_shape {
            return Err(RestoreError::OtherTree {
                theirs: cp.nodes,
                shape: cp.shape.clone(),
                ours,
                our_shape,
            });
        }
        // Checked whole before anything changes.
        for s in &cp.states {
            if s.uid == 0 || s.uid > ours {
                return Err(RestoreError::NoNode(s.uid));
            }
        }
        if let Some(&c) = cp
            .completed
            .iter()
            .find(|&&c| c as usize >= self.completed.len())
        {
            return Err(RestoreError::NoChild(c));
        }
        if let Some((uid, _)) = done
            .iter()
            .find(|(u, s)| *u == 0 || *u > ours || !s.is_completed())
        {
            return Err(RestoreError::NoNode(*uid));
        }
        for (uid, _) in &cp.loops {
            let is_loop = (*uid as usize)
                .checked_sub(1)
                .and_then(|i| self.nodes.get(i))
                .is_some_and(|n| matches!(n.tag, Tag::Loop { .. }));
            if !is_loop {
                return Err(RestoreError::NoLoop(*uid));
            }
        }
        if let Some(e) = cp
            .entries
            .iter()
            .find(|e| e.scope >= self.blackboard.scope_count())
        {
            return Err(RestoreError::NoScope(e.scope));
        }
        self.restored_size_fits(cp)?;
        Ok(())
    }

    /// Every node's status and run state as checkpointed; a RUNNING action
    /// restarts at its next tick unless it ended since (`done`). The uids of
    /// the restarted ones.
    fn restore_states(&mut self, cp: &Checkpoint, done: &[(u32, Status)]) -> Vec<u32> {
        let mut restarted = Vec::new();
        for s in &cp.states {
            let i = s.uid as usize - 1;
            let (n, st) = (&mut self.nodes[i], &mut self.states[i]);
            if matches!(n.tag, Tag::Leaf { .. }) && s.status == Status::Running {
                // Still RUNNING to its parents; started anew at its next tick.
                n.status = Status::Running;
                *st = State {
                    fresh: true,
                    ..BUILT
                };
                match done.iter().rev().find(|(u, _)| *u == s.uid) {
                    // It ended before the process did: its parents get its status.
                    Some(&(_, status)) => {
                        n.status = status;
                        *st = BUILT;
                    }
                    None => restarted.push(s.uid),
                }
            } else {
                n.status = s.status;
                *st = s.state();
            }
        }
        for c in self.completed.iter_mut() {
            *c = false;
        }
        for &c in &cp.completed {
            self.completed[c as usize] = true;
        }
        restarted
    }

    /// The loops' queues and the blackboard as checkpointed.
    fn restore_queues_and_entries(&mut self, cp: &Checkpoint) {
        for (uid, items) in &cp.loops {
            if let Tag::Loop { slot } = self.nodes[*uid as usize - 1].tag {
                if let Some(l) = self.loops.get_mut(slot as usize) {
                    self.blackboard.release(std::mem::take(&mut l.held));
                    l.items = Some(items.iter().map(Value::from).collect::<VecDeque<_>>());
                }
            }
        }
        let kept: BTreeSet<(usize, &str)> = cp
            .entries
            .iter()
            .map(|e| (e.scope, e.key.as_str()))
            .collect();
        for scope in 0..self.blackboard.scope_count() {
            let gone: Vec<String> = self
                .blackboard
                .entries(scope)
                .into_iter()
                .filter(|(k, _)| !kept.contains(&(scope, *k)))
                .map(|(k, _)| k.to_string())
                .collect();
            for k in gone {
                self.blackboard.unset_quietly(scope, &k);
            }
        }
        for e in &cp.entries {
            self.blackboard.put_back(
                e.scope,
                &e.key,
                e.value.as_ref().map(Value::from),
                e.seq,
                (e.scripted, e.retyped, e.own_type),
            );
        }
        // Counted as when the loops read their queues (checked above).
        for (uid, items) in &cp.loops {
            if let Tag::Loop { slot } = self.nodes[*uid as usize - 1].tag {
                if let Some(l) = self.loops.get_mut(slot as usize) {
                    if matches!(l.queue, LoopQueue::Key(_)) {
                        l.held = stored_bytes(items);
                        let _ = self.blackboard.hold(l.held);
                    }
                }
            }
        }
    }

    /// The restored statuses and counters queued as events (from IDLE).
    pub(super) fn queue_restored_events(&mut self) {
        for (i, n) in self.nodes.iter().enumerate() {
            if n.status != Status::Idle {
                self.events.push(Event::Transition {
                    uid: i as u32 + 1,
                    from: Status::Idle,
                    to: n.status,
                });
            }
        }
        for i in 0..self.nodes.len() {
            let uid = i as u32 + 1;
            if self.states[i].count != 0 {
                if let Some(counter) = self.counter(uid) {
                    self.events.push(Event::Counter { uid, counter });
                }
            }
        }
    }

    /// Whether `e` starts or ends a step: an action leaf served by a plugin
    /// began (a checkpoint then has it RUNNING, so that its end, said the
    /// moment it comes, can be put on it) or completed (a checkpoint after it
    /// keeps the step done).
    pub fn marks_step(&self, e: &Event) -> bool {
        match *e {
            Event::Transition { uid, from, to } => {
                (to.is_completed() || (from == Status::Idle && to == Status::Running))
                    && self.is_plugin_leaf(uid)
                    && self
                        .info(uid)
                        .is_some_and(|i| i.category == Category::Action)
            }
            _ => false,
        }
    }
}

/// What the queue `items` takes, as [`super::scripted::LoopKind::bytes`] counts it.
fn stored_bytes(items: &[Stored]) -> usize {
    items
        .iter()
        .map(|v| {
            std::mem::size_of::<Value>()
                + match v {
                    Stored::Str(s) => s.len(),
                    _ => 0,
                }
        })
        .fold(0, usize::saturating_add)
}

impl Tree {
    /// A checkpoint's strings and queues within this blackboard's bounds, as the
    /// run that wrote it had them.
    fn restored_size_fits(&self, cp: &Checkpoint) -> Result<(), RestoreError> {
        let bounds = self.blackboard.bounds();
        let mut total = 0usize;
        for e in &cp.entries {
            if let Some(Stored::Str(s)) = &e.value {
                if s.len() > bounds.value_bytes {
                    return Err(RestoreError::TooLarge(format!(
                        "entry [{}] is {} bytes; a blackboard value holds at most {} bytes",
                        e.key,
                        s.len(),
                        bounds.value_bytes
                    )));
                }
                total = total.saturating_add(s.len());
            }
        }
        for (uid, items) in &cp.loops {
            let keyed = match self.nodes[*uid as usize - 1].tag {
                Tag::Loop { slot } => self
                    .loops
                    .get(slot as usize)
                    .is_some_and(|l| matches!(l.queue, LoopQueue::Key(_))),
                _ => false,
            };
            if keyed {
                total = total.saturating_add(stored_bytes(items));
            }
        }
        if total > bounds.total_bytes {
            return Err(RestoreError::TooLarge(format!(
                "it holds {total} bytes of strings and queues; the bound is {} bytes",
                bounds.total_bytes
            )));
        }
        Ok(())
    }
}

fn same_state(a: &State, b: &State) -> bool {
    a.idx == b.idx
        && a.skipped == b.skipped
        && a.count == b.count
        && a.running_child == b.running_child
        && a.succ == b.succ
        && a.fail == b.fail
        && a.started == b.started
        && a.done == b.done
        && a.flag == b.flag
        && a.returned == b.returned
        && a.t0 == b.t0
        && a.seq == b.seq
}
