//! Operators without a screen: an answers file, JSON lines on stdin, and a
//! recorded session's answers (replay). Each also gives its word on the tree
//! before it runs, and on restarting an execution that was interrupted.

use super::bus::Bus;
use super::event::SessionEvent;
use super::store::Store;
use crate::dialogue::events::{DialogueEvent, ProxyAnswer};
use crate::dialogue::questions::normalize_label;
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{AnswerStatus, Answered, Question};
use moa_plugin_api::diagnostics::printable;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::io::{BufRead, Read};
use std::sync::Arc;

/// What the operator is asked before the robot moves.
#[derive(Debug, Clone)]
pub struct TreeReview {
    pub version: u32,
    pub path: String,
    /// End-to-end estimate, when success rates are known.
    pub estimate: Option<f64>,
    /// The estimate is below `exec.min_estimate`: accepting means running anyway.
    pub below_estimate: bool,
}

/// What the operator is shown when a recovery round proposes a repair.
#[derive(Debug, Clone)]
pub struct RepairReview {
    pub round: u32,
    /// What failed, how often, why (one line).
    pub failure: String,
    /// The failed step's path in the running tree.
    pub path: String,
    /// The failed step's subtree and its proposed replacement, as XML lines.
    pub old: Vec<String>,
    pub new: Vec<String>,
    /// Horizon estimates of the running tree and of the repaired one.
    pub estimate_old: Option<f64>,
    pub estimate_new: Option<f64>,
    /// The repaired tree's version and file.
    pub version: u32,
    pub tree: String,
}

/// The operator's word on a repair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RepairChoice {
    /// Swap it in and go on.
    Keep,
    /// Another round, with this note for the planner.
    Note(String),
    /// Stop the run.
    Stop,
}

/// A run of the session that did not end (stopped, or the process ended), as
/// the operator is asked about it when the session is resumed.
#[derive(Debug, Clone, PartialEq)]
pub struct StoppedRun {
    pub session: String,
    /// What was done, one line ("stopped at 10.8 s in PutOneStrawberryInBlender,
    /// cycle 2 of 2; verified so far: IsStrawberryInBlender ×1").
    pub summary: String,
    /// Why it cannot go on from where it stopped (only a restart can run it).
    pub cannot_continue: Option<String>,
    /// The tree it ran: its version, XML and file.
    pub tree: Option<(u32, String, String)>,
}

/// The operator's word on a run that did not end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResumeChoice {
    /// Go on from where it stopped: finished steps stay done.
    Continue,
    /// Run the tree again from its first step.
    Restart,
    /// Neither: the session stays as it is, resumable.
    Leave,
}

impl ResumeChoice {
    pub fn as_str(self) -> &'static str {
        match self {
            ResumeChoice::Continue => "continue",
            ResumeChoice::Restart => "restart",
            ResumeChoice::Leave => "leave",
        }
    }
}

/// The operator of a whole session (`run`): the dialogue's operator, plus its
/// word on the tree, on re-running an interrupted execution and on a repair.
pub trait SessionOperator: Operator {
    fn accept_tree(&mut self, review: &TreeReview) -> Result<bool, String>;
    /// A run of the session did not end: go on from its stop, run it again
    /// from the first step, or leave it?
    fn resume_run(&mut self, run: &StoppedRun) -> Result<ResumeChoice, String>;
    /// Whether this operator gives a word on repairs (an answers file
    /// without `[recovery]` does not: the staff fallback runs).
    fn decides_repairs(&self) -> bool {
        true
    }
    /// A recovery round's repair: keep it, another round with a note, or stop.
    fn decide_repair(&mut self, review: &RepairReview) -> Result<RepairChoice, String>;
}

