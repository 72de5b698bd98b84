//! Arbitrary execution and node events, for the JSON-line round trip.

use super::*;
use crate::bt::engine::{Call, Category, Counter, CounterKind, HookKind, HookPosition};
use crate::exec::{ActionEnd, InstanceState, LoopStats, NodeRow, VerdictKind};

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

pub(super) fn exec() -> impl Strategy<Value = ExecEvent> {
    let row = (
        1..100u32,
        proptest::option::of(1..100u32),
        text(),
        proptest::option::of(text()),
        (any::<u32>(), proptest::option::of(any::<u32>())),
    )
        .prop_map(|(uid, parent, id, name, (line, num_cycles))| NodeRow {
            uid,
            parent,
            kind: Category::Decorator,
            id,
            name,
            line,
            num_cycles,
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
pub(super) fn node() -> impl Strategy<Value = NodeEvent> {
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
