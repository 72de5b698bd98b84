//! What each node kind does when ticked and when halted. Every rule here mirrors
//! BehaviorTree.CPP 4.10's `src/controls/*`, `src/decorators/*` and action nodes;
//! the comments name the behaviour where it is easy to get wrong.

use super::leaf::LeafCtx;
use super::{CounterKind, Event, Fault, Param, Status, Tag, Tree};
use std::time::Duration;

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
            Tag::Leaf { slot, condition } => self.leaf(i, slot as usize, condition)?,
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
            Tag::Leaf { slot, condition } => self.leaf(i, slot as usize, condition),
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

    /// KeepRunningUntilFailure: RUNNING while the child succeeds.
    #[inline]
    fn keep_running_until_failure(&mut self, i: usize) -> R {
        self.set_status(i, Status::Running);
        let c = self.child(i, 0);
        match self.exec(c)? {
            Status::Failure => {
                self.reset_child_at(i, 0);
                Ok(Status::Failure)
            }
            Status::Success => {
                self.reset_child_at(i, 0);
                Ok(Status::Running)
            }
            _ => Ok(Status::Running),
        }
    }

    /// RunOnce: the child until it completes, then SKIPPED (or its status again).
    #[inline]
    fn run_once(&mut self, i: usize, then_skip: Param<bool>) -> R {
        let skip = self.bool_param(i, then_skip, "then_skip")?;
        let st = self.states[i];
        if st.done {
            return Ok(if skip { Status::Skipped } else { st.returned });
        }
        self.set_status(i, Status::Running);
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.states[i].done = true;
            self.states[i].returned = s;
            self.reset_child_at(i, 0);
        }
        Ok(s)
    }

    #[inline]
    fn subtree(&mut self, i: usize) -> R {
        if self.nodes[i].status == Status::Idle {
            self.set_status(i, Status::Running);
        }
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.reset_child_at(i, 0);
        }
        Ok(s)
    }

    #[inline]
    fn script(&mut self, i: usize, code: u32) -> R {
        if code != super::NO_SCRIPT {
            self.run_script(i, code)?;
        }
        Ok(Status::Success)
    }

    #[inline]
    fn script_condition(&mut self, i: usize, code: u32) -> R {
        if code == super::NO_SCRIPT {
            return Err(self.err(i, "ScriptCondition has an empty code"));
        }
        Ok(if self.test_script(i, code)? {
            Status::Success
        } else {
            Status::Failure
        })
    }

    #[inline]
    fn unset_blackboard(&mut self, i: usize, key: Param<u32>) -> R {
        let key = self
            .str_param(i, key)
            .ok_or_else(|| self.err(i, "missing input port [key]"))?
            .into_owned();
        let scope = self.nodes[i].scope as usize;
        self.blackboard.unset(scope, &key);
        self.collect_writes(i);
        Ok(Status::Success)
    }

    /// SkipUnlessUpdated and WaitValueUpdate: the child once the entry changed.
    #[inline]
    fn entry_updated_gate(&mut self, i: usize, entry: u32, if_not: Status) -> R {
        let c = self.child(i, 0);
        if !self.states[i].flag && !self.entry_updated(i, entry) {
            return Ok(if_not);
        }
        let s = self.exec(c)?;
        self.states[i].flag = s == Status::Running;
        Ok(s)
    }

    /// Sequence, SequenceWithMemory, AsyncSequence (`advance_on` SUCCESS) and
    /// Fallback, AsyncFallback (`advance_on` FAILURE): tick children in order from
    /// the remembered index; the other completed status ends the node.
    fn ordered(&mut self, i: usize, advance_on: Status, memory: bool, asynch: bool) -> R {
        let stop_on = if advance_on == Status::Success {
            Status::Failure
        } else {
            Status::Success
        };
        let (first, n) = (self.nodes[i].first as usize, self.nodes[i].len);
        if !self.nodes[i].status.is_active() {
            self.states[i].skipped = 0;
        }
        self.set_status(i, Status::Running);
        // The index lives in a register while the children run (none of them
        // reads it), and is stored whenever the node returns.
        let mut idx = self.states[i].idx;
        while idx < n {
            let c = self.child_ids[first + idx as usize] as usize;
            let prev = self.nodes[c].status;
            let s = match self.exec(c) {
                Ok(s) => s,
                Err(e) => {
                    self.states[i].idx = idx;
                    return Err(e);
                }
            };
            match s {
                Status::Running => {
                    self.states[i].idx = idx;
                    return Ok(Status::Running);
                }
                s if s == stop_on => {
                    if memory {
                        // The index is kept: the next tick resumes at the failed child.
                        self.states[i].idx = idx;
                        for k in idx..n {
                            self.reset_child_at(i, k);
                        }
                    } else {
                        self.reset_children(i);
                        self.states[i].idx = 0;
                    }
                    return Ok(stop_on);
                }
                Status::Skipped => {
                    idx += 1;
                    self.states[i].skipped += 1;
                }
                Status::Idle => {
                    self.states[i].idx = idx;
                    return Err(self.err(i, "a child must not return IDLE"));
                }
                _ => {
                    idx += 1;
                    // In a tree, SequenceWithMemory and the Async nodes yield after a
                    // child that completed within this very tick.
                    if (memory || asynch) && prev == Status::Idle && idx < n {
                        self.states[i].idx = idx;
                        self.wakeup = true;
                        return Ok(Status::Running);
                    }
                }
            }
        }
        let all_skipped = self.states[i].skipped == n;
        self.reset_children(i);
        self.states[i].idx = 0;
        self.states[i].skipped = 0;
        Ok(if all_skipped {
            Status::Skipped
        } else {
            advance_on
        })
    }

    /// ReactiveSequence (stop on FAILURE) and ReactiveFallback (stop on SUCCESS):
    /// restart from child 0 every tick; a RUNNING child halts all the others.
    fn reactive(&mut self, i: usize, stop_on: Status, done_with: Status) -> R {
        let n = self.nodes[i].len;
        let mut all_skipped = true;
        if self.nodes[i].status == Status::Idle {
            self.states[i].running_child = -1;
        }
        self.set_status(i, Status::Running);
        for k in 0..n {
            let c = self.child(i, k);
            let s = self.exec(c)?;
            all_skipped &= s == Status::Skipped;
            match s {
                Status::Running => {
                    for j in 0..n {
                        if j != k {
                            self.reset_child_at(i, j);
                        }
                    }
                    if self.states[i].running_child == -1 {
                        self.states[i].running_child = k as i32;
                    }
                    return Ok(Status::Running);
                }
                s if s == stop_on => {
                    self.reset_children(i);
                    return Ok(stop_on);
                }
                Status::Skipped => self.reset_child_at(i, k),
                Status::Idle => return Err(self.err(i, "a child must not return IDLE")),
                _ => {}
            }
        }
        self.reset_children(i);
        Ok(if all_skipped {
            Status::Skipped
        } else {
            done_with
        })
    }

    fn clear_completed(&mut self, i: usize) {
        let (first, len) = (self.nodes[i].first as usize, self.nodes[i].len as usize);
        self.completed[first..first + len].fill(false);
        let st = &mut self.states[i];
        st.succ = 0;
        st.fail = 0;
    }

    fn parallel(&mut self, i: usize, success: super::Param<i32>, failure: super::Param<i32>) -> R {
        let raw_s = self.int_param(i, success, "success_count")?;
        let raw_f = self.int_param(i, failure, "failure_count")?;
        let n = self.nodes[i].len as i64;
        let thr = |t: i32| {
            if t < 0 {
                (n + t as i64 + 1).max(0)
            } else {
                t as i64
            }
        };
        let (need_s, need_f) = (thr(raw_s), thr(raw_f));
        if n < need_s {
            return Err(self.err(
                i,
                "Number of children is less than threshold. Can never succeed.",
            ));
        }
        if n < need_f {
            return Err(self.err(
                i,
                "Number of children is less than threshold. Can never fail.",
            ));
        }
        self.set_status(i, Status::Running);
        let first = self.nodes[i].first as usize;
        let mut skipped = 0i64;
        for k in 0..n as u32 {
            if !self.completed[first + k as usize] {
                let c = self.child(i, k);
                match self.exec(c)? {
                    Status::Skipped => skipped += 1,
                    Status::Success => {
                        self.completed[first + k as usize] = true;
                        self.states[i].succ += 1;
                    }
                    Status::Failure => {
                        self.completed[first + k as usize] = true;
                        self.states[i].fail += 1;
                    }
                    Status::Running => {}
                    Status::Idle => return Err(self.err(i, "a child must not return IDLE")),
                }
            }
            // Checked after every child, so later children may not be ticked.
            let (succ, fail) = (self.states[i].succ as i64, self.states[i].fail as i64);
            if succ >= need_s || (raw_s < 0 && succ + skipped >= need_s) {
                self.clear_completed(i);
                self.reset_children(i);
                return Ok(Status::Success);
            }
            if n - fail < need_s || fail == need_f {
                self.clear_completed(i);
                self.reset_children(i);
                return Ok(Status::Failure);
            }
        }
        Ok(if skipped == n {
            Status::Skipped
        } else {
            Status::Running
        })
    }

    fn parallel_all(&mut self, i: usize, max_failures: super::Param<i32>) -> R {
        let raw = self.int_param(i, max_failures, "max_failures")?;
        let n = self.nodes[i].len as i64;
        let thr = if raw < 0 {
            (n + raw as i64 + 1).max(0)
        } else {
            raw as i64
        };
        if n < thr {
            return Err(self.err(
                i,
                "Number of children is less than threshold. Can never fail.",
            ));
        }
        self.set_status(i, Status::Running);
        let first = self.nodes[i].first as usize;
        let mut skipped = 0i64;
        for k in 0..n as u32 {
            if self.completed[first + k as usize] {
                continue;
            }
            let c = self.child(i, k);
            match self.exec(c)? {
                Status::Success => {
                    self.completed[first + k as usize] = true;
                    self.states[i].succ += 1;
                }
                Status::Failure => {
                    self.completed[first + k as usize] = true;
                    self.states[i].succ += 1;
                    self.states[i].fail += 1;
                }
                Status::Running => {}
                Status::Skipped => skipped += 1,
                Status::Idle => return Err(self.err(i, "a child must not return IDLE")),
            }
        }
        if skipped == n {
            return Ok(Status::Skipped);
        }
        // `succ` counts completed children here.
        if skipped + self.states[i].succ as i64 >= n {
            self.reset_children(i);
            let failed = self.states[i].fail as i64 >= thr;
            self.clear_completed(i);
            return Ok(if failed {
                Status::Failure
            } else {
                Status::Success
            });
        }
        Ok(Status::Running)
    }

    fn if_then_else(&mut self, i: usize) -> R {
        let n = self.nodes[i].len;
        if n != 2 && n != 3 {
            return Err(self.err(i, "IfThenElseNode must have either 2 or 3 children"));
        }
        self.set_status(i, Status::Running);
        if self.states[i].idx == 0 {
            let c = self.child(i, 0);
            match self.exec(c)? {
                Status::Running => return Ok(Status::Running),
                Status::Success => self.states[i].idx = 1,
                // With no else branch the condition keeps its FAILURE status, as in BT.CPP.
                Status::Failure if n == 3 => self.states[i].idx = 2,
                Status::Failure => return Ok(Status::Failure),
                other => {
                    return Err(self.err(
                        i,
                        format!(
                            "the condition returned {other}, which IfThenElse cannot branch on"
                        ),
                    ))
                }
            }
        }
        let branch = self.states[i].idx;
        let c = self.child(i, branch);
        let s = self.exec(c)?;
        if s == Status::Running {
            return Ok(Status::Running);
        }
        self.reset_children(i);
        self.states[i].idx = 0;
        Ok(s)
    }

    fn while_do_else(&mut self, i: usize) -> R {
        let n = self.nodes[i].len;
        if n != 2 && n != 3 {
            return Err(self.err(i, "WhileDoElseNode must have either 2 or 3 children"));
        }
        self.set_status(i, Status::Running);
        let c = self.child(i, 0);
        let s = match self.exec(c)? {
            Status::Running => return Ok(Status::Running),
            Status::Success => {
                if n == 3 {
                    self.reset_child_at(i, 2);
                }
                let c = self.child(i, 1);
                self.exec(c)?
            }
            Status::Failure if n == 3 => {
                self.reset_child_at(i, 1);
                let c = self.child(i, 2);
                self.exec(c)?
            }
            Status::Failure => Status::Failure,
            other => {
                // BT.CPP resets the children, then fails on the IDLE it returns.
                self.reset_children(i);
                return Err(self.err(
                    i,
                    format!("the condition returned {other}, which WhileDoElse cannot branch on"),
                ));
            }
        };
        if s == Status::Running {
            return Ok(Status::Running);
        }
        self.reset_children(i);
        Ok(s)
    }

    fn switch(
        &mut self,
        i: usize,
        cases: u8,
        variable: Option<super::Param<u32>>,
        case_base: u32,
    ) -> R {
        let cases = cases as u32;
        if self.nodes[i].len != cases + 1 {
            return Err(self.err(
                i,
                "Wrong number of children in SwitchNode; must be (num_cases + default)",
            ));
        }
        let mut matched = cases;
        if let Some(var) = variable.and_then(|v| self.str_param(i, v)) {
            for k in 0..cases {
                let Some(case) = self.switch_cases[(case_base + k) as usize] else {
                    continue;
                };
                if self
                    .str_param(i, case)
                    .is_some_and(|c| switch_matches(&var, &c))
                {
                    matched = k;
                    break;
                }
            }
        }
        // Switch does not set itself RUNNING first; a previously running branch is halted.
        let running = self.states[i].running_child;
        if running != -1 && running as u32 != matched {
            self.reset_child_at(i, running as u32);
        }
        let c = self.child(i, matched);
        let s = self.exec(c)?;
        match s {
            Status::Skipped => self.states[i].running_child = -1,
            Status::Running => self.states[i].running_child = matched as i32,
            _ => {
                self.reset_children(i);
                self.states[i].running_child = -1;
            }
        }
        Ok(s)
    }

    /// Inverter, ForceSuccess, ForceFailure: map a completed child, pass RUNNING/SKIPPED.
    fn map_child(&mut self, i: usize, f: impl Fn(Status) -> Status) -> R {
        self.set_status(i, Status::Running);
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.reset_child_at(i, 0);
        }
        Ok(f(s))
    }

    /// Repeat (`counts` SUCCESS up to num_cycles) and RetryUntilSuccessful (`counts`
    /// FAILURE up to num_attempts); the other completed status ends the loop at once.
    fn looping(
        &mut self,
        i: usize,
        counts: Status,
        param: super::Param<i32>,
        port: &str,
        kind: CounterKind,
    ) -> R {
        let stop_on = if counts == Status::Success {
            Status::Failure
        } else {
            Status::Success
        };
        let mut max = self.int_param(i, param, port)?;
        let mut do_loop = self.states[i].count < max || max == -1;
        self.set_status(i, Status::Running);
        while do_loop {
            let c = self.child(i, 0);
            let prev = self.nodes[c].status;
            match self.exec(c)? {
                s if s == counts => {
                    // Saturating: an endless Repeat (-1) counts a cycle per tick.
                    self.states[i].count = self.states[i].count.saturating_add(1);
                    // Retry re-reads num_attempts after each failure (BT.CPP PR #905).
                    if kind == CounterKind::Retry {
                        if let Ok(m) = self.int_param(i, param, port) {
                            max = m;
                        }
                    }
                    self.counter_event(i, kind, max);
                    do_loop = self.states[i].count < max || max == -1;
                    self.reset_child_at(i, 0);
                    // Yield after each synchronously completed iteration.
                    if prev == Status::Idle && do_loop {
                        self.wakeup = true;
                        return Ok(Status::Running);
                    }
                }
                s if s == stop_on => {
                    self.set_count(i, 0, kind, max);
                    self.reset_child_at(i, 0);
                    return Ok(stop_on);
                }
                // RUNNING: the same iteration resumes next tick; it never counts.
                Status::Running => return Ok(Status::Running),
                Status::Skipped => {
                    self.reset_child_at(i, 0);
                    return Ok(Status::Skipped);
                }
                _ => return Err(self.err(i, "a child must not return IDLE")),
            }
        }
        self.set_count(i, 0, kind, max);
        Ok(counts)
    }

    fn set_count(&mut self, i: usize, v: i32, kind: CounterKind, total: i32) {
        if self.states[i].count != v {
            self.states[i].count = v;
            self.counter_event(i, kind, total);
        }
    }

    fn elapsed(&self, i: usize) -> Duration {
        self.now().saturating_sub(self.states[i].t0)
    }

    fn delay(&mut self, i: usize, msec: super::Param<u32>) -> R {
        let ms = self.uint_param(i, msec, "delay_msec")?;
        if !self.states[i].started {
            let now = self.now();
            let st = &mut self.states[i];
            st.started = true;
            st.flag = false; // delay complete
            st.t0 = now;
            self.set_status(i, Status::Running);
        }
        if !self.states[i].flag && self.elapsed(i) >= Duration::from_millis(ms as u64) {
            self.states[i].flag = true;
        }
        if !self.states[i].flag {
            return Ok(Status::Running);
        }
        let c = self.child(i, 0);
        let s = self.exec(c)?;
        if s.is_completed() {
            self.states[i].started = false;
            self.reset_child_at(i, 0);
        }
        Ok(s)
    }

    /// BT.CPP halts the child from a timer thread at the deadline; here the deadline
    /// is checked when the Timeout is next ticked, which gives the same trace.
    fn timeout(&mut self, i: usize, msec: super::Param<u32>) -> R {
        let ms = self.uint_param(i, msec, "msec")?;
        if !self.states[i].started {
            let now = self.now();
            let st = &mut self.states[i];
            st.started = true;
            st.flag = false; // child halted by the deadline
            st.t0 = now;
            self.set_status(i, Status::Running);
        }
        let c = self.child(i, 0);
        if ms > 0
            && !self.states[i].flag
            && self.nodes[c].status == Status::Running
            && self.elapsed(i) >= Duration::from_millis(ms as u64)
        {
            self.states[i].flag = true;
            self.reset_child_at(i, 0);
        }
        if self.states[i].flag {
            self.states[i].started = false;
            return Ok(Status::Failure);
        }
        let s = self.exec(c)?;
        if s.is_completed() {
            self.states[i].started = false;
            self.reset_child_at(i, 0);
        }
        Ok(s)
    }

    /// A StatefulActionNode: RUNNING until `msec` has passed.
    fn sleep(&mut self, i: usize, msec: super::Param<u32>) -> R {
        match self.nodes[i].status {
            Status::Idle => {
                let ms = self.uint_param(i, msec, "msec")?;
                if ms == 0 {
                    return Ok(Status::Success);
                }
                let now = self.now();
                self.states[i].started = true;
                self.states[i].t0 = now;
                Ok(Status::Running)
            }
            Status::Running => {
                let ms = self.uint_param(i, msec, "msec")?;
                if self.elapsed(i) >= Duration::from_millis(ms as u64) {
                    self.states[i].started = false;
                    Ok(Status::Success)
                } else {
                    Ok(Status::Running)
                }
            }
            done => Ok(done),
        }
    }

    #[inline(always)]
    fn leaf(&mut self, i: usize, slot: usize, condition: bool) -> R {
        let prev = self.nodes[i].status;
        // Actions follow StatefulActionNode: start() when IDLE, tick() while RUNNING,
        // and a completed action not yet reset by its parent returns its status as is.
        // Conditions are evaluated afresh on every tick they get.
        let started = match (condition, prev) {
            (_, Status::Running) => std::mem::take(&mut self.states[i].fresh),
            (true, _) | (false, Status::Idle) => true,
            (false, done) => return Ok(done),
        };
        let scope = self.nodes[i].scope as usize;
        let Tree {
            leaves,
            infos,
            blackboard,
            clock,
            ..
        } = self;
        let mut ctx = LeafCtx {
            uid: i as u32 + 1,
            clock: &**clock,
            now: Default::default(),
            node: &infos[i],
            blackboard,
            scope,
            refused: None,
        };
        let leaf = &mut leaves[slot];
        let r = if started {
            leaf.start(&mut ctx)
        } else {
            leaf.tick(&mut ctx)
        };
        let refused = ctx.refused.take();
        let s = r.map_err(|e| self.err(i, e.0))?;
        if let Some(why) = refused {
            self.collect_writes(i);
            return Err(self.err(i, why));
        }
        if !matches!(s, Status::Running | Status::Success | Status::Failure) {
            return Err(self.err(
                i,
                format!("a leaf must return SUCCESS, FAILURE or RUNNING, not {s}"),
            ));
        }
        if self.recording {
            self.events.push(Event::LeafTick {
                uid: i as u32 + 1,
                started,
                returns: s,
            });
        }
        self.collect_writes(i);
        Ok(s)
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
                    let scope = self.nodes[i].scope as usize;
                    let slot = slot as usize;
                    let Tree {
                        leaves,
                        infos,
                        blackboard,
                        clock,
                        ..
                    } = self;
                    let mut ctx = LeafCtx {
                        uid: i as u32 + 1,
                        clock: &**clock,
                        now: Default::default(),
                        node: &infos[i],
                        blackboard,
                        scope,
                        refused: None,
                    };
                    leaves[slot].halt(&mut ctx);
                    if let Some(why) = ctx.refused.take() {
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

/// BT.CPP's CheckStringEquality: equal as strings, else as integers, else as reals
/// (within float epsilon); a number must use the whole string.
pub(crate) fn switch_matches(a: &str, b: &str) -> bool {
    if a == b {
        return true;
    }
    if let (Some(x), Some(y)) = (
        crate::bt::schema::parse_int(a),
        crate::bt::schema::parse_int(b),
    ) {
        if i32::try_from(x).is_ok() && i32::try_from(y).is_ok() && x == y {
            return true;
        }
    }
    match (parse_real(a), parse_real(b)) {
        (Some(x), Some(y)) => (x - y).abs() <= f32::EPSILON as f64,
        _ => false,
    }
}

fn parse_real(s: &str) -> Option<f64> {
    // from_chars takes no leading '+' or whitespace; Rust's parser would.
    if s.starts_with('+') || s.starts_with(char::is_whitespace) || s.ends_with(char::is_whitespace)
    {
        return None;
    }
    s.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::switch_matches;

    #[test]
    fn switch_compares_like_btcpp() {
        assert!(switch_matches("5", "5.0"));
        assert!(switch_matches("5", "5"));
        assert!(!switch_matches("5abc", "5"));
        assert!(switch_matches("blue", "blue"));
        assert!(!switch_matches("+5", "5"));
    }
}
