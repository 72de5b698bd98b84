//! A tree's nodes as the frontends name them, built once per tree from either
//! table: the engine's `NodeInfo` (a planned tree, `bt run`) or a stream's
//! `NodeRow` (`RUN_STARTED`, `RUN_RESUMED`). The readable trace, `bt run` and
//! the terminal UI all take their labels from [`labels`].

use crate::bt::engine::{path_in, Category, NodeInfo, PathStep};
use crate::bt::render;
use crate::exec::NodeRow;
use std::collections::{BTreeMap, BTreeSet};

/// What a node table says of one node.
pub trait TableNode {
    fn uid(&self) -> u32;
    fn parent(&self) -> Option<u32>;
    fn category(&self) -> Category;
    fn id(&self) -> &str;
    fn name(&self) -> Option<&str>;
    /// How deep it sits (the root is 0), when the table knows.
    fn depth(&self) -> Option<u32>;
    /// The tree view's text of it: name, ID and the parameters that matter.
    fn text(&self) -> String;
}

impl TableNode for NodeInfo {
    fn uid(&self) -> u32 {
        self.uid
    }
    fn parent(&self) -> Option<u32> {
        self.parent
    }
    fn category(&self) -> Category {
        self.category
    }
    fn id(&self) -> &str {
        &self.id
    }
    fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }
    fn depth(&self) -> Option<u32> {
        Some(self.depth)
    }
    fn text(&self) -> String {
        render::label(self)
    }
}

impl TableNode for NodeRow {
    fn uid(&self) -> u32 {
        self.uid
    }
    fn parent(&self) -> Option<u32> {
        self.parent
    }
    fn category(&self) -> Category {
        self.kind
    }
    fn id(&self) -> &str {
        &self.id
    }
    fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }
    fn depth(&self) -> Option<u32> {
        None
    }
    fn text(&self) -> String {
        render::label(&info(self, 0))
    }
}

/// One node's names.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Label {
    pub glyph: &'static str,
    /// BT.CPP's path (as `Tree::path` writes it): `Name` or `ID::uid`, each
    /// SubTree above it a segment.
    pub path: String,
    /// Its name, else its ID.
    pub name: String,
    pub category: Category,
    pub depth: Option<u32>,
    /// The tree view's text of it (`render::label`).
    pub text: String,
}

impl Label {
    /// As the readable trace names it: a leaf by its name, any other node by
    /// its path, after its glyph.
    pub fn short(&self) -> String {
        let name = match self.category {
            Category::Action | Category::Condition => &self.name,
            _ => &self.path,
        };
        format!("{} {name}", self.glyph)
    }

    /// Its glyph and its path, whatever it is (`bt run`'s lines).
    pub fn full(&self) -> String {
        format!("{} {}", self.glyph, self.path)
    }
}

/// Every node's label by uid, for any table (a malformed one too: a node
/// whose parent is missing is named from where its path stops).
pub fn labels<N: TableNode>(nodes: &[N]) -> BTreeMap<u32, Label> {
    let by_uid: BTreeMap<u32, &N> = nodes.iter().map(|n| (n.uid(), n)).collect();
    let step = |u: u32| {
        by_uid.get(&u).map(|n| PathStep {
            parent: n.parent(),
            category: n.category(),
            id: n.id(),
            name: n.name(),
        })
    };
    nodes
        .iter()
        .map(|n| {
            let label = Label {
                glyph: render::glyph_of(n.category(), n.id()),
                path: path_in(n.uid(), nodes.len(), step),
                name: n.name().unwrap_or(n.id()).to_string(),
                category: n.category(),
                depth: n.depth(),
                text: n.text(),
            };
            (n.uid(), label)
        })
        .collect()
}

/// A node `row` as the tree view's node, at `depth`, without ports or children.
fn info(row: &NodeRow, depth: u32) -> NodeInfo {
    NodeInfo {
        uid: row.uid,
        id: row.id.clone(),
        tag: None,
        name: row.name.clone(),
        category: row.kind,
        parent: row.parent,
        children: Vec::new(),
        depth,
        span: crate::bt::Span::new(row.line, 1),
        ports: Vec::new(),
    }
}

/// A run's node table as the tree view's nodes (names, kinds, nesting; no
/// ports), when the rows are in uid order with each parent before its
/// children; else none.
pub fn infos(rows: &[NodeRow]) -> Vec<NodeInfo> {
    let mut out: Vec<NodeInfo> = Vec::with_capacity(rows.len());
    for (k, r) in rows.iter().enumerate() {
        let parent = r.parent.and_then(|p| (p as usize).checked_sub(1));
        if r.uid as usize != k + 1 || parent.is_some_and(|p| p >= k) || (k > 0) != parent.is_some()
        {
            return Vec::new();
        }
        let depth = parent.map_or(0, |p| out[p].depth + 1);
        if let Some(p) = parent {
            out[p].children.push(r.uid);
        }
        out.push(info(r, depth));
    }
    out
}

/// The uids of `nodes` whose lines (depth and text) `before` does not have:
/// what is new in a tree's version. None when there is nothing before.
pub fn changed(before: &[NodeInfo], nodes: &[NodeInfo]) -> BTreeSet<u32> {
    if before.is_empty() {
        return BTreeSet::new();
    }
    let line = |l: &Label| format!("{}|{}", l.depth.unwrap_or_default(), l.text);
    let old: BTreeSet<String> = labels(before).values().map(line).collect();
    labels(nodes)
        .into_iter()
        .filter(|(_, l)| !old.contains(&line(l)))
        .map(|(u, _)| u)
        .collect()
}

