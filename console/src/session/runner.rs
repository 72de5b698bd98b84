//! The session runner: what every frontend calls. Given a session config it
//! assembles the models, plugins, experts and store, runs the planning dialogue,
//! asks the operator to accept the tree (with the horizon estimate as the gate),
//! binds and executes it, and records everything. It reports only through the
//! event bus; a frontend subscribes to the bus and talks back through the
//! operator port, the cancel token and the stop handle.

use super::bus::Bus;
use super::config::SessionConfig;
use super::event::{Event, PluginRow, SessionEvent, SessionStatus, WeakNode};
use super::operators::{ResumeChoice, SessionOperator, TreeReview};
pub use super::outcome::{ExecOutcome, PlanOutcome, RunResult, SessionOutcome};
use super::recorder::Recorder;
use super::store::{Store, StoreError};
use crate::bt::estimate::{self, Rates};
use crate::bt::Document;
use crate::cancel::CancelToken;
use crate::dialogue::journal::Journal;
use crate::dialogue::planner::{Planner, Vocabulary};
use crate::dialogue::prompts::Prompts;
use crate::dialogue::run::{Dialogue, DialogueError, Limits, Operator, Outcome};
use crate::dialogue::{AnswerStatus, Answered, DialogueEvent, Question};
use crate::exec::{record, ExecError, ExecEvent, Executor, StopHandle};
use crate::llm::{build_provider, LlmService, Provider, Replay, Router};
use crate::plugins::{load_dirs_pinned, PluginExperts, Registry};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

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
fn kept_hint(session: &str) -> String {
    format!(" (the answers recorded before are kept: resume with --resume {session})")
}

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

/// How a tree is executed: runs, seeds, clock and where outcomes go.
#[derive(Debug, Clone)]
pub struct ExecOptions {
    pub runs: u32,
    pub seed: u64,
    pub time_scale: f64,
    /// Outcomes appended here (what `stats` reads); None records nothing there.
    pub record: Option<PathBuf>,
    /// The pace a simulated run is watched at (the TUI's speed keys change it).
    pub watch: crate::exec::WatchSpeed,
    /// Groot2 / Foxglove servers and BT.CPP log files for the runs.
    pub monitors: crate::monitor::settings::Monitors,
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

struct Opened {
    id: String,
    instruction: String,
    store: Arc<Store>,
    recorder: Recorder,
    /// This process's hold on the session, released when the runner goes.
    _lock: super::lock::SessionLock,
}

pub struct Runner {
    pub config: SessionConfig,
    bus: Arc<Bus>,
    cancel: CancelToken,
    stop: StopHandle,
    options: RunnerOptions,
    registry: Registry,
    session: Option<Opened>,
    replaying: Option<String>,
    executing: Arc<AtomicBool>,
    in_flight: crate::llm::InFlight,
    /// The monitors' servers, started with the first run that asks for them.
    watchers: Option<crate::monitor::Watchers>,
    /// Moves the stream to Foxglove; joined at `finish` so a recording is whole.
    forwarder: Option<std::thread::JoinHandle<()>>,
}

impl Runner {
    /// A runner with its bus; nothing is loaded or emitted until `begin`, so the
    /// frontend can subscribe first.
    pub fn new(config: SessionConfig, options: RunnerOptions) -> Runner {
        Runner {
            config,
            bus: Bus::new(),
            cancel: CancelToken::new(),
            stop: StopHandle::new(),
            options,
            registry: Registry::default(),
            session: None,
            replaying: None,
            executing: Arc::new(AtomicBool::new(false)),
            in_flight: crate::llm::InFlight::default(),
            watchers: None,
            forwarder: None,
        }
    }

    pub fn bus(&self) -> &Arc<Bus> {
        &self.bus
    }

    /// The model calls under way, with their tokens so far (for progress lines).
    pub fn calls_in_flight(&self) -> crate::llm::InFlight {
        self.in_flight.clone()
    }

    /// Stops a dialogue during a long LLM call or backoff; the session resumes.
    pub fn cancel_token(&self) -> CancelToken {
        self.cancel.clone()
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
            cancel: self.cancel.clone(),
            stop: self.stop.clone(),
        }
    }

    pub fn session_id(&self) -> Option<&str> {
        self.session.as_ref().map(|s| s.id.as_str())
    }

    pub fn store(&self) -> Option<&Arc<Store>> {
        self.session.as_ref().map(|s| &s.store)
    }

    pub fn registry(&self) -> &Registry {
        &self.registry
    }

