//! Scripts in the tick: pre/post conditions around any node (BT.CPP 4.10's
//! `TreeNode::executeTick`, `checkPreConditions`, `checkPostConditions`,
//! `haltNode`), and the built-ins that run scripts or touch the blackboard:
//! `Script`, `ScriptCondition`, `Precondition`, `SetBlackboard`,
//! `WasEntryUpdated` and the entry-updated decorators.

use super::{Param, Status, TickError, Tree};
use crate::bt::script::Value;

type R = Result<Status, TickError>;

impl Tree {
    /// A node with pre/post conditions: `_failureIf`, `_successIf`, `_skipIf` are
    /// checked only when it is IDLE (or was skipped), `_while` also while it runs
    /// (false then halts it); the first that decides replaces the tick. After a
    /// completed status, `_onSuccess` or `_onFailure`, then `_post`.
    pub(crate) fn tick_with_conditions(&mut self, i: usize, c: usize) -> R {
        let conds = self.conditions[c];
        let status = self.nodes[i].status;
        let mut decided = None;
        for (k, script) in conds.pre.iter().enumerate() {
            let Some(script) = *script else { continue };
            if matches!(status, Status::Idle | Status::Skipped) {
                let holds = self.test_script(i, script)?;
                decided = match (k, holds) {
                    (0, true) => Some(Status::Failure),
                    (1, true) => Some(Status::Success),
                    (2, true) | (3, false) => Some(Status::Skipped),
                    _ => None,
                };
            } else if status == Status::Running && k == 3 && !self.test_script(i, script)? {
                self.halt_node(i);
                decided = Some(Status::Skipped);
            }
            if decided.is_some() {
                break;
            }
        }
        let s = match decided {
            Some(s) => s,
            None => self.tick_node(i)?,
        };
        if s.is_completed() {
            let on = if s == Status::Success {
                conds.post[0]
            } else {
                conds.post[1]
            };
            for script in [on, conds.post[2]].into_iter().flatten() {
                self.run_script(i, script)?;
            }
        }
        Ok(s)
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
    pub(crate) fn run_script(&mut self, i: usize, k: u32) -> Result<Value, TickError> {
        let scope = self.nodes[i].scope as usize;
        let r = self.scripts[k as usize].run(&mut self.blackboard.vars(scope));
        self.collect_writes(i);
        r.map_err(|e| self.script_err(i, k, e))
    }

    pub(crate) fn test_script(&mut self, i: usize, k: u32) -> Result<bool, TickError> {
        let v = self.run_script(i, k)?;
        v.to_bool().map_err(|e| self.script_err(i, k, e))
    }

    fn script_err(&self, i: usize, k: u32, message: String) -> TickError {
        let source = self.scripts[k as usize].source();
        self.err(i, format!("Error in script [{source}]: {message}"))
    }

    /// `Precondition`: the child runs when `if` holds (checked again only once
    /// the child completed), else the `else` status.
    pub(crate) fn precondition(&mut self, i: usize, code: u32, otherwise: Param<u32>) -> R {
        let otherwise = match self.str_param(i, otherwise).as_deref() {
            Some("SUCCESS") => Status::Success,
            Some("FAILURE") => Status::Failure,
            Some("RUNNING") => Status::Running,
            Some("SKIPPED") => Status::Skipped,
            Some("IDLE") => Status::Idle,
            Some(other) => {
                let m = format!("Cannot convert this to NodeStatus: {other}");
                return Err(self.err(i, m));
            }
            None => return Err(self.err(i, "Missing parameter [else] in Precondition")),
        };
        if !self.nodes[i].st.flag {
            if code == super::NO_SCRIPT {
                return Err(self.err(i, "Precondition has an empty if"));
            }
            let holds = self.test_script(i, code)?;
            self.nodes[i].st.flag = holds;
            if !holds {
                return Ok(otherwise);
            }
        }
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.reset_child_at(i, 0);
            self.nodes[i].st.flag = false;
        }
        Ok(s)
    }

    /// `SetBlackboard`: a literal is stored as a string; `{src}` copies that entry.
    /// Onto an entry a script created, a string leaves the entry empty and a second
    /// one throws: BT.CPP 4.10 does the same (see docs/conformance.md).
    pub(crate) fn set_blackboard(&mut self, i: usize, value: u32, key: Param<u32>) -> R {
        let Some(key) = self.str_param(i, key).map(|k| k.into_owned()) else {
            return Err(self.err(i, "missing port [output_key]"));
        };
        let scope = self.nodes[i].scope as usize;
        let raw = &self.strings[value as usize];
        let out = match crate::bt::schema::blackboard_key(raw) {
            Some(src) => {
                let src = if src == "=" { "value" } else { src };
                let Some(entry) = self.blackboard.entry(scope, src) else {
                    return Err(self.err(i, "Can't find the port referred by [value]"));
                };
                entry.value.clone()
            }
            None => Some(Value::Str(raw.clone())),
        };
        let Some(out) = out else {
            return Ok(Status::Failure);
        };
        let (scripted, retyped) = self
            .blackboard
            .entry(scope, &key)
            .map_or((false, false), |e| (e.scripted, e.retyped));
        match &out {
            Value::Str(v) if retyped => {
                let m = format!("Can't convert string [{v}] to type [BT::Any]");
                return Err(self.err(i, m));
            }
            Value::Str(_) if scripted => self.blackboard.clear_retyped(scope, &key),
            _ => self.blackboard.set(scope, &key, out),
        }
        self.collect_writes(i);
        Ok(Status::Success)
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
        let previous = std::mem::replace(&mut self.nodes[i].st.seq, seq);
        previous != seq
    }
}
