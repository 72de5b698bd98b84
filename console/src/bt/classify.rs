//! What a node element is once names are resolved: a built-in, a SubTree, or a
//! leaf bound later (its kind from the document's model, the known-leaves list
//! or the tag).

use super::known_leaves::KnownLeaves;
use super::model::{Document, ExplicitTag, Node, NodeForm};
use super::schema::{builtin, Builtin, LeafKind};

/// What a node element turns out to be once names are resolved.
#[derive(Debug, Clone, Copy)]
pub enum NodeClass {
    Builtin(&'static Builtin),
    SubTree,
    /// A leaf bound later (policy, checker); `declared` when a model or leaves list names it.
    Leaf {
        kind: LeafKind,
        declared: bool,
    },
}

/// Resolve a node: built-ins by ID, `<SubTree>` by tag, everything else is a leaf
/// whose kind comes from `<TreeNodesModel>`, then the known-leaves list, then the tag.
pub fn classify(doc: &Document, node: &Node, known: Option<&KnownLeaves>) -> NodeClass {
    if node.form == NodeForm::Explicit(ExplicitTag::SubTree) {
        return NodeClass::SubTree;
    }
    if let Some(b) = builtin(&node.id) {
        return NodeClass::Builtin(b);
    }
    if let Some(entry) = doc.model_entry(&node.id) {
        match entry.kind {
            ExplicitTag::Condition => {
                return NodeClass::Leaf {
                    kind: LeafKind::Condition,
                    declared: true,
                }
            }
            ExplicitTag::Action => {
                return NodeClass::Leaf {
                    kind: LeafKind::Action,
                    declared: true,
                }
            }
            _ => {}
        }
    }
    if let Some(kind) = known.and_then(|k| k.kind_of(&node.id)) {
        let kind = kind.unwrap_or(match node.form {
            NodeForm::Explicit(ExplicitTag::Condition) => LeafKind::Condition,
            _ => LeafKind::Action,
        });
        return NodeClass::Leaf {
            kind,
            declared: true,
        };
    }
    let kind = match node.form {
        NodeForm::Explicit(ExplicitTag::Condition) => LeafKind::Condition,
        _ => LeafKind::Action,
    };
    NodeClass::Leaf {
        kind,
        declared: false,
    }
}
