//! moa-console, the library: the tree core, the dialogue, execution, monitors,
//! sessions and the frontends, layer by layer (docs/architecture.md).

pub mod bt;
pub mod calls;
pub mod cancel;
pub mod dialogue;
pub mod exec;
pub mod input;
pub mod llm;
pub mod metrics;
pub mod monitor;
pub mod plugins;
pub mod secrets;
pub mod session;
pub mod signals;
pub mod text;
pub mod ui;
