//! The leaves BehaviorTree.CPP 4.10 registers (Script, ScriptCondition,
//! UnsetBlackboard, Sleep) and the plugin leaves, ticked through their contract.

use super::leaf::{Leaf, LeafCtx};
use super::{Event, Fault, Param, Status, Tree};
use std::time::Duration;

type R = Result<Status, Fault>;

impl Tree {
    #[inline]
    pub(super) fn script(&mut self, i: usize, code: u32) -> R {
        if code != super::NO_SCRIPT {
            self.run_script(i, code)?;
        }
        Ok(Status::Success)
    }

    #[inline]
    pub(super) fn script_condition(&mut self, i: usize, code: u32) -> R {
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
    pub(super) fn unset_blackboard(&mut self, i: usize, key: Param<u32>) -> R {
        let key = self
            .str_param(i, key)
            .ok_or_else(|| self.err(i, "missing input port [key]"))?
            .into_owned();
        let scope = self.nodes[i].scope as usize;
        self.blackboard.unset(scope, &key);
        self.collect_writes(i);
        Ok(Status::Success)
    }

    /// A StatefulActionNode: RUNNING until `msec` has passed.
    #[inline]
    pub(super) fn sleep(&mut self, i: usize, msec: super::Param<u32>) -> R {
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
    pub(super) fn leaf(&mut self, i: usize, slot: usize, condition: bool) -> R {
        let prev = self.nodes[i].status;
        // Actions follow StatefulActionNode: start() when IDLE, tick() while RUNNING,
        // and a completed action not yet reset by its parent returns its status as is.
        // Conditions are evaluated afresh on every tick they get.
        let started = match (condition, prev) {
            (_, Status::Running) => std::mem::take(&mut self.states[i].fresh),
            (true, _) | (false, Status::Idle) => true,
            (false, done) => return Ok(done),
        };
        let (r, refused) = self.with_leaf(i, slot, |leaf, ctx| {
            if started {
                leaf.start(ctx)
            } else {
                leaf.tick(ctx)
            }
        });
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

    /// Calls `f` on leaf `slot` (node `i`) with its context; what the leaf
    /// refused to do through the context comes back beside the result.
    #[inline(always)]
    pub(super) fn with_leaf<R>(
        &mut self,
        i: usize,
        slot: usize,
        f: impl FnOnce(&mut dyn Leaf, &mut LeafCtx<'_>) -> R,
    ) -> (R, Option<String>) {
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
        let r = f(&mut *leaves[slot], &mut ctx);
        (r, ctx.refused.take())
    }
}
