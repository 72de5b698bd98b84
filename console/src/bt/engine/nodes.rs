//! A node's tick and halt: the executeTick wrapper (pre/post conditions, the
//! status kept), the dispatch to each node family (`controls.rs`,
//! `decorators.rs`, `actions.rs`, one file per family as BT.CPP keeps them) and
//! the halt of every kind. Every rule mirrors BehaviorTree.CPP 4.10; the
//! comments name the behaviour where it is easy to get wrong.

use super::{CounterKind, Event, Fault, Status, Tag, Tree};

type R = Result<Status, Fault>;

impl Tree {
    /// BT.CPP `executeTick()`: tick, then store the result unless SKIPPED (a skipped
    /// node keeps its status, so no transition is emitted).
    #[inline(always)]
    pub(crate) fn exec(&mut self, i: usize) -> R {
        let n = &self.nodes[i];
        if n.cond != 0 || self.hooks.is_some() {
            return self.exec_guarded(i);
        }
        // Without scripts or a monitor, a node is its own tick (no hook can hold
        // it). Leaves, most of any tree, are done here, inline in their parent's
        // loop: none returns IDLE or SKIPPED, none is a decorator.
        let s = match n.tag {
            Tag::AlwaysSuccess => Status::Success,
            Tag::AlwaysFailure => Status::Failure,
            Tag::Leaf { slot, condition } => {
                let (prev, scope) = (n.status, n.scope);
                self.leaf(i, slot as usize, condition, prev, scope)?
            }
            _ => return self.exec_node(i),
        };
        self.set_status(i, s);
        Ok(s)
    }

    /// `exec` of any other node without scripts or hooks.
    #[inline(never)]
    fn exec_node(&mut self, i: usize) -> R {
        let s = self.tick_node(i)?;
        self.executed(i, s)
    }

    /// `exec` of a node with pre/post conditions, or under a monitor's hooks.
    #[inline(never)]
    fn exec_guarded(&mut self, i: usize) -> R {
        let s = match self.nodes[i].cond {
            0 => self.tick_hooked(i)?,
            c => self.tick_with_conditions(i, c as usize - 1)?,
        };
        if std::mem::take(&mut self.holding) {
            // Held by a breakpoint before its tick: not ticked, status kept.
            return Ok(Status::Running);
        }
        self.executed(i, s)
    }

    /// What `executeTick` does with the status the node's tick returned.
    #[inline(always)]
    fn executed(&mut self, i: usize, s: Status) -> R {
        if s == Status::Idle {
            return Err(self.err(i, "a node must not return IDLE"));
        }
        if s != Status::Skipped {
            self.set_status(i, s);
        } else if self.recording {
            self.events.push(Event::Skipped { uid: i as u32 + 1 });
        }
        // BT.CPP's DecoratorNode::executeTick (SubTree is one too): a child left
        // SUCCESS or FAILURE is reset to IDLE, whatever the decorator did.
        if self.nodes[i].tag.is_decorator() && self.nodes[i].len == 1 {
            let c = self.child(i, 0);
            if self.nodes[c].status.is_completed() {
                self.reset_status(c);
            }
        }
        Ok(s)
    }

    #[inline]
    pub(crate) fn tick_node(&mut self, i: usize) -> R {
        match self.nodes[i].tag {
            Tag::Sequence { memory, asynch } => self.ordered(i, Status::Success, memory, asynch),
            Tag::Fallback { asynch } => self.ordered(i, Status::Failure, false, asynch),
            Tag::ReactiveSequence => self.reactive(i, Status::Failure, Status::Success),
            Tag::ReactiveFallback => self.reactive(i, Status::Success, Status::Failure),
            Tag::Parallel { success, failure } => self.parallel(i, success, failure),
            Tag::ParallelAll { max_failures } => self.parallel_all(i, max_failures),
            Tag::IfThenElse => self.if_then_else(i),
            Tag::WhileDoElse => self.while_do_else(i),
            Tag::Switch {
                cases,
                variable,
                case_base,
            } => self.switch(i, cases, variable, case_base),
            Tag::Inverter => self.map_child(i, |s| match s {
                Status::Success => Status::Failure,
                Status::Failure => Status::Success,
                other => other,
            }),
            Tag::ForceSuccess => {
                self.map_child(i, |s| if s.is_completed() { Status::Success } else { s })
            }
            Tag::ForceFailure => {
                self.map_child(i, |s| if s.is_completed() { Status::Failure } else { s })
            }
            Tag::Repeat { cycles } => self.looping(
                i,
                Status::Success,
                cycles,
                "num_cycles",
                CounterKind::Repeat,
            ),
            Tag::Retry { attempts } => self.looping(
                i,
                Status::Failure,
                attempts,
                "num_attempts",
                CounterKind::Retry,
            ),
            Tag::KeepRunningUntilFailure => self.keep_running_until_failure(i),
            Tag::RunOnce { then_skip } => self.run_once(i, then_skip),
            Tag::Delay { msec } => self.delay(i, msec),
            Tag::Timeout { msec } => self.timeout(i, msec),
            Tag::SubTree => self.subtree(i),
            // SyncActionNodes: no RUNNING in between.
            Tag::AlwaysSuccess => Ok(Status::Success),
            Tag::AlwaysFailure => Ok(Status::Failure),
            Tag::Sleep { msec } => self.sleep(i, msec),
            Tag::Leaf { slot, condition } => {
                let n = &self.nodes[i];
                self.leaf(i, slot as usize, condition, n.status, n.scope)
            }
            Tag::Script { code } => self.script(i, code),
            Tag::ScriptCondition { code } => self.script_condition(i, code),
            Tag::SetBlackboard { value, key } => self.set_blackboard(i, value, key),
            Tag::UnsetBlackboard { key } => self.unset_blackboard(i, key),
            Tag::Precondition { code, otherwise } => self.precondition(i, code, otherwise),
            Tag::WasEntryUpdated { entry } => Ok(if self.entry_updated(i, entry) {
                Status::Success
            } else {
                Status::Failure
            }),
            Tag::Loop { slot } => self.loop_node(i, slot as usize),
            Tag::TryCatch { .. } => self.try_catch(i),
            Tag::EntryUpdated { entry, if_not } => self.entry_updated_gate(i, entry, if_not),
        }
    }

