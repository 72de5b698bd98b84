//! Scripts in the tick: pre/post conditions around any node (BT.CPP 4.10's
//! `TreeNode::executeTick`, `checkPreConditions`, `checkPostConditions`,
//! `haltNode`), and the built-ins that run scripts or touch the blackboard:
//! `Script`, `ScriptCondition`, `Precondition`, `SetBlackboard`,
//! `WasEntryUpdated` and the entry-updated decorators.

use super::blackboard::SetValue;
use super::{Fault, Param, Status, Tree};
use crate::bt::schema::{self, EntryType};
use crate::bt::script::Value;
use std::collections::VecDeque;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum LoopKind {
    Int,
    Bool,
    Double,
    Str,
}

impl LoopKind {
    /// BT.CPP's `convertFromString<SharedQueue<T>>` (see [`schema::convert_queue`]).
    pub fn parse(self, s: &str) -> Result<VecDeque<Value>, String> {
        let t = match self {
            LoopKind::Int => EntryType::Int,
            LoopKind::Bool => EntryType::Bool,
            LoopKind::Double => EntryType::Real,
            LoopKind::Str => EntryType::Str,
        };
        schema::convert_queue(t, s)
    }

    /// What [`LoopKind::parse`] of `s` takes: a value per element, and the
    /// strings' bytes.
    pub fn bytes(self, s: &str) -> usize {
        let elements = if s.is_empty() {
            0
        } else {
            let parts = s.strip_suffix(';').unwrap_or(s);
            parts.bytes().filter(|&c| c == b';').count() + 1
        };
        let strings = if self == LoopKind::Str { s.len() } else { 0 };
        elements * std::mem::size_of::<Value>() + strings
    }
}

#[derive(Debug, Clone)]
pub(crate) enum LoopQueue {
    /// A literal, parsed at load.
    Static(VecDeque<Value>),
    /// `{key}`: a string entry, parsed when the loop starts.
    Key(u32),
}

/// A Loop node's ports and the queue it is working through.
#[derive(Debug, Clone)]
pub(crate) struct LoopRt {
    pub kind: LoopKind,
    pub queue: LoopQueue,
    pub if_empty: Param<u32>,
    /// The `value` output port (a `{key}`), if any.
    pub value: Option<Param<u32>>,
    pub items: Option<VecDeque<Value>>,
    /// Bytes `items` holds on the blackboard's bound, when read from an entry.
    pub held: usize,
}

type R = Result<Status, Fault>;

impl Tree {
    /// A node with pre/post conditions: `_failureIf`, `_successIf`, `_skipIf` are
    /// checked only when it is IDLE (or was skipped), `_while` also while it runs
    /// (false then halts it); the first that decides replaces the tick. After a
    /// completed status, `_onSuccess` or `_onFailure`, then `_post`.
    pub(crate) fn tick_with_conditions(&mut self, i: usize, c: usize) -> R {
        // Only what this tick reads is copied out (the post scripts are read
        // after the tick, and most nodes have one pre script).
        let pre = self.conditions[c].pre;
        let decided = match self.nodes[i].status {
            Status::Idle | Status::Skipped => self.pre_conditions(i, pre)?,
            Status::Running => match pre[3] {
                Some(script) if !self.test_script(i, script)? => {
                    self.halt_node(i);
                    Some(Status::Skipped)
                }
                _ => None,
            },
            _ => None,
        };
        let s = match decided {
            Some(s) => s,
            None => self.tick_hooked(i)?,
        };
        if self.holding {
            return Ok(Status::Running);
        }
        if s.is_completed() {
            let post = &self.conditions[c].post;
            let (on, after) = (post[if s == Status::Success { 0 } else { 1 }], post[2]);
            if let Some(script) = on {
                self.run_script(i, script)?;
            }
            if let Some(script) = after {
                self.run_script(i, script)?;
            }
        }
        Ok(s)
    }

    /// The first of `_failureIf`, `_successIf`, `_skipIf`, `_while` that
    /// decides the tick of an IDLE (or skipped) node, and how.
    #[inline]
    fn pre_conditions(&mut self, i: usize, pre: [Option<u32>; 4]) -> Result<Option<Status>, Fault> {
        for (k, script) in pre.into_iter().enumerate() {
            let Some(script) = script else { continue };
            let holds = self.test_script(i, script)?;
            let decided = match (k, holds) {
                (0, true) => Status::Failure,
                (1, true) => Status::Success,
                (2, true) | (3, false) => Status::Skipped,
                _ => continue,
            };
            return Ok(Some(decided));
        }
        Ok(None)
    }

    /// `_onHalted`, after a node was halted. An error is kept for the next tick:
    /// halting cannot fail, but the fault must not be lost.
    pub(crate) fn on_halted(&mut self, i: usize) {
        let Some(script) = (match self.nodes[i].cond {
            0 => None,
            c => self.conditions[c as usize - 1].post[3],
        }) else {
            return;
        };
        if let Err(e) = self.run_script(i, script) {
            self.halt_error.get_or_insert(e);
        }
    }

