//! The session runner: what every frontend calls. Given a session config it
//! assembles the session's services (models, plugins, experts, store: see
//! `services.rs`), runs the planning dialogue (`planning.rs`), asks the
//! operator to accept the tree with the horizon estimate as the gate, binds and
//! executes it (`execution.rs`), and records everything. It reports only
//! through the event bus; a frontend subscribes to the bus and talks back
//! through the operator port, the cancel token and the stop handle.

use super::bus::Bus;
use super::config::SessionConfig;
use super::ending::{Ending, Files, Ledger, SessionEnded};
pub use super::error::SessionError;
use super::event::{Event, PluginRow, SessionEvent, SessionStatus};
use super::operators::SessionOperator;
pub use super::options::ExecOptions;
pub use super::outcome::{ExecOutcome, PlanOutcome, RunResult, SessionOutcome};
use super::recorder::Recorder;
use super::services::{Opened, Services};
use super::store::Store;
use crate::cancel::CancelToken;
use crate::exec::StopHandle;
use crate::llm::{build_provider, LlmService, Provider, Replay, Router};
use crate::plugins::{load_dirs_pinned, Registry};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How a session begins.
#[derive(Debug, Clone)]
pub enum Start {
    /// A new session for this instruction.
    New { instruction: String },
    /// Continue a stopped or killed session; nothing answered is asked again.
    Resume { id: String },
    /// Re-run a recorded session as a new one, every model reply and answer from
    /// the recording.
    Replay { id: String },
    /// Record an execution under an existing session (`exec --session`).
    Attach { id: String },
    /// No session and no store (`exec` alone).
    Detached,
}

#[derive(Debug, Clone)]
pub struct RunnerOptions {
    /// The command writing the stream (`run`, `plan`, `exec`).
    pub command: &'static str,
    /// Tree versions go to `out_dir/SESSION/vN.xml` and `final.xml`.
    pub out_dir: PathBuf,
    /// Plugin directories after the config's.
    pub extra_plugin_dirs: Vec<PathBuf>,
    /// The config file's text, stored with a new session.
    pub config_text: String,
    /// The config file, recorded so the console can resume the session later.
    pub config_path: Option<PathBuf>,
}

impl RunnerOptions {
    /// A session read from `config_path`: its text is stored with a new
    /// session, its path kept to resume it later; no extra plugin directories.
    pub fn for_file(
        command: &'static str,
        config_path: &Path,
        out_dir: PathBuf,
    ) -> Result<RunnerOptions, crate::input::InputError> {
        Ok(RunnerOptions {
            command,
            out_dir,
            extra_plugin_dirs: Vec::new(),
            config_text: crate::input::read_text(config_path)?,
            config_path: Some(config_path.to_path_buf()),
        })
    }
}

/// Stops one session; cheap to clone, callable from any thread.
#[derive(Clone)]
pub struct Stopper {
    cancel: CancelToken,
    stop: StopHandle,
}

impl Stopper {
    pub fn stop(&self) {
        self.cancel.cancel();
        self.stop.stop();
    }

    /// Waits until no run drives the robot, at most `limit`; true when none does.
    pub fn wait_safe(&self, limit: std::time::Duration) -> bool {
        self.stop.wait_safe(limit)
    }
}

pub struct Runner {
    pub(super) svc: Services,
    pub(super) stop: StopHandle,
    pub(super) options: RunnerOptions,
    replaying: Option<String>,
    pub(super) executing: Arc<AtomicBool>,
    in_flight: crate::calls::InFlight,
    /// The monitors' servers, started with the first run that asks for them.
    pub(super) watchers: Option<crate::monitor::Watchers>,
    /// Moves the stream to Foxglove; joined at `finish` so a recording is whole.
    pub(super) forwarder: Option<std::thread::JoinHandle<()>>,
    /// What `SESSION_ENDED` is read from: the events the ledger tallies.
    ledger: Option<super::bus::Subscription>,
    /// A resumed run's earlier events (those the ledger reads), from the
    /// store: `SESSION_ENDED` counts what the whole session did.
    earlier: Vec<Event>,
}

impl Runner {
    /// A runner with its bus; nothing is loaded or emitted until `begin`, so the
    /// frontend can subscribe first.
    pub fn new(config: SessionConfig, options: RunnerOptions) -> Runner {
        let bus = Bus::new();
        // Bound 0: every event the ledger does not read is passed over at once.
        let ledger = bus.subscribe_lossy("ending", 0, super::ending::unread);
        Runner {
            svc: Services {
                config,
                bus,
                cancel: CancelToken::new(),
                registry: Registry::default(),
                session: None,
                out_dir: options.out_dir.clone(),
            },
            stop: StopHandle::new(),
            options,
            replaying: None,
            executing: Arc::new(AtomicBool::new(false)),
            in_flight: crate::calls::InFlight::default(),
            watchers: None,
            forwarder: None,
            ledger: Some(ledger),
            earlier: Vec::new(),
        }
    }

