//! What the planning dialogue reports, in order: trees, questions, each expert's
//! share of the residual, proxy answers before and after confirmation, the
//! operator's answers, and each turn's ρ. The session store is fed from these.

use super::questions::{Allowed, Answered, By, Question};
use serde::{Deserialize, Serialize};

/// Where an answer stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AnswerStatus {
    /// An expert's answer, not yet confirmed by the operator.
    Proposed,
    Confirmed,
    Edited,
    /// The operator refused it; the question went to the operator queue.
    Rejected,
    /// The operator's own answer.
    Given,
}

impl AnswerStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            AnswerStatus::Proposed => "proposed",
            AnswerStatus::Confirmed => "confirmed",
            AnswerStatus::Edited => "edited",
            AnswerStatus::Rejected => "rejected",
            AnswerStatus::Given => "given",
        }
    }

    pub fn parse(s: &str) -> Option<AnswerStatus> {
        Some(match s {
            "proposed" => AnswerStatus::Proposed,
            "confirmed" => AnswerStatus::Confirmed,
            "edited" => AnswerStatus::Edited,
            "rejected" => AnswerStatus::Rejected,
            "given" => AnswerStatus::Given,
            _ => return None,
        })
    }
}

impl std::fmt::Display for AnswerStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A question as events carry it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Asked {
    pub label: String,
    pub text: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub allowed: Option<Allowed>,
}

impl From<&Question> for Asked {
    fn from(q: &Question) -> Asked {
        Asked {
            label: q.label.clone(),
            text: q.text.clone(),
            allowed: q.allowed.clone(),
        }
    }
}

impl From<&Asked> for Question {
    fn from(a: &Asked) -> Question {
        Question {
            label: a.label.clone(),
            text: a.text.clone(),
            allowed: a.allowed.clone(),
        }
    }
}

/// A proxy answer shown for confirmation.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProxyAnswer {
    pub label: String,
    pub question: String,
    pub by: String,
    pub text: String,
}

impl From<&Answered> for ProxyAnswer {
    fn from(a: &Answered) -> ProxyAnswer {
        ProxyAnswer {
            label: a.question.label.clone(),
            question: a.question.text.clone(),
            by: a.by.as_str().to_string(),
            text: a.text.clone(),
        }
    }
}

impl ProxyAnswer {
    pub fn answered(&self) -> Answered {
        Answered {
            question: Question::new(self.label.clone(), self.question.clone()),
            by: By::parse(&self.by),
            text: self.text.clone(),
        }
    }
}

/// An inclusion question as the INCLUDE event carries it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct IncludeStep {
    pub label: String,
    pub action: String,
    pub text: String,
    /// The planner's guess, preselected: the step is needed.
    pub guess: bool,
}

impl IncludeStep {
    /// The step an inclusion question asks of; None for another question.
    pub fn of(q: &Question) -> Option<IncludeStep> {
        match &q.allowed {
            Some(Allowed::Include { action, guess }) => Some(IncludeStep {
                label: q.label.clone(),
                action: action.clone(),
                text: q.text.clone(),
                guess: *guess,
            }),
            _ => None,
        }
    }
}

/// A label an expert answered that the host dropped, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dropped {
    pub label: String,
    pub why: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, strum::VariantNames)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
#[strum(serialize_all = "SCREAMING_SNAKE_CASE")]
pub enum DialogueEvent {
    /// A tree version: the draft (turn 0) or the update after a turn.
    Tree {
        turn: u32,
        version: u32,
        repairs: u32,
        /// Where the frontend wrote it (`DIR/SESSION/vN.xml`), once written.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        path: Option<String>,
        #[serde(default)]
        xml: String,
        /// Its node rows, filled in where the version is recorded and where a
        /// stream is read back; not in the JSON stream.
        #[serde(skip)]
        rows: crate::bt::TreeRows,
    },
    /// The planner's tree failed validation; it is asked to repair it.
    PlannerRepair {
        turn: u32,
        attempt: u32,
        errors: Vec<String>,
    },
    Question {
        turn: u32,
        label: String,
        text: String,
        /// What an answer may be (shown under the question).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        allowed: Option<Allowed>,
    },
    /// An expert of the cascade is asked the residual (labels) now; its
    /// EXPERT_REPLIED follows.
    ExpertAsked {
        turn: u32,
        expert: String,
        questions: Vec<String>,
    },
    /// One expert call of the cascade: what it answered, abstained on, and what
    /// the host dropped from its reply. `failed` when the call itself failed.
    ExpertReplied {
        turn: u32,
        expert: String,
        answered: Vec<String>,
        abstained: Vec<String>,
        dropped: Vec<Dropped>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        failed: Option<String>,
    },
    /// The proxy answers of a turn, before the operator confirms them.
    Proposed {
        turn: u32,
        answers: Vec<ProxyAnswer>,
    },
    Answer {
        turn: u32,
        label: String,
        by: String,
        text: String,
        status: AnswerStatus,
    },
    /// The questions of the turn left to the operator, all at once.
    OperatorPending { turn: u32, questions: Vec<Asked> },
    Turn {
        turn: u32,
        questions: usize,
        proxy: usize,
        rho: f64,
        expert_calls: usize,
    },
    /// Headless stdin protocol: the console waits for the answer to one question.
    Ask {
        turn: u32,
        label: String,
        text: String,
        /// What the answer may be; an answer outside it is refused and asked again.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        allowed: Option<Allowed>,
    },
    /// Headless stdin protocol: the console waits for the batch decision.
    Confirm {
        turn: u32,
        answers: Vec<ProxyAnswer>,
    },
    /// Headless stdin protocol: the steps the planner could not decide on, in
    /// one batch with its guesses; the console waits for one line
    /// (`{"steps": "accept"}`, `"+A -B"`, or the list to keep).
    Include { turn: u32, steps: Vec<IncludeStep> },
    /// The dialogue stopped for operator answers; resume with more.
    NeedOperator {
        session: String,
        turn: u32,
        questions: Vec<Asked>,
    },
    /// The dialogue ended with a tree.
    Done {
        session: String,
        /// None when no question was asked in the whole session.
        rho: Option<f64>,
        turns: u32,
        tree: String,
        turn_cap: bool,
    },
}
