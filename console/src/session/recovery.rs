//! Recovery rounds: when a step of the running tree fails for good, the
//! planner proposes a replacement for that step from the failure's context,
//! the proposal goes through the same validation, questions, expert cascade
//! and operator as planning (a round of turns of its own, with ρ), the
//! operator keeps it, asks for another round with a note, or stops, and the
//! executor swaps it in where the run stood.

use super::event::SessionEvent;
use super::operators::{RepairChoice, RepairReview, SessionOperator};
use super::services::Services;
use crate::bt::engine::{build_tree, BuildOptions};
use crate::bt::{splice, Document, Span};
use crate::dialogue::planner::{check_tree, Failure, Scope};
use crate::dialogue::run::{Decision, Dialogue, Limits, Operator, Outcome, Start};
use crate::dialogue::{Answered, Question};
use crate::exec::recovery::{FailureContext, Recovery, RecoveryDecision};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// `[recovery] mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum RecoveryMode {
    /// The planner proposes, the operator decides.
    #[default]
    Ask,
    /// The planner's repair is taken when it validates and its estimate
    /// passes; the operator is told.
    Auto,
    /// No repair: the staff fallback runs (the paper's behaviour).
    Off,
}

/// `[recovery]` of a session file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoverySettings {
    pub mode: RecoveryMode,
    /// Repairs per run.
    pub max_repairs: u32,
    /// Repairs per failing action in a run.
    pub max_per_node: u32,
    /// Seconds the round may take (the planner's repair, its questions and
    /// the experts' answers; the operator's own time not counted); over it,
    /// the repair is not offered.
    pub budget_s: f64,
    /// Send the camera frames the checkers judged the last attempt on with
    /// the repair prompt (JPEG), for a planner model that reads images.
    pub images: bool,
}

impl Default for RecoverySettings {
    fn default() -> Self {
        RecoverySettings {
            mode: RecoveryMode::Ask,
            max_repairs: 2,
            max_per_node: 1,
            budget_s: 300.0,
            images: false,
        }
    }
}

/// Bounds of `[recovery]`'s numbers: a run is not a planning session.
const MAX_REPAIRS: u32 = 20;
const BUDGET_S: std::ops::RangeInclusive<f64> = 1.0..=3600.0;
/// Camera frames a repair prompt carries at most (a robot's cameras, before
/// and after), so a plugin's many frames do not make the request huge.
const MAX_IMAGES: usize = 8;
/// Rounds an operator may ask for with a note on one failure.
const MAX_NOTES: u32 = 3;
/// A recovery round's turns are numbered from this times the round, apart
/// from the planning's (which stay far below it).
pub const ROUND_TURNS: u32 = 1000;

impl RecoverySettings {
    pub fn check(&self) -> Result<(), String> {
        if self.max_repairs > MAX_REPAIRS || self.max_per_node > MAX_REPAIRS {
            return Err(format!(
                "[recovery] max_repairs and max_per_node: at most {MAX_REPAIRS} (got {} and {})",
                self.max_repairs, self.max_per_node
            ));
        }
        if !BUDGET_S.contains(&self.budget_s) {
            return Err(format!(
                "[recovery] budget_s: {} is not in [{}, {}] seconds",
                moa_plugin_api::diagnostics::number(self.budget_s),
                BUDGET_S.start(),
                BUDGET_S.end()
            ));
        }
        Ok(())
    }
}

/// A recovery for one execution of a session: the runner's planner, experts
/// and store, and the session's operator.
pub(super) struct SessionRecovery<'r> {
    pub svc: &'r Services,
    pub operator: &'r mut dyn SessionOperator,
    pub settings: RecoverySettings,
    /// The running tree as a document (the last repair's once one was kept).
    pub doc: Document,
    /// Recovery rounds of the session before this run's.
    pub rounds_before: u32,
    pub repairs: u32,
    pub per_node: BTreeMap<String, u32>,
    pending: Option<FailureContext>,
    /// The outcome record the estimate's rates may come from.
    record: Option<std::path::PathBuf>,
}

impl<'r> SessionRecovery<'r> {
    pub fn new(
        svc: &'r Services,
        operator: &'r mut dyn SessionOperator,
        doc: Document,
        rounds_before: u32,
        record: Option<std::path::PathBuf>,
    ) -> Self {
        SessionRecovery {
            svc,
            operator,
            settings: svc.config.recovery.clone(),
            doc,
            rounds_before,
            repairs: 0,
            per_node: BTreeMap::new(),
            pending: None,
            record,
        }
    }

    /// Rounds this run began (kept or not).
    pub fn rounds(&self) -> u32 {
        self.repairs
    }