    pub fn bus(&self) -> &Arc<Bus> {
        &self.svc.bus
    }

    /// The model calls under way, with their tokens so far (for progress lines).
    pub fn calls_in_flight(&self) -> crate::calls::InFlight {
        self.in_flight.clone()
    }

    /// Stops a dialogue during a long LLM call or backoff; the session resumes.
    pub fn cancel_token(&self) -> CancelToken {
        self.svc.cancel.clone()
    }

    /// Halts the tree and safe-stops the robot within one control period.
    pub fn stop_handle(&self) -> StopHandle {
        self.stop.clone()
    }

    /// What stops this session from anywhere (a stop key, a signal, a
    /// frontend that lost its output, a panic): the dialogue cancelled and
    /// the robot safe-stopped.
    pub fn stopper(&self) -> Stopper {
        Stopper {
            cancel: self.svc.cancel.clone(),
            stop: self.stop.clone(),
        }
    }

    pub fn session_id(&self) -> Option<&str> {
        self.svc.session.as_ref().map(|s| s.id.as_str())
    }

    pub fn store(&self) -> Option<&Arc<Store>> {
        self.svc.session.as_ref().map(|s| &s.store)
    }

    pub fn registry(&self) -> &Registry {
        &self.svc.registry
    }

    fn store_path(&self) -> PathBuf {
        self.svc
            .config
            .store
            .clone()
            .unwrap_or_else(super::default_path)
    }

    fn open_store(&self) -> Result<Arc<Store>, SessionError> {
        Ok(Arc::new(Store::open(&self.store_path())?))
    }

    /// Opens (or creates) the session, writes the stream header, loads the
    /// plugins and connects models, plugins and store to the bus.
    pub fn begin(&mut self, start: Start) -> Result<(), SessionError> {
        // A session that could never plan is refused before it is in the store
        // (it used to stay "planning" there for ever).
        if matches!(start, Start::New { .. } | Start::Replay { .. })
            && self.svc.config.planner.is_none()
        {
            return Err(SessionError::no_planner(self.svc.config.file()));
        }
        let (opened, memo) = match &start {
            Start::Detached => (None, Vec::new()),
            Start::New { instruction } => {
                let store = self.open_store()?;
                let id = store.create_session(
                    instruction,
                    &crate::secrets::redact_config(&self.options.config_text),
                )?;
                (Some((store, id, instruction.clone())), Vec::new())
            }
            Start::Resume { id } | Start::Attach { id } => {
                let store = self.open_store()?;
                let s = store.session(id)?;
                let memo = match start {
                    Start::Resume { .. } => store.exchanges(id)?,
                    _ => Vec::new(),
                };
                (Some((store, id.clone(), s.instruction)), memo)
            }
            Start::Replay { id } => {
                let store = self.open_store()?;
                let s = store.session(id)?;
                let new = store.create_session(
                    &s.instruction,
                    &crate::secrets::redact_config(&self.options.config_text),
                )?;
                self.replaying = Some(id.clone());
                (Some((store, new, s.instruction)), Vec::new())
            }
        };
        if let Some((store, id, instruction)) = opened {
            // One process per session: a second console is refused here,
            // before it loads a plugin or writes a line.
            let lock = super::lock::lock_session(&self.store_path(), &id)
                .map_err(|e| SessionError::Setup(e.to_string()))?;
            if let (Some(p), false) = (
                &self.options.config_path,
                matches!(start, Start::Attach { .. }),
            ) {
                store.set_config_path(&id, p)?;
            }
            let recorder =
                Recorder::start(&self.svc.bus, store.clone(), &id).map_err(SessionError::Record)?;
            self.svc.session = Some(Opened {
                id,
                instruction,
                store,
                recorder,
                _lock: lock,
            });
        }
        self.svc
            .bus
            .emit(Event::header(self.options.command, self.session_id()));
        if let Start::Resume { id } = &start {
            let step = self.resume_step(id)?;
            self.svc.bus.emit(SessionEvent::Resumed {
                session: id.clone(),
                step: step.to_string(),
                instruction: self.svc.opened()?.instruction.clone(),
            });
        }
        let mut dirs = self.svc.config.plugin_dirs.clone();
        dirs.extend(self.options.extra_plugin_dirs.iter().cloned());
        self.svc.registry = load_dirs_pinned(&dirs, self.svc.config.plugin_sha256.as_ref());
        for f in &self.svc.registry.failures {
            self.svc.bus.emit(Event::warning(
                None,
                format!("plugin {}: {}", f.path.display(), f.reason),
            ));
        }
        // What the session uses, not every library the folders hold.
        let used = self.svc.config.plugins_used();
        let loaded = self.svc.registry.plugins.iter();
        let loaded = loaded.filter(|p| used.contains(p.manifest.name.as_str()));
        let loaded = loaded.map(|p| PluginRow {
            file: p.path.display().to_string(),
            name: Some(p.manifest.name.clone()),
            version: Some(p.manifest.version.clone()),
            kinds: p.manifest.kinds.iter().map(|k| k.to_string()).collect(),
            refused: None,
        });
        let refused = self.svc.registry.failures.iter().map(|f| PluginRow {
            file: f.path.display().to_string(),
            name: None,
            version: None,
            kinds: Vec::new(),
            refused: Some(f.reason.clone()),
        });
        self.svc.bus.emit(SessionEvent::Plugins {
            plugins: loaded.chain(refused).collect(),
        });
        self.connect_plugin_events();
        if !self.svc.config.models.is_empty() {
            let router = self.router(memo)?;
            self.svc.registry.set_llm(router);
        }
        Ok(())
    }

