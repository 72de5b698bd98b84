//! Every view drawn on a `TestBackend` at 80×24 and 120×40 from a scripted
//! session's events (no clock: the events carry time), compared with insta
//! snapshots; colour only where it is allowed.

use super::operator::Request;
use super::state::{App, Prompt, View};
use super::update::apply;
use super::views;
use crate::bt::engine::{Counter, CounterKind, NodeEvent, Status};
use crate::dialogue::events::{Dropped, ProxyAnswer};
use crate::dialogue::{AnswerStatus, DialogueEvent, Question};
use crate::exec::{ExecEvent, VerdictKind};
use crate::session::event::{SessionEvent, StreamHeader, WeakNode};
use crate::session::operators::TreeReview;
use crate::session::{Event, SessionStatus, STREAM_VERSION};
use ratatui::backend::TestBackend;
use ratatui::style::Color;
use ratatui::Terminal;

mod review;
mod screens;
mod top;

fn smoothie() -> String {
    std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/trees/smoothie.xml"),
    )
    .unwrap()
}

fn d(e: DialogueEvent) -> Event {
    Event::Dialogue(e)
}

/// A smoothie session: turn 1 with three experts, the tree, a run under way.
fn session(colour: bool) -> App {
    let mut app = App::new("Make a smoothie", colour, false);
    let mut events = vec![
        Event::Stream(StreamHeader {
            version: STREAM_VERSION,
            command: "run".into(),
            session: Some("s-test".into()),
        }),
        Event::Session(SessionEvent::SessionStatus {
            session: "s-test".into(),
            status: SessionStatus::Planning,
            rho: None,
            tree: None,
        }),
        d(DialogueEvent::Tree {
            turn: 0,
            version: 1,
            repairs: 0,
            path: Some("plans/s-test/v1.xml".into()),
            xml: smoothie(),
            rows: crate::bt::TreeRows::of(&smoothie(), "plans/s-test/v1.xml"),
        }),
    ];
    let qs = [
        ("Q1", "How many strawberries go into the smoothie?"),
        ("Q2", "Can the robot close the blender lid?"),
        ("Q3", "Should the blender be switched off after blending?"),
        ("Q4", "Which cup does the customer want?"),
    ];
    for (l, t) in qs {
        events.push(d(DialogueEvent::Question {
            turn: 1,
            label: l.into(),
            text: t.into(),
            allowed: None,
        }));
    }
    let replied = |expert: &str, answered: &[&str], abstained: &[&str], dropped: &[&str]| {
        d(DialogueEvent::ExpertReplied {
            turn: 1,
            expert: expert.into(),
            answered: answered.iter().map(|s| s.to_string()).collect(),
            abstained: abstained.iter().map(|s| s.to_string()).collect(),
            dropped: dropped
                .iter()
                .map(|l| Dropped {
                    label: l.to_string(),
                    why: "not in its residual".into(),
                })
                .collect(),
            failed: None,
        })
    };
    events.push(replied("robot", &["Q2"], &["Q1", "Q3", "Q4"], &[]));
    events.push(replied("smoothie", &["Q1"], &["Q3", "Q4"], &["Q2"]));
    events.push(replied("commonsense", &["Q3"], &["Q4"], &[]));
    for (l, by, t, s) in [
        (
            "Q2",
            "robot",
            "Yes, it has the CloseBlenderLid skill.",
            AnswerStatus::Confirmed,
        ),
        ("Q1", "smoothie", "Three.", AnswerStatus::Edited),
        (
            "Q3",
            "commonsense",
            "Yes, switch it off.",
            AnswerStatus::Confirmed,
        ),
        ("Q4", "operator", "the tall glass", AnswerStatus::Given),
    ] {
        events.push(d(DialogueEvent::Answer {
            turn: 1,
            label: l.into(),
            by: by.into(),
            text: t.into(),
            status: s,
        }));
    }
    events.push(d(DialogueEvent::Turn {
        turn: 1,
        questions: 4,
        proxy: 3,
        rho: 0.75,
        expert_calls: 3,
    }));
    events.push(Event::Session(SessionEvent::Estimate {
        p: 0.344,
        threshold: 0.5,
        min_estimate: 0.0,
        weak: vec![WeakNode {
            uid: 8,
            id: "PutOneStrawberryInBlender".into(),
            name: "put one strawberry in the blender".into(),
            p: 0.3,
            line: 15,
        }],
        nodes: vec![(1, 0.344), (8, 0.3), (9, 1.0)],
    }));
    for e in events {
        apply(&mut app, &e);
    }
    app
}

