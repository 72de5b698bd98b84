//! One process per session: a session is held through an exclusive claim on
//! a file beside the store (`sessions.sqlite.locks/ID.lock`, plugin-api's
//! `claim`, as drivers hold their devices), which names the holder. The kernel
//! releases it however the process ends, `kill -9` included, so a lock left by
//! a crash is never in the way; a second console resuming the same session is
//! refused before it loads a plugin.

use moa_plugin_api::claim::{claim, Claim, ClaimError};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error("session {session} is open in process {holder}; stop that console first (or wait for it to finish)")]
    Held { session: String, holder: String },
    #[error("session lock {0}")]
    Io(String),
}

/// A session this process holds; dropping it releases the session.
#[derive(Debug)]
pub struct SessionLock {
    _claim: Claim,
}

/// Where a store's session locks live.
pub fn lock_dir(store: &Path) -> PathBuf {
    let mut name = store.file_name().unwrap_or_default().to_os_string();
    name.push(".locks");
    store.with_file_name(name)
}

/// Takes session `id` of the store at `store` for this process, or says who has it.
pub fn lock_session(store: &Path, id: &str) -> Result<SessionLock, LockError> {
    let dir = lock_dir(store);
    std::fs::create_dir_all(&dir).map_err(|e| LockError::Io(format!("{}: {e}", dir.display())))?;
    match claim(&dir.join(format!("{id}.lock"))) {
        Ok(c) => Ok(SessionLock { _claim: c }),
        Err(ClaimError::Held { holder }) => Err(LockError::Held {
            session: id.to_string(),
            holder,
        }),
        Err(ClaimError::Io(m)) => Err(LockError::Io(m)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_told_who_has_the_session_and_a_released_one_is_free() {
        let dir = tempfile::tempdir().unwrap();
        let store = dir.path().join("sessions.sqlite");
        let held = lock_session(&store, "s1").unwrap();
        let e = lock_session(&store, "s1").unwrap_err().to_string();
        assert_eq!(
            e,
            format!(
                "session s1 is open in process {}; stop that console first (or wait for it to finish)",
                moa_plugin_api::claim::this_process()
            )
        );
        // Another session of the same store is free.
        let other = lock_session(&store, "s2").unwrap();
        drop(held);
        let again = lock_session(&store, "s1").unwrap();
        drop((other, again));
        assert!(lock_dir(&store).ends_with("sessions.sqlite.locks"));
    }
}
