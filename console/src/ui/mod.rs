//! The frontends: headless (JSON lines or a readable trace) and the terminal UI.
//! Each knows the session only through its events, the operator port, the
//! cancel token and the stop handle; nothing of HTTP, XML or plugins. Both end
//! with the session's outcome, whose exit status is `session/exit.rs`'s.
//!
//! May import: `session`, `exec` and `dialogue` (their event types), `bt`
//! (rendering), `signals`. Never: `llm`, `plugins`.

pub mod headless;
pub mod hooks;
pub mod nodes;
pub mod tui;
