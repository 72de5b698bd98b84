//! The execution step of a session: the tree's horizon estimate as the gate,
//! the operator's word on it, the runs on the robot (with the monitors that
//! watch them and the recovery rounds that repair them), and a run that did
//! not end gone on with or run again on the operator's word.

use super::event::{Event, SessionStatus};
use super::operators::SessionOperator;
use super::runner::{ExecOutcome, RunResult, Runner, SessionError};
use crate::bt::Document;
use crate::exec::{record, Executor, RunSummary};
use std::sync::atomic::Ordering;
use std::sync::Arc;

mod gate;
mod monitors;
mod resume;
mod sink;

use sink::RunSink;

pub use super::options::ExecOptions;

impl Runner {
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
            let mut executor = self.prepared(doc, opts, k, version, from.take())?;
            if k == first && ask {
                if let Some(operator) = operator.as_deref_mut() {
                    if !self.gate(&executor, doc, opts, version, operator)? {
                        return Ok(None);
                    }
                }
            }
            // Durable before the robot moves: a killed session knows it was executing.
            self.svc.status(SessionStatus::Executing, None, None)?;
            self.executing.store(true, Ordering::Relaxed);
            let ran = self.run_one(&mut executor, doc, opts, k, &mut operator, &mut rounds);
            self.executing.store(false, Ordering::Relaxed);
            let (summary, alerts) = match ran {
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

    /// Run `k`'s executor: bound, its ends said durably, gone on from `from`,
    /// watched.
    fn prepared(
        &mut self,
        doc: &Document,
        opts: &ExecOptions,
        k: u32,
        version: u32,
        from: Option<Continuation>,
    ) -> Result<Executor, SessionError> {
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
        if let Some(c) = from {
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
        Ok(executor)
    }

    /// Run `k` on the robot, with recovery rounds when the session repairs;
    /// its summary and the operator alerts it raised.
    fn run_one(
        &self,
        executor: &mut Executor,
        doc: &Document,
        opts: &ExecOptions,
        k: u32,
        operator: &mut Option<&mut dyn SessionOperator>,
        rounds: &mut u32,
    ) -> Result<(RunSummary, u32), crate::exec::ExecError> {
        let mut sink = RunSink::new(self, opts, k);
        let this: &Runner = self;
        let summary = match operator.as_deref_mut().filter(|_| this.svc.recovers()) {
            Some(op) => {
                let mut recovery = crate::session::recovery::SessionRecovery::new(
                    &this.svc,
                    op,
                    doc.clone(),
                    *rounds,
                    opts.record.clone(),
                );
                let s = executor.run_recovering(
                    &this.svc.registry,
                    &this.stop,
                    &mut recovery,
                    &mut |item| sink.take(item),
                );
                *rounds += recovery.rounds();
                s
            }
            None => executor.run(&this.svc.registry, &this.stop, &mut |item| sink.take(item)),
        }?;
        Ok((summary, sink.alerts))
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
