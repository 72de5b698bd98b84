//! What the watch screen shows and where the operator is in it: the live
//! tree, the folds, the selection, the search, the pane shown, what the
//! executor last answered. Plain data: the keys change it, the views draw it.

use super::model::{Live, Tr};
use crate::bt::engine::Category;
use crate::monitor::remote::{BlackboardEntry, HookInfo, HookMode, HookPosition};
use std::collections::{BTreeSet, VecDeque};

/// Transitions kept for the pane (the newest).
pub const RECENT: usize = 5_000;

/// The pane beside or below the tree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pane {
    Running,
    Transitions,
    /// Only with an executor attached.
    Blackboard,
    /// Only with an executor attached.
    Hooks,
}

impl Pane {
    pub fn title(self) -> &'static str {
        match self {
            Pane::Running => "running now",
            Pane::Transitions => "transitions",
            Pane::Blackboard => "blackboard",
            Pane::Hooks => "hooks",
        }
    }
}

/// The search: being typed, or confirmed (empty: none).
#[derive(Debug, Clone, Default)]
pub struct Search {
    pub typing: Option<String>,
    pub query: String,
}

impl Search {
    /// The query matches are marked with: the one typed, else the search's.
    pub fn shown(&self) -> &str {
        self.typing.as_deref().unwrap_or(&self.query)
    }
}

/// A change to the executor that waits for the operator's word.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Confirm {
    /// Which result replaces the node's: s, f or k.
    Choose(u32),
    /// Replace the node's result with this one? y.
    Replace(u32, crate::bt::engine::Status),
}

/// A tree instance's blackboard as the executor last sent it.
#[derive(Debug, Clone)]
pub struct Board {
    pub instance: String,
    pub entries: Result<Vec<BlackboardEntry>, String>,
}

/// A replay's place, for the header: (transition k, of n, time, playing, speed).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Place {
    pub k: usize,
    pub n: usize,
    pub t: f64,
    pub playing: bool,
    pub speed: &'static str,
}

#[derive(Debug, Clone)]
pub struct Watch {
    pub title: String,
    pub live: Live,
    pub recent: VecDeque<Tr>,
    /// Now, in the run's time: what running times are measured to.
    pub clock: f64,
    /// The row selected among the visible ones.
    pub selected: usize,
    pub folded: BTreeSet<u32>,
    pub pane: Pane,
    /// Pane lines scrolled back from the newest (0: follow).
    pub scroll: usize,
    /// The transitions pane shows the selected node's only.
    pub filter: bool,
    pub search: Search,
    /// The last key's word for the bar ("no match for …", an executor's error).
    pub note: Option<String>,
    /// The executor's last word ("not answering…", "answering again"): on
    /// the bar under a key's note until the next one.
    pub notice: Option<String>,
    pub help: bool,
    pub colour: bool,
    /// An executor is attached: the blackboard, the hooks and their keys.
    pub remote: bool,
    pub board: Option<Board>,
    /// The blackboard's values pretty-printed whole (else one line each).
    pub board_open: bool,
    pub hooks: Vec<HookInfo>,
    /// The hooks this screen set: taken off when it is left.
    pub ours: Vec<(u16, HookPosition, HookMode)>,
    /// The node a breakpoint holds the executor at.
    pub held: Option<u16>,
    pub confirm: Option<Confirm>,
    pub place: Option<Place>,
    /// Drawn wide enough for the running list beside the pane.
    pub wide: bool,
}

impl Watch {
    pub fn new(title: &str, colour: bool, remote: bool) -> Watch {
        Watch {
            title: title.to_string(),
            live: Live::default(),
            recent: VecDeque::new(),
            clock: 0.0,
            selected: 0,
            folded: BTreeSet::new(),
            pane: Pane::Running,
            scroll: 0,
            filter: false,
            search: Search::default(),
            note: None,
            notice: None,
            help: false,
            colour,
            remote,
            board: None,
            board_open: false,
            hooks: Vec::new(),
            ours: Vec::new(),
            held: None,
            confirm: None,
            place: None,
            wide: false,
        }
    }

    /// One event: the tree, the statuses, the transitions kept.
    pub fn apply(&mut self, s: &crate::exec::Stamped, t: f64) {
        let before = self.live.tree.len();
        if let Some(tr) = self.live.apply(s, t) {
            if self.recent.len() == RECENT {
                self.recent.pop_front();
            }
            self.recent.push_back(tr);
        }
        if matches!(s.event, crate::exec::ExecEvent::RunStarted { .. }) {
            self.recent.clear();
            // A new tree: the old folds and selection mean nothing in it.
            if self.live.tree.len() != before {
                self.folded.clear();
                self.selected = 0;
            }
        }
    }

