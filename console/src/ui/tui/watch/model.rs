//! A watched tree as its execution events make it: the node table's lines,
//! paths and tree instances (built once per run), each node's status, its
//! history and since when it runs, and the transitions as they came.

use crate::bt::engine::{Category, NodeEvent, NodeInfo, Status};
use crate::bt::render::Marks;
use crate::exec::{ExecEvent, NodeRow, Stamped};
use std::sync::Arc;

/// A run's tree, fixed while it runs: what every frame and search reads.
#[derive(Debug, Clone, Default)]
pub struct Tree {
    /// The main tree's ID as `RUN_STARTED` named it (its blackboard instance).
    pub main: String,
    pub nodes: Vec<NodeInfo>,
    /// Each node's guides, glyph and label (`bt render`'s lines, no marks).
    pub lines: Vec<String>,
    /// Each node's path: the names from the root down, joined by `/`.
    pub paths: Vec<String>,
    /// Each node's tree instance: "" for the main tree, else its SubTree's
    /// `_fullpath` (BT.CPP's rule: the SubTree's name, else `ID::uid`, under
    /// its parent instance's path).
    pub instances: Vec<String>,
}

impl Tree {
    /// The tree of a node table in uid order (parents first); empty when the
    /// table is not one.
    pub fn new(main: &str, rows: &[NodeRow]) -> Tree {
        let nodes = crate::ui::nodes::infos(rows);
        let lines = crate::bt::render::render(&nodes, None);
        let mut paths: Vec<String> = Vec::with_capacity(nodes.len());
        let mut instances: Vec<String> = Vec::with_capacity(nodes.len());
        // What a node's children run in: a SubTree's own instance.
        let mut inner: Vec<String> = Vec::with_capacity(nodes.len());
        for n in &nodes {
            let parent = n.parent.map(|p| p as usize - 1);
            let path = match parent {
                Some(p) => format!("{}/{}", paths[p], n.display_name()),
                None => n.display_name().to_string(),
            };
            let instance = parent.map_or(String::new(), |p| inner[p].clone());
            let own = match n.category {
                Category::SubTree => {
                    let segment = match &n.name {
                        Some(name) => name.clone(),
                        None => format!("{}::{}", n.id, n.uid),
                    };
                    match instance.as_str() {
                        "" => segment,
                        up => format!("{up}/{segment}"),
                    }
                }
                _ => instance.clone(),
            };
            paths.push(path);
            instances.push(instance);
            inner.push(own);
        }
        // A SubTree's own blackboard is its inner instance.
        for (k, n) in nodes.iter().enumerate() {
            if n.category == Category::SubTree {
                instances[k] = inner[k].clone();
            }
        }
        Tree {
            main: main.to_string(),
            nodes,
            lines,
            paths,
            instances,
        }
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The node of `uid` (1-based), if the tree has it.
    pub fn node(&self, uid: u32) -> Option<&NodeInfo> {
        self.nodes.get((uid as usize).wrapping_sub(1))
    }

    /// The name a blackboard request gives the instance `uid` runs in: the
    /// main tree's ID, else the SubTree's path.
    pub fn instance(&self, uid: u32) -> Option<String> {
        let i = self.instances.get((uid as usize).wrapping_sub(1))?;
        Some(if i.is_empty() {
            self.main.clone()
        } else {
            i.clone()
        })
    }
}

/// One status change as the transitions pane lists it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tr {
    pub t: f64,
    pub uid: u32,
    pub from: Status,
    pub to: Status,
}

/// Every node's state at one moment: cheap to clone (the tree is shared),
/// so a replay keeps a few as checkpoints.
#[derive(Debug, Clone, Default)]
pub struct Live {
    pub tree: Arc<Tree>,
    pub marks: Option<Marks>,
    /// When each node last went RUNNING (while it still is).
    pub since: Vec<Option<f64>>,
    /// The time of the last event applied.
    pub t: f64,
    /// How the run ended, once it did.
    pub ended: Option<Status>,
}

impl Live {
    /// One event at time `t` (a replay's time runs on across runs); the
    /// transition it was, if one.
    pub fn apply(&mut self, s: &Stamped, t: f64) -> Option<Tr> {
        self.t = t;
        match &s.event {
            ExecEvent::RunStarted { tree, nodes, .. } => {
                let main = tree.rsplit('/').next().unwrap_or(tree);
                self.tree = Arc::new(Tree::new(main, nodes));
                self.marks = Some(Marks::new(self.tree.len()));
                self.since = vec![None; self.tree.len()];
                self.ended = None;
                None
            }
            ExecEvent::RunEnded { status, .. } => {
                self.ended = Some(*status);
                None
            }
            ExecEvent::Node(e) => {
                if let Some(m) = &mut self.marks {
                    m.apply(e);
                }
                let NodeEvent::Transition { uid, from, to, .. } = *e else {
                    return None;
                };
                let slot = (uid as usize)
                    .checked_sub(1)
                    .and_then(|i| self.since.get_mut(i))?;
                *slot = match (to, *slot) {
                    (Status::Running, Some(was)) => Some(was),
                    (Status::Running, None) => Some(t),
                    _ => None,
                };
                Some(Tr { t, uid, from, to })
            }
            _ => None,
        }
    }

    /// The nodes RUNNING now, the longest running first: (uid, since).
    pub fn running(&self) -> Vec<(u32, f64)> {
        let mut out: Vec<(u32, f64)> = self
            .since
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.map(|s| (i as u32 + 1, s)))
            .collect();
        out.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        out
    }
}