/// `[answers]`: a question label or a text fragment → the answer.
/// `[proxy]`: a label → "accept", "reject" or "edit: new text" (default accept).
/// `[run]`: the operator's word on the tree (`accept`, default true), on running a
/// tree below `exec.min_estimate` (`run_below_estimate`, default false) and on
/// a run that did not end: go on from its stop (`continue`, default false) or
/// run it again from the first step (`restart`, default false).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AnswersFile {
    #[serde(default)]
    pub answers: BTreeMap<String, String>,
    #[serde(default)]
    pub proxy: BTreeMap<String, String>,
    #[serde(default)]
    pub run: RunAnswers,
    /// `[recovery]`: the word on every repair (`decision`), and a note for
    /// one more round on the first one (`note`).
    pub recovery: Option<RecoveryAnswers>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct RecoveryAnswers {
    pub decision: RecoveryWord,
    #[serde(default)]
    pub note: Option<String>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RecoveryWord {
    Accept,
    Stop,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunAnswers {
    pub accept: bool,
    pub run_below_estimate: bool,
    pub restart: bool,
    #[serde(rename = "continue")]
    pub go_on: bool,
}

impl Default for RunAnswers {
    fn default() -> Self {
        RunAnswers {
            accept: true,
            run_below_estimate: false,
            restart: false,
            go_on: false,
        }
    }
}

impl RunAnswers {
    /// `[run]`'s word on a run that did not end.
    pub fn resume_choice(&self, run: &StoppedRun) -> Result<ResumeChoice, String> {
        match (self.go_on, self.restart) {
            (true, true) => Err("the answers' [run] says both continue = true and restart = true: give one (continue goes on from the stop, restart runs the tree from its first step)".into()),
            (true, false) => match &run.cannot_continue {
                Some(why) => Err(format!(
                    "the answers' [run] says continue = true, but session {}'s run cannot go on from its stop: {why}; restart = true runs it from the first step",
                    run.session
                )),
                None => Ok(ResumeChoice::Continue),
            },
            (false, true) => Ok(ResumeChoice::Restart),
            (false, false) => Ok(ResumeChoice::Leave),
        }
    }
}

pub fn decision(s: &str) -> Result<Decision, String> {
    match s.trim() {
        "accept" => Ok(Decision::Accept),
        "reject" => Ok(Decision::Reject),
        other => match other.strip_prefix("edit:") {
            Some(t) => Ok(Decision::Edit(t.trim().to_string())),
            None => Err(format!(
                "proxy decision `{other}`: use accept, reject or \"edit: new text\""
            )),
        },
    }
}

pub struct FileOperator(pub AnswersFile);

impl FileOperator {
    pub fn load(path: &str) -> Result<FileOperator, String> {
        let text =
            crate::input::read_text(std::path::Path::new(path)).map_err(|e| e.to_string())?;
        toml::from_str(&text).map(FileOperator).map_err(|e| {
            format!(
                "not an answers file: {}",
                crate::input::toml_error(&text, path, &e)
            )
        })
    }
}

impl FileOperator {
    /// The entry that answers `q`: its label, a fragment of its text, or `"*"`.
    fn entry(&self, q: &Question) -> Option<(&String, &String)> {
        if let Some(kv) = self.0.answers.get_key_value(&q.label) {
            return Some(kv);
        }
        let text = q.text.to_lowercase();
        let by_text = self.0.answers.iter().find(|(k, _)| {
            k.as_str() != "*" && normalize_label(k).is_none() && text.contains(&k.to_lowercase())
        });
        // `"*"` answers whatever nothing else matched.
        by_text.or_else(|| self.0.answers.get_key_value("*"))
    }
}

impl Operator for FileOperator {
    fn answer(&mut self, _turn: u32, q: &Question) -> Result<Option<String>, String> {
        let Some((key, answer)) = self.entry(q) else {
            return Ok(None);
        };
        // Refused here, before the planner reads a value the vocabulary does not have.
        if let Some(Err(why)) = q.allowed.as_ref().map(|a| a.check(answer)) {
            return Err(format!(
                "answers file: [answers] {key:?} = {answer:?} does not answer {} ({:?}): {why}; allowed: {}",
                q.label,
                q.text,
                q.allowed.as_ref().map(|a| a.hint()).unwrap_or_default()
            ));
        }
        Ok(Some(answer.clone()))
    }

    fn confirm(&mut self, _turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        proxies
            .iter()
            .map(|p| match self.0.proxy.get(&p.question.label) {
                Some(d) => decision(d),
                None => Ok(Decision::Accept),
            })
            .collect()
    }
}

impl SessionOperator for FileOperator {
    fn accept_tree(&mut self, review: &TreeReview) -> Result<bool, String> {
        Ok(self.0.run.accept && (!review.below_estimate || self.0.run.run_below_estimate))
    }

    fn resume_run(&mut self, run: &StoppedRun) -> Result<ResumeChoice, String> {
        self.0.run.resume_choice(run)
    }

    fn decides_repairs(&self) -> bool {
        self.0.recovery.is_some()
    }

    fn decide_repair(&mut self, _review: &RepairReview) -> Result<RepairChoice, String> {
        let Some(r) = self.0.recovery.as_mut() else {
            return Err("the answers file has no [recovery] decision".into());
        };
        if let Some(note) = r.note.take().filter(|n| !n.trim().is_empty()) {
            return Ok(RepairChoice::Note(note));
        }
        Ok(match r.decision {
            RecoveryWord::Accept => RepairChoice::Keep,
            RecoveryWord::Stop => RepairChoice::Stop,
        })
    }
}

/// Questions out as JSON-line events (ASK, CONFIRM, ACCEPT_TREE, ASK_RESTART),
/// answers in as JSON lines on stdin.
pub struct StdinOperator {
    pub bus: Arc<Bus>,
}

/// The longest line an operator's answer may be on stdin (an answer is a few
/// words; a line without end, `/dev/zero`, is refused, not buffered).
pub const MAX_LINE_BYTES: u64 = 1 << 20;

fn read_json_line() -> Result<serde_json::Value, String> {
    read_json_line_from(&mut std::io::stdin().lock())
}

fn read_json_line_from(input: &mut impl BufRead) -> Result<serde_json::Value, String> {
    let mut line = Vec::new();
    let n = input
        .take(MAX_LINE_BYTES + 1)
        .read_until(b'\n', &mut line)
        .map_err(|e| format!("stdin: {e}"))?;
    if n == 0 {
        return Err("stdin ended while an answer was expected".into());
    }
    if n as u64 > MAX_LINE_BYTES {
        return Err(format!(
            "stdin: a line is over {} KiB; an answer is one JSON line",
            MAX_LINE_BYTES >> 10
        ));
    }
    let line = String::from_utf8_lossy(&line);
    serde_json::from_str(&line).map_err(|e| {
        format!(
            "not a JSON line ({e}): {}",
            moa_plugin_api::diagnostics::cut(&printable(line.trim()), 200)
        )
    })
}

/// Answers outside what a question allows that stdin may send before the
/// session gives up on it (a script that repeats itself does not loop forever).
const MAX_REFUSALS: u32 = 3;

impl Operator for StdinOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        for refusals in 0.. {
            self.bus.emit(DialogueEvent::Ask {
                turn,
                label: q.label.clone(),
                text: q.text.clone(),
                allowed: q.allowed.clone(),
            });
            let v = read_json_line()?;
            if v["label"] != q.label.as_str() {
                return Err(format!("expected the answer to {}, got {v}", q.label));
            }
            let Some(text) = v["text"].as_str() else {
                return Ok(None);
            };
            match q.allowed.as_ref().map(|a| a.check(text)) {
                Some(Err(why)) if refusals < MAX_REFUSALS => {
                    self.bus.emit(crate::session::Event::warning(
                        Some(turn),
                        format!("{}: answer refused: {why}; asked again", q.label),
                    ))
                }
                Some(Err(why)) => {
                    return Err(format!(
                        "{}: {} answers refused in a row, the last: {why}",
                        q.label,
                        MAX_REFUSALS + 1
                    ))
                }
                _ => return Ok(Some(text.to_string())),
            };
        }
        unreachable!("the loop returns")
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        self.bus.emit(DialogueEvent::Confirm {
            turn,
            answers: proxies.iter().map(ProxyAnswer::from).collect(),
        });
        let v = read_json_line()?;
        if v["accept"] == "all" {
            return Ok(vec![Decision::Accept; proxies.len()]);
        }
        let d = &v["decisions"];
        proxies
            .iter()
            .map(|p| match &d[p.question.label.as_str()] {
                serde_json::Value::Null => Ok(Decision::Accept),
                serde_json::Value::String(s) => decision(s),
                other => match other["edit"].as_str() {
                    Some(t) => Ok(Decision::Edit(t.to_string())),
                    None => Err(format!("decision for {}: {other}", p.question.label)),
                },
            })
            .collect()
    }
}