fn executing(app: &mut App) {
    let x = |t: f64, e: ExecEvent| Event::exec(t, e);
    let mut events = vec![x(
        0.0,
        ExecEvent::RunStarted {
            tree: "plans/s-test/final.xml".into(),
            seed: 1,
            robot: "sim-aloha".into(),
            rate_hz: 50.0,
            time_scale: 1.0,
            nodes: Vec::new(),
            version: 0,
            continues: None,
        },
    )];
    for uid in [1, 2, 3, 4, 6, 7] {
        events.push(x(
            0.0,
            ExecEvent::Node(NodeEvent::Transition {
                uid,
                id: String::new(),
                from: Status::Idle,
                to: Status::Running,
            }),
        ));
    }
    events.push(x(
        0.0,
        ExecEvent::Verdict {
            uid: 5,
            id: "IsStrawberryAvailable".into(),
            checker: "truth".into(),
            verdict: VerdictKind::Holds,
            reason: "4 on the counter".into(),
            status: Status::Success,
        },
    ));
    events.push(x(
        2.98,
        ExecEvent::Node(NodeEvent::Counter {
            uid: 6,
            id: "RetryUntilSuccessful".into(),
            counter: Counter {
                kind: CounterKind::Retry,
                done: 1,
                total: 3,
            },
        }),
    ));
    events.push(x(
        2.98,
        ExecEvent::ActionStarted {
            uid: 8,
            id: "PutOneStrawberryInBlender".into(),
            name: "put one strawberry in the blender".into(),
            policy: "skills".into(),
            attempt: Some((2, 3)),
            cycle: Some((1, 2)),
            budget_s: 20.0,
            instruction: "pick one strawberry and drop it into the blender jar".into(),
        },
    ));
    events.push(x(
        3.0,
        ExecEvent::Node(NodeEvent::Transition {
            uid: 8,
            id: String::new(),
            from: Status::Idle,
            to: Status::Running,
        }),
    ));
    events.push(x(
        4.5,
        ExecEvent::Loop {
            rate_hz: 50.0,
            jitter_p99_ms: 0.41,
            periods: 50,
        },
    ));
    events.push(x(
        4.5,
        ExecEvent::OperatorAlert {
            uid: 11,
            name: "ask staff: strawberry".into(),
        },
    ));
    for e in events {
        apply(app, &e);
    }
}

fn screen(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| views::draw(f, app)).unwrap();
    t
}

fn both_sizes(name: &str, app: &App) {
    for (w, h) in [(80, 24), (120, 40)] {
        insta::assert_snapshot!(format!("{name}_{w}x{h}"), screen(app, w, h).backend());
    }
}

fn q(label: &str, text: &str) -> Question {
    Question::new(label, text)
}

#[test]
fn dialogue_with_the_turns_questions_open() {
    let mut app = session(false);
    app.prompt = Some(Prompt::from_request(Request::Answers {
        turn: 2,
        questions: vec![
            q("Q1", "Which fruit replaces the kiwi?"),
            q("Q2", "How long should it blend?"),
        ],
    }));
    for c in "banana".chars() {
        super::update::key(
            &mut app,
            crossterm::event::KeyEvent::new(
                crossterm::event::KeyCode::Char(c),
                crossterm::event::KeyModifiers::NONE,
            ),
        );
    }
    both_sizes("dialogue_answers", &app);
}

/// Keys into the console, as the terminal sends them.
fn keys(app: &mut App, codes: &[crossterm::event::KeyCode]) -> Vec<super::update::Command> {
    codes
        .iter()
        .flat_map(|c| {
            super::update::key(
                app,
                crossterm::event::KeyEvent::new(*c, crossterm::event::KeyModifiers::NONE),
            )
        })
        .collect()
}

#[test]
fn a_question_shows_its_choices_refuses_others_and_picks_with_the_arrows() {
    use crate::dialogue::questions::Allowed;
    use crossterm::event::KeyCode;
    let mut app = session(false);
    let speed = Question {
        allowed: Some(Allowed::Choice {
            choices: vec!["low".into(), "medium".into(), "high".into()],
        }),
        ..q("Q1", "Which blender speed should be used?")
    };
    let count = Question {
        allowed: Some(Allowed::Count { max: 99 }),
        ..q("Q2", "How many kiwi pieces go into the smoothie?")
    };
    app.prompt = Some(Prompt::from_request(Request::Answers {
        turn: 1,
        questions: vec![speed, count],
    }));
    let typed: Vec<KeyCode> = "fast".chars().map(KeyCode::Char).collect();
    keys(&mut app, &typed);
    // Outside the choices: refused in one line, the text kept, nothing sent.
    assert!(keys(&mut app, &[KeyCode::Enter]).is_empty());
    insta::assert_snapshot!("answers_refused_80x24", screen(&app, 80, 24).backend());
    // ↑↓ step through the choices; Enter takes one.
    keys(
        &mut app,
        &[KeyCode::Down, KeyCode::Down, KeyCode::Down, KeyCode::Up],
    );
    let sent = keys(&mut app, &[KeyCode::Enter]);
    assert_eq!(
        sent,
        [super::update::Command::Answered(0, "medium".into())],
        "the second choice after three downs and an up"
    );
    let typed: Vec<KeyCode> = "lots".chars().map(KeyCode::Char).collect();
    keys(&mut app, &typed);
    assert!(keys(&mut app, &[KeyCode::Enter]).is_empty());
    let Some(Prompt::Answers(answers)) = &app.prompt else {
        panic!("the prompt stays open")
    };
    assert_eq!(
        answers.refused.as_deref(),
        Some("the answer names no number; give a count from 0 to 99")
    );
}