    fn warn(&self, message: String) {
        tracing::info!("recovery: {message}");
        self.svc.bus.emit(super::Event::warning(None, message));
    }

    fn decided(&self, round: u32, decision: &str, version: u32, by: &str, why: Option<String>) {
        let event = SessionEvent::RecoveryDecided {
            round,
            decision: decision.to_string(),
            version,
            by: by.to_string(),
            why,
        };
        if let Err(e) = self.svc.durable(event) {
            tracing::error!("recovery: {e}");
        }
    }

    /// The whole round: proposal, questions, the operator's word.
    fn round(&mut self, failure: FailureContext) -> RecoveryDecision {
        // Counted from 0; `begin` has counted this run's round already.
        let round = self.rounds_before + self.repairs.saturating_sub(1);
        match self.propose(round, &failure) {
            Ok(d) => d,
            // Stopped meanwhile: the run stops, as the operator asked.
            Err(_) if self.svc.cancel.is_cancelled() => {
                let why = "the session was stopped during the round".to_string();
                self.decided(round, "stop", 0, "operator", Some(why));
                RecoveryDecision::Stop
            }
            Err(why) => {
                // The reason is said once, in RECOVERY_DECIDED.
                self.decided(round, "declined", 0, "console", Some(why));
                RecoveryDecision::Decline {
                    why: "no repair was kept".into(),
                }
            }
        }
    }

