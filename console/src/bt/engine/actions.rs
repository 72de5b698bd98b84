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

    /// A plugin leaf's tick; `prev` and `scope` are its node's, as its
    /// caller read them.
    #[inline(always)]
    pub(super) fn leaf(
        &mut self,
        i: usize,
        slot: usize,
        condition: bool,
        prev: Status,
        scope: u32,
    ) -> R {
        // Actions follow StatefulActionNode: start() when IDLE, tick() while RUNNING,
        // and a completed action not yet reset by its parent returns its status as is.
        // Conditions are evaluated afresh on every tick they get.
        let started = match (condition, prev) {
            (_, Status::Running) => std::mem::take(&mut self.states[i].fresh),
            (true, _) | (false, Status::Idle) => true,
            (false, done) => return Ok(done),
        };
        // One test for the usual call (a status a leaf may return, nothing
        // refused); what went wrong is worked out out of line.
        let outcome = {
            let (leaf, mut ctx) = self.leaf_and_ctx(i, slot, scope as usize);
            let r = if started {
                leaf.start(&mut ctx)
            } else {
                leaf.tick(&mut ctx)
            };
            match r {
                Ok(s @ (Status::Running | Status::Success | Status::Failure))
                    if ctx.refused.is_none() =>
                {
                    Ok(s)
                }
                r => Err((r, ctx.refused)),
            }
        };
        let s = match outcome {
            Ok(s) => s,
            Err((r, refused)) => return Err(self.leaf_fault(i, r, refused)),
        };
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

    /// Why a leaf's call failed: its error, else an output it was refused
    /// (its other writes are kept, as they happened), else a status a leaf may
    /// not return.
    #[cold]
    #[inline(never)]
    #[allow(clippy::box_collection)] // LeafCtx::refused, as it is
    fn leaf_fault(
        &mut self,
        i: usize,
        r: Result<Status, super::LeafError>,
        refused: Option<Box<String>>,
    ) -> Fault {
        match (r, refused) {
            (Err(e), _) => self.err(i, e.message()),
            (Ok(_), Some(why)) => {
                self.collect_writes(i);
                self.err(i, *why)
            }
            (Ok(s), None) => self.err(
                i,
                format!("a leaf must return SUCCESS, FAILURE or RUNNING, not {s}"),
            ),
        }
    }

    /// Calls `f` on leaf `slot` (node `i`) with its context; what the leaf
    /// refused to do through the context comes back beside the result.
    pub(super) fn with_leaf<R>(
        &mut self,
        i: usize,
        slot: usize,
        f: impl FnOnce(&mut dyn Leaf, &mut LeafCtx<'_>) -> R,
    ) -> (R, Option<String>) {
        let scope = self.nodes[i].scope as usize;
        let (leaf, mut ctx) = self.leaf_and_ctx(i, slot, scope);
        let r = f(leaf, &mut ctx);
        (r, ctx.refused.map(|why| *why))
    }

    /// Leaf `slot` of node `i`, and its context in blackboard scope `scope`.
    #[inline(always)]
    fn leaf_and_ctx(
        &mut self,
        i: usize,
        slot: usize,
        scope: usize,
    ) -> (&mut dyn Leaf, LeafCtx<'_>) {
        let Tree {
            leaves,
            infos,
            blackboard,
            clock,
            ..
        } = self;
        let ctx = LeafCtx {
            uid: i as u32 + 1,
            clock: &**clock,
            now: Default::default(),
            infos,
            blackboard,
            scope,
            refused: None,
        };
        (&mut *leaves[slot], ctx)
    }
}

#[cfg(test)]
mod tests {
    use crate::bt::engine::{
        build_tree, BuildOptions, Event, Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec, Status,
        Tree,
    };
    use crate::bt::script::Bounds;

    /// What the test leaf does on its call.
    #[derive(Clone, Copy)]
    enum Does {
        Return(Status),
        Fail,
        /// Writes `a` within the bounds, then `b` past them; returns SUCCESS.
        WriteTooMuch,
    }

    struct Probe(Does);
    impl Leaf for Probe {
        fn start(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            match self.0 {
                Does::Return(s) => Ok(s),
                Does::Fail => Err(LeafError::new("the gripper is jammed")),
                Does::WriteTooMuch => {
                    assert!(ctx.set_output("a", "ok"));
                    assert!(!ctx.set_output("b", "x".repeat(64)));
                    Ok(Status::Success)
                }
            }
        }
        fn tick(&mut self, ctx: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            self.start(ctx)
        }
        fn halt(&mut self, _: &mut LeafCtx<'_>) {}
    }
    struct F(Does);
    impl LeafFactory for F {
        fn create(&mut self, _: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
            Ok(Box::new(Probe(self.0)))
        }
    }

    fn tree(does: Does) -> Tree {
        let doc = crate::bt::parse_document(
            r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Sequence><Act a="{a}" b="{b}"/></Sequence></BehaviorTree></root>"#,
            "t.xml",
        )
        .unwrap();
        let (mut t, _) = build_tree(&doc, &mut F(does), BuildOptions::default()).unwrap();
        t.blackboard_mut().set_bounds(Bounds {
            value_bytes: 16,
            total_bytes: 1 << 20,
        });
        t
    }

    #[test]
    fn a_leaf_may_not_return_idle_or_skipped() {
        for s in [Status::Idle, Status::Skipped] {
            let e = tree(Does::Return(s)).tick_exactly_once().unwrap_err();
            assert_eq!(
                e.message,
                format!("a leaf must return SUCCESS, FAILURE or RUNNING, not {s}")
            );
            assert_eq!(e.id, "Act");
        }
    }

    #[test]
    fn a_leaf_error_fails_the_tick_at_its_node() {
        let e = tree(Does::Fail).tick_exactly_once().unwrap_err();
        assert_eq!((e.message.as_str(), e.uid), ("the gripper is jammed", 2));
    }

    #[test]
    fn a_refused_output_fails_the_call_and_keeps_the_writes_before_it() {
        let mut t = tree(Does::WriteTooMuch);
        let e = t.tick_exactly_once().unwrap_err();
        assert!(e.message.starts_with("output port [b]: "), "{}", e.message);
        let writes = t
            .drain_events()
            .filter(|e| matches!(e, Event::Write { uid: 2, .. }))
            .count();
        assert_eq!(writes, 1, "the write of [a] is an event");
        let a = t.root_entries().into_iter().find(|(k, _)| k == "a");
        assert_eq!(a, Some(("a".into(), Some("ok".into()))));
    }

    #[test]
    fn every_status_a_leaf_may_return_is_its_nodes() {
        for s in [Status::Success, Status::Failure, Status::Running] {
            let mut t = tree(Does::Return(s));
            assert_eq!(t.tick_exactly_once().unwrap(), s);
            let tick = t
                .drain_events()
                .find_map(|e| match e {
                    Event::LeafTick {
                        uid: 2,
                        started,
                        returns,
                    } => Some((started, returns)),
                    _ => None,
                })
                .expect("a LeafTick event");
            assert_eq!(tick, (true, s));
        }
    }
}