    /// BT.CPP `haltNode()`: the node's own halt(), which halts RUNNING children and
    /// resets every child, then the node is reset to IDLE.
    #[inline(never)]
    pub(crate) fn halt_node(&mut self, i: usize) {
        let was_running = self.nodes[i].status == Status::Running;
        if !self.parked.is_empty() {
            // A halted node forgets the result a breakpoint kept for it.
            let uid = i as u32 + 1;
            self.parked.retain(|(u, _)| *u != uid);
        }
        if was_running && self.recording {
            self.events.push(Event::Halted { uid: i as u32 + 1 });
        }
        match self.nodes[i].tag {
            Tag::Sequence { memory, .. } => {
                // SequenceWithMemory keeps its index across a halt, as BT.CPP does.
                if !memory {
                    self.states[i].idx = 0;
                }
                self.states[i].skipped = 0;
                self.reset_children(i);
            }
            Tag::Fallback { .. } => {
                self.states[i].idx = 0;
                self.states[i].skipped = 0;
                self.reset_children(i);
            }
            Tag::ReactiveSequence | Tag::ReactiveFallback | Tag::Switch { .. } => {
                self.states[i].running_child = -1;
                self.reset_children(i);
            }
            Tag::Parallel { .. } | Tag::ParallelAll { .. } => {
                self.clear_completed(i);
                self.reset_children(i);
            }
            Tag::IfThenElse => {
                self.states[i].idx = 0;
                self.reset_children(i);
            }
            Tag::WhileDoElse => self.reset_children(i),
            Tag::Repeat { cycles } => {
                let total = self.int_param(i, cycles, "num_cycles").unwrap_or(0);
                self.set_count(i, 0, CounterKind::Repeat, total);
                self.reset_child_at(i, 0);
            }
            Tag::Retry { attempts } => {
                let total = self.int_param(i, attempts, "num_attempts").unwrap_or(0);
                self.set_count(i, 0, CounterKind::Retry, total);
                self.reset_child_at(i, 0);
            }
            Tag::Delay { .. } | Tag::Timeout { .. } => {
                self.states[i].started = false;
                self.reset_child_at(i, 0);
            }
            Tag::Inverter
            | Tag::ForceSuccess
            | Tag::ForceFailure
            | Tag::KeepRunningUntilFailure
            | Tag::RunOnce { .. }
            | Tag::SubTree => self.reset_child_at(i, 0),
            Tag::Sleep { .. } => self.states[i].started = false,
            // Precondition keeps its "child running" flag across a halt, as BT.CPP does.
            Tag::Precondition { .. } => self.reset_child_at(i, 0),
            Tag::EntryUpdated { .. } => {
                self.states[i].flag = false;
                self.reset_child_at(i, 0);
            }
            Tag::TryCatch { catch_on_halt } => self.halt_try_catch(i, catch_on_halt),
            // The queue and "child running" are reset when the loop is next ticked IDLE.
            Tag::Loop { .. } => self.reset_child_at(i, 0),
            Tag::AlwaysSuccess
            | Tag::AlwaysFailure
            | Tag::Script { .. }
            | Tag::ScriptCondition { .. }
            | Tag::SetBlackboard { .. }
            | Tag::UnsetBlackboard { .. }
            | Tag::WasEntryUpdated { .. } => {}
            Tag::Leaf { slot, .. } => {
                // A restored leaf never started here has nothing to halt.
                if was_running && !std::mem::take(&mut self.states[i].fresh) {
                    let ((), refused) = self.with_leaf(i, slot as usize, |l, ctx| l.halt(ctx));
                    if let Some(why) = refused {
                        let e = self.err(i, why);
                        self.halt_error.get_or_insert(e);
                    }
                }
            }
        }
        self.reset_status(i);
        self.on_halted(i);
    }
}
