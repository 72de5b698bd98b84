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
    /// The word on recovery round `round`'s repair (tree `version`):
    /// `accept` (it is swapped in), `edit` (another round with the note in
    /// `why`), `stop`, or `declined` (none offered; `why` says why, and the
    /// staff fallback runs). `by`: operator, auto or console.
    RecoveryDecided {
        round: u32,
        decision: String,
        version: u32,
        by: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        why: Option<String>,
    },
    /// Headless stdin protocol: the console waits for the operator's word on a
    /// repair: `{"recovery": "accept" | "stop"}` or `{"recovery": "edit", "note": "…"}`.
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
                Event::Dialogue(serde_json::from_value(v).map_err(read)?)
            }
            _ if is(ExecEvent::VARIANTS) => Event::Exec(serde_json::from_value(v).map_err(read)?),
            _ => return Err(format!("unknown event {name}")),
        })
    }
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
mod tests {
    use super::*;
    use crate::bt::engine::{Call, Category, Counter, CounterKind, HookKind, HookPosition};
    use crate::dialogue::events::{AnswerStatus, Asked, Dropped, ProxyAnswer};
    use crate::exec::{ActionEnd, InstanceState, LoopStats, NodeRow, VerdictKind};
    use proptest::prelude::*;

    fn text() -> impl Strategy<Value = String> {
        // Quotes, backslashes, newlines and non-ASCII must survive a JSON line.
        "[a-zA-Z0-9 \"\\\\\n→ρé]{0,12}"
    }

    fn allowed() -> impl Strategy<Value = crate::dialogue::questions::Allowed> {
        use crate::dialogue::questions::Allowed;
        prop_oneof![
            proptest::collection::vec(text(), 0..3).prop_map(|choices| Allowed::Choice { choices }),
            any::<u32>().prop_map(|max| Allowed::Count { max }),
            any::<u32>().prop_map(|max| Allowed::Seconds { max }),
            (any::<u32>(), any::<u32>()).prop_map(|(min, max)| Allowed::Number { min, max }),
        ]
    }

    fn num() -> impl Strategy<Value = f64> {
        -1.0e6..1.0e6f64
    }

    fn status() -> impl Strategy<Value = Status> {
        prop_oneof![
            Just(Status::Idle),
            Just(Status::Running),
            Just(Status::Success),
            Just(Status::Failure),
            Just(Status::Skipped)
        ]
    }

    fn dialogue() -> impl Strategy<Value = DialogueEvent> {
        let answer_status = prop_oneof![
            Just(AnswerStatus::Proposed),
            Just(AnswerStatus::Confirmed),
            Just(AnswerStatus::Edited),
            Just(AnswerStatus::Rejected),
            Just(AnswerStatus::Given)
        ];
        fn proxy() -> impl Strategy<Value = ProxyAnswer> {
            (text(), text(), text(), text()).prop_map(|(label, question, by, text)| ProxyAnswer {
                label,
                question,
                by,
                text,
            })
        }
        fn asked() -> impl Strategy<Value = Asked> {
            (text(), text(), proptest::option::of(allowed())).prop_map(|(label, text, allowed)| {
                Asked {
                    label,
                    text,
                    allowed,
                }
            })
        }
        prop_oneof![
            (
                any::<u32>(),
                any::<u32>(),
                any::<u32>(),
                proptest::option::of(text()),
                text()
            )
                .prop_map(|(turn, version, repairs, path, xml)| DialogueEvent::Tree {
                    turn,
                    version,
                    repairs,
                    path,
                    xml
                }),
            (
                any::<u32>(),
                any::<u32>(),
                proptest::collection::vec(text(), 0..3)
            )
                .prop_map(|(turn, attempt, errors)| DialogueEvent::PlannerRepair {
                    turn,
                    attempt,
                    errors
                }),
            (any::<u32>(), text(), text()).prop_map(|(turn, label, text)| {
                DialogueEvent::Question {
                    turn,
                    label,
                    text,
                    allowed: None,
                }
            }),
            (any::<u32>(), text(), text(), allowed()).prop_map(|(turn, label, text, a)| {
                DialogueEvent::Question {
                    turn,
                    label,
                    text,
                    allowed: Some(a),
                }
            }),
            (
                any::<u32>(),
                text(),
                proptest::collection::vec(text(), 0..3),
                proptest::collection::vec(text(), 0..3),
                proptest::collection::vec((text(), text()), 0..2),
                proptest::option::of(text())
            )
                .prop_map(|(turn, expert, answered, abstained, dropped, failed)| {
                    DialogueEvent::ExpertReplied {
                        turn,
                        expert,
                        answered,
                        abstained,
                        dropped: dropped
                            .into_iter()
                            .map(|(label, why)| Dropped { label, why })
                            .collect(),
                        failed,
                    }
                }),
            (any::<u32>(), proptest::collection::vec(proxy(), 0..3))
                .prop_map(|(turn, answers)| DialogueEvent::Proposed { turn, answers }),
            (any::<u32>(), text(), text(), text(), answer_status).prop_map(
                |(turn, label, by, text, status)| DialogueEvent::Answer {
                    turn,
                    label,
                    by,
                    text,
                    status
                }
            ),
            (any::<u32>(), proptest::collection::vec(asked(), 0..3))
                .prop_map(|(turn, questions)| DialogueEvent::OperatorPending { turn, questions }),
            (any::<u32>(), 0..50usize, 0..50usize, 0.0..1.0f64, 0..9usize).prop_map(
                |(turn, questions, proxy, rho, expert_calls)| DialogueEvent::Turn {
                    turn,
                    questions,
                    proxy,
                    rho,
                    expert_calls
                }
            ),
            (
                any::<u32>(),
                text(),
                text(),
                proptest::option::of(allowed())
            )
                .prop_map(|(turn, label, text, allowed)| DialogueEvent::Ask {
                    turn,
                    label,
                    text,
                    allowed
                }),
            (any::<u32>(), proptest::collection::vec(proxy(), 0..2))
                .prop_map(|(turn, answers)| DialogueEvent::Confirm { turn, answers }),
            (
                text(),
                any::<u32>(),
                proptest::collection::vec(asked(), 0..2)
            )
                .prop_map(|(session, turn, questions)| DialogueEvent::NeedOperator {
                    session,
                    turn,
                    questions
                }),
            (
                text(),
                proptest::option::of(0.0..1.0f64),
                any::<u32>(),
                text(),
                any::<bool>()
            )
                .prop_map(|(session, rho, turns, tree, turn_cap)| {
                    DialogueEvent::Done {
                        session,
                        rho,
                        turns,
                        tree,
                        turn_cap,
                    }
                }),
        ]
    }

