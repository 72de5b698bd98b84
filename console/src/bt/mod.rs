//! Behavior trees in the BehaviorTree.CPP v4 format: the model, XML read/write with
//! source spans, load-time validation, the tick engine, the horizon estimate and the
//! text renderer. Nothing here knows about the TUI, tokio or plugins.
//!
//! May import: `input` (file limits), `text` (a leaf). Never: anything else of the crate.

pub mod blackboard;
pub mod classify;
pub mod diagnostics;
pub mod dry_run;
pub mod engine;
pub mod estimate;
pub mod export;
pub mod include;
pub mod known_leaves;
pub mod model;
pub mod render;
pub mod schema;
pub mod script;
pub mod span;
pub mod splice;
pub mod upgrade;
pub mod validate;
pub mod xml_read;
pub mod xml_write;

pub use diagnostics::{Diagnostic, Severity};
pub use model::{Attr, Document, ExplicitTag, Node, NodeForm, TreeDef};
pub use span::Span;
pub use xml_read::{parse_document, ReadError};

/// Read a tree file from disk, with the files its `<include>`s name; the file
/// name is kept for diagnostics.
pub fn load_file(path: &std::path::Path) -> Result<Document, ReadError> {
    let text = crate::input::read_text(path).map_err(|e| ReadError::Io {
        file: path.display().to_string(),
        message: e.reason(),
    })?;
    let mut doc = parse_document(&text, &path.display().to_string())?;
    include::resolve(&mut doc, path)?;
    Ok(doc)
}

/// The node table of a tree version (as the engine numbers it, so execution
/// events' uids match), for views of a tree before it runs.
pub fn tree_nodes(xml: &str, file: &str) -> Result<Vec<crate::bt::engine::NodeInfo>, String> {
    let doc = crate::bt::parse_document(xml, file).map_err(|e| e.to_string())?;
    let mut factory = crate::bt::dry_run::ScriptedFactory::default();
    let (tree, _) = crate::bt::engine::build_tree(
        &doc,
        &mut factory,
        crate::bt::engine::BuildOptions::default(),
    )
    .map_err(|e| e.to_string())?;
    Ok(tree.infos().to_vec())
}

/// A tree version's node rows, computed once where the version is recorded and
/// carried with its event, so no view parses the XML again. The rows are a
/// function of the XML, so two are equal whenever their XML is; they are not
/// part of the JSON stream (a reader of the stream has the XML).
#[derive(Debug, Clone, Default)]
pub struct TreeRows(Option<std::sync::Arc<Result<Vec<crate::bt::engine::NodeInfo>, String>>>);

impl TreeRows {
    pub fn of(xml: &str, file: &str) -> TreeRows {
        TreeRows(Some(std::sync::Arc::new(tree_nodes(xml, file))))
    }

    /// The rows, or why the tree cannot be built; `None` where nobody computed them.
    pub fn get(&self) -> Option<Result<&[crate::bt::engine::NodeInfo], &str>> {
        self.0.as_deref().map(|r| match r {
            Ok(rows) => Ok(rows.as_slice()),
            Err(e) => Err(e.as_str()),
        })
    }
}

impl PartialEq for TreeRows {
    fn eq(&self, _: &TreeRows) -> bool {
        true
    }
}
