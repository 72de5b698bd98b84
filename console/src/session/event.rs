//! One event stream for every frontend. A session's planning dialogue, its
//! executions, what plugins emit, every LLM call and every warning are
//! `Event`s, written as JSON lines (headless), shown by the TUI, and recorded in
//! the session store, in one order. The stream's first line says its version;
//! every line reads back into the type it was written from.

use crate::bt::engine::{NodeEvent, Status};
use crate::dialogue::DialogueEvent;
use crate::exec::{ExecEvent, RunItem, Stamped};
use crate::plugins::PluginEvent;
use serde::{Deserialize, Serialize};
use strum::VariantNames;

/// The stream format's version, on its first line (`STREAM`). Readers refuse a
/// newer one; older ones read with the fields added since taking defaults.
pub const STREAM_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename = "STREAM")]
pub struct StreamHeader {
    pub version: u32,
    /// The command that wrote it: `run`, `plan`, `exec`, `bt run`.
    pub command: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
}

/// Where a session stands, as the store keeps it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SessionStatus {
    Planning,
    /// Operator answers are missing; resume with more.
    Waiting,
    /// The dialogue ended with a tree.
    Planned,
    /// The dialogue hit planner.max_turns with questions still coming.
    TurnCap,
    /// The operator accepted the tree; execution has not begun.
    Accepted,
    /// The robot is (or was, when killed) executing the tree.
    Executing,
    /// Executed to the end (the run's status says how it went).
    Executed,
    /// The operator stopped it; resumable.
    Stopped,
    /// The operator declined the tree or the estimate.
    Declined,
    Failed,
}

impl SessionStatus {
    pub fn as_str(self) -> &'static str {
        match self {
            SessionStatus::Planning => "planning",
            SessionStatus::Waiting => "waiting",
            SessionStatus::Planned => "planned",
            // The store has said "turn cap" since the first release.
            SessionStatus::TurnCap => "turn cap",
            SessionStatus::Accepted => "accepted",
            SessionStatus::Executing => "executing",
            SessionStatus::Executed => "executed",
            SessionStatus::Stopped => "stopped",
            SessionStatus::Declined => "declined",
            SessionStatus::Failed => "failed",
        }
    }

    pub fn parse(s: &str) -> Option<SessionStatus> {
        [
            SessionStatus::Planning,
            SessionStatus::Waiting,
            SessionStatus::Planned,
            SessionStatus::TurnCap,
            SessionStatus::Accepted,
            SessionStatus::Executing,
            SessionStatus::Executed,
            SessionStatus::Stopped,
            SessionStatus::Declined,
            SessionStatus::Failed,
        ]
        .into_iter()
        .find(|v| v.as_str() == s)
    }
}

impl std::fmt::Display for SessionStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A node whose estimated success is below the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeakNode {
    pub uid: u32,
    pub id: String,
    pub name: String,
    pub p: f64,
    pub line: u32,
}

/// A plugin library that loaded, or one that was refused and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PluginRow {
    pub file: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<String>,
    #[serde(default)]
    pub kinds: Vec<String>,
    /// Why it was refused (the same line as `plugins list`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

