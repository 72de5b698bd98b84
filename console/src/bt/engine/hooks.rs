//! Hooks an outside monitor puts on nodes (Groot2's breakpoints and fault
//! injection): asked before and after a node's tick, as BT.CPP's pre- and
//! post-tick callbacks are.
//!
//! One deliberate difference: BT.CPP blocks the ticking thread at a breakpoint.
//! Here a held node returns RUNNING without being ticked, so the control loop
//! keeps its period, the robot is held in place by the executor and an operator
//! stop still works.

use super::{Fault, Status, Tree};

/// What a hook decides about one tick of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HookVerdict {
    /// Tick the node (or keep its result) as if no hook were there.
    Go,
    /// Return this completed status instead (a replace hook, or an unlocked
    /// breakpoint that was told the result).
    Return(Status),
    /// A breakpoint holds: the node is not ticked and reports RUNNING.
    Hold,
}

/// A breakpoint (holds the tree) or a replace hook (a result instead of the tick).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HookKind {
    Breakpoint,
    Replace,
}

/// Where a hook sits: before the node's tick or after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HookPosition {
    Before,
    After,
}

/// What a monitor's hooks did, for the run's stream: a monitor that can
/// change a result says each change. `id` is the node's ID in the tree the
/// hook was on.
#[derive(Debug, Clone, PartialEq)]
pub enum HookNote {
    /// A hook was put on a node (or changed): `status` is what it returns
    /// (SKIPPED: the node ticks as usual).
    Set {
        uid: u32,
        id: String,
        kind: HookKind,
        position: HookPosition,
        status: Status,
    },
    /// A hook was taken off; `why` says by whom or what.
    Removed {
        uid: u32,
        id: String,
        kind: HookKind,
        position: HookPosition,
        why: String,
    },
    /// A hook decided `times` ticks of a node: `status` instead of its own.
    Applied {
        uid: u32,
        id: String,
        kind: HookKind,
        status: Status,
        times: u32,
    },
}

/// The monitor's side. Called on the ticking thread: must not block.
pub trait TickHooks: Send + Sync {
    /// Cheap test whether any hook is set; the tick path asks it per node.
    fn armed(&self) -> bool;
    /// Before the node's tick (not asked while the node is SUCCESS or FAILURE).
    fn before(&self, uid: u32) -> HookVerdict;
    /// After the node's tick returned `status`.
    fn after(&self, uid: u32, status: Status) -> HookVerdict;
    /// What the hooks did since the last call, oldest first.
    fn take_notes(&self) -> Vec<HookNote> {
        Vec::new()
    }
    /// The console lets go of a breakpoint at `uid` that held too long
    /// (`why`); the node ticks from the next tick on.
    fn release_hold(&self, _uid: u32, _why: &str) {}
}

impl Tree {
    /// Lets `hooks` see every tick from now on (None: no monitor).
    pub fn set_hooks(&mut self, hooks: Option<std::sync::Arc<dyn TickHooks>>) {
        self.hooks = hooks;
    }

    /// True while a breakpoint holds some node (it reported RUNNING untouched
    /// in the last tick).
    pub fn held(&self) -> bool {
        self.held.is_some()
    }

    /// The node a breakpoint held in the last tick.
    pub fn held_at(&self) -> Option<u32> {
        self.held
    }

    /// The node's own tick, with the monitor's hooks around it.
    pub(crate) fn tick_hooked(&mut self, i: usize) -> Result<Status, Fault> {
        let Some(hooks) = self.hooks.as_ref().filter(|h| h.armed()).cloned() else {
            return match self.nodes[i].tag {
                // A leaf under a script: its own tick, without the dispatch.
                super::Tag::AlwaysSuccess => Ok(Status::Success),
                super::Tag::AlwaysFailure => Ok(Status::Failure),
                _ => self.tick_node(i),
            };
        };
        let uid = i as u32 + 1;
        if let Some(parked) = self.parked.iter().position(|(u, _)| *u == uid) {
            // A post-tick breakpoint holds the result it saw until unlocked.
            return match hooks.after(uid, self.parked[parked].1) {
                HookVerdict::Hold => self.hold(uid),
                HookVerdict::Return(s) => {
                    self.parked.swap_remove(parked);
                    Ok(s)
                }
                HookVerdict::Go => Ok(self.parked.swap_remove(parked).1),
            };
        }
        if !self.nodes[i].status.is_completed() {
            match hooks.before(uid) {
                HookVerdict::Go => {}
                HookVerdict::Return(s) => return Ok(s),
                HookVerdict::Hold => return self.hold(uid),
            }
        }
        let s = self.tick_node(i)?;
        match hooks.after(uid, s) {
            HookVerdict::Go => Ok(s),
            HookVerdict::Return(r) => Ok(r),
            HookVerdict::Hold => {
                // The tick happened: keep its status so a RUNNING leaf can
                // still be halted, and report RUNNING until unlocked.
                self.set_status(i, s);
                self.parked.push((uid, s));
                self.hold(uid)
            }
        }
    }

