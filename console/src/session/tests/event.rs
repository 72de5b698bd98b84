//! Tests of the session events and their JSON lines.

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
        (text(), text(), proptest::option::of(allowed())).prop_map(|(label, text, allowed)| Asked {
            label,
            text,
            allowed,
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
        (any::<u32>(), text(), num(), num(), text()).prop_map(|(uid, joint, wanted, sent, why)| {
            ExecEvent::Clamped {
                uid,
                joint,
                wanted,
                sent,
                why,
            }
        }),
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
        (text(), text()).prop_map(|(choice, done)| SessionEvent::ResumeDecided { choice, done }),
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