    /// A monitor hook's kind and position.
    fn hook() -> impl Strategy<Value = (HookKind, HookPosition)> {
        (any::<bool>(), any::<bool>()).prop_map(|(b, after)| {
            (
                if b {
                    HookKind::Breakpoint
                } else {
                    HookKind::Replace
                },
                if after {
                    HookPosition::After
                } else {
                    HookPosition::Before
                },
            )
        })
    }

    fn exec() -> impl Strategy<Value = ExecEvent> {
        let row = (
            1..100u32,
            proptest::option::of(1..100u32),
            text(),
            proptest::option::of(text()),
            any::<u32>(),
        )
            .prop_map(|(uid, parent, id, name, line)| NodeRow {
                uid,
                parent,
                kind: Category::Decorator,
                id,
                name,
                line,
            });
        let pair = proptest::option::of((-1..10i32, -1..10i32));
        let verdict = prop_oneof![
            Just(VerdictKind::Holds),
            Just(VerdictKind::DoesNotHold),
            Just(VerdictKind::Uncertain)
        ];
        prop_oneof![
            (
                text(),
                any::<u64>(),
                text(),
                num(),
                num(),
                proptest::collection::vec(row, 0..3),
                proptest::option::of((num(), num(), any::<u32>(), text()))
            )
                .prop_map(|(tree, seed, robot, rate_hz, time_scale, nodes, c)| {
                    ExecEvent::RunStarted {
                        tree,
                        seed,
                        robot,
                        rate_hz,
                        time_scale,
                        nodes,
                        version: seed as u32 % 4,
                        continues: c.map(|(stopped_at, checkpoint_at, uid, id)| {
                            crate::exec::Continues {
                                stopped_at,
                                checkpoint_at,
                                restarted: vec![(uid, id)],
                            }
                        }),
                    }
                }),
            (
                any::<u32>(),
                text(),
                text(),
                text(),
                pair.clone(),
                pair,
                num()
            )
                .prop_map(|(uid, id, name, policy, attempt, cycle, budget_s)| {
                    ExecEvent::ActionStarted {
                        uid,
                        id,
                        instruction: format!("{name}!"),
                        name,
                        policy,
                        attempt,
                        cycle,
                        budget_s,
                    }
                }),
            (any::<u32>(), text(), text(), status(), any::<u64>(), num()).prop_map(
                |(uid, id, policy, status, steps, duration_s)| ExecEvent::ActionEnded {
                    uid,
                    id,
                    policy,
                    status,
                    end: ActionEnd::Budget,
                    steps,
                    duration_s,
                    held: steps / 3,
                    clamps: steps / 5,
                }
            ),
            (any::<u32>(), text(), text(), verdict, text(), status()).prop_map(
                |(uid, id, checker, verdict, reason, status)| ExecEvent::Verdict {
                    uid,
                    id,
                    checker,
                    verdict,
                    reason,
                    status
                }
            ),
            (any::<u32>(), text()).prop_map(|(uid, name)| ExecEvent::OperatorAlert { uid, name }),
            (any::<u32>(), text()).prop_map(|(uid, error)| ExecEvent::PluginFault { uid, error }),
            (text(), text(), text()).prop_map(|(plugin, instance, reason)| {
                ExecEvent::PluginStatus {
                    plugin,
                    instance,
                    state: InstanceState::Abandoned,
                    reason,
                }
            }),
            (num(), num(), 0..100usize).prop_map(|(rate_hz, jitter_p99_ms, periods)| {
                ExecEvent::Loop {
                    rate_hz,
                    jitter_p99_ms,
                    periods,
                }
            }),
            node().prop_map(ExecEvent::Node),
            (any::<u32>(), text(), num(), num(), text()).prop_map(
                |(uid, joint, wanted, sent, why)| ExecEvent::Clamped {
                    uid,
                    joint,
                    wanted,
                    sent,
                    why
                }
            ),
            (any::<u32>(), text(), text()).prop_map(|(uid, id, reason)| ExecEvent::Refused {
                uid,
                id,
                reason
            }),
            (any::<u32>(), text(), any::<u64>())
                .prop_map(|(uid, policy, held)| ExecEvent::PolicyLate { uid, policy, held }),
            num().prop_map(|latency_ms| ExecEvent::Stopped { latency_ms }),
            (any::<u32>(), text(), text()).prop_map(|(uid, id, by)| ExecEvent::BreakpointHeld {
                uid,
                id,
                by
            }),
            (any::<u32>(), text(), proptest::option::of(text()))
                .prop_map(|(uid, by, why)| ExecEvent::BreakpointReleased { uid, by, why }),
            (text(), num()).prop_map(|(by, hold_s)| ExecEvent::MonitorHooks { by, hold_s }),
            (any::<u32>(), text(), hook(), status(), text()).prop_map(
                |(uid, id, (kind, position), status, by)| ExecEvent::HookSet {
                    uid,
                    id,
                    kind,
                    position,
                    status,
                    by
                }
            ),
            (any::<u32>(), text(), hook(), text(), text()).prop_map(
                |(uid, id, (kind, position), why, by)| ExecEvent::HookRemoved {
                    uid,
                    id,
                    kind,
                    position,
                    why,
                    by
                }
            ),
            (any::<u32>(), text(), hook(), status(), text(), 1..5u32).prop_map(
                |(uid, id, (kind, _), status, by, times)| ExecEvent::HookApplied {
                    uid,
                    id,
                    kind,
                    status,
                    by,
                    times
                }
            ),
            (any::<u32>(), text(), status()).prop_map(|(uid, id, status)| ExecEvent::StepDone {
                uid,
                id,
                status
            }),
            (
                any::<u32>(),
                text(),
                proptest::collection::vec((1..100u32, status(), -3..4i32, any::<u64>()), 0..3),
                proptest::collection::vec((0..3usize, text(), proptest::option::of(num())), 0..3),
            )
                .prop_map(|(nodes, shape, states, entries)| ExecEvent::Checkpoint {
                    state: crate::bt::engine::Checkpoint {
                        nodes,
                        shape,
                        states: states
                            .into_iter()
                            .map(|(uid, status, count, t0_ns)| crate::bt::engine::NodeState {
                                uid,
                                status,
                                idx: uid % 3,
                                skipped: 0,
                                count,
                                running_child: count - 1,
                                succ: 0,
                                fail: 1,
                                started: count > 0,
                                done: false,
                                flag: true,
                                returned: status,
                                t0_ns,
                                seq: 2,
                            })
                            .collect(),
                        completed: vec![nodes % 7],
                        loops: vec![(1, vec![crate::bt::engine::Stored::Int(3)])],
                        entries: entries
                            .into_iter()
                            .map(|(scope, key, v)| crate::bt::engine::StoredEntry {
                                scope,
                                value: v.map(crate::bt::engine::Stored::Real),
                                seq: key.len() as u64,
                                key,
                                scripted: scope == 1,
                                retyped: false,
                                own_type: scope == 2,
                            })
                            .collect(),
                    },
                }),
            (status(), any::<bool>(), any::<u64>(), num(), num(), num()).prop_map(
                |(status, stopped, ticks, sim_time_s, wall_time_s, j)| ExecEvent::RunEnded {
                    status,
                    stopped,
                    ticks,
                    sim_time_s,
                    wall_time_s,
                    loop_stats: LoopStats {
                        nominal_period_ms: 20.0,
                        periods: 3,
                        rate_hz: 50.0,
                        jitter_p50_ms: j,
                        jitter_p99_ms: j,
                        jitter_max_ms: j,
                        watchdog_holds: ticks / 7,
                    },
                }
            ),
        ]
    }

