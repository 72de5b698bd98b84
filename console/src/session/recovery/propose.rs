//! A round's proposal: the planner repairs the failed step, the repair goes
//! through the dialogue (questions, experts, operator), is spliced into the
//! running tree, recorded and estimated, and is put to the operator (or kept
//! by auto mode) until it is kept, the run is stopped, or the notes run out.

use super::round_operator::RoundOperator;
use super::{auto_refusal, RecoveryMode, SessionRecovery, MAX_IMAGES, MAX_NOTES, ROUND_TURNS};
use crate::bt::model::Node;
use crate::bt::{splice, Document, Span};
use crate::dialogue::planner::{check_tree, Failure, Planner, Scope, Vocabulary};
use crate::dialogue::run::{Dialogue, Limits, Outcome, Start};
use crate::exec::recovery::{FailureContext, RecoveryDecision};
use crate::session::error::SessionError;
use crate::session::experts::PluginExperts;
use crate::session::operators::{RepairChoice, RepairReview};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// The round's time against `[recovery] budget_s`: the operator's own time
/// (`waited`) is not the planner's.
struct Budget {
    started: Instant,
    limit_s: f64,
    waited: Duration,
}

impl Budget {
    fn check(&self) -> Result<(), String> {
        let spent = self.started.elapsed().saturating_sub(self.waited);
        if spent > Duration::from_secs_f64(self.limit_s) {
            return Err(format!(
                "the repair round took longer than [recovery] budget_s = {}: not offered",
                crate::text::number(self.limit_s)
            ));
        }
        Ok(())
    }
}

/// The failed step: where it is in the running tree, and as the planner and
/// the operator are shown it.
struct Failed<'f> {
    context: &'f FailureContext,
    at: Span,
    node: Node,
    xml: String,
    summary: String,
}

/// What the round's dialogue talks with.
struct Talk<'a> {
    planner: Planner<'a>,
    experts: &'a mut PluginExperts,
    max_turns: u32,
    /// The instruction as the round's questions see it.
    task: String,
}

/// A repair through its dialogue, spliced in, recorded and estimated.
struct Offer {
    proposal: String,
    version: u32,
    doc: Document,
    path: PathBuf,
    estimate_old: Option<f64>,
    estimate_new: Option<f64>,
}