    fn propose(
        &mut self,
        round: u32,
        failure: &FailureContext,
    ) -> Result<RecoveryDecision, String> {
        let svc = self.svc;
        if svc.config.planner.is_none() {
            return Err("no [planner] in the session: nothing can repair the plan".into());
        }
        let text = |e: super::runner::SessionError| e.to_string();
        let (kit, mut experts) = svc.planning().map_err(text)?;
        let vocabulary = &kit.vocabulary;
        let instruction = svc.opened().map_err(text)?.instruction.clone();
        let at = Span::new(failure.line, failure.col);
        let failed = splice::node_at(&self.doc, at)
            .ok_or_else(|| format!("the failed step {} is not in the main tree", failure.path))?
            .clone();
        let failed_xml = splice::as_document(&failed, "Failed");
        let tree_xml = crate::bt::xml_write::write_document(
            &self.doc,
            crate::bt::xml_write::WriteOptions::default(),
        );
        let attempts = failure.attempt_lines();
        let summary = failure.summary();
        let blackboard: Vec<(String, String)> = failure
            .blackboard
            .iter()
            .map(|(k, v)| (k.clone(), v.clone().unwrap_or_default()))
            .collect();
        let failure_notes = Failure {
            path: &failure.path,
            summary: &summary,
            attempts: attempts.clone(),
            succeeded: &failure.succeeded,
            blackboard,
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
        };
        let planner = kit.planner(Scope::Repair);
        let started = Instant::now();
        let budget = Duration::from_secs_f64(self.settings.budget_s);
        // The operator's own time is not the planner's.
        let mut waited = Duration::ZERO;
        let over = |waited: Duration| -> Result<(), String> {
            if started.elapsed().saturating_sub(waited) > budget {
                return Err(format!(
                    "the repair round took longer than [recovery] budget_s = {}: not offered",
                    moa_plugin_api::diagnostics::number(self.settings.budget_s)
                ));
            }
            Ok(())
        };
        let first_turn = ROUND_TURNS * (round + 1);
        let (mut proposal, repairs) = planner
            .repair_failure(
                &instruction,
                &tree_xml,
                &failed_xml,
                &failure_notes,
                &mut |_, _| {},
            )
            .map_err(|e| format!("the planner could not repair {}: {e}", failure.path))?;
        over(waited)?;
        let task = format!("{instruction} (repairing {}: {summary})", failure.path);
        // A session resumed after a crash: the operator's words on this round
        // stand for the same proposals.
        let recorded = svc.recorded_repair_words(round);
        let mut note: Option<String> = None;
        for notes in 0..=MAX_NOTES {
            over(waited)?;
            let turn0 = first_turn + notes * (ROUND_TURNS / (MAX_NOTES + 1));
            let mut journal = svc.journal();
            let mut op = RoundOperator {
                inner: &mut *self.operator,
                note: note.take(),
                waited: &mut waited,
            };
            let outcome = Dialogue {
                planner,
                experts: &mut experts,
                operator: &mut op,
                journal: &mut journal,
                instruction: &task,
                limits: Limits {
                    max_turns: kit.settings.max_turns,
                },
                cancel: svc.cancel.clone(),
                start: Start::Given {
                    tree: proposal.clone(),
                    repairs: if notes == 0 { repairs } else { 0 },
                    first_turn: turn0,
                },
            }
            .run()
            .map_err(|e| format!("the recovery round stopped: {e}"))?;
            proposal = match outcome {
                Outcome::Done { tree, .. } | Outcome::TurnCap { tree, .. } => tree,
                Outcome::NeedOperator { questions, .. } => {
                    return Err(format!(
                        "the repair has {} question{} nobody could answer now",
                        questions.len(),
                        if questions.len() == 1 { "" } else { "s" }
                    ))
                }
            };
            over(waited)?;
            let (new_doc, text) = self.spliced(&proposal, at, vocabulary)?;
            let version = svc.record_repaired_tree(turn0, &text)?;
            let path = svc.tree_path(version);
            let new_doc = Document {
                file: path.display().to_string(),
                ..new_doc
            };
            let (old_p, new_p) = (
                svc.estimate_doc(&self.doc, self.record.as_deref()),
                svc.estimate_doc(&new_doc, self.record.as_deref()),
            );
            let min = svc.config.bindings.exec.min_estimate;
            if let Some(p) = new_p.filter(|p| *p < min) {
                return Err(format!(
                    "the repaired tree's estimate {p:.2} is below exec.min_estimate {min:.2}: not offered"
                ));
            }
            let said = recorded
                .get(notes as usize)
                .filter(|(v, _, _)| *v == version)
                .and_then(|(_, d, why)| recorded_choice(d, why.as_deref()));
            // Auto mode keeps only what keeps the failed step's own work.
            let refusal = match self.settings.mode {
                RecoveryMode::Auto => crate::bt::parse_document(&proposal, "repair.xml")
                    .ok()
                    .and_then(|d| splice::proposed(&d).ok())
                    .map_or(Some("it does not read".to_string()), |node| {
                        auto_refusal(&failed, &node, vocabulary)
                    }),
                _ => None,
            };
            let asked = match (&refusal, self.operator.decides_repairs()) {
                (None, _) => self.settings.mode,
                (Some(why), true) => {
                    self.warn(format!(
                        "recovery.mode = auto does not keep the repair of {} (tree v{version}) without the operator: {why}; the operator is asked",
                        failure.path
                    ));
                    RecoveryMode::Ask
                }
                (Some(why), false) => {
                    return Err(format!(
                        "recovery.mode = auto does not keep the repair of {} without the operator ({why}), and no operator gives a word on repairs: not offered",
                        failure.path
                    ))
                }
            };
            let choice = match (asked, said) {
                (RecoveryMode::Auto, _) => {
                    self.warn(format!(
                        "recovery.mode = auto: the repair of {} (tree v{version}) is taken without asking",
                        failure.path
                    ));
                    RepairChoice::Keep
                }
                (_, Some(c)) => {
                    self.warn(format!(
                        "repair round {}: the operator's recorded word on tree v{version} stands; nothing is asked again",
                        round + 1
                    ));
                    c
                }
                _ => self
                    .operator
                    .decide_repair(&RepairReview {
                        round,
                        failure: summary.clone(),
                        path: failure.path.clone(),
                        old: xml_lines(&failed_xml),
                        new: xml_lines(&proposal),
                        estimate_old: old_p,
                        estimate_new: new_p,
                        version,
                        tree: path.display().to_string(),
                    })
                    .map_err(|e| format!("operator: {e}"))?,
            };
            let by = if asked == RecoveryMode::Auto {
                "auto"
            } else {
                "operator"
            };
            match choice {
                RepairChoice::Keep => {
                    self.decided(round, "accept", version, by, None);
                    self.doc = new_doc.clone();
                    return Ok(RecoveryDecision::Swap {
                        doc: Box::new(new_doc),
                        version,
                    });
                }
                RepairChoice::Stop => {
                    self.decided(round, "stop", version, by, None);
                    return Ok(RecoveryDecision::Stop);
                }
                RepairChoice::Note(n) if notes < MAX_NOTES => {
                    self.decided(round, "edit", version, by, Some(n.clone()));
                    note = Some(n);
                }
                RepairChoice::Note(_) => {
                    return Err(format!(
                        "{MAX_NOTES} rounds with a note on one failure: the staff fallback runs"
                    ))
                }
            }
        }
        Err("no repair was kept".into())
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

impl Recovery for SessionRecovery<'_> {
    fn begin(&mut self, failure: &FailureContext, _tree_file: &str) -> bool {
        if self.settings.mode == RecoveryMode::Off {
            return false;
        }
        let next = self.rounds_before + self.repairs;
        if self.settings.mode == RecoveryMode::Ask
            && !self.operator.decides_repairs()
            && self.svc.recorded_repair_words(next).is_empty()
        {
            self.warn(format!(
                "{}: no repair is asked for (the answers file has no [recovery] decision): the staff fallback runs",
                failure.summary()
            ));
            return false;
        }
        if self.repairs >= self.settings.max_repairs {
            self.warn(format!(
                "{}: no repair (recovery.max_repairs = {} this run): the staff fallback runs",
                failure.summary(),
                self.settings.max_repairs
            ));
            return false;
        }
        let node = failure
            .failed_action
            .clone()
            .unwrap_or_else(|| failure.path.clone());
        let done = self.per_node.get(&node).copied().unwrap_or(0);
        if done >= self.settings.max_per_node {
            self.warn(format!(
                "{}: no repair ({node} was repaired {done} time{} already, recovery.max_per_node = {}): the staff fallback runs",
                failure.summary(),
                if done == 1 { "" } else { "s" },
                self.settings.max_per_node
            ));
            return false;
        }
        *self.per_node.entry(node).or_default() += 1;
        self.repairs += 1;
        self.pending = Some(failure.clone());
        true
    }

    fn poll(&mut self, _wait: Duration) -> Option<RecoveryDecision> {
        let failure = self.pending.take()?;
        Some(self.round(failure))
    }
}

/// The session's operator for a recovery round: its answers and
/// confirmations; its word on the proposal comes after the round
/// (`decide_repair`), so the round's review only carries a note given there.
struct RoundOperator<'o> {
    inner: &'o mut dyn SessionOperator,
    note: Option<String>,
    /// Time spent waiting for the operator, which the round's budget leaves out.
    waited: &'o mut Duration,
}