    fn store_path(&self) -> PathBuf {
        self.config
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
        let (opened, memo) = match &start {
            Start::Detached => (None, Vec::new()),
            Start::New { instruction } => {
                let store = self.open_store()?;
                let id = store.create_session(
                    instruction,
                    &super::config::redacted(&self.options.config_text),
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
                    &super::config::redacted(&self.options.config_text),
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
                Recorder::start(&self.bus, store.clone(), &id).map_err(SessionError::Record)?;
            self.session = Some(Opened {
                id,
                instruction,
                store,
                recorder,
                _lock: lock,
            });
        }
        self.bus
            .emit(Event::header(self.options.command, self.session_id()));
        if let Start::Resume { id } = &start {
            let step = self.resume_step(id)?;
            self.bus.emit(SessionEvent::Resumed {
                session: id.clone(),
                step: step.to_string(),
                instruction: self.opened()?.instruction.clone(),
            });
        }
        let mut dirs = self.config.plugin_dirs.clone();
        dirs.extend(self.options.extra_plugin_dirs.iter().cloned());
        self.registry = load_dirs_pinned(&dirs, self.config.plugin_sha256.as_ref());
        for f in &self.registry.failures {
            self.bus.emit(Event::warning(
                None,
                format!("plugin {}: {}", f.path.display(), f.reason),
            ));
        }
        let loaded = self.registry.plugins.iter().map(|p| PluginRow {
            file: p.path.display().to_string(),
            name: Some(p.manifest.name.clone()),
            version: Some(p.manifest.version.clone()),
            kinds: p.manifest.kinds.iter().map(|k| k.to_string()).collect(),
            refused: None,
        });
        let refused = self.registry.failures.iter().map(|f| PluginRow {
            file: f.path.display().to_string(),
            name: None,
            version: None,
            kinds: Vec::new(),
            refused: Some(f.reason.clone()),
        });
        self.bus.emit(SessionEvent::Plugins {
            plugins: loaded.chain(refused).collect(),
        });
        self.connect_plugin_events();
        if !self.config.models.is_empty() {
            let router = self.router(memo)?;
            self.registry.set_llm(router);
        }
        Ok(())
    }

    fn resume_step(&self, id: &str) -> Result<&'static str, SessionError> {
        let store = &self.opened()?.store;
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
        let bus = self.bus.clone();
        let executing = self.executing.clone();
        let events = self.registry.events().clone();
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
        let recording = match (&self.replaying, &self.session) {
            (Some(id), Some(s)) => Some(s.store.exchanges(id)?),
            _ => None,
        };
        let mut providers: BTreeMap<String, Arc<dyn Provider>> = BTreeMap::new();
        for (name, m) in &self.config.models {
            let p: Arc<dyn Provider> = match &recording {
                Some(ex) => Arc::new(Replay::new(name, ex)),
                None => build_provider(name, m).map_err(|e| SessionError::Setup(e.to_string()))?,
            };
            providers.insert(name.clone(), p);
        }
        let bus = self.bus.clone();
        let mut router = Router::new(providers)
            .with_memo(memo)
            .with_cancel(self.cancel.clone())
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
        if let Some(s) = &self.session {
            router = router.with_recorder(s.store.clone().exchange_recorder(s.id.clone()));
        }
        Ok(Arc::new(router))
    }

    fn opened(&self) -> Result<&Opened, SessionError> {
        self.session
            .as_ref()
            .ok_or_else(|| SessionError::Setup("no session is open".into()))
    }

    /// Emits `event` and waits until the store has it.
    fn durable(&self, event: impl Into<Event>) -> Result<(), SessionError> {
        let seq = self.bus.emit(event);
        if let Some(s) = &self.session {
            s.recorder
                .wait(seq)
                .map_err(|e| SessionError::Record(format!("{e}{}", kept_hint(&s.id))))?;
        }
        Ok(())
    }

    fn status(
        &self,
        status: SessionStatus,
        rho: Option<f64>,
        tree: Option<&Path>,
    ) -> Result<(), SessionError> {
        let Some(s) = &self.session else {
            return Ok(());
        };
        self.durable(SessionEvent::SessionStatus {
            session: s.id.clone(),
            status,
            rho,
            tree: tree.map(|p| p.display().to_string()),
        })
    }

    fn experts(&self) -> Result<PluginExperts, SessionError> {
        let budget = Duration::from_secs_f64(self.config.bindings.exec.constructor_s);
        let mut experts = PluginExperts {
            experts: Vec::new(),
            budget: Duration::from_secs_f64(self.config.bindings.exec.expert_call_s),
        };
        for e in &self.config.experts {
            let setup = moa_plugin_api::Setup {
                instance: e.name.as_str().into(),
                config_json: super::config::table_json(&e.config).into(),
                seed: self.config.seed.unwrap_or(0),
                base_dir: self.config.base_dir().display().to_string().into(),
                run: crate::plugins::new_run_id().into(),
            };
            let mut w = self
                .registry
                .new_expert(&e.plugin, setup, budget)
                .map_err(|err| SessionError::Setup(format!("expert '{}': {err}", e.name)))?;
            // A cancel abandons an expert call in flight.
            w.set_interrupt(self.cancel.flag());
            experts.experts.push((e.name.clone(), w));
        }
        Ok(experts)
    }

    fn vocabulary(&self) -> Result<Vocabulary, SessionError> {
        self.config
            .planner_vocabulary()
            .map_err(SessionError::Setup)
    }

    /// The planning dialogue (Algorithm 1) of the open session.
    pub fn plan(&mut self, operator: &mut dyn Operator) -> Result<PlanOutcome, SessionError> {
        let id = self.session_id().map(str::to_string);
        self.plan_dialogue(operator).map_err(|e| match (e, id) {
            // A store that fails mid-dialogue (a full disk) loses nothing it acknowledged.
            (SessionError::Store(s @ StoreError::Sql { .. }), Some(id)) => {
                SessionError::Record(format!("{s}{}", kept_hint(&id)))
            }
            (e, _) => e,
        })
    }

    fn plan_dialogue(&mut self, operator: &mut dyn Operator) -> Result<PlanOutcome, SessionError> {
        let Some(ps) = self.config.planner.clone() else {
            return Err(SessionError::Setup(format!(
                "{}: no [planner] section (planner.model names one of [models])",
                self.config.file()
            )));
        };
        let opened = self.opened()?;
        let (id, instruction) = (opened.id.clone(), opened.instruction.clone());
        let prepared = (|| -> Result<_, SessionError> {
            let prompts = Prompts::load(ps.prompts_dir.as_deref())
                .map_err(|e| SessionError::Setup(e.to_string()))?;
            Ok((
                prompts,
                self.vocabulary()?,
                self.experts()?,
                self.registry_llm()?,
            ))
        })();
        let (prompts, vocabulary, mut experts, llm) = match prepared {
            Ok(p) => p,
            Err(e) => {
                // Not left "planning" for ever: failed, with the reason in the record.
                self.bus.emit(Event::warning(
                    None,
                    format!("the session failed before its dialogue began: {e}"),
                ));
                self.status(SessionStatus::Failed, None, None)?;
                return Err(e);
            }
        };
        self.status(SessionStatus::Planning, None, None)?;
        let mut journal = SessionJournal { runner: self };
        let mut dialogue = Dialogue {
            planner: Planner {
                llm: llm.as_ref(),
                model: &ps.model,
                prompts: &prompts,
                vocabulary: &vocabulary,
                max_repairs: ps.max_repairs,
                max_questions: ps.max_questions,
                mode: self.config.plan_mode(),
                scope: crate::dialogue::planner::Scope::Task,
            },
            experts: &mut experts,
            operator,
            journal: &mut journal,
            instruction: &instruction,
            limits: Limits {
                max_turns: ps.max_turns,
            },
            cancel: self.cancel.clone(),
            start: Default::default(),
        };
        let outcome = dialogue.run();
        match outcome {
            Ok(Outcome::NeedOperator { turn, questions }) => {
                self.durable(DialogueEvent::NeedOperator {
                    session: id.clone(),
                    turn,
                    questions: questions.iter().map(Into::into).collect(),
                })?;
                self.status(SessionStatus::Waiting, None, None)?;
                Ok(PlanOutcome::NeedOperator { turn, questions })
            }
            Ok(Outcome::Done { tree, rho, turns }) => self.planned(&id, tree, rho, turns, false),
            Ok(Outcome::TurnCap { tree, rho, turns }) => self.planned(&id, tree, rho, turns, true),
            Err(DialogueError::Cancelled) => {
                self.status(SessionStatus::Stopped, None, None)?;
                Ok(PlanOutcome::Stopped)
            }
            Err(e) => {
                // On a full disk this cannot be written either; the dialogue's
                // error is the one to report.
                if let Err(mark) = self.status(SessionStatus::Failed, None, None) {
                    tracing::warn!("session {id}: cannot mark it failed: {mark}");
                }
                Err(SessionError::Dialogue {
                    session: id,
                    error: e,
                })
            }
        }
    }

    /// `final.xml`, unless the operator edited the one written before (a
    /// resumed session): the edit is kept and said so, and the planned tree,
    /// the one that runs, goes beside it.
    fn write_final(&self, id: &str, xml: &str) -> Result<PathBuf, SessionError> {
        let out = &self.options.out_dir;
        let existing = out.join(id).join("final.xml");
        let text = tree_text(xml, "final.xml");
        if let Ok(on_disk) = std::fs::read_to_string(&existing) {
            if on_disk != text {
                let planned = write_text(out, id, "final-planned.xml", &text)?;
                self.bus.emit(Event::warning(
                    None,
                    format!(
                        "{} was edited after it was written: kept as it is; the session goes on with the planned tree ({}); to run the edit, exec it with --session {id}",
                        existing.display(),
                        planned.display()
                    ),
                ));
                return Ok(planned);
            }
        }
        write_text(out, id, "final.xml", &text)
    }

    fn registry_llm(&self) -> Result<Arc<dyn LlmService>, SessionError> {
        self.registry
            .llm()
            .ok_or_else(|| SessionError::Setup(format!("{}: no [models]", self.config.file())))
    }

    fn planned(
        &self,
        id: &str,
        xml: String,
        rho: Option<f64>,
        turns: u32,
        turn_cap: bool,
    ) -> Result<PlanOutcome, SessionError> {
        let store = &self.opened()?.store;
        let version = store
            .trees(id)?
            .iter()
            .rev()
            .find(|t| t.2 == xml)
            .map_or(0, |t| t.0);
        let path = self.write_final(id, &xml)?;
        self.durable(DialogueEvent::Done {
            session: id.to_string(),
            rho,
            turns,
            tree: path.display().to_string(),
            turn_cap,
        })?;
        let status = if turn_cap {
            SessionStatus::TurnCap
        } else {
            SessionStatus::Planned
        };
        self.status(status, rho, Some(&path))?;
        Ok(PlanOutcome::Planned {
            xml,
            path,
            version,
            rho,
            turns,
            turn_cap,
        })
    }

    /// The success rates of the estimate gate: `exec.rates`, else what the
    /// outcome record holds; None when neither exists.
    fn rates(&self, record: Option<&Path>) -> Result<Option<Rates>, SessionError> {
        if let Some(path) = &self.config.bindings.exec.rates {
            let text =
                crate::input::read_text(path).map_err(|e| SessionError::Setup(e.to_string()))?;
            return Rates::from_toml(&text, &path.display().to_string())
                .map(Some)
                .map_err(|e| SessionError::Setup(e.to_string()));
        }
        let Some(path) = record.filter(|p| p.exists()) else {
            return Ok(None);
        };
        let lines = record::read(path).map_err(|e| SessionError::Setup(e.to_string()))?;
        let mut by_id: BTreeMap<String, (u32, u32)> = BTreeMap::new();
        for l in &lines {
            let e = by_id.entry(l.outcome.action_id.clone()).or_default();
            e.0 += u32::from(l.outcome.success);
            e.1 += 1;
        }
        Ok(Some(Rates {
            by_id: by_id
                .into_iter()
                .map(|(k, (ok, n))| (k, f64::from(ok) / f64::from(n)))
                .collect(),
            // Conditions and unseen actions: no evidence against them.
            default: Some(1.0),
        }))
    }

    /// The estimate of the bound tree, emitted; None without rates.
    fn estimate(
        &self,
        executor: &Executor,
        record: Option<&Path>,
    ) -> Result<Option<f64>, SessionError> {
        let Some(rates) = self.rates(record)? else {
            self.bus.emit(Event::warning(
                None,
                "no success rates (exec.rates, or recorded outcomes): the horizon estimate is skipped",
            ));
            return Ok(None);
        };
        let opts = estimate::Options {
            threshold: self.config.bindings.exec.estimate_threshold,
            ..estimate::Options::default()
        };
        let est = estimate::estimate(executor.tree(), &rates, &opts)
            .map_err(|e| SessionError::Setup(format!("horizon estimate: {e}")))?;
        self.bus.emit(SessionEvent::Estimate {
            p: est.estimate,
            threshold: est.threshold,
            min_estimate: self.config.bindings.exec.min_estimate,
            weak: est
                .weak
                .iter()
                .map(|n| WeakNode {
                    uid: n.uid,
                    id: n.id.clone(),
                    name: n.name.clone().unwrap_or_else(|| n.id.clone()),
                    p: n.p,
                    line: n.span.line,
                })
                .collect(),
            nodes: est.nodes.iter().map(|n| (n.uid, n.p)).collect(),
        });
        Ok(Some(est.estimate))
    }

    /// Starts the monitors' servers and recordings now (before planning, so a
    /// recording holds the dialogue too); a port in use is an error here. Every
    /// event of the stream goes to Foxglove from here on.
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
            let sub = self.bus.subscribe_complete("foxglove");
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
    fn watch(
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
            self.config
                .bindings
                .actions
                .keys()
                .map(|a| (a.clone(), Some(crate::bt::schema::LeafKind::Action)))
                .chain(
                    self.config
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
                self.bus.emit(SessionEvent::Recording {
                    run: k,
                    seed: opts.seed.wrapping_add(u64::from(k)),
                    kind: kind.into(),
                    path: path.display().to_string(),
                });
            }
        }
        Ok(())
    }

