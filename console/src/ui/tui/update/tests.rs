//! The update's own tests: events and keys into the state, without a terminal.

use super::super::state::View;
use super::*;
use crate::dialogue::events::{Dropped, ProxyAnswer};
use crate::dialogue::run::Decision;
use crate::dialogue::{AnswerStatus, Question};
use crate::exec::ExecEvent;
use crossterm::event::{KeyCode, KeyModifiers};

fn press(code: KeyCode) -> KeyEvent {
    KeyEvent::new(code, KeyModifiers::NONE)
}

fn typed(app: &mut App, s: &str) {
    for c in s.chars() {
        key(app, press(KeyCode::Char(c)));
    }
}

fn q(label: &str) -> Question {
    Question::new(label, format!("question {label}"))
}

#[test]
fn one_update_serves_a_live_session_a_review_and_the_browser() {
    // Live: a request opens its prompt on its view; the end is said; a
    // hang-up stops and quits.
    let mut app = App::new("smoothie", false, false);
    app.view = View::Tree;
    let r = Request::Answers {
        turn: 1,
        questions: vec![q("Q1")],
    };
    assert!(update(&mut app, AppEvent::Request(r)).is_empty());
    assert_eq!(app.view, View::Dialogue);
    assert!(matches!(app.prompt, Some(Prompt::Answers { .. })));
    update(
        &mut app,
        AppEvent::Tick {
            now: std::time::Instant::now(),
            log: vec!["log: one".into()],
            dropped: 3,
            calls: None,
        },
    );
    assert_eq!(
        (app.log.back().map(String::as_str), app.dropped),
        (Some("log: one"), 3)
    );
    update(&mut app, AppEvent::End("run ended: SUCCESS".into()));
    assert_eq!(app.finished.as_deref(), Some("run ended: SUCCESS"));
    assert_eq!(
        update(&mut app, AppEvent::Gone),
        [Command::Stop, Command::Quit]
    );

    // Review: space steps, p plays (a tick steps a batch), the last event stops play.
    let mut app = App::new("recording", false, false);
    app.review = Some((0, 2, false));
    let space = AppEvent::Key(press(KeyCode::Char(' ')));
    assert_eq!(update(&mut app, space), [Command::Step(1)]);
    update(&mut app, AppEvent::Key(press(KeyCode::Char('p'))));
    let tick = || AppEvent::Tick {
        now: std::time::Instant::now(),
        log: Vec::new(),
        dropped: 0,
        calls: None,
    };
    assert_eq!(update(&mut app, tick()), [Command::Step(PLAY)]);
    for _ in 0..2 {
        update(&mut app, AppEvent::Session(Event::warning(None, "w")));
    }
    assert_eq!(app.review, Some((2, 2, false)));
    assert!(update(&mut app, tick()).is_empty());
    assert_eq!(
        update(&mut app, AppEvent::Key(press(KeyCode::Char('q')))),
        [Command::Quit]
    );

    // Browse: move down, open, resume.
    let row = |id: &str| crate::session::SessionRow {
        id: id.into(),
        created: "0".into(),
        instruction: "i".into(),
        status: "executed".into(),
        rho: None,
        tree_path: None,
        config_path: None,
    };
    let mut app = App::new("", false, false);
    app.browse = Some(super::super::state::Browse {
        rows: vec![row("s2"), row("s1")],
        selected: 0,
    });
    update(&mut app, AppEvent::Key(press(KeyCode::Down)));
    assert_eq!(
        update(&mut app, AppEvent::Key(press(KeyCode::Enter))),
        [Command::Open(Choice::Review("s1".into()))]
    );
    assert_eq!(
        update(&mut app, AppEvent::Key(press(KeyCode::Char('r')))),
        [Command::Open(Choice::Resume("s1".into()))]
    );
}

