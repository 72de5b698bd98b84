//! Resuming a repaired tree where the old one stood: after one subtree of a
//! running tree was replaced (a recovery's repair), the new tree takes over the
//! run state of every node outside the replaced subtree, so a Sequence resumes
//! at the repaired child, finished steps are not redone and counters above the
//! repair keep counting. Inside the replacement everything starts IDLE.

use super::{Category, Status, Tree};

/// Where the new tree differs from the old: `old_target` (a uid of the old
/// tree) became `new_count` siblings at its place.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Splice {
    pub old_target: u32,
    pub new_count: u32,
}

/// What a resume took over.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Resumed {
    /// The first replacing node (where the run goes on), in the new tree.
    pub first: u32,
    /// (old uid, new uid) of every node outside the replaced subtree, in the
    /// old tree's order: the same node at the same place.
    pub uids: Vec<(u32, u32)>,
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ResumeError {
    #[error("node {0} is not in the tree")]
    NoNode(u32),
    #[error("the tree's root cannot be replaced while it runs")]
    Root,
    #[error("{0} is running outside the replaced subtree; it would lose its run")]
    RunningOutside(String),
    #[error("the replaced subtree is under a {0}, whose bookkeeping cannot be carried over")]
    Parallel(String),
    #[error(
        "the new tree's shape does not match the old one's outside the replaced subtree (at {0})"
    )]
    Shape(String),
}

impl Tree {
    /// Child indices from the root down to `uid` (empty for the root).
    fn index_path(&self, uid: u32) -> Option<Vec<u32>> {
        let mut path = Vec::new();
        let mut u = uid;
        for _ in 0..self.len() {
            let info = self.info(u)?;
            let Some(p) = info.parent else {
                path.reverse();
                return Some(path);
            };
            let k = self.info(p)?.children.iter().position(|&c| c == u)?;
            path.push(k as u32);
            u = p;
        }
        None
    }

    fn at_path(&self, path: &[u32]) -> Option<u32> {
        let mut u = 1u32;
        for &k in path {
            u = *self.info(u)?.children.get(k as usize)?;
        }
        Some(u)
    }

    fn within(&self, uid: u32, top: u32) -> bool {
        let mut u = Some(uid);
        for _ in 0..=self.len() {
            match u {
                Some(x) if x == top => return true,
                Some(x) => u = self.info(x).and_then(|i| i.parent),
                None => return false,
            }
        }
        false
    }

    /// Takes over `old`'s run state outside `splice` (statuses, sequence
    /// positions, retry and repeat counts, timers) and its root blackboard.
    /// Refused, changing nothing, when a leaf outside the replaced subtree is
    /// RUNNING or the subtree sits under a Parallel. When recording, the
    /// statuses and counters taken over are queued as events (from IDLE, as a
    /// restored checkpoint's), so every watcher sees the resume point's
    /// ancestors RUNNING and the finished steps done in the new uids.
    pub fn resume_from(&mut self, old: &Tree, splice: Splice) -> Result<Resumed, ResumeError> {
        let target = old
            .info(splice.old_target)
            .ok_or(ResumeError::NoNode(splice.old_target))?;
        let parent = target.parent.ok_or(ResumeError::Root)?;
        let parent_path = old.index_path(parent).ok_or(ResumeError::NoNode(parent))?;
        let k = old
            .info(parent)
            .and_then(|p| p.children.iter().position(|&c| c == splice.old_target))
            .ok_or(ResumeError::NoNode(splice.old_target))? as u32;
        let mut a = Some(parent);
        while let Some(u) = a {
            let info = old.info(u).ok_or(ResumeError::NoNode(u))?;
            if info.id == "Parallel" || info.id == "ParallelAll" {
                return Err(ResumeError::Parallel(old.path(u)));
            }
            a = info.parent;
        }
        let mut moves: Vec<(usize, usize)> = Vec::new();
        for info in old.infos() {
            if old.within(info.uid, splice.old_target) {
                continue;
            }
            let leaf = matches!(info.category, Category::Action | Category::Condition);
            if leaf && old.status(info.uid) == Some(Status::Running) {
                return Err(ResumeError::RunningOutside(old.path(info.uid)));
            }
            let mut path = old
                .index_path(info.uid)
                .ok_or(ResumeError::NoNode(info.uid))?;
            let depth = parent_path.len();
            if path.len() > depth && path[..depth] == parent_path[..] && path[depth] > k {
                path[depth] = path[depth] + splice.new_count - 1;
            }
            let new_uid = self
                .at_path(&path)
                .filter(|&n| self.info(n).is_some_and(|i| same_kind(&i.id, &info.id)))
                .ok_or_else(|| ResumeError::Shape(old.path(info.uid)))?;
            moves.push(((info.uid - 1) as usize, (new_uid - 1) as usize));
        }
        let first = self
            .at_path(&[parent_path.as_slice(), &[k]].concat())
            .ok_or_else(|| ResumeError::Shape(old.path(splice.old_target)))?;
        for &(from, to) in &moves {
            self.nodes[to].status = old.nodes[from].status;
            self.states[to] = old.states[from];
        }
        for (key, entry) in old.blackboard.entries(0) {
            if let Some(v) = &entry.value {
                self.blackboard.set(0, key, v.clone());
            }
        }
        if self.recording {
            self.queue_restored_events();
        }
        let uids = moves
            .into_iter()
            .map(|(from, to)| (from as u32 + 1, to as u32 + 1))
            .collect();
        Ok(Resumed { first, uids })
    }
}