    /// Runs script `k` in node `i`'s blackboard scope; its writes become events.
    pub(crate) fn run_script(&mut self, i: usize, k: u32) -> Result<Value, Fault> {
        let scope = self.nodes[i].scope as usize;
        let script = &self.scripts[k as usize];
        let site = &mut self.sites[k as usize];
        let r = script.run(
            &mut self
                .blackboard
                .vars(scope, script.names(), site, &self.enums),
        );
        self.collect_writes(i);
        r.map_err(|e| self.script_err(i, k, e))
    }

    #[inline]
    pub(crate) fn test_script(&mut self, i: usize, k: u32) -> Result<bool, Fault> {
        let scope = self.nodes[i].scope as usize;
        let script = &self.scripts[k as usize];
        let site = &mut self.sites[k as usize];
        let mut vars = self
            .blackboard
            .vars(scope, script.names(), site, &self.enums);
        // A comparison of a number reads nothing but it, and writes nothing.
        if let Some(holds) = script.quick_test(&vars) {
            return Ok(holds);
        }
        let r = script.test(&mut vars);
        if script.writes() {
            self.collect_writes(i);
        }
        r.map_err(|e| self.script_err(i, k, e))
    }

    fn script_err(&self, i: usize, k: u32, message: String) -> Fault {
        let source = self.scripts[k as usize].source();
        self.err(i, format!("Error in script [{source}]: {message}"))
    }