fn yes(v: &serde_json::Value, key: &str) -> Result<bool, String> {
    v[key]
        .as_bool()
        .ok_or_else(|| format!("expected {{\"{key}\": true|false}}, got {v}"))
}

impl SessionOperator for StdinOperator {
    fn accept_tree(&mut self, review: &TreeReview) -> Result<bool, String> {
        self.bus.emit(SessionEvent::AcceptTree {
            version: review.version,
            path: review.path.clone(),
            p: review.estimate,
            below_estimate: review.below_estimate,
        });
        yes(&read_json_line()?, "accept")
    }

    fn resume_run(&mut self, run: &StoppedRun) -> Result<ResumeChoice, String> {
        self.bus.emit(SessionEvent::AskRestart {
            session: run.session.clone(),
            done: run.summary.clone(),
            can_continue: run.cannot_continue.is_none(),
            why: run.cannot_continue.clone(),
        });
        resume_choice(&read_json_line()?, run)
    }

    fn decide_repair(&mut self, review: &RepairReview) -> Result<RepairChoice, String> {
        self.bus.emit(SessionEvent::AcceptRepair {
            round: review.round,
            version: review.version,
            path: review.tree.clone(),
            failure: review.failure.clone(),
            p_old: review.estimate_old,
            p_new: review.estimate_new,
        });
        repair_choice(&read_json_line()?)
    }
}