    /// Executes `doc` `runs` times. With `gate`, the operator first sees the
    /// estimate and accepts the tree (explicitly when it is below
    /// `exec.min_estimate`); nothing moves before that.
    pub fn execute(
        &mut self,
        doc: &Document,
        opts: &ExecOptions,
        gate: Option<(&mut dyn SessionOperator, u32)>,
    ) -> Result<Option<ExecOutcome>, SessionError> {
        let (operator, version) = match gate {
            Some((o, v)) => (Some(o), v),
            None => (None, 0),
        };
        let runs = Runs {
            version,
            ask: operator.is_some(),
            first: 0,
            from: None,
        };
        self.execute_runs(doc, opts, operator, runs)
    }

    /// The operator's word on tree `version` that a process before this one
    /// recorded: accepted (true, and whether below the estimate), if it was.
    fn accepted_before(&self, version: u32) -> Result<Option<bool>, SessionError> {
        let Some(s) = &self.session else {
            return Ok(None);
        };
        if version == 0 {
            return Ok(None);
        }
        Ok(s.store
            .events(&s.id)?
            .into_iter()
            .rev()
            .find_map(|e| match e {
                Event::Session(SessionEvent::TreeDecision {
                    version: v,
                    accepted: true,
                    below_estimate,
                }) if v == version => Some(below_estimate),
                _ => None,
            }))
    }

