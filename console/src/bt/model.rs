//! The document model of a BehaviorTree.CPP v4 XML file, close to the XML so that
//! diagnostics can point at it and the writer can reproduce it.

use super::Span;
use serde::Serialize;

/// One attribute with the position of its name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Attr {
    pub key: String,
    pub value: String,
    pub span: Span,
}

impl Attr {
    /// Where byte `offset` of the value is in the file: the value starts after
    /// `key="`; a newline inside the value moves to the next line.
    pub fn span_at(&self, offset: usize) -> Span {
        let before = &self.value[..offset.min(self.value.len())];
        match before.rfind('\n') {
            Some(nl) => Span::new(
                self.span.line + before.matches('\n').count() as u32,
                (before.len() - nl) as u32,
            ),
            None => Span::new(
                self.span.line,
                self.span.col + self.key.len() as u32 + 2 + before.chars().count() as u32,
            ),
        }
    }
}

/// The five explicit tags; `<Action ID="X"/>` selects the node by `ID` only.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
pub enum ExplicitTag {
    Action,
    Condition,
    Control,
    Decorator,
    SubTree,
}

impl ExplicitTag {
    pub fn from_tag(tag: &str) -> Option<Self> {
        Some(match tag {
            "Action" => ExplicitTag::Action,
            "Condition" => ExplicitTag::Condition,
            "Control" => ExplicitTag::Control,
            "Decorator" => ExplicitTag::Decorator,
            "SubTree" => ExplicitTag::SubTree,
            _ => return None,
        })
    }

    pub fn as_str(self) -> &'static str {
        match self {
            ExplicitTag::Action => "Action",
            ExplicitTag::Condition => "Condition",
            ExplicitTag::Control => "Control",
            ExplicitTag::Decorator => "Decorator",
            ExplicitTag::SubTree => "SubTree",
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum NodeForm {
    /// `<MyAction a="1"/>`: the tag is the registration ID.
    Compact,
    /// `<Action ID="MyAction"/>` and friends, including `<SubTree ID="T"/>`.
    Explicit(ExplicitTag),
}

/// One node element. `attrs` holds every attribute except `ID` (whose position is
/// `id_span`), in document order.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Node {
    pub form: NodeForm,
    pub id: String,
    pub id_span: Span,
    pub attrs: Vec<Attr>,
    pub children: Vec<Node>,
    pub span: Span,
}

impl Node {
    pub fn attr(&self, key: &str) -> Option<&Attr> {
        self.attrs.iter().find(|a| a.key == key)
    }

    pub fn attr_value(&self, key: &str) -> Option<&str> {
        self.attr(key).map(|a| a.value.as_str())
    }

    /// The element's tag as written.
    pub fn tag(&self) -> &str {
        match self.form {
            NodeForm::Compact => &self.id,
            NodeForm::Explicit(t) => t.as_str(),
        }
    }

