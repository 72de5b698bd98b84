//! The execution step of a session: the tree's horizon estimate as the gate,
//! the operator's word on it, the runs on the robot (with the monitors that
//! watch them and the recovery rounds that repair them), and a run that did
//! not end gone on with or run again on the operator's word.

use super::event::{Event, SessionEvent, SessionStatus, WeakNode};
use super::operators::{ResumeChoice, SessionOperator, TreeReview};
use super::runner::{ExecOutcome, RunResult, Runner, SessionError, SessionOutcome};
use crate::bt::estimate;
use crate::bt::Document;
use crate::exec::{record, ExecEvent, Executor};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::Arc;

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

impl Runner {
    /// The estimate of the bound tree, emitted; None without rates.
    fn estimate(
        &self,
        executor: &Executor,
        record: Option<&Path>,
    ) -> Result<Option<f64>, SessionError> {
        let Some(rates) = self.svc.rates(record)? else {
            self.svc.bus.emit(Event::warning(
                None,
                "no success rates (exec.rates, or recorded outcomes): the horizon estimate is skipped",
            ));
            return Ok(None);
        };
        let opts = estimate::Options {
            threshold: self.svc.config.bindings.exec.estimate_threshold,
            ..estimate::Options::default()
        };
        let est = estimate::estimate(executor.tree(), &rates, &opts)
            .map_err(|e| SessionError::Setup(format!("horizon estimate: {e}")))?;
        self.svc.bus.emit(SessionEvent::Estimate {
            p: est.estimate,
            threshold: est.threshold,
            min_estimate: self.svc.config.bindings.exec.min_estimate,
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
        let Some(s) = &self.svc.session else {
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
                &self.svc.config.bindings,
                &self.svc.registry,
                seed,
                opts.time_scale,
            )?;
            executor.set_version(version);
            if let Some(s) = &self.svc.session {
                // An action's end is in the store before the tree goes on.
                let (bus, waiter) = (self.svc.bus.clone(), s.recorder.waiter());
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
                    let below = p.is_some_and(|p| p < self.svc.config.bindings.exec.min_estimate);
                    if let Some(was_below) = self.accepted_before(version)? {
                        // The operator's word stands: a resumed session does
                        // not ask for it again, and says so.
                        self.svc.bus.emit(Event::warning(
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
                        self.svc.durable(SessionEvent::TreeDecision {
                            version,
                            accepted,
                            below_estimate: below,
                        })?;
                        if !accepted {
                            self.svc.status(SessionStatus::Declined, None, None)?;
                            return Ok(None);
                        }
                    }
                    self.svc.status(SessionStatus::Accepted, None, None)?;
                }
            }
            // Durable before the robot moves: a killed session knows it was executing.
            self.svc.status(SessionStatus::Executing, None, None)?;
            let bus = self.svc.bus.clone();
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
            let recorder = self.svc.session.as_ref().map(|s| &s.recorder);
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
            let summary = match operator.as_deref_mut().filter(|_| this.svc.recovers()) {
                Some(op) => {
                    let mut recovery = super::recovery::SessionRecovery::new(
                        &this.svc,
                        op,
                        doc.clone(),
                        rounds,
                        opts.record.clone(),
                    );
                    let s = executor.run_recovering(
                        &this.svc.registry,
                        &this.stop,
                        &mut recovery,
                        &mut sink,
                    );
                    rounds += recovery.rounds();
                    s
                }
                None => executor.run(&this.svc.registry, &this.stop, &mut sink),
            };
            self.executing.store(false, Ordering::Relaxed);
            let summary = match summary {
                Ok(s) => s,
                Err(e) => {
                    self.svc.status(SessionStatus::Failed, None, None)?;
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
        self.svc.status(status, None, None)?;
        Ok(Some(out))
    }

    fn save_outcomes(
        &self,
        lines: &[record::RecordLine],
        opts: &ExecOptions,
    ) -> Result<(), SessionError> {
        if let Some(s) = &self.svc.session {
            s.store.record_outcomes(&s.id, lines)?;
        }
        if let Some(path) = &opts.record {
            record::append(path, lines).map_err(|e| SessionError::Setup(e.to_string()))?;
            tracing::info!(path = %path.display(), n = lines.len(), "outcomes recorded");
        }
        Ok(())
    }

    /// A run of this session that did not end: the operator is told what it
    /// did and chooses. Nothing is planned or accepted again (their word on
    /// the tree stands); nothing moves before the choice is recorded.
    pub(super) fn resume_run(
        &mut self,
        operator: &mut dyn SessionOperator,
        opts: &ExecOptions,
        run: super::resume::Interrupted,
    ) -> Result<SessionOutcome, SessionError> {
        let id = self.svc.opened()?.id.clone();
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
        self.svc.durable(SessionEvent::ResumeDecided {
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
                self.svc.status(SessionStatus::Stopped, None, None)?;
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
                self.svc.bus.emit(Event::warning(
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
        let s = self.svc.opened()?;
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
            let path = self.svc.tree_path(version);
            (xml, path.display().to_string())
        } else {
            let xml = crate::input::read_text(Path::new(file))
                .map_err(|e| SessionError::Setup(e.to_string()))?;
            (xml, file.to_string())
        };
        crate::bt::parse_document(&xml, &path)
            .map_err(|e| SessionError::Setup(format!("the tree the run ran does not read: {e}")))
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
