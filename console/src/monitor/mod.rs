//! Watching a run with the tools labs already use: a Groot2 server (Groot2,
//! btview), BT.CPP's log files (`.btlog`, SQLite) and Foxglove (live and MCAP).
//!
//! Each is an [`exec::Observer`](crate::exec::Observer): it sees the run's items
//! and the tree after each tick, on the control loop's thread, and never blocks
//! it. May import: `bt`, `exec`. Never: `session`, `dialogue`, `ui`.

pub mod groot2;