#[test]
fn the_cascade_table_shows_each_experts_part() {
    let mut app = App::new("Make a smoothie", false, false);
    for l in ["Q1", "Q2"] {
        apply(
            &mut app,
            &Event::Dialogue(DialogueEvent::Question {
                turn: 1,
                label: l.into(),
                text: format!("question {l}"),
                allowed: None,
            }),
        );
    }
    apply(
        &mut app,
        &Event::Dialogue(DialogueEvent::ExpertReplied {
            turn: 1,
            expert: "robot".into(),
            answered: vec!["Q2".into()],
            abstained: vec!["Q1".into()],
            dropped: vec![Dropped {
                label: "Q9".into(),
                why: "not in its residual".into(),
            }],
            failed: None,
        }),
    );
    apply(
        &mut app,
        &Event::Dialogue(DialogueEvent::Answer {
            turn: 1,
            label: "Q1".into(),
            by: "operator".into(),
            text: "two".into(),
            status: AnswerStatus::Given,
        }),
    );
    let rows = &app.turns[0].rows;
    assert_eq!(rows[0].parts["robot"], Part::Abstained);
    assert_eq!(rows[1].parts["robot"], Part::Answered);
    assert_eq!(rows[0].answer.as_ref().unwrap().1, "two");
    assert_eq!(app.experts, vec!["robot"]);
    assert_eq!(app.history, vec!["two"]);
}

#[test]
fn all_pending_questions_are_answered_in_one_reply() {
    let mut app = App::new("x", false, false);
    app.prompt = Some(Prompt::from_request(Request::Answers {
        turn: 1,
        questions: vec![q("Q1"), q("Q3")],
    }));
    typed(&mut app, "two");
    assert_eq!(
        key(&mut app, press(KeyCode::Enter)),
        vec![Command::Answered(0, "two".into())]
    );
    // An empty answer is not submitted.
    assert_eq!(key(&mut app, press(KeyCode::Enter)), vec![]);
    typed(&mut app, "the tall glass");
    let cmds = key(&mut app, press(KeyCode::Enter));
    assert_eq!(
        cmds,
        vec![
            Command::Answered(1, "the tall glass".into()),
            Command::Reply(Reply::Answers(vec![
                Some("two".into()),
                Some("the tall glass".into())
            ]))
        ]
    );
    assert!(app.prompt.is_none());
}

#[test]
fn a_proxy_can_be_edited_or_rejected_before_the_batch_goes() {
    let mut app = App::new("x", false, false);
    let p = |l: &str| ProxyAnswer {
        label: l.into(),
        question: "q".into(),
        by: "robot".into(),
        text: "yes".into(),
    };
    app.prompt = Some(Prompt::from_request(Request::Confirm {
        turn: 1,
        proxies: vec![p("Q1"), p("Q2"), p("Q3")],
    }));
    key(&mut app, press(KeyCode::Char('r')));
    key(&mut app, press(KeyCode::Down));
    key(&mut app, press(KeyCode::Char('e')));
    key(
        &mut app,
        KeyEvent::new(KeyCode::Char('w'), KeyModifiers::CONTROL),
    );
    typed(&mut app, "with the left arm");
    key(&mut app, press(KeyCode::Enter));
    let cmds = key(&mut app, press(KeyCode::Enter));
    assert_eq!(
        cmds,
        vec![Command::Reply(Reply::Decisions(vec![
            Decision::Reject,
            Decision::Edit("with the left arm".into()),
            Decision::Accept
        ]))]
    );
}

#[test]
fn the_tree_is_kept_or_sent_back_with_a_note() {
    let mut app = App::new("x", false, false);
    app.prompt = Some(Prompt::from_request(Request::ReviewTree {
        turn: 2,
        review: None,
    }));
    assert_eq!(
        key(&mut app, press(KeyCode::Enter)),
        vec![Command::Reply(Reply::Note(None))]
    );
    app.prompt = Some(Prompt::from_request(Request::ReviewTree {
        turn: 2,
        review: None,
    }));
    key(&mut app, press(KeyCode::Char('a')));
    typed(&mut app, "use two bananas");
    assert_eq!(
        key(&mut app, press(KeyCode::Enter)),
        vec![Command::Reply(Reply::Note(Some("use two bananas".into())))]
    );
    assert!(app.prompt.is_none());
}

