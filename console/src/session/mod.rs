//! A session from instruction to executed tree, for every frontend: the config,
//! the one event stream (`Event`), its bus and the store that records it, the
//! operators without a screen, and the `Runner` that assembles and drives it.
//!
//! The store is one SQLite file per lab (WAL), holding every question, who
//! answered it, every answer and its confirmation, every tree version, every
//! LLM exchange (never a key) and every event, each committed before anything
//! depends on it.
//!
//! May import every library folder below it (`bt`, `llm`, `dialogue`,
//! `plugins`, `exec`, …). Never: `ui` (frontends depend on the session, not
//! the other way).

pub mod bus;
pub mod config;
pub mod ending;
mod error;
pub mod event;
mod execution;
pub mod exit;
mod experts;
pub mod kept;
pub mod lock;
pub mod operators;
mod options;
pub mod outcome;
mod planning;
mod recorder;
pub mod recovery;
pub mod resume;
pub mod runner;
mod services;
mod store;

/// The model calls in flight, as the runner lists them for a frontend.
pub use bus::{Bus, Sequenced, Subscription};
pub use config::SessionConfig;
pub use ending::{Ending, Ends, SessionEnded};
pub use event::{read_stream, Event, SessionEvent, SessionStatus, STREAM_VERSION};
pub use experts::PluginExperts;
pub use kept::KeptOptions;
pub use outcome::ExecOutcome;
pub use runner::{
    ExecOptions, PlanOutcome, Runner, RunnerOptions, SessionError, SessionOutcome, Start, Stopper,
};
pub use store::{default_path, AnswerRow, SessionRow, Store, StoreError};

/// How session `id`'s first `run` ran, if the store kept it (a store older
/// than this console's, or a session that never ran `run`, has none).
pub fn kept_options(config: &SessionConfig, id: &str) -> Result<Option<KeptOptions>, String> {
    let path = config.store.clone().unwrap_or_else(default_path);
    let store = Store::open(&path).map_err(|e| e.to_string())?;
    let Some(json) = store.run_options(id).map_err(|e| e.to_string())? else {
        return Ok(None);
    };
    serde_json::from_str(&json)
        .map(Some)
        .map_err(|e| format!("{}: session {id}'s kept run options: {e}", path.display()))
}
