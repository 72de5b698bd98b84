//! A run that did not end, gone on with from its checkpoint or run again on
//! the operator's word.

use super::{Continuation, ExecOptions, Runs};
use crate::bt::Document;
use crate::session::event::{Event, SessionEvent, SessionStatus};
use crate::session::operators::{ResumeChoice, SessionOperator};
use crate::session::runner::{Runner, SessionError, SessionOutcome};
use std::path::Path;

impl Runner {
    /// A run of this session that did not end: the operator is told what it
    /// did and chooses. Nothing is planned or accepted again (their word on
    /// the tree stands); nothing moves before the choice is recorded.
    pub(in crate::session) fn resume_run(
        &mut self,
        operator: &mut dyn SessionOperator,
        opts: &ExecOptions,
        run: crate::session::resume::Interrupted,
    ) -> Result<SessionOutcome, SessionError> {
        let id = self.svc.opened()?.id.clone();
        let now = self.tree_of_run(run.version, &run.tree)?;
        let (from, cannot_continue) = match &run.checkpoint {
            None => (None, None),
            Some((at, cp, v)) => match self.tree_of_run(*v, &run.tree) {
                Err(e) => (None, Some(e.to_string())),
                Ok(doc) => match crate::bt::dry_run::inert_tree(&doc).map(|t| t.shape()) {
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
        let view = crate::session::operators::StoppedRun {
            session: id.clone(),
            summary: run.summary.clone(),
            cannot_continue,
            tree: Some((
                run.version,
                crate::bt::TreeRows::of(
                    &crate::bt::xml_write::write_document(&now, Default::default()),
                    &now.file,
                ),
            )),
        };
        let choice = operator.resume_run(&view).map_err(SessionError::Operator)?;
        // The monitors start on the operator's word that it runs (the recording
        // holds that word): a run left as it was binds no port and writes no file.
        if choice != ResumeChoice::Leave {
            self.start_monitors(&opts.monitors)?;
        }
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