    /// Runs `first..opts.runs` of `doc`; the first of them goes on from a
    /// stopped run's checkpoint when `runs.from` says so.
    fn execute_runs(
        &mut self,
        doc: &Document,
        opts: &ExecOptions,
        mut operator: Option<&mut dyn SessionOperator>,
        runs: Runs,
    ) -> Result<Option<ExecOutcome>, SessionError> {
        if opts.runs == 0 {
            return Err(SessionError::Setup("runs must be at least 1".into()));
        }
        let mut out = ExecOutcome::default();
        let Runs {
            version,
            ask,
            first,
            mut from,
        } = runs;
        let mut rounds = 0u32;
        for k in first..opts.runs.max(first + 1) {
            let seed = opts.seed.wrapping_add(u64::from(k));
            let mut executor = Executor::prepare(
                doc,
                &self.config.bindings,
                &self.registry,
                seed,
                opts.time_scale,
            )?;
            executor.set_version(version);
            if let Some(s) = &self.session {
                // An action's end is in the store before the tree goes on.
                let (bus, waiter) = (self.bus.clone(), s.recorder.waiter());
                executor.on_step_done(Arc::new(move |t, event| {
                    let seq = bus.emit(Event::Exec(crate::exec::Stamped { t, event }));
                    if let Err(e) = waiter.wait(seq) {
                        tracing::error!("an action's end was not recorded: {e}");
                    }
                }));
            }
            if let Some(c) = from.take() {
                executor
                    .continue_from(&c.checkpoint, &c.done, c.checkpoint_at, c.stopped_at)
                    .map_err(|e| {
                        SessionError::Setup(format!(
                            "the run cannot go on from its checkpoint: {e}; restart runs it from the first step"
                        ))
                    })?;
            }
            executor.watch_at(opts.watch.clone());
            self.watch(&mut executor, doc, opts, k)?;
            if k == first && ask {
                if let Some(operator) = operator.as_deref_mut() {
                    let p = self.estimate(&executor, opts.record.as_deref())?;
                    let below = p.is_some_and(|p| p < self.config.bindings.exec.min_estimate);
                    if let Some(was_below) = self.accepted_before(version)? {
                        // The operator's word stands: a resumed session does
                        // not ask for it again, and says so.
                        self.bus.emit(Event::warning(
                            None,
                            format!(
                                "tree v{version} was accepted before the session was resumed{}: it is not asked again",
                                if was_below { " (below exec.min_estimate)" } else { "" }
                            ),
                        ));
                    } else {
                        let review = TreeReview {
                            version,
                            path: doc.file.clone(),
                            estimate: p,
                            below_estimate: below,
                        };
                        let accepted = operator
                            .accept_tree(&review)
                            .map_err(SessionError::Operator)?;
                        self.durable(SessionEvent::TreeDecision {
                            version,
                            accepted,
                            below_estimate: below,
                        })?;
                        if !accepted {
                            self.status(SessionStatus::Declined, None, None)?;
                            return Ok(None);
                        }
                    }
                    self.status(SessionStatus::Accepted, None, None)?;
                }
            }
            // Durable before the robot moves: a killed session knows it was executing.
            self.status(SessionStatus::Executing, None, None)?;
            let bus = self.bus.clone();
            let mut alerts = 0u32;
            self.executing.store(true, Ordering::Relaxed);
            // After each repair kept, the run's .btlog goes on in a file of its own.
            let btlog = opts
                .monitors
                .btlog
                .as_deref()
                .map(|p| crate::monitor::settings::per_run(p, k));
            let mut swaps = 0u32;
            // A checkpoint is waited for until the store has it, before the
            // next tick: however the process ends, no finished step is lost.
            let recorder = self.session.as_ref().map(|s| &s.recorder);
            let mut unrecorded = false;
            let mut sink = |item| {
                let e = Event::from(item);
                let mut relogged = None;
                let mut durable = false;
                if let Event::Exec(s) = &e {
                    match &s.event {
                        ExecEvent::Checkpoint { .. } => durable = true,
                        ExecEvent::OperatorAlert { .. } => alerts += 1,
                        ExecEvent::RunResumed {
                            replaced: Some(_),
                            nodes,
                            ..
                        } if !nodes.is_empty() => {
                            swaps += 1;
                            relogged = btlog
                                .as_deref()
                                .map(|p| crate::monitor::settings::after_repair(p, swaps));
                        }
                        _ => {}
                    }
                }
                let seq = bus.emit(e);
                if let (true, Some(r), false) = (durable, recorder, unrecorded) {
                    if let Err(why) = r.wait(seq) {
                        // Said once; the run goes on (the robot is not stopped for it).
                        unrecorded = true;
                        bus.emit(Event::warning(
                            None,
                            format!("the run's checkpoints cannot be recorded ({why}): if it stops now, resuming it may repeat steps"),
                        ));
                    }
                }
                if let Some(path) = relogged {
                    bus.emit(SessionEvent::Recording {
                        run: k,
                        seed: opts.seed.wrapping_add(u64::from(k)),
                        kind: "btlog".into(),
                        path: path.display().to_string(),
                    });
                }
            };
            let this: &Runner = self;
            let summary = match operator.as_deref_mut().filter(|_| this.recovers()) {
                Some(op) => {
                    let mut recovery = super::recovery::SessionRecovery::new(
                        this,
                        op,
                        doc.clone(),
                        rounds,
                        opts.record.clone(),
                    );
                    let s = executor.run_recovering(
                        &this.registry,
                        &this.stop,
                        &mut recovery,
                        &mut sink,
                    );
                    rounds += recovery.rounds();
                    s
                }
                None => executor.run(&this.registry, &this.stop, &mut sink),
            };
            self.executing.store(false, Ordering::Relaxed);
            let summary = match summary {
                Ok(s) => s,
                Err(e) => {
                    self.status(SessionStatus::Failed, None, None)?;
                    self.save_outcomes(&out.lines, opts)?;
                    return Err(e.into());
                }
            };
            let run_id = format!("{}-{seed}", std::process::id());
            out.lines
                .extend(summary.record_lines(&run_id, &doc.file, seed));
            out.stopped = summary.stopped;
            out.runs.push(RunResult {
                seed,
                status: summary.status,
                stopped: summary.stopped,
                ticks: summary.ticks,
                sim_time_s: summary.sim_time_s,
                alerts,
                outcomes: summary.outcomes,
                loop_stats: summary.loop_stats,
            });
            if out.stopped {
                break;
            }
        }
        self.save_outcomes(&out.lines, opts)?;
        let status = if out.stopped {
            SessionStatus::Stopped
        } else {
            SessionStatus::Executed
        };
        self.status(status, None, None)?;
        Ok(Some(out))
    }