impl RoundOperator<'_> {
    fn timed<T>(&mut self, ask: impl FnOnce(&mut dyn SessionOperator) -> T) -> T {
        let t0 = Instant::now();
        let r = ask(&mut *self.inner);
        *self.waited += t0.elapsed();
        r
    }
}

impl Operator for RoundOperator<'_> {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        self.timed(|o| o.answer(turn, q))
    }
    fn answer_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        self.timed(|o| o.answer_batch(turn, questions))
    }
    fn answer_batch_live(
        &mut self,
        turn: u32,
        questions: &[Question],
        commit: &mut dyn FnMut(usize, &str) -> Result<(), String>,
    ) -> Result<Vec<Option<String>>, String> {
        self.timed(|o| o.answer_batch_live(turn, questions, commit))
    }
    fn review_tree(&mut self, _turn: u32, _tree: &str) -> Result<Option<String>, String> {
        Ok(self.note.take())
    }
    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        self.timed(|o| o.confirm(turn, proxies))
    }
}

/// Why `mode = "auto"` does not keep `repair` of `failed` without the
/// operator, if it does not: it would drop an action or a condition of the
/// failed step (the one that failed, or the check that verifies it), or make a
/// result constant (a node that always succeeds or fails, forces a result, or
/// decides by a script).
pub fn auto_refusal(
    failed: &crate::bt::model::Node,
    repair: &crate::bt::model::Node,
    vocabulary: &crate::dialogue::planner::Vocabulary,
) -> Option<String> {
    use crate::bt::model::Node;
    fn walk<'n>(n: &'n Node, out: &mut Vec<&'n Node>) {
        // The planner's trees are shallow; the validator bounds their depth.
        out.push(n);
        for c in &n.children {
            walk(c, out);
        }
    }
    let (mut old, mut new) = (Vec::new(), Vec::new());
    walk(failed, &mut old);
    walk(repair, &mut new);
    let leaf = |n: &Node| vocabulary.action(&n.id).is_some() || vocabulary.has_condition(&n.id);
    let mut dropped: Vec<&str> = old
        .iter()
        .filter(|n| leaf(n) && !new.iter().any(|m| m.id == n.id))
        .map(|n| n.id.as_str())
        .collect();
    dropped.dedup();
    if !dropped.is_empty() {
        return Some(format!(
            "it drops {} of the failed step",
            dropped.join(", ")
        ));
    }
    const CONSTANT: [&str; 7] = [
        "AlwaysSuccess",
        "AlwaysFailure",
        "ForceSuccess",
        "ForceFailure",
        "ScriptCondition",
        "Script",
        "SetBlackboard",
    ];
    const DECIDING: [&str; 4] = ["_successIf", "_failureIf", "_skipIf", "_while"];
    for n in &new {
        let had = |f: &dyn Fn(&&Node) -> bool| old.iter().any(f);
        if CONSTANT.contains(&n.id.as_str()) && !had(&|m| m.id == n.id) {
            return Some(format!(
                "it adds a {} (a result not made by the robot)",
                n.id
            ));
        }
        if let Some(a) = n.attrs.iter().find(|a| DECIDING.contains(&a.key.as_str())) {
            if !had(&|m| m.attr(&a.key).is_some()) {
                return Some(format!(
                    "it gives {} a {} script (a result not made by the robot)",
                    n.id, a.key
                ));
            }
        }
    }
    None
}

