//! The decorators as BehaviorTree.CPP 4.10's `src/decorators/*` has them:
//! status maps, Repeat and Retry, KeepRunningUntilFailure, RunOnce, Delay,
//! Timeout, the entry-updated gates, and the SubTree node that holds its tree.

use super::{CounterKind, Fault, Param, Status, Tree};
use std::time::Duration;

type R = Result<Status, Fault>;

impl Tree {
    /// KeepRunningUntilFailure: RUNNING while the child succeeds.
    #[inline]
    pub(super) fn keep_running_until_failure(&mut self, i: usize) -> R {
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
    pub(super) fn run_once(&mut self, i: usize, then_skip: Param<bool>) -> R {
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
    pub(super) fn subtree(&mut self, i: usize) -> R {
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

    /// SkipUnlessUpdated and WaitValueUpdate: the child once the entry changed.
    #[inline]
    pub(super) fn entry_updated_gate(&mut self, i: usize, entry: u32, if_not: Status) -> R {
        let c = self.child(i, 0);
        if !self.states[i].flag && !self.entry_updated(i, entry) {
            return Ok(if_not);
        }
        let s = self.exec(c)?;
        self.states[i].flag = s == Status::Running;
        Ok(s)
    }

    /// Inverter, ForceSuccess, ForceFailure: map a completed child, pass RUNNING/SKIPPED.
    #[inline]
    pub(super) fn map_child(&mut self, i: usize, f: impl Fn(Status) -> Status) -> R {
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
    #[inline]
    pub(super) fn looping(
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

    #[inline]
    pub(super) fn set_count(&mut self, i: usize, v: i32, kind: CounterKind, total: i32) {
        if self.states[i].count != v {
            self.states[i].count = v;
            self.counter_event(i, kind, total);
        }
    }

    #[inline]
    pub(super) fn elapsed(&self, i: usize) -> Duration {
        self.now().saturating_sub(self.states[i].t0)
    }

    #[inline]
    pub(super) fn delay(&mut self, i: usize, msec: super::Param<u32>) -> R {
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
    #[inline]
    pub(super) fn timeout(&mut self, i: usize, msec: super::Param<u32>) -> R {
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
}