/// The same node kind: `Selector` is BT.CPP's alias of `Fallback` (a tree
/// written out strictly says Fallback where it was read as Selector).
pub fn same_kind(a: &str, b: &str) -> bool {
    fn alias(s: &str) -> &str {
        if s == crate::bt::schema::SELECTOR_ALIAS {
            "Fallback"
        } else {
            s
        }
    }
    alias(a) == alias(b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::engine::{
        build_tree, BuildOptions, Event, Leaf, LeafCtx, LeafError, LeafFactory, LeafSpec,
    };

    /// Every leaf succeeds except `Bad`, which fails.
    struct Scripted(String);
    impl Leaf for Scripted {
        fn start(&mut self, _: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            Ok(if self.0 == "Bad" {
                Status::Failure
            } else {
                Status::Success
            })
        }
        fn tick(&mut self, c: &mut LeafCtx<'_>) -> Result<Status, LeafError> {
            self.start(c)
        }
        fn halt(&mut self, _: &mut LeafCtx<'_>) {}
    }
    struct F;
    impl LeafFactory for F {
        fn create(&mut self, spec: &LeafSpec<'_>) -> Result<Box<dyn Leaf>, LeafError> {
            Ok(Box::new(Scripted(spec.id.to_string())))
        }
    }

    fn build(xml: &str) -> Tree {
        let doc = crate::bt::parse_document(xml, "t.xml").unwrap();
        build_tree(&doc, &mut F, BuildOptions::default()).unwrap().0
    }

    fn calls(t: &mut Tree) -> Vec<String> {
        let evs: Vec<Event> = t.drain_events().collect();
        evs.iter()
            .filter_map(|e| match e {
                Event::LeafTick { uid, .. } => Some(t.info(*uid).unwrap().id.clone()),
                _ => None,
            })
            .collect()
    }

    const OLD: &str = r#"<root BTCPP_format="4"><BehaviorTree ID="T">
      <Sequence>
        <A/>
        <Sleep msec="100"/>
        <Bad/>
        <C/>
      </Sequence></BehaviorTree></root>"#;

    const NEW: &str = r#"<root BTCPP_format="4"><BehaviorTree ID="T">
      <Sequence>
        <A/>
        <Sleep msec="100"/>
        <Fix/>
        <Good/>
        <C/>
      </Sequence></BehaviorTree></root>"#;

    #[test]
    fn the_sequence_resumes_at_the_repaired_child_and_nothing_before_it_runs_again() {
        let mut old = build(OLD);
        // A, then the Sleep runs: the tree stands at the Sleep (child 1).
        assert_eq!(old.tick_exactly_once().unwrap(), Status::Running);
        assert_eq!(calls(&mut old), ["A"]);
        // Pretend the Sleep is done and the sequence moved on to Bad (uid 4).
        old.states[0].idx = 2;
        old.nodes[2].status = Status::Success;
        old.states[2] = Default::default();
        old.blackboard.set(0, "fruit", "banana");
        let mut new = build(NEW);
        new.resume_from(
            &old,
            Splice {
                old_target: 4,
                new_count: 2,
            },
        )
        .unwrap();
        assert_eq!(new.tick_exactly_once().unwrap(), Status::Success);
        assert_eq!(calls(&mut new), ["Fix", "Good", "C"], "A is not redone");
        assert_eq!(
            new.blackboard().get(0, "fruit").as_deref(),
            Some("banana"),
            "the blackboard came along"
        );
    }

    #[test]
    fn a_running_leaf_outside_the_repair_or_a_parallel_above_it_refuses() {
        let mut old = build(OLD);
        old.nodes[1].status = Status::Running;
        let mut new = build(NEW);
        let splice = Splice {
            old_target: 4,
            new_count: 2,
        };
        assert!(matches!(
            new.resume_from(&old, splice),
            Err(ResumeError::RunningOutside(_))
        ));
        let par = |x: &str| {
            format!(
                r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Parallel success_count="1" failure_count="1">{x}<C/></Parallel></BehaviorTree></root>"#
            )
        };
        let old = build(&par("<Bad/>"));
        let mut new = build(&par("<Fix/>"));
        let splice = Splice {
            old_target: 2,
            new_count: 1,
        };
        assert!(matches!(
            new.resume_from(&old, splice),
            Err(ResumeError::Parallel(_))
        ));
    }

    #[test]
    fn a_new_tree_of_another_shape_is_refused() {
        let old = build(OLD);
        let mut new = build(
            r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Sequence><X/><Fix/></Sequence></BehaviorTree></root>"#,
        );
        let splice = Splice {
            old_target: 4,
            new_count: 1,
        };
        assert!(matches!(
            new.resume_from(&old, splice),
            Err(ResumeError::Shape(_))
        ));
    }
}