impl SessionRecovery<'_> {
    pub(super) fn propose(
        &mut self,
        round: u32,
        failure: &FailureContext,
    ) -> Result<RecoveryDecision, String> {
        let svc = self.svc;
        if svc.config.planner.is_none() {
            return Err("no [planner] in the session: nothing can repair the plan".into());
        }
        let text = |e: SessionError| e.to_string();
        let (kit, mut experts) = svc.planning().map_err(text)?;
        let instruction = svc.opened().map_err(text)?.instruction.clone();
        let failed = self.failed(failure)?;
        let mut budget = Budget {
            started: Instant::now(),
            limit_s: self.settings.budget_s,
            waited: Duration::ZERO,
        };
        let planner = kit.planner(Scope::Repair);
        let tree_xml = crate::bt::xml_write::write_document(
            &self.doc,
            crate::bt::xml_write::WriteOptions::default(),
        );
        let (mut proposal, repairs) = planner
            .repair_failure(
                &instruction,
                &tree_xml,
                &failed.xml,
                &self.failure_notes(failure, &failed.summary),
                &mut |_, _| {},
            )
            .map_err(|e| format!("the planner could not repair {}: {e}", failure.path))?;
        budget.check()?;
        let mut talk = Talk {
            planner,
            experts: &mut experts,
            max_turns: kit.settings.max_turns,
            task: format!(
                "{instruction} (repairing {}: {})",
                failure.path, failed.summary
            ),
        };
        // A session resumed after a crash: the operator's words on this round
        // stand for the same proposals.
        let recorded = svc.recorded_repair_words(round);
        let mut note: Option<String> = None;
        for notes in 0..=MAX_NOTES {
            budget.check()?;
            let turn0 = ROUND_TURNS * round + notes * (ROUND_TURNS / (MAX_NOTES + 1));
            let given = if notes == 0 { repairs } else { 0 };
            proposal =
                self.converse(&mut talk, proposal, given, turn0, note.take(), &mut budget)?;
            budget.check()?;
            let offer = self.offer(proposal.clone(), turn0, &failed, &kit.vocabulary)?;
            let said = recorded
                .get(notes as usize)
                .filter(|(v, _, _)| *v == offer.version)
                .and_then(|(_, d, why)| recorded_choice(d, why.as_deref()));
            let (choice, by, caution) =
                self.choose(round, &failed, &offer, said, &kit.vocabulary)?;
            match choice {
                RepairChoice::Keep => {
                    // A risky repair kept with the second word: the record
                    // says it was kept against the warning, and what it was.
                    let why = caution.map(|c| format!("kept despite the warning that {c}"));
                    self.decided(round, "accept", offer.version, by, why);
                    self.doc = offer.doc.clone();
                    return Ok(RecoveryDecision::Swap {
                        doc: Box::new(offer.doc),
                        version: offer.version,
                    });
                }
                RepairChoice::Stop => {
                    self.decided(round, "stop", offer.version, by, None);
                    return Ok(RecoveryDecision::Stop);
                }
                RepairChoice::Note(n) if notes < MAX_NOTES => {
                    self.decided(round, "edit", offer.version, by, Some(n.clone()));
                    note = Some(n);
                }
                RepairChoice::Note(_) => {
                    return Err(format!(
                        "{MAX_NOTES} rounds with a note on one failure: the staff fallback runs"
                    ))
                }
                // The operator's word did not keep it (a risky repair kept
                // only with its second word): as for a repair not offered.
                RepairChoice::Decline(why) => {
                    self.decided(round, "declined", offer.version, by, Some(why));
                    return Ok(RecoveryDecision::Decline {
                        why: "no repair was kept".into(),
                    });
                }
            }
        }
        Err("no repair was kept".into())
    }

    /// The failed step of the running tree, by its place.
    fn failed<'f>(&self, failure: &'f FailureContext) -> Result<Failed<'f>, String> {
        let at = Span::new(failure.line, failure.col);
        let node = splice::node_at(&self.doc, at)
            .ok_or_else(|| format!("the failed step {} is not in the main tree", failure.path))?
            .clone();
        Ok(Failed {
            context: failure,
            at,
            xml: splice::as_document(&node, "Failed"),
            node,
            summary: failure.summary(),
        })
    }

    /// The failure as the planner's repair prompt tells it.
    fn failure_notes<'f>(&self, failure: &'f FailureContext, summary: &'f str) -> Failure<'f> {
        Failure {
            path: &failure.path,
            summary,
            attempts: failure.attempt_lines(),
            succeeded: &failure.succeeded,
            blackboard: failure
                .blackboard
                .iter()
                .map(|(k, v)| (k.clone(), v.clone().unwrap_or_default()))
                .collect(),
            images: if self.settings.images {
                failure
                    .images
                    .iter()
                    .take(MAX_IMAGES)
                    .filter_map(image_part)
                    .collect()
            } else {
                Vec::new()
            },
            action: failure.failed_action.as_deref(),
            unmet: failure
                .checks
                .iter()
                .filter(|v| v.verdict != crate::exec::VerdictKind::Holds)
                .map(|v| v.condition.clone())
                .collect(),
        }
    }

    /// The proposal through the round's dialogue (its questions, the experts,
    /// the operator, and the operator's note of the last offer, if any).
    fn converse(
        &mut self,
        talk: &mut Talk<'_>,
        proposal: String,
        repairs: u32,
        first_turn: u32,
        note: Option<String>,
        budget: &mut Budget,
    ) -> Result<String, String> {
        let svc = self.svc;
        let mut journal = svc.journal();
        let mut op = RoundOperator {
            inner: &mut *self.operator,
            note,
            waited: &mut budget.waited,
        };
        let outcome = Dialogue {
            planner: talk.planner,
            experts: &mut *talk.experts,
            operator: &mut op,
            journal: &mut journal,
            instruction: &talk.task,
            limits: Limits {
                max_turns: talk.max_turns,
            },
            cancel: svc.cancel.clone(),
            start: Start::Given {
                tree: proposal,
                repairs,
                first_turn,
            },
        }
        .run()
        .map_err(|e| format!("the recovery round stopped: {e}"))?;
        match outcome {
            Outcome::Done { tree, .. } | Outcome::TurnCap { tree, .. } => Ok(tree),
            Outcome::NeedOperator { questions, .. } => Err(format!(
                "the repair has {} question{} nobody could answer now",
                questions.len(),
                if questions.len() == 1 { "" } else { "s" }
            )),
        }
    }

    /// The proposal spliced in where the step failed, recorded as the next
    /// tree version, and both trees' estimates; refused below the gate.
    fn offer(
        &self,
        proposal: String,
        turn: u32,
        failed: &Failed<'_>,
        vocabulary: &Vocabulary,
    ) -> Result<Offer, String> {
        let svc = self.svc;
        let (new_doc, text) = self.spliced(&proposal, failed.at, vocabulary)?;
        let version = svc.record_repaired_tree(turn, &text)?;
        let path = svc.tree_path(version);
        let doc = Document {
            file: path.display().to_string(),
            ..new_doc
        };
        let estimate_old = svc.estimate_doc(&self.doc, self.record.as_deref());
        let estimate_new = svc.estimate_doc(&doc, self.record.as_deref());
        let min = svc.config.bindings.exec.min_estimate;
        if let Some(p) = estimate_new.filter(|p| *p < min) {
            return Err(format!(
                "the repaired tree's estimate {p:.2} is below exec.min_estimate {min:.2}: not offered"
            ));
        }
        Ok(Offer {
            proposal,
            version,
            doc,
            path,
            estimate_old,
            estimate_new,
        })
    }

    /// The word on an offer, and whose it is: auto mode's (when the repair
    /// keeps the failed step's own work), the operator's recorded word (a
    /// resumed session), or the operator's, asked now (with the caution the
    /// operator was shown, when the repair is risky).
    fn choose(
        &mut self,
        round: u32,
        failed: &Failed<'_>,
        offer: &Offer,
        said: Option<RepairChoice>,
        vocabulary: &Vocabulary,
    ) -> Result<(RepairChoice, &'static str, Option<String>), String> {
        let (path, version) = (&failed.context.path, offer.version);
        // Auto mode keeps only what keeps the failed step's own work.
        let refusal = match self.settings.mode {
            RecoveryMode::Auto => crate::bt::parse_document(&offer.proposal, "repair.xml")
                .ok()
                .and_then(|d| splice::proposed(&d).ok())
                .map_or(Some("it does not read".to_string()), |node| {
                    auto_refusal(&failed.node, &node, vocabulary)
                }),
            _ => None,
        };
        let asked = match (&refusal, self.operator.decides_repairs()) {
            (None, _) => self.settings.mode,
            (Some(why), true) => {
                self.warn(format!(
                    "recovery.mode = auto does not keep the repair of {path} (tree v{version}) without the operator: {why}; the operator is asked"
                ));
                RecoveryMode::Ask
            }
            (Some(why), false) => {
                return Err(format!(
                    "recovery.mode = auto does not keep the repair of {path} without the operator ({why}), and no operator gives a word on repairs: not offered"
                ))
            }
        };
        if asked == RecoveryMode::Auto {
            self.warn(format!(
                "recovery.mode = auto: the repair of {path} (tree v{version}) is taken without asking"
            ));
            return Ok((RepairChoice::Keep, "auto", None));
        }
        if let Some(c) = said {
            self.warn(format!(
                "repair round {round}: the operator's recorded word on tree v{version} stands; nothing is asked again"
            ));
            return Ok((c, "operator", None));
        }
        let (old, new) = (xml_lines(&failed.xml), xml_lines(&offer.proposal));
        // The one judgement of risk every frontend asks its second word by.
        let caution = super::diff::caution(
            &super::diff::diff(&old, &new),
            offer.estimate_old,
            offer.estimate_new,
        );
        let review = RepairReview {
            round,
            failure: failed.summary.clone(),
            path: path.clone(),
            old,
            new,
            estimate_old: offer.estimate_old,
            estimate_new: offer.estimate_new,
            version,
            tree: offer.path.display().to_string(),
            caution: caution.clone(),
        };
        let choice = self
            .operator
            .decide_repair(&review)
            .map_err(|e| format!("operator: {e}"))?;
        Ok((choice, "operator", caution))
    }

    /// The running tree with the failed step replaced by `proposal`, checked
    /// against the vocabulary; with its text.
    fn spliced(
        &self,
        proposal: &str,
        at: Span,
        vocabulary: &crate::dialogue::planner::Vocabulary,
    ) -> Result<(Document, String), String> {
        let repair =
            crate::bt::parse_document(proposal, "repair.xml").map_err(|e| e.to_string())?;
        let node = splice::proposed(&repair).map_err(|e| e.to_string())?;
        let doc = splice::replace_at(&self.doc, at, node).map_err(|e| e.to_string())?;
        let text = crate::bt::xml_write::write_document(
            &doc,
            crate::bt::xml_write::WriteOptions {
                btcpp: true,
                ..Default::default()
            },
        );
        let errors = check_tree(&text, vocabulary);
        if !errors.is_empty() {
            return Err(format!(
                "the repaired tree does not validate: {}",
                errors.join("; ")
            ));
        }
        let doc = crate::bt::parse_document(&text, &self.doc.file).map_err(|e| e.to_string())?;
        Ok((doc, text))
    }
}