#[test]
fn a_model_call_in_flight_shows_who_how_long_and_its_tokens() {
    let mut app = App::new("Make a smoothie", false, false);
    apply(
        &mut app,
        &Event::LlmStarted(crate::session::event::LlmCallStarted {
            call: 1,
            model: "planner".into(),
            purpose: "generate".into(),
        }),
    );
    let live = crate::calls::CallView {
        call: 1,
        model: "planner".into(),
        purpose: "generate".into(),
        elapsed: std::time::Duration::from_millis(12_340),
        tokens: 140,
        retries: 1,
    };
    super::update::update(
        &mut app,
        super::update::AppEvent::Tick {
            now: std::time::Instant::now(),
            log: Vec::new(),
            dropped: 0,
            calls: Some(vec![live]),
        },
    );
    insta::assert_snapshot!("call_in_flight_80x24", screen(&app, 80, 24).backend());
    // Its end takes it away, into the log with its tokens.
    apply(
        &mut app,
        &Event::Llm(crate::session::event::LlmCall {
            call: 1,
            model: "planner".into(),
            purpose: "generate".into(),
            prompt_tokens: Some(400),
            completion_tokens: Some(152),
            latency_ms: 13_000.0,
            first_token_ms: None,
            retries: 1,
            memoized: false,
            error: None,
        }),
    );
    assert!(app.calls.is_empty());
    assert_eq!(
        app.log.back().map(String::as_str),
        Some("llm planner generate 13000 ms, 152 tokens, 1 retries")
    );
}

#[test]
fn dialogue_batch_confirmation() {
    let mut app = session(false);
    let p = |l: &str, by: &str, t: &str| ProxyAnswer {
        label: l.into(),
        question: format!("question {l}?"),
        by: by.into(),
        text: t.into(),
    };
    app.prompt = Some(Prompt::from_request(Request::Confirm {
        turn: 1,
        proxies: vec![
            p("Q2", "robot", "Yes, it has the CloseBlenderLid skill."),
            p("Q1", "smoothie", "Two strawberries."),
            p("Q3", "commonsense", "Yes, switch it off."),
        ],
    }));
    if let Some(Prompt::Confirm(p)) = &mut app.prompt {
        p.decisions[1] = crate::dialogue::run::Decision::Reject;
    }
    both_sizes("dialogue_confirm", &app);
}

#[test]
fn the_tree_before_it_runs_with_the_estimate_and_the_accept_prompt() {
    let mut app = session(false);
    app.view = View::Tree;
    app.prompt = Some(Prompt::AcceptTree(TreeReview {
        version: 2,
        path: "plans/s-test/final.xml".into(),
        estimate: Some(0.344),
        below_estimate: false,
    }));
    both_sizes("tree_accept", &app);
}

#[test]
fn a_repair_of_a_failed_step_with_its_diff_estimates_and_keys() {
    let mut app = session(false);
    executing(&mut app);
    app.prompt = Some(Prompt::from_request(Request::Repair(
        crate::session::operators::RepairReview {
            round: 1,
            failure: "banana_or_staff failed before any attempt (IsBananaAvailable does not hold: 0 banana on the table)".into(),
            path: "banana_or_staff".into(),
            old: vec![
                "<Selector name=\"banana_or_staff\">".into(),
                "  <Action ID=\"PutOneBananaInBlender\"/>".into(),
                "</Selector>".into(),
            ],
            new: vec![
                "<Fallback name=\"kiwi_for_banana\">".into(),
                "  <Action ID=\"PutOneKiwiInBlender\"/>".into(),
                "</Fallback>".into(),
            ],
            estimate_old: Some(0.344),
            estimate_new: Some(0.41),
            version: 5,
            tree: "plans/s-test/v5.xml".into(),
            caution: None,
        },
    )));
    both_sizes("recovery_prompt", &app);
    // A whole step each side (the demo's banana and kiwi, 12 lines each): the
    // diff is cut, the key line stays, and the tree stays in view above it.
    let mut long = app.clone();
    if let Some(Prompt::Repair(r)) = &long.prompt {
        let step = |f: &str| -> Vec<String> {
            let leaves = (0..11).map(|i| format!("  <Action ID=\"Node{i}{f}\"/>"));
            std::iter::once("<Sequence>".to_string())
                .chain(leaves)
                .chain(["</Sequence>".to_string()])
                .collect()
        };
        let mut review = r.review.clone();
        review.old = step("banana");
        review.new = step("kiwi");
        long.prompt = Some(Prompt::Repair(super::prompts::Repair::new(review)));
    }
    let text = format!("{:?}", screen(&long, 80, 24).backend());
    assert!(text.contains("k keep it and go on"), "{text}");
    assert!(text.contains("more lines (t shows the tree)"), "{text}");
    assert!(text.contains("┌ tree v1"), "{text}");
    insta::assert_snapshot!(
        "recovery_prompt_long_80x24",
        screen(&long, 80, 24).backend()
    );
    // `t` folds the diff away: the tree has the screen, the keys stay; `t`
    // again brings the diff back.
    use crossterm::event::KeyCode as Code;
    let mut folded = long.clone();
    keys(&mut folded, &[Code::Char('t')]);
    let text = format!("{:?}", screen(&folded, 80, 24).backend());
    assert!(!text.contains("Node3kiwi"), "{text}");
    assert!(text.contains("t the diff"), "{text}");
    insta::assert_snapshot!(
        "recovery_prompt_folded_80x24",
        screen(&folded, 80, 24).backend()
    );
    keys(&mut folded, &[Code::Char('t')]);
    assert_eq!(
        format!("{:?}", screen(&folded, 80, 24).backend()),
        format!("{:?}", screen(&long, 80, 24).backend())
    );
    // `e` opens the note; Enter sends it as another round.
    use crossterm::event::KeyCode;
    let mut keyed = app.clone();
    keys(
        &mut keyed,
        &[KeyCode::Char('e'), KeyCode::Char('n'), KeyCode::Char('o')],
    );
    assert_eq!(
        keys(&mut keyed, &[KeyCode::Enter]),
        vec![super::update::Command::Reply(
            super::operator::Reply::Repair(crate::session::operators::RepairChoice::Note(
                "no".into()
            ))
        )]
    );
    let mut keyed = app.clone();
    assert_eq!(
        keys(&mut keyed, &[KeyCode::Char('k')]),
        vec![super::update::Command::Reply(
            super::operator::Reply::Repair(crate::session::operators::RepairChoice::Keep)
        )]
    );
}