/// What the session runner decides and reports between the dialogue and the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, strum::VariantNames)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
#[strum(serialize_all = "SCREAMING_SNAKE_CASE")]
pub enum SessionEvent {
    SessionStatus {
        session: String,
        status: SessionStatus,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rho: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        tree: Option<String>,
    },
    /// The horizon estimate of the tree about to run (paper Sec. V-C).
    Estimate {
        p: f64,
        threshold: f64,
        min_estimate: f64,
        weak: Vec<WeakNode>,
        /// Every node's estimate, by uid (uid, p).
        #[serde(default)]
        nodes: Vec<(u32, f64)>,
    },
    /// The operator's word on the tree (and, below `min_estimate`, on running it anyway).
    TreeDecision {
        version: u32,
        accepted: bool,
        below_estimate: bool,
    },
    /// Headless stdin protocol: the console waits for the operator's word on the tree.
    AcceptTree {
        version: u32,
        path: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p: Option<f64>,
        below_estimate: bool,
    },
    /// Headless stdin protocol: a run of the resumed session did not end
    /// (`done` says what it did); the console waits for `{"resume":
    /// "continue" | "restart" | "leave"}` (`can_continue` false, with `why`:
    /// only a restart can run it).
    AskRestart {
        session: String,
        #[serde(default)]
        done: String,
        #[serde(default)]
        can_continue: bool,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        why: Option<String>,
    },
    /// The word on a run that did not end, before anything moves: `continue`,
    /// `restart` or `leave`; `done` says what the run had done.
    ResumeDecided { choice: String, done: String },
    /// The plugin directories were read.
    Plugins { plugins: Vec<PluginRow> },
    /// A killed session was resumed at `step`.
    Resumed {
        session: String,
        step: String,
        /// The session's instruction, for a frontend that was not told it.
        #[serde(default, skip_serializing_if = "String::is_empty")]
        instruction: String,
    },
    /// The word on recovery round `round`'s repair (tree `version`; rounds
    /// count from 1 in the session, as every screen names them):
    /// `accept` (it is swapped in), `edit` (another round with the note in
    /// `why`), `stop`, or `declined` (the staff fallback runs; `why` says
    /// why: none offered, `version` 0 and `by` console, or a risky repair the
    /// operator's plain accept does not keep, `by` operator with its
    /// version). `by`: operator, auto or console.
    RecoveryDecided {
        round: u32,
        decision: String,
        version: u32,
        by: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        why: Option<String>,
    },
    /// Headless stdin protocol: the console waits for the operator's word on
    /// repair round `round` (from 1): `{"recovery": "accept" | "stop"}`,
    /// `{"recovery": "edit", "note": "…"}`, or `{"recovery": "accept_risky"}`,
    /// the only word that keeps a risky repair (a `WARNING` before says why).
    AcceptRepair {
        round: u32,
        version: u32,
        path: String,
        failure: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p_old: Option<f64>,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        p_new: Option<f64>,
    },
    /// Run `run` (seed `seed`) is recorded in `path`: an MCAP file ("mcap"),
    /// BT.CPP's FileLogger2 log ("btlog") or its SQLite log ("btdb").
    Recording {
        run: u32,
        seed: u64,
        kind: String,
        path: String,
    },
    /// The stream's last event: how the session ended (docs/session.md).
    SessionEnded(super::ending::SessionEnded),
}

/// A live model call goes out (its LLM_CALL follows with the same `call`), so a
/// frontend can show a call that has not ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename = "LLM_CALL_STARTED")]
pub struct LlmCallStarted {
    pub call: u64,
    pub model: String,
    pub purpose: String,
}

/// One model call: who asked what of which model, and what it cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename = "LLM_CALL")]
pub struct LlmCall {
    /// The call's number in the session (0 in recordings made before 0.3.1).
    #[serde(default)]
    pub call: u64,
    pub model: String,
    pub purpose: String,
    pub prompt_tokens: Option<u64>,
    pub completion_tokens: Option<u64>,
    pub latency_ms: f64,
    /// Until the first generated token, where the provider says (the embedded
    /// model): the rest of `latency_ms` is decoding.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_token_ms: Option<f64>,
    /// Attempts after the first (429, 5xx, time-outs).
    pub retries: u32,
    /// Answered from a resumed session's recording; no model was called.
    pub memoized: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename = "WARNING")]
pub struct Warning {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub turn: Option<u32>,
    pub message: String,
}

/// `bt run`: one engine event of a dry run, by tick.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DryRunLine {
    pub tick: u64,
    #[serde(flatten)]
    pub event: DryRunEvent,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, strum::VariantNames)]
#[serde(tag = "event", rename_all = "SCREAMING_SNAKE_CASE")]
#[strum(serialize_all = "SCREAMING_SNAKE_CASE")]
pub enum DryRunEvent {
    /// What the root returned this tick.
    Root { status: Status },
    /// The tree's events, as `exec` gives them.
    #[serde(untagged)]
    Node(NodeEvent),
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Event {
    Stream(StreamHeader),
    Session(SessionEvent),
    Dialogue(DialogueEvent),
    Exec(Stamped),
    Plugin(PluginEvent),
    LlmStarted(LlmCallStarted),
    Llm(LlmCall),
    Warning(Warning),
    DryRun(DryRunLine),
}

impl From<DialogueEvent> for Event {
    fn from(e: DialogueEvent) -> Event {
        Event::Dialogue(e)
    }
}

impl From<RunItem> for Event {
    fn from(item: RunItem) -> Event {
        match item {
            RunItem::Exec(s) => Event::Exec(s),
            RunItem::Plugin(p) => Event::Plugin(p),
        }
    }
}

impl From<SessionEvent> for Event {
    fn from(e: SessionEvent) -> Event {
        Event::Session(e)
    }
}

impl Event {
    pub fn exec(t: f64, event: ExecEvent) -> Event {
        Event::Exec(Stamped { t, event })
    }

