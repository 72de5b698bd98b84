//! The planning dialogue (the paper's Algorithm 1): questions, the abstention
//! cascade of experts with the partition enforced by the host, the operator as
//! terminal fallback, and the planner that drafts and updates the tree.
//!
//! May import: `bt`, `llm`, `metrics`, `cancel`. Never: `plugins`, `exec`,
//! `session`, `ui` (experts reach it through the `Experts` port, `ports.rs`).

pub mod answers;
pub mod cascade;
pub mod events;
pub mod inclusion;
pub mod journal;
mod lark;
pub mod planner;
pub mod ports;
pub mod process;
pub mod prompts;
pub mod questions;
pub mod run;
pub mod steps;
mod steps_planner;
#[cfg(test)]
mod tests;
pub mod vocabulary;

pub use cascade::{apply_reply, proxy_ratio, ReplyNotes};
pub use events::{AnswerStatus, DialogueEvent};
pub use journal::{Journal, MemoryJournal};
pub use ports::{Decision, DialogueError, Experts, Operator};
pub use questions::{parse_questions, Answered, By, Question};
