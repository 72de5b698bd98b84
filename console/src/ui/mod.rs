//! Frontends that are more than printing: the terminal UI. It knows the session
//! only through its events, the operator port, the cancel token and the stop
//! handle; nothing of HTTP, XML or plugins.

pub mod tui;
