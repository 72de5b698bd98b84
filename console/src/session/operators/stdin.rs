//! The operator on stdin: questions out as JSON-line events, answers in as
//! JSON lines.

use super::*;
use crate::dialogue::events::{DialogueEvent, IncludeStep, ProxyAnswer};
use crate::dialogue::inclusion::{decide, toggles};
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{Answered, Question};
use crate::session::bus::Bus;
use crate::session::event::SessionEvent;
use crate::text::printable;
use std::io::{BufRead, Read};
use std::sync::Arc;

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

pub(super) fn read_json_line_from(input: &mut impl BufRead) -> Result<serde_json::Value, String> {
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

/// An answer line's `text`: a string, or a number where a choice or a count
/// is asked (`{"label": "Q1", "text": 3}`), as its digits; None: unanswered.
pub(super) fn answer_text(v: &serde_json::Value) -> Option<String> {
    match &v["text"] {
        serde_json::Value::Number(n) => Some(n.to_string()),
        serde_json::Value::String(s) => Some(s.clone()),
        _ => None,
    }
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
            let Some(text) = answer_text(&v) else {
                return Ok(None);
            };
            let text = text.as_str();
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

    /// One INCLUDE event for the batch, one line back: `{"steps": "accept"}`,
    /// `{"steps": "+A -B"}` (toggles), or `{"steps": ["A", "B"]}` (exactly these).
    fn include_batch(
        &mut self,
        turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        for refusals in 0.. {
            self.bus.emit(DialogueEvent::Include {
                turn,
                steps: questions.iter().filter_map(IncludeStep::of).collect(),
            });
            let v = read_json_line()?;
            let picked = steps_reply(&v["steps"], questions)
                .and_then(|(inc, exc)| decide(questions, &inc, &exc, true));
            match picked {
                Ok(d) => return Ok(d.into_iter().map(Some).collect()),
                Err(why) if refusals < MAX_REFUSALS => {
                    self.bus.emit(crate::session::Event::warning(
                        Some(turn),
                        format!("steps: {why}; asked again"),
                    ));
                }
                Err(why) => {
                    return Err(format!(
                        "steps: {} replies refused in a row, the last: {why}",
                        MAX_REFUSALS + 1
                    ))
                }
            }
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

/// An INCLUDE reply's `steps`: "accept" or toggles (a string), or the list of
/// the actions to keep (every other one asked is left out).
fn steps_reply(
    v: &serde_json::Value,
    questions: &[Question],
) -> Result<(Vec<String>, Vec<String>), String> {
    match v {
        serde_json::Value::String(line) => toggles(line),
        serde_json::Value::Array(items) => {
            let keep: Vec<String> = items
                .iter()
                .map(|i| i.as_str().map(str::to_string))
                .collect::<Option<_>>()
                .ok_or_else(|| format!("expected action names, got {v}"))?;
            let asked = questions
                .iter()
                .filter_map(IncludeStep::of)
                .map(|s| s.action);
            let drop = asked.filter(|a| !keep.contains(a)).collect();
            Ok((keep, drop))
        }
        _ => Err(format!(
            "expected {{\"steps\": \"accept\" | \"+Action -Action\" | [\"Action\", …]}}, got {v}"
        )),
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
        let (round, version) = (review.round, review.version);
        if let Some(why) = &review.caution {
            self.bus.emit(crate::session::Event::warning(
                None,
                format!("repair round {round}: keeping tree v{version} takes {{\"recovery\": \"accept_risky\"}}: {why}"),
            ));
        }
        for refusals in 0.. {
            self.bus.emit(SessionEvent::AcceptRepair {
                round,
                version,
                path: review.tree.clone(),
                failure: review.failure.clone(),
                p_old: review.estimate_old,
                p_new: review.estimate_new,
            });
            let (choice, risky) = repair_choice(&read_json_line()?)?;
            let Some(why) = review
                .caution
                .as_ref()
                .filter(|_| choice == RepairChoice::Keep && !risky)
            else {
                return Ok(choice);
            };
            if refusals >= MAX_REFUSALS {
                return Ok(RepairChoice::Decline(format!(
                    "{why}, and {} plain accepts in a row do not keep it ({{\"recovery\": \"accept_risky\"}} does)",
                    MAX_REFUSALS + 1
                )));
            }
            self.bus.emit(crate::session::Event::warning(
                None,
                format!("repair round {round}: tree v{version} is not kept with {{\"recovery\": \"accept\"}}: {why}; {{\"recovery\": \"accept_risky\"}} keeps it; asked again"),
            ));
        }
        unreachable!("the loop returns")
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

/// `{"recovery": "accept" | "accept_risky" | "stop"}` or `{"recovery":
/// "edit", "note": "…"}`; with whether the keep was the second, explicit word
/// a risky repair takes.
fn repair_choice(v: &serde_json::Value) -> Result<(RepairChoice, bool), String> {
    let choice = match v["recovery"].as_str() {
        Some("accept") => RepairChoice::Keep,
        Some("accept_risky") => return Ok((RepairChoice::Keep, true)),
        Some("stop") => RepairChoice::Stop,
        Some("edit") => match v["note"].as_str().filter(|n| !n.trim().is_empty()) {
            Some(n) => RepairChoice::Note(n.to_string()),
            None => {
                return Err(format!(
                    "an edit needs a note: {{\"recovery\": \"edit\", \"note\": \"…\"}}, got {v}"
                ))
            }
        },
        _ => {
            return Err(format!(
                "expected {{\"recovery\": \"accept\" | \"accept_risky\" | \"stop\" | \"edit\"}}, got {v}"
            ))
        }
    };
    Ok((choice, false))
}
