//! The console's real loop on ratatui's `TestBackend`: keys from a channel as
//! the keyboard thread sends them, the session's requests answered through
//! it; and the clock, read by the loop alone, so what is drawn depends only
//! on the events.

use super::operator::{Reply, Request};
use super::sessions::Choice;
use super::state::{App, Browse};
use super::update::AppEvent;
use super::{Console, Feeds};
use crate::dialogue::{DialogueEvent, Question};
use crate::session::Event;
use crossterm::event::{Event as TermEvent, KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::time::{Duration, Instant};
use tokio::sync::mpsc::unbounded_channel;

fn press(c: KeyCode) -> std::io::Result<TermEvent> {
    Ok(TermEvent::Key(KeyEvent::new(c, KeyModifiers::NONE)))
}

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

fn row(id: &str) -> crate::session::SessionRow {
    crate::session::SessionRow {
        id: id.into(),
        created: "1797331234.5".into(),
        instruction: format!("instruction of {id}"),
        status: "executed".into(),
        rho: None,
        tree_path: None,
        config_path: None,
    }
}

#[test]
fn the_loop_itself_runs_the_browser_on_a_test_backend() {
    let mut app = App::new("", false, false);
    app.browse = Some(Browse {
        rows: vec![row("s2"), row("s1")],
        selected: 0,
    });
    let mut terminal = Terminal::new(TestBackend::new(80, 24)).unwrap();
    let mut feeds = Feeds::default();
    let (keys_tx, mut keys) = unbounded_channel();
    let (_signals_tx, mut signals) = unbounded_channel();
    keys_tx.send(press(KeyCode::Down)).unwrap();
    keys_tx.send(press(KeyCode::Enter)).unwrap();
    let console = Console::new(&mut terminal, &mut app, &mut feeds, None);
    let ended = runtime()
        .block_on(console.run(&mut keys, &mut signals))
        .unwrap();
    assert_eq!(ended.choice, Some(Choice::Review("s1".into())));
    assert!(!ended.signalled);
    let text = terminal.backend().to_string();
    assert!(
        text.contains("▶ s1"),
        "the selection moved before Enter: {text}"
    );
}

#[test]
fn the_loop_itself_answers_a_request_with_the_keys_typed() {
    let mut app = App::new("Make a smoothie", false, false);
    let mut terminal = Terminal::new(TestBackend::new(80, 24)).unwrap();
    let (requests_tx, requests) = unbounded_channel();
    let mut feeds = Feeds {
        requests: Some(requests),
        ..Feeds::default()
    };
    let (keys_tx, mut keys) = unbounded_channel();
    let (_signals_tx, mut signals) = unbounded_channel();
    let (reply_tx, replies) = std::sync::mpsc::sync_channel(8);
    let request = Request::Answers {
        turn: 1,
        questions: vec![Question::new("Q1", "How many strawberries?")],
    };
    requests_tx.send((request, reply_tx)).unwrap();
    let console = Console::new(&mut terminal, &mut app, &mut feeds, None);
    let typist = async move {
        // The request first (the loop takes it while this waits), then the keys.
        tokio::time::sleep(Duration::from_millis(50)).await;
        for c in ['t', 'w', 'o'] {
            keys_tx.send(press(KeyCode::Char(c))).unwrap();
        }
        keys_tx.send(press(KeyCode::Enter)).unwrap();
        // Leave: q asks, y stops and quits.
        keys_tx.send(press(KeyCode::Char('q'))).unwrap();
        keys_tx.send(press(KeyCode::Char('y'))).unwrap();
        keys_tx
    };
    let (ended, _keys_tx) =
        runtime().block_on(async { tokio::join!(console.run(&mut keys, &mut signals), typist) });
    ended.unwrap();
    let got: Vec<Reply> = replies.try_iter().collect();
    assert_eq!(
        got,
        [
            Reply::Answer(0, "two".into()),
            Reply::Answers(vec![Some("two".into())])
        ]
    );
    assert!(app.prompt.is_none());
    let text = terminal.backend().to_string();
    assert!(
        text.contains("quit? y: stop the robot and quit (resumable)"),
        "{text}"
    );
}

/// The tick brings the time; the expert being asked shows how long by it,
/// so two frames of the same events are the same whenever they are drawn.
#[test]
fn a_duration_on_screen_comes_from_the_ticks_not_the_clock() {
    let t0 = Instant::now();
    let tick = |now: Instant| AppEvent::Tick {
        now,
        log: Vec::new(),
        dropped: 0,
        calls: Some(Vec::new()),
    };
    let asked = AppEvent::Session(Event::Dialogue(DialogueEvent::ExpertAsked {
        turn: 1,
        expert: "smoothie".into(),
        questions: vec!["Q1".into(), "Q2".into()],
    }));
    let frame = || {
        let mut app = App::new("Make a smoothie", false, false);
        let mut terminal = Terminal::new(TestBackend::new(80, 24)).unwrap();
        let mut feeds = Feeds::default();
        let mut console = Console::new(&mut terminal, &mut app, &mut feeds, None);
        let events = vec![
            tick(t0),
            asked.clone(),
            tick(t0 + Duration::from_millis(1500)),
        ];
        assert!(!console.handle(events));
        console.draw().unwrap();
        terminal.backend().to_string()
    };
    let first = frame();
    std::thread::sleep(Duration::from_millis(20));
    assert_eq!(first, frame(), "the same events, the same frame");
    assert!(
        first.contains("⋯ asking the smoothie expert about Q1, Q2 (1.5 s)"),
        "{first}"
    );
}
