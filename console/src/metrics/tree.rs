//! The tree that is compared: the executable tree of a file's main
//! `<BehaviorTree>` (its single child down; `<root>` and `<BehaviorTree>` are not
//! nodes), SubTrees expanded in place, each node labelled by kind and identity.
//!
//! Labels (the default, `LabelMode::Kind`): leaves `Action:PutOneStrawberryInBlender`
//! and `Condition:IsStrawberryInBlender`; controls by tag, `Selector` ≡ `Fallback`;
//! decorators with their parameter, `Repeat(2)`, `RetryUntilSuccessful(3)`,
//! `Delay(1000)`, `Timeout(500)`. `LabelMode::IdOnly` drops the kind prefix and the
//! parameters, so only the node IDs are compared.

use crate::bt::classify::{classify, NodeClass};
use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::{Document, ExplicitTag, Node, NodeForm};
use crate::bt::schema::{Category, LeafKind};
use crate::bt::validate;
use crate::bt::Span;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LabelMode {
    #[default]
    Kind,
    IdOnly,
}

#[derive(Debug, thiserror::Error)]
pub enum MetricsError {
    #[error(transparent)]
    Read(#[from] crate::bt::ReadError),
    #[error("{file}: the tree is not valid, so it is not compared:\n{errors}")]
    Invalid { file: String, errors: String },
    #[error("{file}: no main tree to compare (name one with main_tree_to_execute)")]
    NoMainTree { file: String },
}

/// One node of a compared tree.
#[derive(Debug, Clone, PartialEq)]
pub struct MetricNode {
    pub label: String,
    /// The node's ID (`Fallback` for a Selector), its `name` attribute and kind, for
    /// phrases and explanations.
    pub id: String,
    pub name: Option<String>,
    pub kind: NodeKind,
    /// Decorator parameter (num_cycles, num_attempts, delay_msec, msec), if any.
    pub param: Option<String>,
    pub span: Span,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    Action,
    Condition,
    Control,
    Decorator,
}

/// A tree in post-order with each node's children, ready for Zhang–Shasha.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MetricTree {
    pub file: String,
    pub nodes: Vec<MetricNode>,
    /// Children of each node (post-order indices), left to right.
    pub children: Vec<Vec<usize>>,
}

impl MetricTree {
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Bracket notation, `{label{child}{child}}`, as APTED and many TED tools read
    /// it; `{`, `}` and `\` in labels are escaped with a backslash.
    pub fn to_bracket(&self) -> String {
        fn walk(t: &MetricTree, i: usize, out: &mut String) {
            out.push('{');
            for c in t.nodes[i].label.chars() {
                if matches!(c, '{' | '}' | '\\') {
                    out.push('\\');
                }
                out.push(c);
            }
            for &c in &t.children[i] {
                walk(t, c, out);
            }
            out.push('}');
        }
        let mut out = String::new();
        if !self.is_empty() {
            walk(self, self.len() - 1, &mut out);
        }
        out
    }

    /// A tree from nested (label, children) pairs, for tests and generated inputs.
    pub fn from_nested(root: &Nested) -> MetricTree {
        let mut t = MetricTree::default();
        fn walk(n: &Nested, t: &mut MetricTree) -> usize {
            let kids: Vec<usize> = n.1.iter().map(|c| walk(c, t)).collect();
            t.nodes.push(MetricNode {
                label: n.0.clone(),
                id: n.0.clone(),
                name: None,
                kind: if kids.is_empty() {
                    NodeKind::Action
                } else {
                    NodeKind::Control
                },
                param: None,
                span: Span::default(),
            });
            t.children.push(kids);
            t.nodes.len() - 1
        }
        walk(root, &mut t);
        t
    }
}

/// (label, children): a tree written as data.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Nested(pub String, pub Vec<Nested>);

