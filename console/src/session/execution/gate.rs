//! The gate before the robot moves: the tree's horizon estimate and the
//! operator's word on it (once per tree version, kept across a resume), and
//! the planned tree estimated before its review for an operator who gives
//! one word on both.

use super::ExecOptions;
use crate::bt::engine::Tree;
use crate::bt::estimate::Rates;
use crate::bt::{estimate, Document};
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{Answered, Question};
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
        self.emit_estimate(executor.tree(), &rates).map(Some)
    }

    /// `tree`'s estimate from `rates`, emitted as `ESTIMATE`.
    fn emit_estimate(&self, tree: &Tree, rates: &Rates) -> Result<f64, SessionError> {
        let opts = estimate::Options {
            threshold: self.svc.config.bindings.exec.estimate_threshold,
            ..estimate::Options::default()
        };
        let est = estimate::estimate(tree, rates, &opts)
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
        Ok(est.estimate)
    }

    /// The planning dialogue with `operator`, its planned tree estimated
    /// before its review when the operator reviews it with its estimate.
    pub(in crate::session) fn plan_reviewed(
        &self,
        operator: &mut dyn SessionOperator,
        record: Option<&Path>,
    ) -> Result<crate::session::outcome::PlanOutcome, SessionError> {
        self.plan(&mut Reviewing {
            runner: self,
            record,
            inner: operator,
        })
    }

    /// The planned tree as the operator reviews it on one screen (see
    /// `SessionOperator::merges_review`): its version, file and estimate, the
    /// estimate emitted. Without rates, or when the tree does not build here,
    /// no estimate (the gate says why when it comes to it).
    fn planned_review(&self, xml: &str, record: Option<&Path>) -> TreeReview {
        let version = self.svc.opened().ok().and_then(|s| {
            let trees = s.store.trees(&s.id).ok()?;
            trees.iter().rev().find(|t| t.2 == xml).map(|t| t.0)
        });
        let version = version.unwrap_or(0);
        let path = self.svc.tree_path(version).display().to_string();
        let estimate = crate::bt::parse_document(xml, &path)
            .ok()
            .and_then(|doc| crate::bt::dry_run::inert_tree(&doc))
            .and_then(|tree| {
                let rates = self.svc.rates(record).ok().flatten()?;
                self.emit_estimate(&tree, &rates).ok()
            });
        TreeReview {
            version,
            path,
            estimate,
            below_estimate: estimate
                .is_some_and(|p| p < self.svc.config.bindings.exec.min_estimate),
        }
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

/// The session's operator as the planning dialogue's: the same words, but
/// the planned tree is estimated before its review when the operator reviews
/// it with its estimate (`SessionOperator::merges_review`).
struct Reviewing<'a> {
    runner: &'a Runner,
    record: Option<&'a Path>,
    inner: &'a mut dyn SessionOperator,
}

impl Operator for Reviewing<'_> {
    fn answer(&mut self, turn: u32, question: &Question) -> Result<Option<String>, String> {
        self.inner.answer(turn, question)
    }

    fn answer_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.inner.answer_batch(turn, questions)
    }

    fn answer_batch_live(
        &mut self,
        turn: u32,
        questions: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        self.inner.answer_batch_live(turn, questions, commit)
    }

    fn review_tree(&mut self, turn: u32, tree: &str) -> Result<Option<String>, String> {
        if !self.inner.merges_review() {
            return self.inner.review_tree(turn, tree);
        }
        let review = self.runner.planned_review(tree, self.record);
        self.inner.review_planned(turn, tree, &review)
    }

    fn reviews_trees(&self) -> bool {
        self.inner.reviews_trees()
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        self.inner.confirm(turn, proxies)
    }
}