#[test]
fn the_tree_while_it_runs_with_the_execution_panel_and_an_alert() {
    let mut app = session(false);
    executing(&mut app);
    both_sizes("tree_running", &app);
}

#[test]
fn help_plugins_and_a_screen_too_small() {
    let mut app = session(false);
    app.help = true;
    insta::assert_snapshot!("help_80x24", screen(&app, 80, 24).backend());
    app.help = false;
    app.view = View::Plugins;
    apply(
        &mut app,
        &Event::Session(SessionEvent::Plugins {
            plugins: vec![crate::session::event::PluginRow {
                file: "target/debug/libmoa_plugin_sim_aloha.so".into(),
                name: Some("sim-aloha".into()),
                version: Some("0.1.0".into()),
                kinds: vec!["robot".into(), "policy".into(), "checker".into()],
                refused: None,
            }],
        }),
    );
    both_sizes("plugins", &app);
    app.view = View::Log;
    apply(
        &mut app,
        &Event::warning(Some(1), "expert smoothie: dropped second answers: Q2"),
    );
    both_sizes("log", &app);
    insta::assert_snapshot!("too_small", screen(&app, 60, 20).backend());
}

#[test]
fn colour_only_where_allowed_and_state_readable_without_it() {
    let colours = |app: &App| {
        let t = screen(app, 120, 40);
        t.backend()
            .buffer()
            .content()
            .iter()
            .filter(|c| c.fg != Color::Reset)
            .count()
    };
    let mut plain = session(false);
    executing(&mut plain);
    let mut coloured = session(true);
    executing(&mut coloured);
    assert_eq!(colours(&plain), 0, "NO_COLOR: no colour at all");
    assert!(colours(&coloured) > 0);
    // Without colour the running path is in reverse video and statuses are words.
    let t = screen(&plain, 120, 40);
    let text = t.backend().to_string();
    assert!(text.contains("● RUNNING"), "{text}");
    assert!(text.contains("attempt 2/3"), "{text}");
    let reversed = t
        .backend()
        .buffer()
        .content()
        .iter()
        .filter(|c| c.modifier.contains(ratatui::style::Modifier::REVERSED))
        .count();
    assert!(reversed > 0);
}

#[test]
fn a_recording_with_impossible_uids_draws_without_a_panic() {
    let mut app = session(false);
    executing(&mut app);
    for uid in [0, 9_999, u32::MAX] {
        apply(
            &mut app,
            &Event::exec(
                5.0,
                ExecEvent::Verdict {
                    uid,
                    id: "X".into(),
                    checker: "c".into(),
                    verdict: VerdictKind::Uncertain,
                    reason: "?".into(),
                    status: Status::Failure,
                },
            ),
        );
        apply(
            &mut app,
            &Event::exec(
                5.0,
                ExecEvent::ActionStarted {
                    uid,
                    id: "X".into(),
                    name: "x".into(),
                    policy: "p".into(),
                    attempt: None,
                    cycle: None,
                    budget_s: 1.0,
                    instruction: String::new(),
                },
            ),
        );
        for (w, h) in [(80, 24), (120, 40)] {
            screen(&app, w, h);
        }
    }
}

