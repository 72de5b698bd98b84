//! The control nodes as BehaviorTree.CPP 4.10's `src/controls/*` has them:
//! sequences and fallbacks (with memory, reactive, async), Parallel and
//! ParallelAll, IfThenElse, WhileDoElse and the Switches.

use super::{Fault, Param, Status, Tree};

type R = Result<Status, Fault>;

impl Tree {
    /// Sequence, SequenceWithMemory, AsyncSequence (`advance_on` SUCCESS) and
    /// Fallback, AsyncFallback (`advance_on` FAILURE): tick children in order from
    /// the remembered index; the other completed status ends the node.
    #[inline]
    pub(super) fn ordered(
        &mut self,
        i: usize,
        advance_on: Status,
        memory: bool,
        asynch: bool,
    ) -> R {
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
    #[inline]
    pub(super) fn reactive(&mut self, i: usize, stop_on: Status, done_with: Status) -> R {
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

    #[inline]
    pub(super) fn clear_completed(&mut self, i: usize) {
        let (first, len) = (self.nodes[i].first as usize, self.nodes[i].len as usize);
        self.completed[first..first + len].fill(false);
        let st = &mut self.states[i];
        st.succ = 0;
        st.fail = 0;
    }

    #[inline]
    pub(super) fn parallel(&mut self, i: usize, success: Param<i32>, failure: Param<i32>) -> R {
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

    #[inline]
    pub(super) fn parallel_all(&mut self, i: usize, max_failures: Param<i32>) -> R {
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

    #[inline]
    pub(super) fn if_then_else(&mut self, i: usize) -> R {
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

    #[inline]
    pub(super) fn while_do_else(&mut self, i: usize) -> R {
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

    #[inline]
    pub(super) fn switch(
        &mut self,
        i: usize,
        cases: u8,
        variable: Option<Param<u32>>,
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