    /// `Precondition`: the child runs when `if` holds (checked again only once
    /// the child completed), else the `else` status.
    pub(crate) fn precondition(&mut self, i: usize, code: u32, otherwise: Param<u32>) -> R {
        let otherwise = self.status_param(i, otherwise, "else")?;
        if !self.states[i].flag {
            if code == super::NO_SCRIPT {
                return Err(self.err(i, "Precondition has an empty if"));
            }
            let holds = self.test_script(i, code)?;
            self.states[i].flag = holds;
            if !holds {
                return Ok(otherwise);
            }
        }
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.reset_child_at(i, 0);
            self.states[i].flag = false;
        }
        Ok(s)
    }

    /// `SetBlackboard`: a literal is a string, `{src}` that entry's value, written
    /// as BT.CPP's `SetBlackboard` and `Blackboard::set` do (see
    /// [`Blackboard::set_blackboard`](super::blackboard::Blackboard::set_blackboard)):
    /// a string is converted to the type a port gave the entry, onto an entry a
    /// script created it leaves that entry empty and a second one throws (a BT.CPP
    /// bug 4.10 still has, see docs/conformance.md).
    pub(crate) fn set_blackboard(&mut self, i: usize, value: u32, key: Param<u32>) -> R {
        let Some(key) = self.str_param(i, key).map(|k| k.into_owned()) else {
            return Err(self.err(i, "missing port [output_key]"));
        };
        let scope = self.nodes[i].scope as usize;
        let raw = &self.strings[value as usize];
        let value = match crate::bt::schema::blackboard_key(raw) {
            Some("=") => SetValue::Entry("value"),
            Some(src) => SetValue::Entry(src),
            None => SetValue::Literal(raw),
        };
        match self.blackboard.set_blackboard(scope, &key, value) {
            Ok(true) => {}
            Ok(false) => return Ok(Status::Failure),
            Err(m) => return Err(self.err(i, m)),
        }
        self.collect_writes(i);
        Ok(Status::Success)
    }

    /// `LoopInt` and friends (BT.CPP 4.10's LoopNode): an element per iteration
    /// into `value`, RUNNING after each; `if_empty` once nothing is left (also
    /// when the queue was empty from the start); a failing child fails the loop.
    pub(crate) fn loop_node(&mut self, i: usize, slot: usize) -> R {
        if self.nodes[i].status == Status::Idle {
            self.states[i].flag = false;
            let lp = &mut self.loops[slot];
            self.blackboard.release(std::mem::take(&mut lp.held));
            lp.items = match &lp.queue {
                LoopQueue::Static(q) => Some(q.clone()),
                LoopQueue::Key(_) => None,
            };
        }
        let mut popped = false;
        if !self.states[i].flag {
            if let LoopQueue::Key(k) = self.loops[slot].queue {
                if self.loops[slot].items.is_none() {
                    let scope = self.nodes[i].scope as usize;
                    let key = &self.keys[k as usize];
                    if let Some(entry) = self.blackboard.entry(scope, key) {
                        let text = match &entry.value {
                            Some(v) => v.to_string(),
                            None => return Err(self.err(i, "Any::cast failed because it is empty")),
                        };
                        // A short string may name many elements: counted before they are made.
                        let kind = self.loops[slot].kind;
                        let bytes = kind.bytes(&text);
                        self.blackboard.hold(bytes).map_err(|e| self.err(i, e))?;
                        let items = kind.parse(&text).map_err(|e| {
                            self.blackboard.release(bytes);
                            self.err(i, e)
                        })?;
                        self.loops[slot].items = Some(items);
                        self.loops[slot].held = bytes;
                    }
                }
            }
            if let Some(v) = self.loops[slot]
                .items
                .as_mut()
                .and_then(VecDeque::pop_front)
            {
                popped = true;
                if let Some(out) = self.loops[slot].value {
                    self.write_output(i, out, v)?;
                }
            }
        }
        if !popped && !self.states[i].flag {
            let if_empty = self.loops[slot].if_empty;
            return self.status_param(i, if_empty, "if_empty");
        }
        if self.nodes[i].status == Status::Idle {
            self.set_status(i, Status::Running);
        }
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        self.states[i].flag = s == Status::Running;
        if s.is_completed() {
            self.reset_child_at(i, 0);
        }
        Ok(if s == Status::Failure {
            Status::Failure
        } else {
            Status::Running
        })
    }

    /// TryCatch: `st.idx` the try child, `st.flag` in the catch.
    pub(crate) fn try_catch(&mut self, i: usize) -> R {
        let n = self.nodes[i].len;
        if n < 2 {
            return Err(self.err(i, "TryCatch requires at least 2 children"));
        }
        if !self.nodes[i].status.is_active() {
            self.states[i].skipped = 0;
            self.states[i].flag = false;
        }
        self.set_status(i, Status::Running);
        let tries = n - 1;
        if !self.states[i].flag {
            while self.states[i].idx < tries {
                let c = self.child(i, self.states[i].idx);
                match self.exec(c)? {
                    Status::Running => return Ok(Status::Running),
                    Status::Failure => {
                        self.reset_children(i);
                        self.states[i].idx = 0;
                        self.states[i].flag = true;
                        break;
                    }
                    Status::Skipped => {
                        self.states[i].idx += 1;
                        self.states[i].skipped += 1;
                    }
                    Status::Success => self.states[i].idx += 1,
                    Status::Idle => return Err(self.err(i, "a child must not return IDLE")),
                }
            }
            if !self.states[i].flag {
                let all_skipped = self.states[i].skipped == tries;
                self.reset_children(i);
                self.states[i].idx = 0;
                self.states[i].skipped = 0;
                return Ok(if all_skipped {
                    Status::Skipped
                } else {
                    Status::Success
                });
            }
        }
        let c = self.child(i, n - 1);
        if self.exec(c)? == Status::Running {
            return Ok(Status::Running);
        }
        self.reset_children(i);
        self.states[i].idx = 0;
        self.states[i].flag = false;
        Ok(Status::Failure)
    }

    /// TryCatch's halt: with `catch_on_halt`, a halt inside the try block runs the
    /// catch once (halted if it keeps running).
    pub(crate) fn halt_try_catch(&mut self, i: usize, catch_on_halt: Param<bool>) {
        let n = self.nodes[i].len;
        let catch = self
            .bool_param(i, catch_on_halt, "catch_on_halt")
            .unwrap_or(false);
        if catch && !self.states[i].flag && self.nodes[i].status.is_active() && n >= 2 {
            for k in 0..n - 1 {
                self.reset_child_at(i, k);
            }
            let c = self.child(i, n - 1);
            match self.exec(c) {
                Ok(Status::Running) => self.reset_child_at(i, n - 1),
                Ok(_) => {}
                Err(e) => {
                    self.halt_error.get_or_insert(e);
                }
            }
        }
        self.states[i].idx = 0;
        self.states[i].skipped = 0;
        self.states[i].flag = false;
        self.reset_children(i);
    }

    /// An output port: a `{key}` is written; a literal is ignored, as BT.CPP's
    /// failed `setOutput` is.
    fn write_output(&mut self, i: usize, port: Param<u32>, v: Value) -> Result<(), Fault> {
        if let Param::Key(k) = port {
            let scope = self.nodes[i].scope as usize;
            let key = self.keys[k as usize].clone();
            let r = self.blackboard.try_set(scope, &key, v);
            self.collect_writes(i);
            r.map_err(|e| self.err(i, e))?;
        }
        Ok(())
    }

    /// A NodeStatus port (`else`, `if_empty`), as BT.CPP converts it.
    pub(crate) fn status_param(&self, i: usize, p: Param<u32>, port: &str) -> R {
        match self.str_param(i, p).as_deref() {
            Some("SUCCESS") => Ok(Status::Success),
            Some("FAILURE") => Ok(Status::Failure),
            Some("RUNNING") => Ok(Status::Running),
            Some("SKIPPED") => Ok(Status::Skipped),
            Some("IDLE") => Ok(Status::Idle),
            Some(other) => Err(self.err(i, format!("Cannot convert this to NodeStatus: {other}"))),
            None => Err(self.err(i, format!("Missing parameter [{port}]"))),
        }
    }

    /// Whether entry `entry`'s sequence number moved since this node last looked.
    pub(crate) fn entry_updated(&mut self, i: usize, entry: u32) -> bool {
        let scope = self.nodes[i].scope as usize;
        let Some(seq) = self
            .blackboard
            .entry(scope, &self.keys[entry as usize])
            .map(|e| e.seq)
        else {
            return false;
        };
        let previous = std::mem::replace(&mut self.states[i].seq, seq);
        previous != seq
    }
}