    /// The uids shown, in order: a folded node's descendants are hidden.
    pub fn visible(&self) -> Vec<u32> {
        let nodes = &self.live.tree.nodes;
        let mut out = Vec::with_capacity(nodes.len());
        let mut under: Option<u32> = None; // depth of a folded node
        for n in nodes {
            if let Some(d) = under {
                if n.depth > d {
                    continue;
                }
                under = None;
            }
            out.push(n.uid);
            if self.folded.contains(&n.uid) {
                under = Some(n.depth);
            }
        }
        out
    }

    /// The selected node's uid.
    pub fn selected_uid(&self) -> Option<u32> {
        let shown = self.visible();
        shown
            .get(self.selected.min(shown.len().saturating_sub(1)))
            .copied()
    }

    /// Folds or unfolds the selected node (one with children).
    pub fn fold(&mut self) {
        let Some(uid) = self.selected_uid() else {
            return;
        };
        let has_children = self
            .live
            .tree
            .node(uid)
            .is_some_and(|n| !n.children.is_empty());
        if !self.folded.remove(&uid) && has_children {
            self.folded.insert(uid);
        }
    }

    /// Folds every SubTree, or unfolds them all when any is folded.
    pub fn fold_all(&mut self) {
        let at = self.selected_uid();
        let subtrees: Vec<u32> = self
            .live
            .tree
            .nodes
            .iter()
            .filter(|n| n.category == Category::SubTree && !n.children.is_empty())
            .map(|n| n.uid)
            .collect();
        if subtrees.iter().any(|u| self.folded.contains(u)) {
            self.folded.clear();
        } else {
            self.folded.extend(subtrees);
        }
        self.select(at);
    }

    /// Selects `uid`, opening the folds above it.
    pub fn select(&mut self, uid: Option<u32>) {
        let Some(uid) = uid else { return };
        let tree = self.live.tree.clone();
        let mut up = tree.node(uid).and_then(|n| n.parent);
        for _ in 0..tree.len() {
            let Some(u) = up else { break };
            self.folded.remove(&u);
            up = tree.node(u).and_then(|n| n.parent);
        }
        if let Some(row) = self.visible().iter().position(|u| *u == uid) {
            self.selected = row;
        }
    }

    /// What a search looks through for a node: its name, its ID, its path.
    pub fn matches(&self, uid: u32, q: &str) -> bool {
        let t = &self.live.tree;
        let i = (uid as usize).wrapping_sub(1);
        let (Some(n), Some(p)) = (t.nodes.get(i), t.paths.get(i)) else {
            return false;
        };
        [n.display_name(), n.id.as_str(), p.as_str()]
            .iter()
            .any(|h| super::super::nav::hit(h, q).is_some())
    }

    /// Every node the search matches, in tree order (folded ones too).
    pub fn hits(&self) -> Vec<u32> {
        let q = self.search.shown();
        if q.is_empty() {
            return Vec::new();
        }
        (1..=self.live.tree.len() as u32)
            .filter(|u| self.matches(*u, q))
            .collect()
    }

    /// Goes to the next (or previous) match from the selected node; `here`
    /// counts the selected one. Says so when there is none.
    pub fn find(&mut self, forward: bool, here: bool) {
        let hits = self.hits();
        self.note = None;
        if hits.is_empty() {
            self.note = Some(format!("no match for “{}”", self.search.query));
            return;
        }
        let at = self.selected_uid().unwrap_or(0);
        let next = if forward {
            hits.iter()
                .find(|u| **u > at || (here && **u == at))
                .or(hits.first())
        } else {
            hits.iter().rev().find(|u| **u < at).or(hits.last())
        };
        self.select(next.copied());
    }

    /// The transitions the pane lists: all kept, or the selected node's.
    pub fn transitions(&self) -> Vec<Tr> {
        let only = self.filter.then(|| self.selected_uid()).flatten();
        self.recent
            .iter()
            .filter(|t| only.is_none_or(|u| t.uid == u))
            .copied()
            .collect()
    }

    /// The panes offered: the blackboard and hooks only with an executor;
    /// the running list is beside them when the screen is wide.
    pub fn panes(&self) -> Vec<Pane> {
        let mut p = vec![Pane::Running, Pane::Transitions];
        if self.remote {
            p.extend([Pane::Blackboard, Pane::Hooks]);
        }
        if self.wide {
            p.retain(|p| *p != Pane::Running);
        }
        p
    }

    /// The pane drawn (below the running list when wide).
    pub fn pane_shown(&self) -> Pane {
        match (self.wide, self.pane) {
            (true, Pane::Running) => Pane::Transitions,
            (_, p) => p,
        }
    }
}
