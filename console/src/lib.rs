pub mod bt;
pub mod cancel;
pub mod dialogue;
pub mod exec;
pub mod llm;
pub mod metrics;
pub mod plugins;
pub mod session;