/// Each node's place in `nodes`: its child indices from the root (a table
/// lists a node after its parent, siblings in order); None for a node whose
/// parent is not listed before it.
fn places<N: TableNode>(nodes: &[N]) -> BTreeMap<u32, Vec<u32>> {
    let mut places: BTreeMap<u32, Vec<u32>> = BTreeMap::new();
    let mut next: BTreeMap<Option<u32>, u32> = BTreeMap::new();
    for n in nodes {
        let mut place = match n.parent() {
            None => Vec::new(),
            Some(p) => match places.get(&p) {
                Some(at) => at.clone(),
                None => continue,
            },
        };
        let k = next.entry(n.parent()).or_insert(0);
        place.push(*k);
        *k += 1;
        places.insert(n.uid(), place);
    }
    places
}

/// A repair's uid map, as the engine carries the run state over
/// (`Tree::resume_from`, one subtree in place of one): (old uid, new uid) of
/// each node of `old` outside the subtree at `replaced`, found in `new` at the
/// same place with the same ID (`Selector` ≡ `Fallback`). Empty when the
/// trees differ outside the subtree (the engine refuses such a swap).
pub fn carried<A: TableNode, B: TableNode>(old: &[A], new: &[B], replaced: u32) -> Vec<(u32, u32)> {
    let (before, after) = (places(old), places(new));
    let Some(repaired) = before.get(&replaced) else {
        return Vec::new();
    };
    let at: BTreeMap<&[u32], &B> = new
        .iter()
        .filter_map(|n| Some((after.get(&n.uid())?.as_slice(), n)))
        .collect();
    let mut map = Vec::new();
    for o in old {
        let Some(place) = before.get(&o.uid()) else {
            return Vec::new();
        };
        if place.starts_with(repaired) {
            continue;
        }
        match at.get(place.as_slice()) {
            Some(n) if crate::bt::engine::same_kind(o.id(), n.id()) => map.push((o.uid(), n.uid())),
            _ => return Vec::new(),
        }
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repair_keeps_the_uids_of_what_lies_outside_it_at_their_places() {
        use Category::{Action, Control, Decorator};
        // Root Sequence (1): A (2), Selector (3) [Bad (4)], Repeat (5) [C (6)].
        let old = [
            row(1, None, Control, "Sequence", None),
            row(2, Some(1), Action, "A", None),
            row(3, Some(1), Control, "Selector", Some("step")),
            row(4, Some(3), Action, "Bad", None),
            row(5, Some(1), Decorator, "Repeat", None),
            row(6, Some(5), Action, "C", None),
        ];
        // The step replaced by a Fallback of two: what follows moves on by one.
        let new = [
            row(1, None, Control, "Sequence", None),
            row(2, Some(1), Action, "A", None),
            row(3, Some(1), Control, "Fallback", Some("step")),
            row(4, Some(3), Action, "Fix", None),
            row(5, Some(3), Action, "Good", None),
            row(6, Some(1), Decorator, "Repeat", None),
            row(7, Some(6), Action, "C", None),
        ];
        assert_eq!(carried(&old, &new, 3), [(1, 1), (2, 2), (5, 6), (6, 7)]);
        // Another kind of node at a place: another tree, nothing carried.
        let mut other = new.clone();
        other[5].id = "Retry".into();
        assert!(carried(&old, &other, 3).is_empty());
        assert!(carried(&old, &new, 99).is_empty(), "no such node");
    }

    fn row(uid: u32, parent: Option<u32>, kind: Category, id: &str, name: Option<&str>) -> NodeRow {
        NodeRow {
            uid,
            parent,
            kind,
            id: id.into(),
            name: name.map(str::to_string),
            line: uid,
            num_cycles: None,
        }
    }

    #[test]
    fn one_table_of_labels_from_either_kind_of_node_table() {
        let rows = [
            row(1, None, Category::Control, "Sequence", Some("main")),
            row(2, Some(1), Category::SubTree, "Go", Some("go")),
            row(3, Some(2), Category::Action, "Move", None),
            row(4, Some(2), Category::Condition, "IsSafe", Some("safe")),
        ];
        let from_rows = labels(&rows);
        assert_eq!(from_rows[&1].short(), "→ main");
        assert_eq!(from_rows[&2].short(), "▣ go");
        // A leaf by its name (or ID) in the trace, by its path in `bt run`.
        assert_eq!(from_rows[&3].short(), "■ Move");
        assert_eq!(from_rows[&3].full(), "■ go/Move::3");
        assert_eq!(from_rows[&4].full(), "◆ go/safe");
        // The tree view's nodes name them the same way.
        let from_infos = labels(&infos(&rows));
        for uid in 1..=4 {
            assert_eq!(from_infos[&uid].short(), from_rows[&uid].short());
            assert_eq!(from_infos[&uid].full(), from_rows[&uid].full());
        }
        assert_eq!(from_infos[&3].depth, Some(2));
    }

    #[test]
    fn a_table_out_of_order_has_no_tree_but_keeps_its_labels() {
        let rows = [
            row(2, Some(1), Category::Action, "Move", Some("go")),
            row(1, None, Category::Control, "Sequence", None),
        ];
        assert!(infos(&rows).is_empty());
        assert_eq!(labels(&rows)[&2].short(), "■ go");
        assert_eq!(labels(&rows)[&1].short(), "→ Sequence::1");
    }
}