    fn save_outcomes(
        &self,
        lines: &[record::RecordLine],
        opts: &ExecOptions,
    ) -> Result<(), SessionError> {
        if let Some(s) = &self.session {
            s.store.record_outcomes(&s.id, lines)?;
        }
        if let Some(path) = &opts.record {
            record::append(path, lines).map_err(|e| SessionError::Setup(e.to_string()))?;
            tracing::info!(path = %path.display(), n = lines.len(), "outcomes recorded");
        }
        Ok(())
    }

    /// A whole session: plan, accept the tree (estimate gate), execute. A resumed
    /// session whose run did not end (stopped, or the process ended) goes on
    /// or runs again only on the operator's word, and is not planned again.
    pub fn run_session(
        &mut self,
        operator: &mut dyn SessionOperator,
        opts: &ExecOptions,
    ) -> Result<SessionOutcome, SessionError> {
        let id = self.opened()?.id.clone();
        let store = self.opened()?.store.clone();
        // Kept once, by the first `run`: every resume runs the same way.
        let kept = super::kept::KeptOptions::of(opts, &self.options.out_dir);
        let kept = serde_json::to_string(&kept)
            .map_err(|e| SessionError::Setup(format!("the run's options: {e}")))?;
        store.set_run_options(&id, &kept)?;
        if let Some(run) = super::resume::interrupted(&store.events(&id)?) {
            return self.resume_run(operator, opts, run);
        }
        if SessionStatus::parse(&store.session(&id)?.status) == Some(SessionStatus::Executed) {
            return Ok(SessionOutcome::AlreadyExecuted);
        }
        let planned = self.plan(operator)?;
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

    /// A run of this session that did not end: the operator is told what it
    /// did and chooses. Nothing is planned or accepted again (their word on
    /// the tree stands); nothing moves before the choice is recorded.
    fn resume_run(
        &mut self,
        operator: &mut dyn SessionOperator,
        opts: &ExecOptions,
        run: super::resume::Interrupted,
    ) -> Result<SessionOutcome, SessionError> {
        let id = self.opened()?.id.clone();
        let now = self.tree_of_run(run.version, &run.tree)?;
        let (from, cannot_continue) = match &run.checkpoint {
            None => (None, None),
            Some((at, cp, v)) => match self.tree_of_run(*v, &run.tree) {
                Err(e) => (None, Some(e.to_string())),
                Ok(doc) => match super::recovery::inert_tree(&doc).map(|t| t.shape()) {
                    Some(shape) if shape == cp.shape => {
                        let c = Continuation {
                            checkpoint: cp.clone(),
                            done: run.done_since.clone(),
                            checkpoint_at: *at,
                            stopped_at: run.stopped_at,
                        };
                        (Some((doc, *v, c)), None)
                    }
                    _ => (
                        None,
                        Some(format!(
                            "its checkpoint is not of the tree {} (it was changed after it ran)",
                            doc.file
                        )),
                    ),
                },
            },
        };
        let view = super::operators::StoppedRun {
            session: id.clone(),
            summary: run.summary.clone(),
            cannot_continue,
            tree: Some((
                run.version,
                crate::bt::xml_write::write_document(&now, Default::default()),
                now.file.clone(),
            )),
        };
        let choice = operator.resume_run(&view).map_err(SessionError::Operator)?;
        self.durable(SessionEvent::ResumeDecided {
            choice: choice.as_str().to_string(),
            done: run.summary.clone(),
        })?;
        // The run it was, of the runs the first process was asked for.
        let k = run.seed.wrapping_sub(opts.seed);
        let first = if k < u64::from(opts.runs) {
            k as u32
        } else {
            0
        };
        let again = |version| Runs {
            version,
            ask: false,
            first,
            from: None,
        };
        let out = match (choice, from) {
            (ResumeChoice::Leave, _) => {
                self.status(SessionStatus::Stopped, None, None)?;
                return Ok(SessionOutcome::NotRestarted {
                    summary: run.summary,
                });
            }
            (ResumeChoice::Restart, _) => {
                self.execute_runs(&now, opts, Some(operator), again(run.version))?
            }
            (ResumeChoice::Continue, Some((doc, version, c))) => self.execute_runs(
                &doc,
                opts,
                Some(operator),
                Runs {
                    from: Some(c),
                    ..again(version)
                },
            )?,
            (ResumeChoice::Continue, None) => {
                self.bus.emit(Event::warning(
                    None,
                    "the run had finished no step: it goes on from its first one",
                ));
                self.execute_runs(&now, opts, Some(operator), again(run.version))?
            }
        };
        Ok(match out {
            Some(out) => SessionOutcome::Executed(out),
            None => SessionOutcome::Declined,
        })
    }

    /// The tree a run ran: the session's version `version` (as recorded), or,
    /// from a stream older than versions in RUN_STARTED, the file it named.
    fn tree_of_run(&self, version: u32, file: &str) -> Result<Document, SessionError> {
        let s = self.opened()?;
        let (xml, path) = if version > 0 {
            let xml = s
                .store
                .trees(&s.id)?
                .into_iter()
                .find(|t| t.0 == version)
                .map(|t| t.2)
                .ok_or_else(|| {
                    SessionError::Setup(format!(
                        "session {}: tree v{version}, which its run ran, is not in the store",
                        s.id
                    ))
                })?;
            let path = self.repaired_tree_path(version);
            (xml, path.display().to_string())
        } else {
            let xml = crate::input::read_text(Path::new(file))
                .map_err(|e| SessionError::Setup(e.to_string()))?;
            (xml, file.to_string())
        };
        crate::bt::parse_document(&xml, &path)
            .map_err(|e| SessionError::Setup(format!("the tree the run ran does not read: {e}")))
    }

    /// Closes the bus and waits until the store has every event.
    pub fn finish(mut self) -> Result<(), SessionError> {
        self.registry.events().set_sink(None);
        self.bus.close();
        if let Some(f) = self.forwarder.take() {
            // The bus is closed: it writes what is queued and closes the MCAP file.
            let _ = f.join();
        }
        match self.session.take() {
            Some(s) => s.recorder.finish().map_err(SessionError::Record),
            None => Ok(()),
        }
    }
}

/// Which runs `execute_runs` does, and how the first begins.
struct Runs {
    /// The session's version of the tree (0: none).
    version: u32,
    /// The operator accepts the tree before the first run moves.
    ask: bool,
    /// The first run (of `opts.runs`, from 0).
    first: u32,
    /// It goes on from a stopped run's checkpoint.
    from: Option<Continuation>,
}

/// A stopped run's checkpoint, the actions that ended after it, and where
/// on its clock it was taken and the run stopped.
struct Continuation {
    checkpoint: crate::bt::engine::Checkpoint,
    done: Vec<(u32, crate::bt::engine::Status)>,
    checkpoint_at: f64,
    stopped_at: f64,
}

/// What a recovery round needs of the runner.
impl Runner {
    pub(super) fn vocabulary_for_recovery(&self) -> Result<Vocabulary, String> {
        self.vocabulary().map_err(|e| e.to_string())
    }