/// A camera frame as a JPEG image part of the planner's request.
fn image_part(i: &crate::exec::recovery::ImageRef) -> Option<crate::llm::Part> {
    use base64::Engine as _;
    let jpeg = crate::exec::observe::jpeg(i.width, i.height, !i.rgb, &i.pixels)
        .map_err(|e| {
            tracing::warn!(
                "recovery: the {} frame of {} is not sent: {e}",
                i.phase,
                i.camera
            )
        })
        .ok()?;
    Some(crate::llm::Part::Image {
        mime: "image/jpeg".into(),
        base64: base64::engine::general_purpose::STANDARD.encode(jpeg),
    })
}

/// A recorded `RECOVERY_DECIDED` as the operator's choice (`declined` is the
/// console's, not a choice).
fn recorded_choice(decision: &str, why: Option<&str>) -> Option<RepairChoice> {
    match decision {
        "accept" => Some(RepairChoice::Keep),
        "stop" => Some(RepairChoice::Stop),
        "edit" => Some(RepairChoice::Note(why.unwrap_or_default().to_string())),
        _ => None,
    }
}

fn xml_lines(xml: &str) -> Vec<String> {
    let doc = crate::bt::parse_document(xml, "repair.xml").ok();
    let node = doc.as_ref().and_then(|d| splice::proposed(d).ok());
    match node {
        Some(n) => {
            let text = splice::as_document(&n, "T");
            // The subtree's own lines: between the BehaviorTree tags.
            text.lines()
                .filter(|l| {
                    let t = l.trim();
                    !(t.starts_with("<?xml")
                        || t.starts_with("<root")
                        || t.starts_with("</root")
                        || t.starts_with("<BehaviorTree")
                        || t.starts_with("</BehaviorTree"))
                })
                .map(|l| l.strip_prefix("    ").unwrap_or(l).to_string())
                .collect()
        }
        None => xml.lines().map(str::to_string).collect(),
    }
}