/// The executable tree of `doc`; the document must validate (leaf IDs unknown to
/// `known` are fine unless a list is given).
pub fn executable_tree(
    doc: &Document,
    known: Option<&KnownLeaves>,
    mode: LabelMode,
) -> Result<MetricTree, MetricsError> {
    let report = validate::validate(
        doc,
        &validate::Options {
            known_leaves: known,
        },
    );
    if report.has_errors() {
        let errors = report
            .errors()
            .map(|d| d.to_string())
            .collect::<Vec<_>>()
            .join("\n");
        return Err(MetricsError::Invalid {
            file: doc.file.clone(),
            errors,
        });
    }
    let root = doc
        .main_tree()
        .and_then(|t| t.root())
        .ok_or_else(|| MetricsError::NoMainTree {
            file: doc.file.clone(),
        })?;
    let mut t = MetricTree {
        file: doc.file.clone(),
        ..MetricTree::default()
    };
    add(doc, known, mode, root, &mut t);
    Ok(t)
}

/// Adds `node` after its children (post-order); returns its index. A SubTree call
/// is replaced by the root of the tree it names. Depth is bounded by validation.
fn add(
    doc: &Document,
    known: Option<&KnownLeaves>,
    mode: LabelMode,
    node: &Node,
    t: &mut MetricTree,
) -> usize {
    if node.form == NodeForm::Explicit(ExplicitTag::SubTree) {
        if let Some(root) = doc.tree(&node.id).and_then(|tr| tr.root()) {
            return add(doc, known, mode, root, t);
        }
    }
    let kids: Vec<usize> = node
        .children
        .iter()
        .map(|c| add(doc, known, mode, c, t))
        .collect();
    let (kind, id, param) = match classify(doc, node, known) {
        NodeClass::Builtin(b) => {
            let param = b.phrase_port().and_then(|port| node.attr_value(port));
            let kind = match b.category {
                Category::Control => NodeKind::Control,
                Category::Decorator => NodeKind::Decorator,
                Category::Leaf(_) => NodeKind::Action,
            };
            (kind, b.name.to_string(), param.map(str::to_string))
        }
        NodeClass::Leaf { kind, .. } => {
            let kind = if kind == LeafKind::Condition {
                NodeKind::Condition
            } else {
                NodeKind::Action
            };
            (kind, node.id.clone(), None)
        }
        // A SubTree naming no tree does not validate, so it cannot get here.
        NodeClass::SubTree => (NodeKind::Control, node.id.clone(), None),
    };
    let label = match (mode, kind, &param) {
        (LabelMode::IdOnly, _, _) => id.clone(),
        (_, NodeKind::Action, _) => format!("Action:{id}"),
        (_, NodeKind::Condition, _) => format!("Condition:{id}"),
        (_, _, Some(p)) => format!("{id}({p})"),
        _ => id.clone(),
    };
    t.nodes.push(MetricNode {
        label,
        id,
        name: node.attr_value("name").map(str::to_string),
        kind,
        param,
        span: node.span,
    });
    t.children.push(kids);
    t.nodes.len() - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_follow_kind_and_identity_with_subtrees_expanded() {
        let xml = r#"<root BTCPP_format="4" main_tree_to_execute="M">
          <BehaviorTree ID="M"><Sequence><Selector><IsA/><SubTree ID="S"/></Selector><Repeat num_cycles="2"><DoB/></Repeat></Sequence></BehaviorTree>
          <BehaviorTree ID="S"><RetryUntilSuccessful num_attempts="3"><Condition ID="IsC"/></RetryUntilSuccessful></BehaviorTree>
        </root>"#;
        let doc = crate::bt::parse_document(xml, "t.xml").unwrap();
        let t = executable_tree(&doc, None, LabelMode::Kind).unwrap();
        let labels: Vec<&str> = t.nodes.iter().map(|n| n.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "Action:IsA",
                "Condition:IsC",
                "RetryUntilSuccessful(3)",
                "Fallback",
                "Action:DoB",
                "Repeat(2)",
                "Sequence"
            ]
        );
        assert_eq!(t.children[6], [3, 5]);
        assert_eq!(
            t.to_bracket(),
            "{Sequence{Fallback{Action:IsA}{RetryUntilSuccessful(3){Condition:IsC}}}{Repeat(2){Action:DoB}}}"
        );
        let t = executable_tree(&doc, None, LabelMode::IdOnly).unwrap();
        assert_eq!(t.nodes[2].label, "RetryUntilSuccessful");
        assert_eq!(t.nodes[1].label, "IsC");
    }
}
