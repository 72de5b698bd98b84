//! What stops a session: the store, the dialogue, the setup, execution, the
//! recorder or the operator, each said with how to go on.

use super::store::StoreError;
use crate::dialogue::run::DialogueError;
use crate::exec::ExecError;

impl SessionError {
    /// A config without `[planner]` cannot plan.
    pub fn no_planner(file: &str) -> SessionError {
        SessionError::Setup(format!(
            "{file}: no [planner] section (planner.model names one of [models])"
        ))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Store(#[from] StoreError),
    /// The dialogue stopped on a fault; what was recorded is kept.
    #[error("session {session}: {error}{}", kept(session, error))]
    Dialogue {
        session: String,
        error: DialogueError,
    },
    #[error("{0}")]
    Setup(String),
    #[error(transparent)]
    Exec(#[from] ExecError),
    /// The store could not record an event (its message names the store).
    #[error("{0}")]
    Record(String),
    #[error("operator: {0}")]
    Operator(String),
}

/// How to go on after a dialogue's fault (a store fault says it already).
fn kept(session: &str, e: &DialogueError) -> String {
    match e {
        DialogueError::Journal(_) => String::new(),
        _ => kept_hint(session),
    }
}

/// What a fault mid-session leaves: everything acknowledged is in the store.
pub(super) fn kept_hint(session: &str) -> String {
    format!(" (the answers recorded before are kept: resume with --resume {session})")
}
