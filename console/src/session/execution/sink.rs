//! Where a run's items go: onto the bus as events, a checkpoint waited for
//! until the store has it, an operator alert counted, and a repair's new
//! `.btlog` file said.

use super::ExecOptions;
use crate::exec::{ExecEvent, RunItem};
use crate::session::bus::Bus;
use crate::session::event::{Event, SessionEvent};
use crate::session::recorder::Recorder;
use crate::session::runner::Runner;
use std::path::PathBuf;
use std::sync::Arc;

pub(super) struct RunSink<'r> {
    bus: Arc<Bus>,
    /// The store's writer, when the session has a store.
    recorder: Option<&'r Recorder>,
    /// Run `run`'s .btlog; after each repair kept, the run goes on in a file
    /// of its own.
    btlog: Option<PathBuf>,
    run: u32,
    seed: u64,
    swaps: u32,
    /// A checkpoint could not be recorded (said once).
    unrecorded: bool,
    pub alerts: u32,
}

impl<'r> RunSink<'r> {
    pub fn new(runner: &'r Runner, opts: &ExecOptions, run: u32) -> Self {
        RunSink {
            bus: runner.svc.bus.clone(),
            recorder: runner.svc.session.as_ref().map(|s| &s.recorder),
            btlog: opts
                .monitors
                .btlog
                .as_deref()
                .map(|p| crate::monitor::settings::per_run(p, run)),
            run,
            seed: opts.seed.wrapping_add(u64::from(run)),
            swaps: 0,
            unrecorded: false,
            alerts: 0,
        }
    }

    pub fn take(&mut self, item: RunItem) {
        let e = Event::from(item);
        let mut relogged = None;
        let mut durable = false;
        if let Event::Exec(s) = &e {
            match &s.event {
                ExecEvent::Checkpoint { .. } => durable = true,
                ExecEvent::OperatorAlert { .. } => self.alerts += 1,
                ExecEvent::RunResumed {
                    replaced: Some(_),
                    nodes,
                    ..
                } if !nodes.is_empty() => {
                    self.swaps += 1;
                    relogged = self
                        .btlog
                        .as_deref()
                        .map(|p| crate::monitor::settings::after_repair(p, self.swaps));
                }
                _ => {}
            }
        }
        let seq = self.bus.emit(e);
        // A checkpoint is waited for until the store has it, before the next
        // tick: however the process ends, no finished step is lost.
        if let (true, Some(r), false) = (durable, self.recorder, self.unrecorded) {
            if let Err(why) = r.wait(seq) {
                // Said once; the run goes on (the robot is not stopped for it).
                self.unrecorded = true;
                self.bus.emit(Event::warning(
                    None,
                    format!("the run's checkpoints cannot be recorded ({why}): if it stops now, resuming it may repeat steps"),
                ));
            }
        }
        if let Some(path) = relogged {
            self.bus.emit(SessionEvent::Recording {
                run: self.run,
                seed: self.seed,
                kind: "btlog".into(),
                path: path.display().to_string(),
            });
        }
    }
}
