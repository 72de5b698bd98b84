//! The planning step of a session: Algorithm 1 with the expert cascade and the
//! operator (`crate::dialogue`), its tree versions written and recorded, the
//! final tree kept as the operator may have edited it.

use super::error::{kept_hint, SessionError};
use super::event::SessionStatus;
use super::outcome::PlanOutcome;
use super::runner::Runner;
use super::services::{tree_text, write_text};
use super::store::StoreError;
use crate::dialogue::run::{Dialogue, DialogueError, Limits, Operator, Outcome};
use crate::dialogue::DialogueEvent;
use crate::session::Event;
use std::path::PathBuf;

impl Runner {
    /// The planning dialogue (Algorithm 1) of the open session.
    pub fn plan(&self, operator: &mut dyn Operator) -> Result<PlanOutcome, SessionError> {
        let id = self.session_id().map(str::to_string);
        self.plan_dialogue(operator).map_err(|e| match (e, id) {
            // A store that fails mid-dialogue (a full disk) loses nothing it acknowledged.
            (SessionError::Store(s @ StoreError::Sql { .. }), Some(id)) => {
                SessionError::Record(format!("{s}{}", kept_hint(&id)))
            }
            (e, _) => e,
        })
    }

    fn plan_dialogue(&self, operator: &mut dyn Operator) -> Result<PlanOutcome, SessionError> {
        if self.svc.config.planner.is_none() {
            return Err(SessionError::no_planner(self.svc.config.file()));
        }
        let opened = self.svc.opened()?;
        let (id, instruction) = (opened.id.clone(), opened.instruction.clone());
        let (kit, mut experts) = match self.svc.planning() {
            Ok(p) => p,
            Err(e) => {
                // Not left "planning" for ever: failed, with the reason in the record.
                self.svc.bus.emit(Event::warning(
                    None,
                    format!("the session failed before its dialogue began: {e}"),
                ));
                self.svc.status(SessionStatus::Failed, None, None)?;
                return Err(e);
            }
        };
        self.svc.status(SessionStatus::Planning, None, None)?;
        let mut journal = self.svc.journal();
        let mut dialogue = Dialogue {
            planner: kit.planner(crate::dialogue::planner::Scope::Task),
            experts: &mut experts,
            operator,
            journal: &mut journal,
            instruction: &instruction,
            limits: Limits {
                max_turns: kit.settings.max_turns,
            },
            cancel: self.svc.cancel.clone(),
            start: Default::default(),
        };
        let outcome = dialogue.run();
        match outcome {
            Ok(Outcome::NeedOperator { turn, questions }) => {
                self.svc.durable(DialogueEvent::NeedOperator {
                    session: id.clone(),
                    turn,
                    questions: questions.iter().map(Into::into).collect(),
                })?;
                self.svc.status(SessionStatus::Waiting, None, None)?;
                Ok(PlanOutcome::NeedOperator { turn, questions })
            }
            Ok(Outcome::Done { tree, rho, turns }) => self.planned(&id, tree, rho, turns, false),
            Ok(Outcome::TurnCap { tree, rho, turns }) => self.planned(&id, tree, rho, turns, true),
            Err(DialogueError::Cancelled) => {
                self.svc.status(SessionStatus::Stopped, None, None)?;
                Ok(PlanOutcome::Stopped)
            }
            Err(e) => {
                // On a full disk this cannot be written either; the dialogue's
                // error is the one to report.
                if let Err(mark) = self.svc.status(SessionStatus::Failed, None, None) {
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
        let out = &self.svc.out_dir;
        let existing = out.join(id).join("final.xml");
        let text = tree_text(xml, "final.xml");
        if let Ok(on_disk) = std::fs::read_to_string(&existing) {
            if on_disk != text {
                let planned = write_text(out, id, "final-planned.xml", &text)?;
                self.svc.bus.emit(Event::warning(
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

    fn planned(
        &self,
        id: &str,
        xml: String,
        rho: Option<f64>,
        turns: u32,
        turn_cap: bool,
    ) -> Result<PlanOutcome, SessionError> {
        let store = &self.svc.opened()?.store;
        let version = store
            .trees(id)?
            .iter()
            .rev()
            .find(|t| t.2 == xml)
            .map_or(0, |t| t.0);
        let path = self.write_final(id, &xml)?;
        self.svc.durable(DialogueEvent::Done {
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
        self.svc.status(status, rho, Some(&path))?;
        Ok(PlanOutcome::Planned {
            xml,
            path,
            version,
            rho,
            turns,
            turn_cap,
        })
    }
}