#[test]
fn the_stop_key_works_from_any_view_and_quit_asks_first() {
    let mut app = App::new("x", false, false);
    app.prompt = Some(Prompt::from_request(Request::Answers {
        turn: 1,
        questions: vec![q("Q1")],
    }));
    let cmds = key(
        &mut app,
        KeyEvent::new(KeyCode::Char('s'), KeyModifiers::CONTROL),
    );
    assert_eq!(cmds, vec![Command::Stop]);
    app.prompt = None;
    assert_eq!(key(&mut app, press(KeyCode::Char('q'))), vec![]);
    assert!(app.confirm_quit);
    assert_eq!(key(&mut app, press(KeyCode::Char('n'))), vec![]);
    key(&mut app, press(KeyCode::Char('q')));
    assert_eq!(
        key(&mut app, press(KeyCode::Char('y'))),
        vec![Command::Stop, Command::Quit]
    );
}

#[test]
fn alerts_stay_until_acknowledged_and_ring_the_bell() {
    let mut app = App::new("x", false, true);
    let cmds = apply(
        &mut app,
        &Event::exec(
            3.0,
            ExecEvent::OperatorAlert {
                uid: 9,
                name: "ask staff: strawberry".into(),
            },
        ),
    );
    assert_eq!(cmds, vec![Command::Bell]);
    assert_eq!(app.unacked_alerts().count(), 1);
    key(&mut app, press(KeyCode::Char('!')));
    assert_eq!(app.unacked_alerts().count(), 0);
    // `!` opens every alert: the log, filtered to them.
    assert_eq!(app.view, View::Log);
    assert_eq!(app.nav.log_kind, crate::ui::tui::nav::LogKind::Alerts);
    let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(80, 24)).unwrap();
    t.draw(|f| super::super::views::draw(f, &app)).unwrap();
    let log = format!("{:?}", t.backend());
    assert!(log.contains("ask staff: strawberry"), "{log}");
}

#[test]
fn groot2_hooks_are_alerts_and_a_result_replaced_tick_after_tick_is_one() {
    use crate::bt::engine::{HookKind, HookPosition, Status};
    let mut app = App::new("x", false, true);
    let on = ExecEvent::MonitorHooks {
        by: "Groot2".into(),
        hold_s: 60.0,
    };
    apply(&mut app, &Event::exec(0.0, on));
    assert!(super::super::views::exec::lines(&app, 80)
        .iter()
        .any(|l| l.contains("Groot2 hooks on")));
    let set = ExecEvent::HookSet {
        uid: 3,
        id: "IsBlenderLidClosed".into(),
        kind: HookKind::Replace,
        position: HookPosition::Before,
        status: Status::Success,
        by: "Groot2".into(),
    };
    assert_eq!(apply(&mut app, &Event::exec(0.5, set)), vec![Command::Bell]);
    let applied = ExecEvent::HookApplied {
        uid: 3,
        id: "IsBlenderLidClosed".into(),
        kind: HookKind::Replace,
        status: Status::Success,
        by: "Groot2".into(),
        times: 1,
    };
    let bells: usize = (0..3)
        .map(|k| apply(&mut app, &Event::exec(1.0 + f64::from(k), applied.clone())).len())
        .sum();
    assert_eq!(bells, 1, "one bell for the first");
    let alerts: Vec<&str> = app.unacked_alerts().map(|a| a.text.as_str()).collect();
    assert_eq!(
        alerts,
        [
            "Groot2 set a replace hook on IsBlenderLidClosed (before its tick): SUCCESS instead of its result",
            "IsBlenderLidClosed: result replaced by a Groot2 hook: SUCCESS, 3 ticks",
        ]
    );
}

#[test]
fn a_groot2_breakpoint_shows_in_the_execution_panel_until_released() {
    let mut app = App::new("x", false, true);
    app.executing = true;
    let held = ExecEvent::BreakpointHeld {
        uid: 3,
        id: "PutOneStrawberryInBlender".into(),
        by: "Groot2".into(),
    };
    apply(&mut app, &Event::exec(1.0, held));
    let lines = super::super::views::exec::lines(&app, 80);
    assert_eq!(
        lines[0],
        "⏸ the robot holds: Groot2's breakpoint at PutOneStrawberryInBlender"
    );
    let released = ExecEvent::BreakpointReleased {
        uid: 3,
        by: "Groot2".into(),
        why: None,
    };
    apply(&mut app, &Event::exec(2.0, released));
    assert!(!super::super::views::exec::lines(&app, 80)[0].contains("holds"));
}