#[test]
fn a_failed_session_shows_its_whole_reason_in_the_dialogue() {
    let mut app = App::new("Make a smoothie", false, false);
    for e in [
        Event::Stream(StreamHeader {
            version: STREAM_VERSION,
            command: "run".into(),
            session: Some("s1-ab".into()),
        }),
        Event::Session(SessionEvent::SessionStatus {
            session: "s1-ab".into(),
            status: SessionStatus::Failed,
            rho: None,
            tree: None,
        }),
    ] {
        apply(&mut app, &e);
    }
    app.finished = Some(
        "session failed: session s1-ab: planner: gave up after 4 attempts: cannot connect: http://127.0.0.1:11434: connection refused (the answers recorded before are kept: resume with --resume s1-ab)".into(),
    );
    let t = screen(&app, 80, 24);
    let cells: Vec<&str> = t
        .backend()
        .buffer()
        .content()
        .iter()
        .map(|c| c.symbol())
        .collect();
    // The rows inside the border, joined: a reason wrapped over rows reads on.
    let flat = cells
        .chunks(80)
        .map(|row| {
            row.concat()
                .trim_matches(|c| c == '│' || c == ' ')
                .to_string()
        })
        .filter(|r| !r.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    // Not "drafting" any more, and every word of the reason is on the screen.
    assert!(!flat.contains("drafting"));
    for w in ["connection refused", "--resume s1-ab)"] {
        assert!(flat.contains(w), "{w} not on the screen:\n{}", t.backend());
    }
    both_sizes("failed_session", &app);
}

#[test]
fn a_long_log_line_wraps_whole_and_the_log_scrolls_back() {
    use crossterm::event::KeyCode;
    let mut app = App::new("Make a smoothie", false, false);
    app.view = View::Log;
    let long = format!("plugin sim-aloha: {} END", "word ".repeat(40));
    app.log_line(long);
    for k in 0..40 {
        app.log_line(format!("line {k}"));
    }
    let text = |app: &App| {
        let t = screen(app, 80, 24);
        let b = t.backend().buffer().clone();
        (0..24)
            .map(|y| {
                (0..80)
                    .map(|x| b[(x, y)].symbol().to_string())
                    .collect::<String>()
            })
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(text(&app).contains("line 39") && !text(&app).contains("END"));
    keys(&mut app, &[KeyCode::Home]);
    let back = text(&app);
    assert!(back.contains("END"), "the whole line, wrapped:\n{back}");
    assert!(back.contains("lines back · End follows"), "{back}");
    keys(&mut app, &[KeyCode::End]);
    assert!(text(&app).contains("line 39"));
}

#[test]
fn z_shows_the_tree_alone() {
    let mut app = session(false);
    executing(&mut app);
    app.view = View::Tree;
    let before = format!("{:?}", screen(&app, 80, 24).backend());
    keys(&mut app, &[crossterm::event::KeyCode::Char('z')]);
    let after = format!("{:?}", screen(&app, 80, 24).backend());
    assert!(before.contains(" execution "), "{before}");
    assert!(!after.contains(" execution "), "{after}");
}

/// An `exec` stream carries no planned tree: the run's node table is shown, and
/// a skipped node reads "(last time: SKIPPED)".
#[test]
fn an_exec_stream_shows_its_node_table_as_the_tree() {
    use crate::bt::engine::Category;
    use crate::exec::events::NodeRow;
    let row = |uid, parent, kind, id: &str, name: Option<&str>| NodeRow {
        uid,
        parent,
        kind,
        id: id.into(),
        name: name.map(str::to_string),
        line: uid + 1,
        num_cycles: None,
    };
    let mut app = App::new("exec", false, false);
    let x = |e: ExecEvent| Event::exec(0.0, e);
    for e in [
        x(ExecEvent::RunStarted {
            tree: "t.xml".into(),
            seed: 1,
            robot: "sim-aloha".into(),
            rate_hz: 50.0,
            time_scale: 0.0,
            nodes: vec![
                row(1, None, Category::Control, "Sequence", None),
                row(2, Some(1), Category::Action, "Script", Some("count")),
                row(
                    3,
                    Some(1),
                    Category::Decorator,
                    "Repeat",
                    Some("add_bananas"),
                ),
                row(4, Some(3), Category::Action, "PutOneBananaInBlender", None),
            ],
            version: 0,
            continues: None,
        }),
        x(ExecEvent::Node(NodeEvent::Skipped {
            uid: 3,
            id: "Repeat".into(),
        })),
    ] {
        apply(&mut app, &e);
    }
    assert_eq!(app.tree.nodes.len(), 4);
    assert_eq!(app.tree.nodes[0].children, vec![2, 3]);
    assert_eq!(app.tree.nodes[3].depth, 2);
    app.view = View::Tree;
    let text = format!("{:?}", screen(&app, 80, 24).backend().buffer());
    assert!(text.contains("add_bananas (Repeat)"), "{text}");
    assert!(text.contains("(last time: SKIPPED)"), "{text}");
}

/// A repair round shows its trees while the robot holds; a kept repair marks
/// only its own lines as new, and a declined one gives the view back the tree
/// that goes on running, with its statuses.
#[test]
fn the_tree_view_follows_a_repair_kept_or_declined() {
    let x = |t: f64, e: ExecEvent| Event::exec(t, e);
    let failure: crate::exec::recovery::FailureContext =
        serde_json::from_value(serde_json::json!({
            "uid": 3, "id": "Fallback", "path": "banana_or_staff", "line": 9, "col": 7,
            "staff_uid": 9, "attempts": [], "succeeded": [], "blackboard": []
        }))
        .unwrap();
    let mut app = session(false);
    executing(&mut app);
    let (version, nodes, marks) = (
        app.tree.version,
        app.tree.nodes.clone(),
        app.tree.marks.clone(),
    );
    assert!(marks.is_some());
    let rows: Vec<crate::exec::NodeRow> = nodes
        .iter()
        .map(|n| crate::exec::NodeRow {
            uid: n.uid,
            parent: n.parent,
            kind: n.category,
            id: n.id.clone(),
            name: n.name.clone(),
            line: n.span.line,
            num_cycles: n.literal_cycles(),
        })
        .collect();
    let kiwi = r#"<root BTCPP_format="4" main_tree_to_execute="R"><BehaviorTree ID="R"><Action ID="PutOneKiwiInBlender"/></BehaviorTree></root>"#;
    let round = |app: &mut App| {
        super::update::apply(
            app,
            &x(
                5.0,
                ExecEvent::RecoveryStarted {
                    failure: failure.clone(),
                },
            ),
        );
        // The round's proposal, a document of the step alone.
        super::update::apply(
            app,
            &d(DialogueEvent::Tree {
                turn: 1000,
                version: version + 1,
                repairs: 0,
                path: None,
                xml: kiwi.into(),
                rows: crate::bt::TreeRows::of(kiwi, "tree.xml"),
            }),
        );
        assert_eq!(
            app.tree.nodes.len(),
            1,
            "the proposal is shown while the robot holds"
        );
    };
    let resumed = |replaced: Option<u32>, nodes: Vec<crate::exec::NodeRow>| {
        x(
            5.0,
            ExecEvent::RunResumed {
                at: crate::exec::events::ResumedAt {
                    uid: 3,
                    id: "Fallback".into(),
                    path: "banana_or_staff".into(),
                },
                replaced,
                tree: "plans/s-test/v3.xml".into(),
                version: if replaced.is_some() { version + 2 } else { 0 },
                nodes,
                note: replaced.is_none().then(|| "not offered".into()),
            },
        )
    };
    // Declined: the running tree comes back as it was.
    let mut declined = app.clone();
    round(&mut declined);
    super::update::apply(&mut declined, &resumed(None, Vec::new()));
    let dbg = |v: &dyn std::fmt::Debug| format!("{v:?}");
    assert_eq!(dbg(&declined.tree.nodes), dbg(&nodes));
    assert_eq!(declined.tree.version, version);
    assert_eq!(dbg(&declined.tree.marks), dbg(&marks), "with its statuses");
    assert_eq!(declined.tree.changed, app.tree.changed);
    // Kept: the round's last tree (the running one, a step renamed) is the one
    // the run resumes with; its one new line is marked, its ports are kept.
    let mut kept = app.clone();
    round(&mut kept);
    let kept_xml = smoothie().replace("strawberry_or_staff", "kiwi_for_strawberry");
    super::update::apply(
        &mut kept,
        &d(DialogueEvent::Tree {
            turn: 1000,
            version: version + 2,
            repairs: 0,
            path: Some("plans/s-test/v3.xml".into()),
            xml: kept_xml.clone(),
            rows: crate::bt::TreeRows::of(&kept_xml, "plans/s-test/v3.xml"),
        }),
    );
    let mut new_rows = rows.clone();
    new_rows[2].name = Some("kiwi_for_strawberry".into());
    super::update::apply(&mut kept, &resumed(Some(3), new_rows));
    assert_eq!(kept.tree.version, version + 2);
    assert_eq!(kept.tree.changed, [3].into_iter().collect());
    // A later round that is declined leaves those marks as they were.
    round(&mut kept);
    super::update::apply(&mut kept, &resumed(None, Vec::new()));
    assert_eq!(kept.tree.changed, [3].into_iter().collect());
    assert_eq!(kept.tree.version, version + 2);
    assert!(!nodes[1].ports.is_empty());
    assert_eq!(
        dbg(&kept.tree.nodes[1].ports),
        dbg(&nodes[1].ports),
        "the Repeat keeps its num_cycles"
    );
}

/// `s` at the repair prompt: the repair is not kept and the run stops; the
/// tree view shows the tree that ran (not the proposal), its running nodes
/// halted as after Ctrl-S.
#[test]
fn a_repair_not_kept_gives_the_view_back_the_running_tree_halted() {
    let x = |t: f64, e: ExecEvent| Event::exec(t, e);
    let failure: crate::exec::recovery::FailureContext =
        serde_json::from_value(serde_json::json!({
            "uid": 3, "id": "Fallback", "path": "banana_or_staff", "line": 9, "col": 7,
            "staff_uid": 9, "attempts": [], "succeeded": [], "blackboard": []
        }))
        .unwrap();
    let mut app = session(false);
    executing(&mut app);
    let (version, nodes) = (app.tree.version, app.tree.nodes.clone());
    let kiwi = r#"<root BTCPP_format="4" main_tree_to_execute="R"><BehaviorTree ID="R"><Action ID="PutOneKiwiInBlender"/></BehaviorTree></root>"#;
    let mut events = vec![
        x(5.0, ExecEvent::RecoveryStarted { failure }),
        d(DialogueEvent::Tree {
            turn: 1000,
            version: version + 3,
            repairs: 0,
            path: None,
            xml: kiwi.into(),
            rows: crate::bt::TreeRows::of(kiwi, "tree.xml"),
        }),
        Event::Session(SessionEvent::RecoveryDecided {
            round: 1,
            decision: "stop".into(),
            version: version + 3,
            by: "operator".into(),
            why: None,
        }),
    ];
    // The stop halts what ran.
    for uid in [8, 7, 6] {
        events.push(x(
            5.0,
            ExecEvent::Node(NodeEvent::Transition {
                uid,
                id: String::new(),
                from: Status::Running,
                to: Status::Idle,
            }),
        ));
        events.push(x(
            5.0,
            ExecEvent::Node(NodeEvent::Halted {
                uid,
                id: String::new(),
            }),
        ));
    }
    events.push(x(5.0, ExecEvent::Stopped { latency_ms: 0.7 }));
    for e in events {
        apply(&mut app, &e);
    }
    let dbg = |v: &dyn std::fmt::Debug| format!("{v:?}");
    assert_eq!(dbg(&app.tree.nodes), dbg(&nodes), "the tree that ran");
    assert_eq!(app.tree.version, version);
    assert!(app.tree.marks.as_ref().unwrap().get(8).halted);
    let text = format!("{:?}", screen(&app, 120, 40).backend());
    assert!(text.contains(&format!("┌ tree v{version} ")), "{text}");
    assert!(text.contains("◌ halted"), "{text}");
    assert!(!text.contains("PutOneKiwiInBlender"), "{text}");
}

/// After a kept repair's swap only the nodes the repair's diff added carry
/// `+`: a tree written back with `Fallback` for `Selector` (the same node, by
/// the diff's meaning) marks nothing outside the repaired step.
#[test]
fn after_a_swap_only_the_nodes_the_diff_added_are_marked_new() {
    let x = |t: f64, e: ExecEvent| Event::exec(t, e);
    let failure: crate::exec::recovery::FailureContext =
        serde_json::from_value(serde_json::json!({
            "uid": 3, "id": "Fallback", "path": "strawberry_or_staff", "line": 10, "col": 9,
            "staff_uid": 11, "attempts": [], "succeeded": [], "blackboard": []
        }))
        .unwrap();
    let mut app = session(false);
    executing(&mut app);
    let version = app.tree.version;
    let xml = smoothie()
        .replace("<Selector", "<Fallback")
        .replace("</Selector", "</Fallback")
        .replacen(
            r#"<Action ID="PutOneStrawberryInBlender" name="put one strawberry in the blender"/>"#,
            r#"<Action ID="PutOneKiwiInBlender" name="put one kiwi in the blender"/>"#,
            1,
        );
    let rows = crate::bt::TreeRows::of(&xml, "plans/s-test/v3.xml");
    let new_nodes = rows.get().unwrap().unwrap().to_vec();
    let kiwi = new_nodes
        .iter()
        .find(|n| {
            n.id == "PutOneKiwiInBlender"
                && n.name.as_deref() == Some("put one kiwi in the blender")
        })
        .unwrap()
        .uid;
    let table: Vec<crate::exec::NodeRow> = new_nodes
        .iter()
        .map(|n| crate::exec::NodeRow {
            uid: n.uid,
            parent: n.parent,
            kind: n.category,
            id: n.id.clone(),
            name: n.name.clone(),
            line: n.span.line,
            num_cycles: n.literal_cycles(),
        })
        .collect();
    for e in [
        x(5.0, ExecEvent::RecoveryStarted { failure }),
        d(DialogueEvent::Tree {
            turn: 1000,
            version: version + 1,
            repairs: 0,
            path: Some("plans/s-test/v3.xml".into()),
            xml: xml.clone(),
            rows,
        }),
        x(
            5.0,
            ExecEvent::RunResumed {
                at: crate::exec::events::ResumedAt {
                    uid: 3,
                    id: "Fallback".into(),
                    path: "strawberry_or_staff".into(),
                },
                replaced: Some(3),
                tree: "plans/s-test/v3.xml".into(),
                version: version + 1,
                nodes: table,
                note: None,
            },
        ),
    ] {
        apply(&mut app, &e);
    }
    assert_eq!(app.tree.changed, [kiwi].into_iter().collect());
    let t = screen(&app, 120, 40);
    let b = t.backend().buffer();
    let rows: Vec<String> = (0..40)
        .map(|y| (0..120).map(|x| b[(x, y)].symbol()).collect())
        .collect();
    let text = rows.join("\n");
    // The `+` column: the tree's third, after its frame and status.
    let marked: Vec<&String> = rows
        .iter()
        .filter(|r| r.chars().nth(2) == Some('+'))
        .collect();
    assert_eq!(marked.len(), 1, "{text}");
    assert!(marked[0].contains("put one kiwi"), "{text}");
}

/// At 120×40 (the tree beside the execution panel) a counter is never cut
/// and the statuses stand in one column; an idle node's past status reads as
/// history ("last time"), not as its result beside its counter.
#[test]
fn counters_are_whole_and_statuses_in_one_column_at_120x40() {
    let mut app = session(false);
    executing(&mut app);
    let x = |e: NodeEvent| Event::exec(6.0, ExecEvent::Node(e));
    for e in [
        NodeEvent::Transition {
            uid: 6,
            id: String::new(),
            from: Status::Running,
            to: Status::Success,
        },
        NodeEvent::Counter {
            uid: 6,
            id: "RetryUntilSuccessful".into(),
            counter: Counter {
                kind: CounterKind::Retry,
                done: 0,
                total: 3,
            },
        },
        NodeEvent::Transition {
            uid: 6,
            id: String::new(),
            from: Status::Success,
            to: Status::Idle,
        },
    ] {
        apply(&mut app, &x(e));
    }
    let t = screen(&app, 120, 40);
    let b = t.backend().buffer();
    let rows: Vec<String> = (0..40)
        .map(|y| (0..120).map(|x| b[(x, y)].symbol()).collect())
        .collect();
    let text = rows.join("\n");
    let retry = rows
        .iter()
        .find(|r| r.contains("attempts failed"))
        .expect("the retry's row");
    assert!(retry.contains("⟲ RetryUntil"), "{text}");
    assert!(retry.contains("[1 of 3 attempts failed]"), "{text}");
    assert!(retry.contains("(last time: SUCCESS)"), "{text}");
    let col = |r: &String, s: &str| r.find(s).map(|i| r[..i].chars().count());
    let running = rows
        .iter()
        .find(|r| r.contains("make_smoothie"))
        .expect("the root's row");
    assert_eq!(
        col(retry, "(last time"),
        col(running, "● RUNNING"),
        "one status column:\n{text}"
    );
}

/// Small words: a Repeat whose name says its count is not told it twice; a
/// turn not yet answered says so; the planned tree's review says it waits
/// on the operator; a replay of a run that had no planning, played to its
/// end, says neither "starting" nor that the planner drafts.
#[test]
fn small_words_say_each_thing_once_and_truly() {
    let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="T"><Repeat num_cycles="2" name="PutOneStrawberryInBlender x2"><Action ID="A"/></Repeat></BehaviorTree></root>"#;
    let nodes = crate::bt::tree_nodes(xml, "t.xml").unwrap();
    let label = crate::bt::render::label(&nodes[0]);
    assert_eq!(label, "PutOneStrawberryInBlender x2 (Repeat)");
    let other = crate::bt::tree_nodes(&xml.replace(" x2", ""), "t.xml").unwrap();
    assert_eq!(
        crate::bt::render::label(&other[0]),
        "PutOneStrawberryInBlender (Repeat) ×2"
    );

    let mut asked = App::new("Make a smoothie", false, false);
    apply(
        &mut asked,
        &d(DialogueEvent::Question {
            turn: 1,
            label: "Q1".into(),
            text: "How many strawberries?".into(),
            allowed: None,
        }),
    );
    let text: String = views::dialogue::lines(&asked, 80)
        .iter()
        .map(|l| l.to_string() + "\n")
        .collect();
    assert!(
        text.contains("turn 1: 1 question, no answers yet"),
        "{text}"
    );
    assert!(!text.contains("experts –"), "{text}");

    let review = tests_review_app();
    let top = format!("{:?}", screen(&review, 120, 40).backend());
    assert!(top.contains("plan awaits review"), "{top}");

    // A recording of an `exec` run, played to its end.
    let rows: Vec<crate::exec::NodeRow> = session(false)
        .tree
        .nodes
        .iter()
        .map(|n| crate::exec::NodeRow {
            uid: n.uid,
            parent: n.parent,
            kind: n.category,
            id: n.id.clone(),
            name: n.name.clone(),
            line: n.span.line,
            num_cycles: n.literal_cycles(),
        })
        .collect();
    let events = [
        Event::exec(
            0.0,
            ExecEvent::RunStarted {
                tree: "t.xml".into(),
                seed: 1,
                robot: "sim-aloha".into(),
                rate_hz: 50.0,
                time_scale: 0.0,
                nodes: rows,
                version: 0,
                continues: None,
            },
        ),
        Event::exec(
            9.0,
            ExecEvent::RunEnded {
                status: Status::Success,
                stopped: false,
                ticks: 450,
                sim_time_s: 9.0,
                wall_time_s: 0.1,
                loop_stats: Default::default(),
            },
        ),
    ];
    let mut replay = App::new("", false, false);
    replay.review = Some((0, events.len(), false));
    for e in events {
        super::update::update(&mut replay, super::update::AppEvent::Session(e));
    }
    let mut both = String::new();
    for v in [View::Tree, View::Dialogue] {
        replay.view = v;
        both += &format!("{:?}", screen(&replay, 80, 24).backend());
    }
    assert!(!both.contains("starting"), "{both}");
    assert!(both.contains("○ idle  ended"), "{both}");
    assert!(!both.contains("drafting"), "{both}");
    assert!(both.contains("no planning in this session"), "{both}");
}

fn tests_review_app() -> App {
    review::at_review(false, false)
}
