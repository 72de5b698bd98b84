//! The gate before the robot moves: the tree's horizon estimate and the
//! operator's word on it (once per tree version, kept across a resume).

use super::ExecOptions;
use crate::bt::{estimate, Document};
use crate::exec::Executor;
use crate::session::event::{Event, SessionEvent, SessionStatus, WeakNode};
use crate::session::operators::{SessionOperator, TreeReview};
use crate::session::runner::{Runner, SessionError};
use std::path::Path;

impl Runner {
    /// The estimate of the bound tree, emitted; None without rates.
    pub(super) fn estimate(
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

    /// The operator's word on tree `version` that a process before this one
    /// recorded: accepted (true, and whether below the estimate), if it was.
    pub(super) fn accepted_before(&self, version: u32) -> Result<Option<bool>, SessionError> {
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

    /// The operator's word on tree `version` before run one moves: once per
    /// version (a resumed session does not ask again, and says so); false
    /// when the operator declines it.
    pub(super) fn gate(
        &self,
        executor: &Executor,
        doc: &Document,
        opts: &ExecOptions,
        version: u32,
        operator: &mut dyn SessionOperator,
    ) -> Result<bool, SessionError> {
        let p = self.estimate(executor, opts.record.as_deref())?;
        let below = p.is_some_and(|p| p < self.svc.config.bindings.exec.min_estimate);
        if let Some(was_below) = self.accepted_before(version)? {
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
                return Ok(false);
            }
        }
        self.svc.status(SessionStatus::Accepted, None, None)?;
        Ok(true)
    }
}