/// `{"resume": "continue" | "restart" | "leave"}`; also `{"continue": true}`
/// and `{"restart": true | false}` (the reply before there was a choice).
fn resume_choice(v: &serde_json::Value, run: &StoppedRun) -> Result<ResumeChoice, String> {
    let choice = match (
        v["resume"].as_str(),
        v["continue"].as_bool(),
        v["restart"].as_bool(),
    ) {
        (Some("continue"), None, None) | (None, Some(true), None) => ResumeChoice::Continue,
        (Some("restart"), None, None) | (None, None, Some(true)) => ResumeChoice::Restart,
        (Some("leave"), None, None) | (None, None, Some(false)) | (None, Some(false), None) => {
            ResumeChoice::Leave
        }
        _ => {
            return Err(format!(
                "expected {{\"resume\": \"continue\" | \"restart\" | \"leave\"}}, got {v}"
            ))
        }
    };
    match (&run.cannot_continue, choice) {
        (Some(why), ResumeChoice::Continue) => Err(format!(
            "the run cannot go on from its stop: {why}; reply {{\"resume\": \"restart\"}} to run it from the first step"
        )),
        _ => Ok(choice),
    }
}

/// `{"recovery": "accept" | "stop"}` or `{"recovery": "edit", "note": "…"}`.
fn repair_choice(v: &serde_json::Value) -> Result<RepairChoice, String> {
    match v["recovery"].as_str() {
        Some("accept") => Ok(RepairChoice::Keep),
        Some("stop") => Ok(RepairChoice::Stop),
        Some("edit") => match v["note"].as_str().filter(|n| !n.trim().is_empty()) {
            Some(n) => Ok(RepairChoice::Note(n.to_string())),
            None => Err(format!(
                "an edit needs a note: {{\"recovery\": \"edit\", \"note\": \"…\"}}, got {v}"
            )),
        },
        _ => Err(format!(
            "expected {{\"recovery\": \"accept\" | \"stop\" | \"edit\"}}, got {v}"
        )),
    }
}

