//! Tests of the session events and their JSON lines.

use super::*;
use crate::exec::VerdictKind;
use proptest::prelude::*;

#[path = "event_exec.rs"]
mod exec_events;
#[path = "event_session.rs"]
mod session_events;

use exec_events::{exec, node};
use session_events::{dialogue, session_event};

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

#[test]
fn a_tree_version_carries_its_rows_but_not_in_its_json_line() {
    let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence><Action ID="A"/><Action ID="B"/></Sequence></BehaviorTree></root>"#;
    let tree = Event::Dialogue(crate::dialogue::DialogueEvent::Tree {
        turn: 0,
        version: 1,
        repairs: 0,
        path: Some("plans/s/v1.xml".into()),
        xml: xml.into(),
        rows: crate::bt::TreeRows::of(xml, "plans/s/v1.xml"),
    });
    let line = tree.to_json_line();
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(String::as_str).collect();
    assert_eq!(
        keys,
        ["event", "turn", "version", "repairs", "path", "xml"],
        "the stream's shape is the one scripts read"
    );
    // Read back (a replay, the store), the version has its rows again.
    let Event::Dialogue(crate::dialogue::DialogueEvent::Tree { rows, .. }) =
        Event::from_json_line(&line).unwrap()
    else {
        panic!("not a tree: {line}");
    };
    let rows = rows.get().expect("rows filled in when read").unwrap();
    let ids: Vec<&str> = rows.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(ids, ["Sequence", "A", "B"]);
    assert_eq!(rows[1].parent, Some(rows[0].uid));
    // A version that does not build says why, once, in its rows.
    let Event::Dialogue(crate::dialogue::DialogueEvent::Tree { rows, .. }) =
        Event::from_json_line(r#"{"event":"TREE","turn":0,"version":2,"repairs":0,"xml":"<root"}"#)
            .unwrap()
    else {
        panic!("not a tree");
    };
    assert!(rows.get().unwrap().is_err());
}
