//! Frontends that are more than printing: the terminal UI. It knows the session
//! only through its events, the operator port, the cancel token and the stop
//! handle; nothing of HTTP, XML or plugins.
//!
//! May import: `session`, `exec` and `dialogue` (their event types), `bt`
//! (rendering), `signals`. Never: `llm`, `plugins`.

pub mod tui;