    /// Every kind of engine event, as `bt run` and `exec` carry them.
    fn node() -> impl Strategy<Value = NodeEvent> {
        let kind = prop_oneof![Just(CounterKind::Retry), Just(CounterKind::Repeat)];
        let call = prop_oneof![Just(Call::Start), Just(Call::Tick)];
        prop_oneof![
            (any::<u32>(), text(), status(), status())
                .prop_map(|(uid, id, from, to)| NodeEvent::Transition { uid, id, from, to }),
            (
                any::<u32>(),
                text(),
                proptest::option::of(text()),
                call,
                status()
            )
                .prop_map(|(uid, id, name, call, returns)| NodeEvent::LeafTick {
                    uid,
                    id,
                    name,
                    call,
                    returns
                }),
            (any::<u32>(), text()).prop_map(|(uid, id)| NodeEvent::Halted { uid, id }),
            (any::<u32>(), text(), kind, -1..9i32, -1..9i32).prop_map(
                |(uid, id, kind, done, total)| NodeEvent::Counter {
                    uid,
                    id,
                    counter: Counter { kind, done, total },
                }
            ),
            (any::<u32>(), text()).prop_map(|(uid, id)| NodeEvent::Skipped { uid, id }),
            (any::<u32>(), text(), text(), proptest::option::of(text())).prop_map(
                |(uid, id, key, value)| NodeEvent::BlackboardWrite {
                    uid,
                    id,
                    key,
                    value
                }
            ),
        ]
    }

