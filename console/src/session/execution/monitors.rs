//! The monitors of a session's runs: their servers and recordings start once,
//! and each run is attached to them.

use super::ExecOptions;
use crate::bt::Document;
use crate::exec::Executor;
use crate::session::event::SessionEvent;
use crate::session::runner::{Runner, SessionError};

impl Runner {
    /// Starts the monitors' servers and recordings now (before planning, so a
    /// recording holds the dialogue too; a resumed session's where it plans
    /// again or its run goes on, not before); a port in use is an error here.
    /// Every event of the stream goes to Foxglove from here on. Once only.
    pub fn start_monitors(
        &mut self,
        monitors: &crate::monitor::settings::Monitors,
    ) -> Result<(), SessionError> {
        if !monitors.any() || self.watchers.is_some() {
            return Ok(());
        }
        let w = crate::monitor::Watchers::start(monitors.clone())
            .map_err(|e| SessionError::Setup(e.to_string()))?;
        if let Some(hub) = w.foxglove().cloned() {
            let sub = self.svc.bus.subscribe_complete("foxglove");
            let forward = std::thread::Builder::new()
                .name("foxglove-stream".into())
                .spawn(move || {
                    for e in sub.rx {
                        if let Ok(v) = serde_json::to_value(&e.event) {
                            hub.event(&v);
                        }
                    }
                    if let Err(e) = hub.close_recording() {
                        tracing::error!("{e}");
                    }
                })
                .map_err(|e| SessionError::Setup(format!("Foxglove stream: {e}")))?;
            self.forwarder = Some(forward);
        }
        self.watchers = Some(w);
        Ok(())
    }

    /// Attaches the monitors `opts` asks for to run `k` (the servers start
    /// with the first run and serve every later one).
    pub(super) fn watch(
        &mut self,
        executor: &mut Executor,
        doc: &Document,
        opts: &ExecOptions,
        k: u32,
    ) -> Result<(), SessionError> {
        if !opts.monitors.any() {
            return Ok(());
        }
        if self.watchers.is_none() {
            self.start_monitors(&opts.monitors)?;
        }
        let registered = crate::bt::known_leaves::KnownLeaves::from_ids(
            self.svc
                .config
                .bindings
                .actions
                .keys()
                .map(|a| (a.clone(), Some(crate::bt::schema::LeafKind::Action)))
                .chain(
                    self.svc
                        .config
                        .bindings
                        .conditions
                        .keys()
                        .map(|c| (c.clone(), Some(crate::bt::schema::LeafKind::Condition))),
                ),
        );
        if let Some(w) = &self.watchers {
            w.attach(executor, doc, Some(&registered), k)
                .map_err(|e| SessionError::Setup(e.to_string()))?;
        }
        let m = &opts.monitors;
        let files = [
            ("mcap", m.mcap.clone()),
            (
                "btlog",
                m.btlog
                    .as_deref()
                    .map(|p| crate::monitor::settings::per_run(p, k)),
            ),
            ("btdb", m.btdb.clone()),
        ];
        for (kind, path) in files {
            if let Some(path) = path {
                self.svc.bus.emit(SessionEvent::Recording {
                    run: k,
                    seed: opts.seed.wrapping_add(u64::from(k)),
                    kind: kind.into(),
                    path: path.display().to_string(),
                });
            }
        }
        Ok(())
    }
}
