//! The stable plugin ABI of moa-console: expert agents, policy backends, robot
//! drivers and condition checkers built as separate libraries (abi_stable).
//!
//! The types arrive with the plugins-and-execution issue; until then this crate
//! only states the version a plugin would be checked against.

/// The plugin-api version; a host refuses plugins built against another one.
pub const API_VERSION: &str = env!("CARGO_PKG_VERSION");
