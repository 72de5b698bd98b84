//! How BT.CPP lays a tree out for Groot2: one instance per SubTree (the main
//! tree first, then each SubTree in creation order), the FULLTREE XML of
//! `WriteTreeToXML(tree, true, true)`, and the status buffer's node order.

use super::models::{tree_models, Model};
use crate::bt::engine::{Category, Tree};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::Document;
use quick_xml::escape::escape;
use std::fmt::Write;

/// One tree instance: the main tree or one SubTree node's expansion.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Instance {
    /// The tree's ID (`MainTree`, `Sub`).
    pub tree_id: String,
    /// BT.CPP's `_fullpath`: empty for the main tree, else `Sub::3` or the
    /// SubTree's name, each enclosing SubTree a segment before a `/`.
    pub path: String,
    /// Its nodes, in creation (uid) order: the root first.
    pub nodes: Vec<u32>,
}

impl Instance {
    /// The name Groot2 asks its blackboard by: the path, or the main tree's ID.
    pub fn blackboard_name(&self) -> &str {
        if self.path.is_empty() {
            &self.tree_id
        } else {
            &self.path
        }
    }
}

/// The instances of `tree`, in BT.CPP's `tree.subtrees` order.
pub fn instances(doc: &Document, tree: &Tree) -> Vec<Instance> {
    let main_id = doc
        .main_tree()
        .and_then(|t| t.id.clone())
        .unwrap_or_else(|| "MainTree".to_string());
    let mut out = vec![Instance {
        tree_id: main_id,
        path: String::new(),
        nodes: Vec::new(),
    }];
    // The instance each node belongs to: its nearest SubTree ancestor's.
    let mut owner: Vec<usize> = Vec::with_capacity(tree.len());
    for info in tree.infos() {
        let parent_owner = info.parent.map_or(0, |p| owner[p as usize - 1]);
        let parent_is_subtree = info
            .parent
            .and_then(|p| tree.info(p))
            .is_some_and(|p| p.category == Category::SubTree);
        let mine = if parent_is_subtree {
            let sub = info.parent.unwrap_or(0);
            out.push(Instance {
                tree_id: tree.info(sub).map(|i| i.id.clone()).unwrap_or_default(),
                path: tree.path(sub),
                nodes: Vec::new(),
            });
            out.len() - 1
        } else {
            parent_owner
        };
        out[mine].nodes.push(info.uid);
        owner.push(mine);
    }
    out
}

/// A tree as BT.CPP's monitors and loggers describe it: its instances and its
/// FULLTREE XML, made once per run and shared by the Groot2 server and the
/// log files.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub instances: Vec<Instance>,
    pub xml: String,
    /// Each node's ID, by uid − 1 (what the hook events name).
    pub ids: Vec<String>,
}

impl Snapshot {
    /// `registered`: the leaf types the session can run, listed in the model
    /// as BT.CPP lists its factory's.
    pub fn of(doc: &Document, tree: &Tree, registered: Option<&KnownLeaves>) -> Snapshot {
        let instances = instances(doc, tree);
        let xml = full_tree_xml(doc, tree, &instances, registered);
        let ids = tree.infos().iter().map(|i| i.id.clone()).collect();
        Snapshot {
            instances,
            xml,
            ids,
        }
    }
}

/// The status buffer's node order: instance by instance.
pub fn status_order(instances: &[Instance]) -> Vec<u32> {
    instances
        .iter()
        .flat_map(|i| i.nodes.iter().copied())
        .collect()
}

/// The FULLTREE reply: BT.CPP's `WriteTreeToXML(tree, true, true)`.
pub fn full_tree_xml(
    doc: &Document,
    tree: &Tree,
    instances: &[Instance],
    registered: Option<&KnownLeaves>,
) -> String {
    let mut x = String::from("<root BTCPP_format=\"4\">\n");
    for inst in instances {
        let _ = writeln!(
            x,
            "    <BehaviorTree ID=\"{}\" _fullpath=\"{}\">",
            escape(inst.tree_id.as_str()),
            escape(inst.path.as_str())
        );
        if let Some(&root) = inst.nodes.first() {
            node_xml(tree, root, 2, &mut x);
        }
        x.push_str("    </BehaviorTree>\n");
    }
    x.push_str("    <TreeNodesModel>\n");
    for m in tree_models(doc, tree, registered) {
        model_xml(&m, &mut x);
    }
    x.push_str("    </TreeNodesModel>\n</root>\n");
    x
}

fn indent(depth: usize, x: &mut String) {
    for _ in 0..depth {
        x.push_str("    ");
    }
}

fn attr(x: &mut String, k: &str, v: &str) {
    let _ = write!(x, " {}=\"{}\"", k, escape(v));
}

/// One node and (unless it is a SubTree) its children.
fn node_xml(tree: &Tree, uid: u32, depth: usize, x: &mut String) {
    let Some(info) = tree.info(uid) else { return };
    indent(depth, x);
    let subtree = info.category == Category::SubTree;
    if subtree {
        x.push_str("<SubTree");
        attr(x, "ID", &info.id);
        attr(x, "_fullpath", &tree.path(uid));
    } else {
        let _ = write!(x, "<{}", registration_id(&info.id));
        attr(x, "name", info.name.as_deref().unwrap_or(&info.id));
    }
    let _ = write!(x, " _uid=\"{uid}\"");
    for (k, v) in &info.ports {
        // BT.CPP keeps `_autoremap` out of the node's remapping table.
        if subtree && k == "_autoremap" {
            continue;
        }
        attr(x, k, v);
    }
    if subtree || info.children.is_empty() {
        x.push_str("/>\n");
        return;
    }
    x.push_str(">\n");
    for &c in &info.children {
        node_xml(tree, c, depth + 1, x);
    }
    indent(depth, x);
    let _ = writeln!(x, "</{}>", registration_id(&info.id));
}

/// The ID BT.CPP registers a node under: the paper's `Selector` is BT.CPP's
/// `Fallback` (Groot2's model knows only that one).
fn registration_id(id: &str) -> &str {
    if id == crate::bt::schema::SELECTOR_ALIAS {
        "Fallback"
    } else {
        id
    }
}

fn model_xml(m: &Model, x: &mut String) {
    indent(2, x);
    let _ = write!(x, "<{}", m.kind.as_str());
    attr(x, "ID", &m.id);
    if m.ports.is_empty() {
        x.push_str("/>\n");
        return;
    }
    x.push_str(">\n");
    for (dir, name, ty, default) in &m.ports {
        indent(3, x);
        let _ = write!(x, "<{}", dir.tag());
        attr(x, "name", name);
        if let Some(t) = ty {
            attr(x, "type", t);
        }
        if let Some(d) = default {
            attr(x, "default", d);
        }
        x.push_str("/>\n");
    }
    indent(2, x);
    let _ = writeln!(x, "</{}>", m.kind.as_str());
}