    pub fn warning(turn: Option<u32>, message: impl Into<String>) -> Event {
        Event::Warning(Warning {
            turn,
            message: message.into(),
        })
    }

    pub fn header(command: &str, session: Option<&str>) -> Event {
        Event::Stream(StreamHeader {
            version: STREAM_VERSION,
            command: command.to_string(),
            session: session.map(str::to_string),
        })
    }

    pub fn to_json_line(&self) -> String {
        // Every field is a string, a number, a bool, a list or a map: this cannot fail.
        serde_json::to_string(self).unwrap_or_else(|e| {
            format!(r#"{{"event":"WARNING","message":"an event did not serialize: {e}"}}"#)
        })
    }

    /// Reads one JSON line back, naming what is wrong with it.
    pub fn from_json_line(line: &str) -> Result<Event, String> {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| format!("not a JSON line: {e}"))?;
        Event::from_value(v)
    }

    pub fn from_value(v: serde_json::Value) -> Result<Event, String> {
        let name = v
            .get("event")
            .and_then(|n| n.as_str())
            .ok_or("no \"event\" name")?
            .to_string();
        let read = |e: serde_json::Error| format!("event {name}: {e}");
        // One group per name, the names derived from the types. A node event
        // is the same in every stream; its stamp says which: a dry run's tick
        // or an execution's time.
        let is = |names: &[&str]| names.contains(&name.as_str());
        Ok(match name.as_str() {
            "STREAM" => {
                let h: StreamHeader = serde_json::from_value(v).map_err(read)?;
                if h.version > STREAM_VERSION {
                    return Err(format!(
                        "stream version {} is newer than this console's {STREAM_VERSION}: upgrade moa-console",
                        h.version
                    ));
                }
                Event::Stream(h)
            }
            "LLM_CALL" => Event::Llm(serde_json::from_value(v).map_err(read)?),
            "LLM_CALL_STARTED" => Event::LlmStarted(serde_json::from_value(v).map_err(read)?),
            "WARNING" => Event::Warning(serde_json::from_value(v).map_err(read)?),
            "PLUGIN" => Event::Plugin(serde_json::from_value(v).map_err(read)?),
            _ if is(NodeEvent::VARIANTS) && v.get("tick").is_some() => {
                Event::DryRun(serde_json::from_value(v).map_err(read)?)
            }
            _ if is(NodeEvent::VARIANTS) => Event::Exec(serde_json::from_value(v).map_err(read)?),
            _ if is(DryRunEvent::VARIANTS) => {
                Event::DryRun(serde_json::from_value(v).map_err(read)?)
            }
            _ if is(SessionEvent::VARIANTS) => {
                Event::Session(serde_json::from_value(v).map_err(read)?)
            }
            _ if is(DialogueEvent::VARIANTS) => {
                Event::Dialogue(with_rows(serde_json::from_value(v).map_err(read)?))
            }
            _ if is(ExecEvent::VARIANTS) => Event::Exec(serde_json::from_value(v).map_err(read)?),
            _ => return Err(format!("unknown event {name}")),
        })
    }
}

/// A tree version read back gets its rows here, as the journal gave them when
/// it was recorded: whoever reads a stream or the store has them, as a live
/// subscriber does.
fn with_rows(mut d: DialogueEvent) -> DialogueEvent {
    if let DialogueEvent::Tree {
        xml, path, rows, ..
    } = &mut d
    {
        *rows = crate::bt::TreeRows::of(xml, path.as_deref().unwrap_or("tree.xml"));
    }
    d
}

impl<'de> Deserialize<'de> for Event {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Event, D::Error> {
        let v = serde_json::Value::deserialize(d)?;
        Event::from_value(v).map_err(serde::de::Error::custom)
    }
}

/// Reads a whole JSON-lines stream; an error names the line.
pub fn read_stream(text: &str, file: &str) -> Result<Vec<Event>, String> {
    let mut out = Vec::new();
    for (k, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let e = Event::from_json_line(line).map_err(|e| format!("{file}:{}: {e}", k + 1))?;
        out.push(e);
    }
    Ok(out)
}

#[cfg(test)]
#[path = "tests/event.rs"]
mod tests;
