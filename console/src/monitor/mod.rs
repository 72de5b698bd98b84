//! Watching a run with the tools labs already use: a Groot2 server (Groot2,
//! btview), BT.CPP's log files (`.btlog`, SQLite) and Foxglove (live and MCAP).
//!
//! Each is an [`exec::Observer`](crate::exec::Observer): it sees the run's items
//! and the tree after each tick, on the control loop's thread, and never blocks
//! it. May import: `bt`, `exec`, `plugins`. Never: `session`, `dialogue`,
//! `ui`, `llm`.

pub mod btlog;
pub mod btlog_read;
pub mod foxglove;
pub mod groot2;
pub mod groot2_client;
pub mod remote;
pub mod settings;

use crate::bt::known_leaves::KnownLeaves;
use crate::bt::model::Document;
use crate::exec::Executor;
use settings::{per_run, Monitors};

#[derive(Debug, thiserror::Error)]
pub enum MonitorError {
    #[error(transparent)]
    Groot2(#[from] groot2::Groot2Error),
    #[error(transparent)]
    Log(#[from] btlog::LogError),
    #[error(transparent)]
    Foxglove(#[from] foxglove::FoxgloveError),
}

/// A session's monitors: the servers live as long as the session (clients keep
/// their connection across runs and new trees); the log files are per run.
pub struct Watchers {
    settings: Monitors,
    groot2: Option<groot2::Groot2>,
    foxglove: Option<std::sync::Arc<foxglove::Hub>>,
    /// The `.btdb` was made (or first added to) by this session: its later
    /// runs append.
    btdb_ours: std::sync::atomic::AtomicBool,
}

impl Watchers {
    /// Binds the servers `settings` asks for; a port in use is an error here,
    /// before anything moves, and so is a log file that may not be written
    /// (a symbolic link, or a file already there without leave to use it).
    pub fn start(settings: Monitors) -> Result<Watchers, MonitorError> {
        if let Some(p) = &settings.btlog {
            btlog::refused(&per_run(p, 0), settings.btlog_overwrite).map_or(Ok(()), Err)?;
        }
        if let Some(p) = &settings.btdb {
            btlog::refused(p, settings.btdb_append).map_or(Ok(()), Err)?;
        }
        let options = groot2::Options {
            hooks: settings.groot2_hooks,
        };
        let groot2 = settings
            .groot2
            .map(|a| groot2::Groot2::start(a, options))
            .transpose()?;
        let foxglove = if settings.foxglove.is_some() || settings.mcap.is_some() {
            let hub = foxglove::Hub::start(settings.foxglove, settings.mcap.as_deref())?;
            Some(std::sync::Arc::new(hub))
        } else {
            None
        };
        Ok(Watchers {
            settings,
            groot2,
            foxglove,
            btdb_ours: Default::default(),
        })
    }

    /// Foxglove's channels (live and recorded), when asked for: they take every
    /// event of the session's stream.
    pub fn foxglove(&self) -> Option<&std::sync::Arc<foxglove::Hub>> {
        self.foxglove.as_ref()
    }

    /// Lets every monitor watch run `k` of `executor`, whose tree came from
    /// `doc`; `registered` are the leaf types the session binds.
    pub fn attach(
        &self,
        executor: &mut Executor,
        doc: &Document,
        registered: Option<&KnownLeaves>,
        k: u32,
    ) -> Result<(), MonitorError> {
        if let Some(hub) = &self.foxglove {
            executor.tap_robot(hub.tap());
        }
        let s = &self.settings;
        if self.groot2.is_none() && s.btlog.is_none() && s.btdb.is_none() {
            return Ok(());
        }
        // The tree's XML and layout, once for the server and both log files.
        let snapshot = groot2::layout::Snapshot::of(doc, executor.tree(), registered);
        // A repair's tree is served and logged the same way (`swapped`).
        let registered = registered.cloned();
        if let Some(g) = &self.groot2 {
            g.publish(&snapshot)?;
            executor.observe(g.watch(registered.clone()));
            // Only the operator's word lets a monitor change what the tree does.
            if s.groot2_hooks {
                executor.set_hooks("Groot2", g.hooks(), s.groot2_hold);
            }
        }
        if let Some(p) = &self.settings.btlog {
            let log = btlog::FileLogger2::with_repairs(
                &per_run(p, k),
                &snapshot,
                registered.clone(),
                s.btlog_overwrite,
            )?;
            executor.observe(Box::new(log));
        }
        if let Some(p) = &self.settings.btdb {
            // One file for the session: each run appends its own session_id.
            use std::sync::atomic::Ordering;
            let append = s.btdb_append || self.btdb_ours.load(Ordering::Acquire);
            let log = btlog::SqliteLogger::with_repairs(
                p,
                executor.tree(),
                &snapshot,
                registered,
                append,
            )?;
            self.btdb_ours.store(true, Ordering::Release);
            executor.observe(Box::new(log));
        }
        Ok(())
    }
}