    fn session_event() -> impl Strategy<Value = SessionEvent> {
        let weak = (any::<u32>(), text(), text(), 0.0..1.0f64, any::<u32>()).prop_map(
            |(uid, id, name, p, line)| WeakNode {
                uid,
                id,
                name,
                p,
                line,
            },
        );
        prop_oneof![
            (
                text(),
                proptest::option::of(0.0..1.0f64),
                proptest::option::of(text())
            )
                .prop_map(|(session, rho, tree)| SessionEvent::SessionStatus {
                    session,
                    status: SessionStatus::Executing,
                    rho,
                    tree
                }),
            (
                0.0..1.0f64,
                0.0..1.0f64,
                0.0..1.0f64,
                proptest::collection::vec(weak, 0..3)
            )
                .prop_map(|(p, threshold, min_estimate, weak)| {
                    SessionEvent::Estimate {
                        nodes: weak.iter().map(|w| (w.uid, w.p)).collect(),
                        p,
                        threshold,
                        min_estimate,
                        weak,
                    }
                }),
            (any::<u32>(), any::<bool>(), any::<bool>()).prop_map(
                |(version, accepted, below_estimate)| SessionEvent::TreeDecision {
                    version,
                    accepted,
                    below_estimate
                }
            ),
            (
                any::<u32>(),
                text(),
                proptest::option::of(0.0..1.0f64),
                any::<bool>()
            )
                .prop_map(|(version, path, p, below_estimate)| {
                    SessionEvent::AcceptTree {
                        version,
                        path,
                        p,
                        below_estimate,
                    }
                }),
            (text(), text(), any::<bool>()).prop_map(|(session, done, can_continue)| {
                SessionEvent::AskRestart {
                    why: (!can_continue).then(|| done.clone()),
                    session,
                    done,
                    can_continue,
                }
            }),
            (text(), text())
                .prop_map(|(choice, done)| SessionEvent::ResumeDecided { choice, done }),
            proptest::collection::vec(
                (
                    text(),
                    proptest::option::of(text()),
                    proptest::option::of(text())
                ),
                0..3
            )
            .prop_map(|rows| SessionEvent::Plugins {
                plugins: rows
                    .into_iter()
                    .map(|(file, name, refused)| PluginRow {
                        file,
                        version: name.clone(),
                        name,
                        kinds: vec!["robot".into()],
                        refused,
                    })
                    .collect()
            }),
            (text(), text()).prop_map(|(session, step)| SessionEvent::Resumed {
                instruction: format!("{step}?"),
                session,
                step,
            }),
        ]
    }