    /// Number of nodes in this subtree, this one included (SubTrees not expanded).
    pub fn count(&self) -> usize {
        1 + self.children.iter().map(Node::count).sum::<usize>()
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TreeDef {
    pub id: Option<String>,
    pub id_span: Span,
    /// Attributes other than `ID` (BT.CPP ignores them; kept for the round trip).
    pub attrs: Vec<Attr>,
    /// Must be exactly one; the validator says so when it is not.
    pub children: Vec<Node>,
    pub span: Span,
    /// The file it came from when an `<include>` brought it in; `None` for the
    /// document's own trees.
    #[serde(skip)]
    pub file: Option<String>,
}

impl TreeDef {
    pub fn root(&self) -> Option<&Node> {
        self.children.first()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PortDirection {
    Input,
    Output,
    InOut,
}

impl PortDirection {
    pub fn tag(self) -> &'static str {
        match self {
            PortDirection::Input => "input_port",
            PortDirection::Output => "output_port",
            PortDirection::InOut => "inout_port",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct PortModel {
    pub direction: PortDirection,
    pub name: String,
    pub type_name: Option<String>,
    pub default: Option<String>,
    pub description: String,
    pub span: Span,
}

/// One `<Action|Condition|Control|Decorator|SubTree ID="..">` entry of `<TreeNodesModel>`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ModelEntry {
    pub kind: ExplicitTag,
    pub id: String,
    pub ports: Vec<PortModel>,
    /// Attributes other than `ID` (e.g. `editable`), kept for the round trip.
    pub attrs: Vec<Attr>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct NodesModel {
    pub entries: Vec<ModelEntry>,
    pub span: Span,
    /// The included file it came from; `None` for the document's own.
    #[serde(skip)]
    pub file: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Include {
    pub path: Option<String>,
    pub attrs: Vec<Attr>,
    /// Its trees were read into the document (`bt::load_file` does that).
    #[serde(skip)]
    pub resolved: bool,
    pub span: Span,
}

/// Lookups by ID, built on first use: a linear scan per node made validation
/// quadratic (50,000 model entries took minutes). Built for the document's
/// current counts of trees and entries; a document changed since falls back
/// to the scan, so the index is never stale.
#[derive(Debug, Clone, Default)]
pub struct DocIndex {
    cell: std::sync::OnceLock<IndexMaps>,
}

#[derive(Debug, Clone)]
struct IndexMaps {
    trees: std::collections::HashMap<String, usize>,
    /// (model, entry) of each ID's first entry.
    entries: std::collections::HashMap<String, (usize, usize)>,
    counts: (usize, usize),
}

// The index is a cache of the document: it does not take part in comparisons.
impl PartialEq for DocIndex {
    fn eq(&self, _: &DocIndex) -> bool {
        true
    }
}
impl Eq for DocIndex {}

/// A whole file: `<root BTCPP_format="4" main_tree_to_execute="..">`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Document {
    /// Shown in diagnostics; the path as the user gave it.
    pub file: String,
    /// Attributes of `<root>` in order (`BTCPP_format`, `main_tree_to_execute`, ...).
    pub root_attrs: Vec<Attr>,
    pub root_span: Span,
    pub trees: Vec<TreeDef>,
    pub models: Vec<NodesModel>,
    pub includes: Vec<Include>,
    #[serde(skip)]
    pub index: DocIndex,
}

impl Document {
    fn counts(&self) -> (usize, usize) {
        (
            self.trees.len(),
            self.models.iter().map(|m| m.entries.len()).sum(),
        )
    }

    /// The index, when it matches the document as it is now.
    fn maps(&self) -> Option<&IndexMaps> {
        let m = self.index.cell.get_or_init(|| {
            let mut trees = std::collections::HashMap::with_capacity(self.trees.len());
            for (i, t) in self.trees.iter().enumerate() {
                if let Some(id) = &t.id {
                    trees.entry(id.clone()).or_insert(i);
                }
            }
            let mut entries = std::collections::HashMap::new();
            for (mi, m) in self.models.iter().enumerate() {
                for (ei, e) in m.entries.iter().enumerate() {
                    entries.entry(e.id.clone()).or_insert((mi, ei));
                }
            }
            IndexMaps {
                trees,
                entries,
                counts: self.counts(),
            }
        });
        (m.counts == self.counts()).then_some(m)
    }

    pub fn root_attr(&self, key: &str) -> Option<&Attr> {
        self.root_attrs.iter().find(|a| a.key == key)
    }

    pub fn tree(&self, id: &str) -> Option<&TreeDef> {
        match self.maps() {
            Some(m) => m.trees.get(id).map(|&i| &self.trees[i]),
            None => self.trees.iter().find(|t| t.id.as_deref() == Some(id)),
        }
    }

    /// The tree to execute: `main_tree_to_execute`, else the only tree.
    pub fn main_tree(&self) -> Option<&TreeDef> {
        match self.root_attr("main_tree_to_execute") {
            Some(a) => self.tree(&a.value),
            None if self.trees.len() == 1 => self.trees.first(),
            None => None,
        }
    }

    pub fn model_entry(&self, id: &str) -> Option<&ModelEntry> {
        // Most files declare no models: no index to build or hash into.
        if self.models.iter().all(|m| m.entries.is_empty()) {
            return None;
        }
        match self.maps() {
            Some(m) => m
                .entries
                .get(id)
                .map(|&(mi, ei)| &self.models[mi].entries[ei]),
            None => self
                .models
                .iter()
                .flat_map(|m| m.entries.iter())
                .find(|e| e.id == id),
        }
    }

    /// A copy with every span zeroed, for comparing trees read from different texts.
    pub fn without_spans(&self) -> Document {
        fn attrs(a: &[Attr]) -> Vec<Attr> {
            a.iter()
                .map(|a| Attr {
                    span: Span::default(),
                    ..a.clone()
                })
                .collect()
        }
        fn node(n: &Node) -> Node {
            Node {
                form: n.form,
                id: n.id.clone(),
                id_span: Span::default(),
                attrs: attrs(&n.attrs),
                children: n.children.iter().map(node).collect(),
                span: Span::default(),
            }
        }
        Document {
            file: String::new(),
            root_attrs: attrs(&self.root_attrs),
            root_span: Span::default(),
            trees: self
                .trees
                .iter()
                .map(|t| TreeDef {
                    id: t.id.clone(),
                    id_span: Span::default(),
                    attrs: attrs(&t.attrs),
                    children: t.children.iter().map(node).collect(),
                    span: Span::default(),
                    file: t.file.clone(),
                })
                .collect(),
            models: self
                .models
                .iter()
                .map(|m| NodesModel {
                    span: Span::default(),
                    file: m.file.clone(),
                    entries: m
                        .entries
                        .iter()
                        .map(|e| ModelEntry {
                            kind: e.kind,
                            id: e.id.clone(),
                            attrs: attrs(&e.attrs),
                            span: Span::default(),
                            ports: e
                                .ports
                                .iter()
                                .map(|p| PortModel {
                                    span: Span::default(),
                                    ..p.clone()
                                })
                                .collect(),
                        })
                        .collect(),
                })
                .collect(),
            includes: self
                .includes
                .iter()
                .map(|i| Include {
                    path: i.path.clone(),
                    attrs: attrs(&i.attrs),
                    span: Span::default(),
                    resolved: i.resolved,
                })
                .collect(),
            index: DocIndex::default(),
        }
    }
}
