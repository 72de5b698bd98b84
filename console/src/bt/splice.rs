//! Replacing one node of a document's main tree with another subtree (a
//! recovery's repair), and reading the subtree a repair proposes.

use super::model::{Document, Node};
use super::Span;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpliceError {
    #[error("the document has no main tree")]
    NoMainTree,
    #[error("no node of the main tree is written at {0}")]
    NotFound(Span),
    #[error("the main tree's root cannot be replaced")]
    Root,
    #[error("the repair has no tree: {0}")]
    Empty(String),
}

/// `doc` with the main-tree node written at `at` replaced by `with`. A node
/// inside a SubTree definition is not in the main tree: the SubTree node that
/// holds it is the one to replace.
pub fn replace_at(doc: &Document, at: Span, with: Node) -> Result<Document, SpliceError> {
    let mut out = doc.clone();
    let main_id = doc
        .main_tree()
        .and_then(|t| t.id.clone())
        .ok_or(SpliceError::NoMainTree)?;
    let tree = out
        .trees
        .iter_mut()
        .find(|t| t.id.as_deref() == Some(main_id.as_str()))
        .ok_or(SpliceError::NoMainTree)?;
    let root = tree.children.first_mut().ok_or(SpliceError::NoMainTree)?;
    if root.span == at {
        return Err(SpliceError::Root);
    }
    if !replace_in(root, at, &with, 0) {
        return Err(SpliceError::NotFound(at));
    }
    Ok(out)
}

/// Documents are read with a depth limit; this walk stays within it too.
const MAX_DEPTH: usize = 256;

fn replace_in(node: &mut Node, at: Span, with: &Node, depth: usize) -> bool {
    if depth > MAX_DEPTH {
        return false;
    }
    if let Some(k) = node.children.iter().position(|c| c.span == at) {
        node.children[k] = with.clone();
        return true;
    }
    node.children
        .iter_mut()
        .any(|c| replace_in(c, at, with, depth + 1))
}

/// The main-tree node written at `at`, if there is one.
pub fn node_at(doc: &Document, at: Span) -> Option<&Node> {
    fn find(n: &Node, at: Span, depth: usize) -> Option<&Node> {
        if n.span == at {
            return Some(n);
        }
        if depth > MAX_DEPTH {
            return None;
        }
        n.children.iter().find_map(|c| find(c, at, depth + 1))
    }
    find(doc.main_tree()?.root()?, at, 0)
}

/// The subtree a repair proposes: the root node of its main tree (a planner
/// writes a whole document).
pub fn proposed(repair: &Document) -> Result<Node, SpliceError> {
    repair
        .main_tree()
        .and_then(|t| t.root())
        .cloned()
        .ok_or_else(|| SpliceError::Empty(repair.file.clone()))
}

/// One subtree as a document of its own (what the planner is shown and writes
/// back), with the main tree's ID `id`.
pub fn as_document(node: &Node, id: &str) -> String {
    let doc = Document {
        file: String::new(),
        root_attrs: vec![attr("BTCPP_format", "4"), attr("main_tree_to_execute", id)],
        root_span: Span::default(),
        trees: vec![super::model::TreeDef {
            id: Some(id.to_string()),
            id_span: Span::default(),
            attrs: Vec::new(),
            children: vec![node.clone()],
            span: Span::default(),
            file: None,
        }],
        models: Vec::new(),
        includes: Vec::new(),
        index: Default::default(),
    };
    super::xml_write::write_document(&doc, Default::default())
}

fn attr(key: &str, value: &str) -> super::model::Attr {
    super::model::Attr {
        key: key.into(),
        value: value.into(),
        span: Span::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::parse_document;

    const TREE: &str = r#"<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence>
      <A/>
      <Fallback>
        <Pour/>
        <InformStaffProblem/>
      </Fallback>
      <C/>
    </Sequence>
  </BehaviorTree>
</root>"#;

    #[test]
    fn a_node_is_replaced_where_it_stands_and_the_rest_is_kept() {
        let doc = parse_document(TREE, "t.xml").unwrap();
        let fallback = doc.main_tree().unwrap().root().unwrap().children[1].span;
        let repair = parse_document(
            r#"<root BTCPP_format="4"><BehaviorTree ID="Repair"><Sequence><OpenLid/><Pour/></Sequence></BehaviorTree></root>"#,
            "repair.xml",
        )
        .unwrap();
        let new = replace_at(&doc, fallback, proposed(&repair).unwrap()).unwrap();
        let seq = new.main_tree().unwrap().root().unwrap();
        let ids: Vec<&str> = seq.children.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, ["A", "Sequence", "C"]);
        assert_eq!(seq.children[1].children[0].id, "OpenLid");
        assert_eq!(node_at(&doc, fallback).unwrap().id, "Fallback");
    }

    #[test]
    fn the_root_or_a_span_nowhere_is_refused() {
        let doc = parse_document(TREE, "t.xml").unwrap();
        let root = doc.main_tree().unwrap().root().unwrap();
        let any = root.children[0].clone();
        assert_eq!(
            replace_at(&doc, root.span, any.clone()),
            Err(SpliceError::Root)
        );
        let nowhere = Span::new(99, 1);
        assert!(matches!(
            replace_at(&doc, nowhere, any),
            Err(SpliceError::NotFound(_))
        ));
    }

    #[test]
    fn a_subtree_as_its_own_document_reads_back() {
        let doc = parse_document(TREE, "t.xml").unwrap();
        let fallback = &doc.main_tree().unwrap().root().unwrap().children[1];
        let text = as_document(fallback, "Failed");
        let back = parse_document(&text, "f.xml").unwrap();
        assert_eq!(proposed(&back).unwrap().children.len(), 2);
    }
}
