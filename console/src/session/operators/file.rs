//! The operator of an answers file (`--answers FILE`).

use super::*;
use crate::dialogue::inclusion::decide;
use crate::dialogue::questions::{normalize_label, Allowed};
use crate::dialogue::run::{Decision, Operator};
use crate::dialogue::{Answered, Question};
use serde::Deserialize;
use std::collections::BTreeMap;

/// `[answers]`: a question label or a text fragment → the answer.
/// `[proxy]`: a label → "accept", "reject" or "edit: new text" (default accept).
/// `[steps]`: the planner's inclusion questions: `include` and `exclude` name
/// actions; every other step keeps the planner's guess (accepted as shown).
/// `[run]`: the operator's word on the tree (`accept`, default true), on running a
/// tree below `exec.min_estimate` (`run_below_estimate`, default false) and on
/// a run that did not end: go on from its stop (`continue`, default false) or
/// run it again from the first step (`restart`, default false).
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct AnswersFile {
    /// Text, or a number where a choice or a count is asked (`speed = 3`).
    #[serde(default, deserialize_with = "answer_texts")]
    pub answers: BTreeMap<String, String>,
    #[serde(default)]
    pub proxy: BTreeMap<String, String>,
    #[serde(default)]
    pub steps: StepAnswers,
    #[serde(default)]
    pub run: RunAnswers,
    /// `[recovery]`: the word on every repair (`decision`), and a note for
    /// one more round on the first one (`note`).
    pub recovery: Option<RecoveryAnswers>,
}

/// An answer as written: text, an integer or a number (kept as the digits
/// an operator would type); anything else is refused with its place.
#[derive(Deserialize)]
#[serde(
    untagged,
    expecting = "an answer: text, or a number where a choice or a count is asked"
)]
enum AnswerText {
    Text(String),
    Integer(i64),
    Number(f64),
}

fn answer_texts<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<BTreeMap<String, String>, D::Error> {
    let raw = BTreeMap::<String, AnswerText>::deserialize(d)?;
    Ok(raw
        .into_iter()
        .map(|(k, v)| {
            let text = match v {
                AnswerText::Text(s) => s,
                AnswerText::Integer(n) => n.to_string(),
                AnswerText::Number(x) => crate::text::number(x),
            };
            (k, text)
        })
        .collect())
}

/// `[steps]`: which of the undecided steps the task needs.
#[derive(Debug, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct StepAnswers {
    #[serde(default)]
    pub include: Vec<String>,
    #[serde(default)]
    pub exclude: Vec<String>,
}

#[derive(Debug, Deserialize, Clone)]
#[serde(deny_unknown_fields)]
pub struct RecoveryAnswers {
    pub decision: RecoveryWord,
    #[serde(default)]
    pub note: Option<String>,
}

/// `[recovery] decision`: `accept` keeps a repair unless it is risky (it
/// lowers the estimate or grows the step past its bound), `accept_risky`
/// keeps that one too, `stop` stops the run.
#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum RecoveryWord {
    Accept,
    AcceptRisky,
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
    fn answer(&mut self, turn: u32, q: &Question) -> Result<Option<String>, String> {
        if matches!(q.allowed, Some(Allowed::Include { .. })) {
            return Ok(self
                .include_batch(turn, std::slice::from_ref(q))?
                .pop()
                .flatten());
        }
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

    fn include_batch(
        &mut self,
        _turn: u32,
        questions: &[Question],
    ) -> Result<Vec<Option<String>>, String> {
        let s = &self.0.steps;
        let chosen = decide(questions, &s.include, &s.exclude, false)
            .map_err(|e| format!("answers file: [steps]: {e}"))?;
        Ok(chosen.into_iter().map(Some).collect())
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

    fn decide_repair(&mut self, review: &RepairReview) -> Result<RepairChoice, String> {
        let Some(r) = self.0.recovery.as_mut() else {
            return Err("the answers file has no [recovery] decision".into());
        };
        if let Some(note) = r.note.take().filter(|n| !n.trim().is_empty()) {
            return Ok(RepairChoice::Note(note));
        }
        Ok(match (r.decision, &review.caution) {
            // A risky repair takes the second word; without it, not kept.
            (RecoveryWord::Accept, Some(why)) => RepairChoice::Decline(format!(
                "{why}, and the answers file's [recovery] decision = \"accept\" does not keep that (decision = \"accept_risky\" does)"
            )),
            (RecoveryWord::Accept | RecoveryWord::AcceptRisky, _) => RepairChoice::Keep,
            (RecoveryWord::Stop, _) => RepairChoice::Stop,
        })
    }
}