/// The operator of a recorded session: its stored answers and batch decisions.
pub struct RecordedOperator {
    pub store: Arc<Store>,
    pub session: String,
}

impl Operator for RecordedOperator {
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        self.store
            .operator_answer(&self.session, turn, q)
            .map_err(|e| e.to_string())
    }

    fn confirm(&mut self, turn: u32, proxies: &[Answered]) -> Result<Vec<Decision>, String> {
        proxies
            .iter()
            .map(|p| {
                match self
                    .store
                    .proxy_decision(&self.session, turn, p)
                    .map_err(|e| e.to_string())?
                {
                    Some((AnswerStatus::Rejected, _)) => Ok(Decision::Reject),
                    Some((AnswerStatus::Edited, t)) => Ok(Decision::Edit(t)),
                    Some(_) => Ok(Decision::Accept),
                    None => Err(format!(
                        "the recording has no decision on {}'s answer to {} (turn {turn})",
                        p.by.as_str(),
                        p.question.label
                    )),
                }
            })
            .collect()
    }
}

impl SessionOperator for RecordedOperator {
    fn accept_tree(&mut self, _review: &TreeReview) -> Result<bool, String> {
        Err("a replayed session only plans; it does not run the robot".into())
    }

    fn resume_run(&mut self, _run: &StoppedRun) -> Result<ResumeChoice, String> {
        Ok(ResumeChoice::Leave)
    }

    fn decides_repairs(&self) -> bool {
        false
    }

    fn decide_repair(&mut self, _review: &RepairReview) -> Result<RepairChoice, String> {
        Err("a replayed session only plans; it does not run the robot".into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_answer_outside_its_question_is_an_error_naming_the_entry() {
        use crate::dialogue::questions::Allowed;
        let mut op = FileOperator(
            toml::from_str("[answers]\nspeed = \"as fast as it goes\"\n\"*\" = \"Two.\"\n")
                .unwrap(),
        );
        let speed = Question {
            allowed: Some(Allowed::Choice {
                choices: vec!["low".into(), "high".into()],
            }),
            ..Question::new("Q1", "Which blender speed should be used?")
        };
        let e = op.answer(1, &speed).unwrap_err();
        assert_eq!(
            e,
            "answers file: [answers] \"speed\" = \"as fast as it goes\" does not answer Q1 (\"Which blender speed should be used?\"): the answer names none of low, high; allowed: one of: low, high"
        );
        let count = Question {
            allowed: Some(Allowed::Count { max: 99 }),
            ..Question::new("Q2", "How many kiwi pieces?")
        };
        assert_eq!(op.answer(1, &count).unwrap().as_deref(), Some("Two."));
    }

    #[test]
    fn an_answers_file_that_is_not_one_is_refused_in_one_line_with_its_place() {
        let dir = std::env::temp_dir().join(format!("moa-answers-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("answers.toml");
        std::fs::write(&path, "[answers]\nQ1 = \"high\"\nQ2 = 3\n").unwrap();
        let path = path.display().to_string();
        let e = FileOperator::load(&path).err().unwrap();
        assert_eq!(
            e,
            format!("not an answers file: {path}:3:6: answers.Q2: invalid type: integer `3`, expected a string")
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

#[cfg(test)]
mod line_tests {
    use super::*;

    #[test]
    fn a_line_without_end_is_refused_after_its_bound() {
        let mut zeros = std::io::BufReader::new(std::io::repeat(0));
        let e = read_json_line_from(&mut zeros).unwrap_err();
        assert_eq!(
            e,
            "stdin: a line is over 1024 KiB; an answer is one JSON line"
        );
        let mut ok = std::io::Cursor::new(b"{\"accept\": true}\nrest".to_vec());
        assert_eq!(read_json_line_from(&mut ok).unwrap()["accept"], true);
        let mut bad = std::io::Cursor::new(b"\x1b[2Jnope\n".to_vec());
        let e = read_json_line_from(&mut bad).unwrap_err();
        assert!(e.ends_with("\\u{1b}[2Jnope"), "{e}");
    }
}