    fn event() -> impl Strategy<Value = Event> {
        let payload = prop_oneof![
            text().prop_map(serde_json::Value::String),
            (text(), num()).prop_map(|(k, v)| serde_json::json!({ k: v, "list": [1, "two"] })),
        ];
        prop_oneof![
            (text(), proptest::option::of(text())).prop_map(|(command, session)| {
                Event::Stream(StreamHeader {
                    version: STREAM_VERSION,
                    command,
                    session,
                })
            }),
            session_event().prop_map(Event::Session),
            dialogue().prop_map(Event::Dialogue),
            (num(), exec()).prop_map(|(t, event)| Event::Exec(Stamped { t, event })),
            (
                num(),
                text(),
                proptest::option::of(text()),
                proptest::option::of(any::<u32>()),
                text(),
                payload
            )
                .prop_map(|(t, plugin, instance, uid, kind, payload)| {
                    Event::Plugin(PluginEvent {
                        t,
                        plugin,
                        instance,
                        uid,
                        kind,
                        payload,
                        seq: 0,
                    })
                }),
            (any::<u64>(), text(), text()).prop_map(|(call, model, purpose)| {
                Event::LlmStarted(LlmCallStarted {
                    call,
                    model,
                    purpose,
                })
            }),
            (
                (any::<u64>(), text(), text()),
                proptest::option::of(any::<u64>()),
                (num(), proptest::option::of(num())),
                any::<u32>(),
                any::<bool>(),
                proptest::option::of(text())
            )
                .prop_map(
                    |(
                        (call, model, purpose),
                        tokens,
                        (latency_ms, first_token_ms),
                        retries,
                        memoized,
                        error,
                    )| {
                        Event::Llm(LlmCall {
                            call,
                            model,
                            purpose,
                            prompt_tokens: tokens,
                            completion_tokens: tokens,
                            latency_ms,
                            first_token_ms,
                            retries,
                            memoized,
                            error,
                        })
                    }
                ),
            (proptest::option::of(any::<u32>()), text())
                .prop_map(|(turn, message)| Event::Warning(Warning { turn, message })),
            (any::<u64>(), node()).prop_map(|(tick, node)| {
                Event::DryRun(DryRunLine {
                    tick,
                    event: DryRunEvent::Node(node),
                })
            }),
            (any::<u64>(), status()).prop_map(|(tick, status)| Event::DryRun(DryRunLine {
                tick,
                event: DryRunEvent::Root { status }
            })),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn every_event_reads_back_from_its_json_line(events in proptest::collection::vec(event(), 1..8)) {
            let text: String = events.iter().map(|e| e.to_json_line() + "\n").collect();
            let back = read_stream(&text, "stream.jsonl").map_err(TestCaseError::fail)?;
            prop_assert_eq!(back, events);
        }
    }

    #[test]
    fn a_bad_line_is_named_by_its_number_and_event() {
        let text = "{\"event\":\"STREAM\",\"version\":1,\"command\":\"run\"}\n{\"event\":\"TURN\",\"turn\":1}\n";
        let e = read_stream(text, "run.jsonl").unwrap_err();
        assert!(
            e.starts_with("run.jsonl:2: event TURN: missing field"),
            "{e}"
        );
        let e = Event::from_json_line("{\"event\":\"NOPE\"}").unwrap_err();
        assert_eq!(e, "unknown event NOPE");
        let newer = format!(
            "{{\"event\":\"STREAM\",\"version\":{},\"command\":\"run\"}}",
            STREAM_VERSION + 1
        );
        assert!(Event::from_json_line(&newer)
            .unwrap_err()
            .contains("upgrade moa-console"));
    }

    #[test]
    fn exec_lines_keep_the_names_and_fields_scripts_read() {
        let line = Event::exec(
            1.5,
            ExecEvent::Verdict {
                uid: 3,
                id: "IsBlenderOn".into(),
                checker: "truth".into(),
                verdict: VerdictKind::DoesNotHold,
                reason: "off".into(),
                status: Status::Failure,
            },
        )
        .to_json_line();
        let v: serde_json::Value = serde_json::from_str(&line).unwrap();
        assert_eq!(v["t"], 1.5);
        assert_eq!(v["event"], "VERDICT");
        assert_eq!(v["verdict"], "does not hold");
        assert_eq!(v["status"], "FAILURE");
    }
}
