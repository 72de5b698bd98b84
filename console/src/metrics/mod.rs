//! The paper's Experiment 1 metrics on real trees: normalised tree edit distance
//! (Zhang–Shasha, Li & Zhang normalisation) and the tables built from them.
//!
//! May import: `bt`. Never: `dialogue`, `exec`, `session`, `ui`.

pub use moa_bert as bert;
pub mod plot;
pub mod similarity;
pub mod table;
pub mod ted;
pub mod tree;

pub use ted::{normalized, ted, EditOp, TedResult};
pub use tree::{executable_tree, LabelMode, MetricTree, MetricsError};
