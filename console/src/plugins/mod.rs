//! The host side of plugins: loading libraries with their version and layout
//! checks, the services the console offers them, and the worker threads every
//! call goes through (a plugin that does not answer in time is abandoned).
//!
//! May import: `bt`, `llm`. Never: `dialogue` (the session adapts the
//! plugins' experts to it), `exec`, `session`, `ui`.

mod host_services;
mod loader;
mod worker;

pub use host_services::{ConsoleHost, PluginEvent, PluginEvents, MAX_PLUGIN_TEXT};
pub use loader::{
    load_dirs, load_dirs_pinned, read_manifest, sha256_hex, summarize_layout_report, InstanceError,
    LayoutSummary, LoadFailure, LoadedPlugin, ManifestInfo, Registry,
};
pub use worker::{CallError, InFlight, Poster, Worker};

pub use moa_plugin_api as api;

/// A run id no other run of this process has (`Setup::run`).
pub fn new_run_id() -> String {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    format!("{}-{n}", std::process::id())
}