    pub(super) fn experts_for_recovery(&self) -> Result<PluginExperts, String> {
        self.experts().map_err(|e| e.to_string())
    }

    pub(super) fn llm_for_recovery(&self) -> Result<Arc<dyn LlmService>, String> {
        self.registry_llm().map_err(|e| e.to_string())
    }

    pub(super) fn instruction_for_recovery(&self) -> Result<String, String> {
        self.opened()
            .map(|o| o.instruction.clone())
            .map_err(|e| e.to_string())
    }

    pub(super) fn journal_for_recovery(&self) -> SessionJournal<'_> {
        SessionJournal { runner: self }
    }

    pub(super) fn durable_event(&self, event: impl Into<Event>) -> Result<(), String> {
        self.durable(event).map_err(|e| e.to_string())
    }

    /// The operator's recorded words on recovery round `round` of this
    /// session (an earlier process's, before a crash or a stop), in order: the
    /// tree version each was said of, the decision, its note.
    pub(super) fn recorded_repair_words(&self, round: u32) -> Vec<(u32, String, Option<String>)> {
        let Ok(s) = self.opened() else {
            return Vec::new();
        };
        let events = match s.store.events(&s.id) {
            Ok(e) => e,
            Err(e) => {
                tracing::warn!("recovery: the recorded decisions cannot be read: {e}");
                return Vec::new();
            }
        };
        events
            .into_iter()
            .filter_map(|e| match e {
                Event::Session(SessionEvent::RecoveryDecided {
                    round: r,
                    decision,
                    version,
                    by,
                    why,
                    // A stop was the word on that run, not on the repair: the
                    // operator's word to go on (or restart) supersedes it.
                }) if r == round && by != "console" && by != "auto" && decision != "stop" => {
                    Some((version, decision, why))
                }
                _ => None,
            })
            .collect()
    }

