//! Arbitrary dialogue and session events, for the JSON-line round trip.

use super::*;
use crate::dialogue::events::{AnswerStatus, Asked, Dropped, ProxyAnswer};

pub(super) fn dialogue() -> impl Strategy<Value = DialogueEvent> {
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
                xml,
                rows: Default::default(),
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

pub(super) fn session_event() -> impl Strategy<Value = SessionEvent> {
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