    fn resume_step(&self, id: &str) -> Result<&'static str, SessionError> {
        let store = &self.svc.opened()?.store;
        Ok(if store.execution_interrupted(id)? {
            "execution"
        } else {
            match SessionStatus::parse(&store.session(id)?.status) {
                Some(SessionStatus::Planned | SessionStatus::Accepted) => "tree",
                Some(SessionStatus::Executed) => "done",
                _ => "dialogue",
            }
        })
    }

    /// Plugin events go straight to the bus, stamped when emitted: with the run's
    /// clock while executing (the executor sets it), else seconds since the start.
    fn connect_plugin_events(&self) {
        let bus = self.svc.bus.clone();
        let executing = self.executing.clone();
        let events = self.svc.registry.events().clone();
        let clock = events.clone();
        events.set_sink(Some(Arc::new(move |mut pe| {
            if !executing.load(Ordering::Relaxed) {
                pe.t = bus.elapsed_s();
            } else {
                pe.t = clock.time();
            }
            bus.emit(Event::Plugin(pe));
        })));
    }

    /// The session's models by name: recorded before use, memoized on resume,
    /// replayed from a recording, reported as LLM_CALL events, cancellable.
    fn router(&self, memo: Vec<crate::llm::Exchange>) -> Result<Arc<dyn LlmService>, SessionError> {
        let recording = match (&self.replaying, &self.svc.session) {
            (Some(id), Some(s)) => Some(s.store.exchanges(id)?),
            _ => None,
        };
        let mut providers: BTreeMap<String, Arc<dyn Provider>> = BTreeMap::new();
        for (name, m) in &self.svc.config.models {
            let p: Arc<dyn Provider> = match &recording {
                Some(ex) => Arc::new(Replay::new(name, ex)),
                None => build_provider(name, m).map_err(|e| SessionError::Setup(e.to_string()))?,
            };
            providers.insert(name.clone(), p);
        }
        let bus = self.svc.bus.clone();
        let mut router = Router::new(providers)
            .with_memo(memo)
            .with_cancel(self.svc.cancel.clone())
            .with_in_flight(self.in_flight.clone())
            .with_observer(move |r| {
                if r.stage == crate::llm::CallStage::Started {
                    bus.emit(Event::LlmStarted(super::event::LlmCallStarted {
                        call: r.call,
                        model: r.model.to_string(),
                        purpose: r.request.purpose.clone().unwrap_or_default(),
                    }));
                    return;
                }
                bus.emit(Event::Llm(super::event::LlmCall {
                    call: r.call,
                    model: r.model.to_string(),
                    purpose: r.request.purpose.clone().unwrap_or_default(),
                    prompt_tokens: r.reply.and_then(|x| x.prompt_tokens),
                    completion_tokens: r.reply.and_then(|x| x.completion_tokens),
                    latency_ms: r.reply.map_or(0.0, |x| x.latency_ms),
                    first_token_ms: r.reply.and_then(|x| x.first_token_ms),
                    retries: r.reply.map_or(0, |x| x.attempts.saturating_sub(1)),
                    memoized: r.memoized,
                    error: r.error.map(|e| e.to_string()),
                }));
            });
        if let Some(s) = &self.svc.session {
            router = router.with_recorder(s.store.clone().exchange_recorder(s.id.clone()));
        }
        Ok(Arc::new(router))
    }

    /// A whole session: plan, accept the tree (estimate gate), execute. A resumed
    /// session whose run did not end (stopped, or the process ended) goes on
    /// or runs again only on the operator's word, and is not planned again.
    pub fn run_session(
        &mut self,
        operator: &mut dyn SessionOperator,
        opts: &ExecOptions,
    ) -> Result<SessionOutcome, SessionError> {
        let id = self.svc.opened()?.id.clone();
        let store = self.svc.opened()?.store.clone();
        // Kept once, by the first `run`: every resume runs the same way.
        let kept = super::kept::KeptOptions::of(opts, &self.svc.out_dir);
        let kept = serde_json::to_string(&kept)
            .map_err(|e| SessionError::Setup(format!("the run's options: {e}")))?;
        store.set_run_options(&id, &kept)?;
        let events = store.events(&id)?;
        if let Some(run) = super::resume::interrupted(&events) {
            let read = events.into_iter().filter(|e| !super::ending::unread(e));
            self.earlier = read.collect();
            return self.resume_run(operator, opts, run);
        }
        if SessionStatus::parse(&store.session(&id)?.status) == Some(SessionStatus::Executed) {
            return Ok(SessionOutcome::AlreadyExecuted);
        }
        // A resumed session's monitors start here, where it plans again (a new
        // one's started before its header); an interrupted run's, once the
        // operator's word is that it runs.
        self.start_monitors(&opts.monitors)?;
        let planned = self.plan_reviewed(operator, opts.record.as_deref())?;
        let PlanOutcome::Planned {
            xml,
            path,
            version,
            turn_cap,
            ..
        } = &planned
        else {
            return Ok(SessionOutcome::Planned(planned));
        };
        if *turn_cap {
            return Ok(SessionOutcome::Planned(planned));
        }
        let doc = crate::bt::parse_document(xml, &path.display().to_string()).map_err(|e| {
            SessionError::Setup(format!("the planned tree does not read back: {e}"))
        })?;
        match self.execute(&doc, opts, Some((operator, *version)))? {
            Some(out) => Ok(SessionOutcome::Executed(out)),
            None => Ok(SessionOutcome::Declined),
        }
    }

    /// Ends the stream with `SESSION_ENDED`: how the work ended (its exit
    /// code by the one map, `exit.rs`) with the ledger's rows and the files
    /// written. Said once; the frontend shows what it returns.
    pub fn end(&mut self, how: &Ending<'_>) -> SessionEnded {
        let mut ledger = Ledger::default();
        for e in std::mem::take(&mut self.earlier) {
            ledger.observe(&e);
        }
        if let Some(sub) = self.ledger.take() {
            while let Ok(e) = sub.recv_timeout(std::time::Duration::ZERO) {
                ledger.observe(&e.event);
            }
        }
        // Whatever failed, the store does not keep the session "planning".
        if let (Ending::Failed(why), Some(s)) = (how, &self.svc.session) {
            let row = s.store.session(&s.id);
            if row.is_ok_and(|r| SessionStatus::parse(&r.status) == Some(SessionStatus::Planning)) {
                if let Err(e) = self.svc.status(SessionStatus::Failed, None, None) {
                    tracing::warn!("session {}: cannot mark it failed ({why}): {e}", s.id);
                }
            }
        }
        let ended = ledger.ended(how, self.files());
        self.svc.bus.emit(SessionEvent::SessionEnded(ended.clone()));
        ended
    }

    /// The session's tree folder and the versions in it.
    fn files(&self) -> Files {
        let Some(id) = self.session_id() else {
            return Files::default();
        };
        let dir = self.svc.out_dir.join(id);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            return Files::default();
        };
        let mut trees: Vec<String> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "xml"))
            .map(|p| p.display().to_string())
            .collect();
        // v2 before v10; final.xml last.
        trees.sort_by_key(|t| {
            let name = t.rsplit('/').next().unwrap_or(t);
            let n: Option<u64> = name
                .strip_prefix('v')
                .and_then(|r| r.strip_suffix(".xml"))
                .and_then(|v| v.parse().ok());
            (n.is_none(), n, t.clone())
        });
        Files {
            out_dir: Some(dir.display().to_string()),
            trees,
            recordings: Vec::new(),
        }
    }

    /// Closes the bus and waits until the store has every event.
    pub fn finish(mut self) -> Result<(), SessionError> {
        self.svc.registry.events().set_sink(None);
        self.svc.bus.close();
        if let Some(f) = self.forwarder.take() {
            // The bus is closed: it writes what is queued and closes the MCAP file.
            let _ = f.join();
        }
        match self.svc.session.take() {
            Some(s) => s.recorder.finish().map_err(SessionError::Record),
            None => Ok(()),
        }
    }
}