    fn hold(&mut self, uid: u32) -> Result<Status, Fault> {
        self.held = Some(uid);
        self.holding = true;
        Ok(Status::Running)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::engine::{
        build_tree, BuildOptions, Event, Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec,
    };
    use std::sync::{Arc, Mutex};

    struct Once;
    impl Leaf for Once {
        fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            Ok(Status::Success)
        }
        fn tick(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            Ok(Status::Success)
        }
        fn halt(&mut self, _: &mut LeafCtx<'_>) {}
    }
    struct F;
    impl LeafFactory for F {
        fn create(&mut self, _: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
            Ok(Box::new(Once))
        }
    }

    /// Holds `uid` at `position` while `hold` is set, then lets it go.
    struct Point {
        uid: u32,
        position: u8,
        hold: Mutex<bool>,
    }
    impl TickHooks for Point {
        fn armed(&self) -> bool {
            true
        }
        fn before(&self, uid: u32) -> HookVerdict {
            self.at(uid, 0)
        }
        fn after(&self, uid: u32, _: Status) -> HookVerdict {
            self.at(uid, 1)
        }
    }
    impl Point {
        fn at(&self, uid: u32, position: u8) -> HookVerdict {
            if uid == self.uid && position == self.position && *self.hold.lock().unwrap() {
                HookVerdict::Hold
            } else {
                HookVerdict::Go
            }
        }
    }

    fn tree(point: Arc<Point>) -> Tree {
        let doc = crate::bt::parse_document(
            r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Sequence><Act/><Act/></Sequence></BehaviorTree></root>"#,
            "t.xml",
        )
        .unwrap();
        let (mut t, _) = build_tree(&doc, &mut F, BuildOptions::default()).unwrap();
        t.set_hooks(Some(point));
        t
    }

    fn leaf_calls(t: &mut Tree) -> Vec<u32> {
        t.drain_events()
            .filter_map(|e| match e {
                Event::LeafTick { uid, .. } => Some(uid),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_pre_tick_hold_leaves_the_node_unticked_and_idle() {
        let p = Arc::new(Point {
            uid: 3,
            position: 0,
            hold: Mutex::new(true),
        });
        let mut t = tree(p.clone());
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Running);
        assert_eq!(t.held_at(), Some(3));
        assert_eq!(t.status(3), Some(Status::Idle), "its stored status is kept");
        assert_eq!(leaf_calls(&mut t), [2], "the held leaf was not called");
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Running);
        assert!(leaf_calls(&mut t).is_empty());
        *p.hold.lock().unwrap() = false;
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Success);
        assert_eq!(t.held_at(), None);
        assert_eq!(leaf_calls(&mut t), [3]);
    }

    #[test]
    fn a_post_tick_hold_keeps_the_result_until_released() {
        let p = Arc::new(Point {
            uid: 2,
            position: 1,
            hold: Mutex::new(true),
        });
        let mut t = tree(p.clone());
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Running);
        assert_eq!(leaf_calls(&mut t), [2], "ticked once, then held");
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Running);
        assert!(leaf_calls(&mut t).is_empty(), "not ticked again while held");
        *p.hold.lock().unwrap() = false;
        assert_eq!(t.tick_exactly_once().unwrap(), Status::Success);
        assert_eq!(
            leaf_calls(&mut t),
            [3],
            "the kept SUCCESS let the sequence go on"
        );
    }
}