    /// Records the repaired tree as a version of the session's (written as
    /// `vN.xml`, its `TREE` event in the stream); its version.
    pub(super) fn record_repaired_tree(&self, turn: u32, xml: &str) -> Result<u32, String> {
        let mut journal = self.journal_for_recovery();
        let version = journal.tree_version(turn, xml)?;
        journal.record(DialogueEvent::Tree {
            turn,
            version,
            repairs: 0,
            path: None,
            xml: xml.to_string(),
        })?;
        Ok(version)
    }

    pub(super) fn repaired_tree_path(&self, version: u32) -> PathBuf {
        let id = self.session_id().unwrap_or_default();
        self.options
            .out_dir
            .join(id)
            .join(format!("v{version}.xml"))
    }

    /// The horizon estimate of `doc` from the session's rates, if any.
    pub(super) fn estimate_doc(&self, doc: &Document, record: Option<&Path>) -> Option<f64> {
        let rates = self.rates(record).ok().flatten()?;
        let tree = super::recovery::inert_tree(doc)?;
        let opts = estimate::Options {
            threshold: self.config.bindings.exec.estimate_threshold,
            ..estimate::Options::default()
        };
        estimate::estimate(&tree, &rates, &opts)
            .ok()
            .map(|e| e.estimate)
    }