/// Builds `doc` with inert leaves, for its horizon estimate.
pub(super) fn inert_tree(doc: &Document) -> Option<crate::bt::engine::Tree> {
    let mut f = crate::bt::dry_run::ScriptedFactory::new(Vec::new());
    build_tree(doc, &mut f, BuildOptions::default())
        .ok()
        .map(|(t, _)| t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn node(xml: &str) -> crate::bt::model::Node {
        let doc = crate::bt::parse_document(
            &format!(r#"<root BTCPP_format="4"><BehaviorTree ID="R">{xml}</BehaviorTree></root>"#),
            "r.xml",
        )
        .unwrap();
        splice::proposed(&doc).unwrap()
    }

    fn vocabulary() -> crate::dialogue::planner::Vocabulary {
        super::super::config::SessionConfig::parse(
            "[vocabulary.actions]\nPutOneBananaInBlender = \"b\"\nPutOneKiwiInBlender = \"k\"\n[vocabulary.conditions]\nIsBananaInBlender = \"b\"\nIsKiwiInBlender = \"k\"\n",
            "s.toml",
        )
        .unwrap()
        .planner_vocabulary()
        .unwrap()
    }

    #[test]
    fn auto_mode_keeps_only_a_repair_that_keeps_the_failed_steps_own_work() {
        let v = vocabulary();
        let failed = node(
            r#"<RetryUntilSuccessful num_attempts="3"><Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence></RetryUntilSuccessful>"#,
        );
        // More attempts at the same action, verified the same way: kept.
        let more = node(
            r#"<RetryUntilSuccessful num_attempts="5"><Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence></RetryUntilSuccessful>"#,
        );
        assert_eq!(auto_refusal(&failed, &more, &v), None);
        for (repair, why) in [
            (
                r#"<Sequence><Action ID="PutOneKiwiInBlender"/><Condition ID="IsKiwiInBlender"/></Sequence>"#,
                "drops PutOneBananaInBlender",
            ),
            (
                r#"<Sequence><Action ID="PutOneBananaInBlender"/></Sequence>"#,
                "drops IsBananaInBlender",
            ),
            (
                r#"<Sequence><Action ID="PutOneBananaInBlender"/><ForceSuccess><Condition ID="IsBananaInBlender"/></ForceSuccess></Sequence>"#,
                "adds a ForceSuccess",
            ),
            (
                r#"<Sequence><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender" _successIf="true"/></Sequence>"#,
                "_successIf",
            ),
            (
                r#"<Sequence><AlwaysSuccess/><Action ID="PutOneBananaInBlender"/><Condition ID="IsBananaInBlender"/></Sequence>"#,
                "adds a AlwaysSuccess",
            ),
        ] {
            let got = auto_refusal(&failed, &node(repair), &v).unwrap_or_default();
            assert!(got.contains(why), "{repair}: {got}");
        }
    }

    fn settings(toml_text: &str) -> Result<(), String> {
        let s: RecoverySettings = toml::from_str(toml_text).map_err(|e| e.to_string())?;
        s.check()
    }

    #[test]
    fn the_bounds_of_recovery_are_checked_where_they_are_read() {
        assert_eq!(settings(""), Ok(()), "the defaults");
        assert_eq!(
            settings("mode = \"auto\"\nimages = true\nbudget_s = 3600"),
            Ok(())
        );
        let e = settings("max_repairs = 21").unwrap_err();
        assert!(
            e.contains("[recovery] max_repairs and max_per_node: at most 20 (got 21 and 1)"),
            "{e}"
        );
        let e = settings("max_per_node = 1000000").unwrap_err();
        assert!(e.contains("at most 20"), "{e}");
        for bad in ["0", "0.5", "3601", "nan", "inf", "-1"] {
            let e = settings(&format!("budget_s = {bad}")).unwrap_err();
            assert!(e.starts_with("[recovery] budget_s: "), "{bad}: {e}");
        }
        let e = settings("mode = \"sometimes\"").unwrap_err();
        assert!(e.contains("sometimes"), "{e}");
        let e = settings("decision = \"accept\"").unwrap_err();
        assert!(
            e.contains("decision"),
            "an answers-file key in a session file: {e}"
        );
    }
}