    /// Whether a run of this session repairs its failures: a stored session
    /// with a planner, and `[recovery]` not off.
    fn recovers(&self) -> bool {
        self.session.is_some()
            && self.config.planner.is_some()
            && self.config.recovery.mode != super::recovery::RecoveryMode::Off
    }
}

/// The dialogue's journal for a stored session: events through the bus (the
/// store is one subscriber), each waited for until durable; tree versions
/// written to files; lookups from the store.
pub(super) struct SessionJournal<'r> {
    runner: &'r Runner,
}

impl Journal for SessionJournal<'_> {
    fn record(&mut self, mut event: DialogueEvent) -> Result<(), String> {
        let s = self.runner.opened().map_err(|e| e.to_string())?;
        if let DialogueEvent::Tree {
            version, xml, path, ..
        } = &mut event
        {
            let p = write_tree(
                &self.runner.options.out_dir,
                &s.id,
                &format!("v{version}.xml"),
                xml,
            )
            .map_err(|e| e.to_string())?;
            *path = Some(p.display().to_string());
        }
        self.runner.durable(event).map_err(|e| e.to_string())
    }

    fn warn(&mut self, turn: u32, message: String) {
        self.runner.bus.emit(Event::warning(Some(turn), message));
    }

    fn operator_answer(&self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        let s = self.runner.opened().map_err(|e| e.to_string())?;
        s.store
            .operator_answer(&s.id, turn, q)
            .map_err(|e| e.to_string())
    }

    fn proxy_decision(
        &self,
        turn: u32,
        p: &Answered,
    ) -> Result<Option<(AnswerStatus, String)>, String> {
        let s = self.runner.opened().map_err(|e| e.to_string())?;
        s.store
            .proxy_decision(&s.id, turn, p)
            .map_err(|e| e.to_string())
    }

    fn tree_version(&self, turn: u32, xml: &str) -> Result<u32, String> {
        let s = self.runner.opened().map_err(|e| e.to_string())?;
        s.store
            .tree_version(&s.id, turn, xml)
            .map_err(|e| e.to_string())
    }
}

/// Writes a tree version as strict BT.CPP XML (Selector as Fallback).
fn write_tree(out: &Path, session: &str, name: &str, xml: &str) -> Result<PathBuf, SessionError> {
    write_text(out, session, name, &tree_text(xml, name))
}

/// Writes `text` as `out/SESSION/NAME`.
fn write_text(out: &Path, session: &str, name: &str, text: &str) -> Result<PathBuf, SessionError> {
    let dir = out.join(session);
    let io = |what: &str, p: &Path, e: std::io::Error| {
        SessionError::Setup(format!("cannot {what} {}: {e}", p.display()))
    };
    std::fs::create_dir_all(&dir).map_err(|e| io("create", &dir, e))?;
    let path = dir.join(name);
    std::fs::write(&path, text).map_err(|e| io("write", &path, e))?;
    Ok(path)
}

/// A tree as the session writes it: strict BT.CPP XML when it reads.
fn tree_text(xml: &str, name: &str) -> String {
    match crate::bt::parse_document(xml, name) {
        Ok(doc) => crate::bt::xml_write::write_document(
            &doc,
            crate::bt::xml_write::WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        ),
        Err(_) => xml.to_string(),
    }
}
