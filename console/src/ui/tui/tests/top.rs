//! The robot's state on every screen (the top line's field, the execution
//! panel, the fallback below 80×24) and the layouts that keep status whole,
//! at 80×24, 120×40 and 60×20.

use super::super::keys::key;
use super::super::robot::Robot;
use super::super::update::{apply, Command};
use super::{executing, screen, session};
use crate::bt::engine::Status;
use crate::exec::ExecEvent;
use crate::session::Event;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

fn x(t: f64, e: ExecEvent) -> Event {
    Event::exec(t, e)
}

fn three_sizes(name: &str, app: &super::App) {
    for (w, h) in [(80, 24), (120, 40), (60, 20)] {
        insta::assert_snapshot!(format!("{name}_{w}x{h}"), screen(app, w, h).backend());
    }
}

/// The top line of `app` `w` columns wide.
fn top(app: &super::App, w: u16) -> String {
    let t = screen(app, w, 24);
    let buf = t.backend().buffer();
    (0..w)
        .map(|x| buf[(x, 0)].symbol().to_string())
        .collect::<String>()
        .trim_end()
        .to_string()
}

/// The failed step's repair under way, then the operator's stop: the run's
/// last events as a stop during a repair gives them.
fn stopped_during_a_repair(app: &mut super::App) {
    let failure: crate::exec::recovery::FailureContext =
        serde_json::from_value(serde_json::json!({
            "uid": 3, "id": "Fallback", "path": "banana_or_staff", "line": 9, "col": 7,
            "staff_uid": 9, "attempts": [], "succeeded": [], "blackboard": []
        }))
        .unwrap();
    apply(app, &x(5.0, ExecEvent::RecoveryStarted { failure }));
    assert!(matches!(Robot::of(app), Robot::Holding(_)));
    key(
        app,
        KeyEvent::new(KeyCode::Char('s'), KeyModifiers::CONTROL),
    );
    apply(app, &x(5.0, ExecEvent::Stopped { latency_ms: 4.6 }));
    apply(
        app,
        &x(
            5.0,
            ExecEvent::RunEnded {
                status: Status::Running,
                stopped: true,
                ticks: 250,
                sim_time_s: 5.0,
                wall_time_s: 5.0,
                loop_stats: Default::default(),
            },
        ),
    );
}

#[test]
fn the_top_line_names_the_robots_state_and_the_monitors_on() {
    let mut app = session(false);
    app.monitors = vec![
        "groot2 :1667".into(),
        "foxglove :8765".into(),
        "mcap run.mcap".into(),
    ];
    let mut lines = vec![format!("idle      {}", top(&app, 120))];
    executing(&mut app);
    lines.push(format!("moving    {}", top(&app, 120)));
    lines.push(format!("moving    {}", top(&app, 80)));
    let mut held = app.clone();
    apply(
        &mut held,
        &x(
            4.6,
            ExecEvent::BreakpointHeld {
                uid: 8,
                id: "PutOneStrawberryInBlender".into(),
                by: "Groot2".into(),
            },
        ),
    );
    lines.push(format!("holding   {}", top(&held, 80)));
    stopped_during_a_repair(&mut app);
    lines.push(format!("stopped   {}", top(&app, 120)));
    lines.push(format!("stopped   {}", top(&app, 80)));
    for l in &lines[1..] {
        assert!(!l.ends_with('…'), "{l}");
    }
    assert!(lines[5].contains("■ safe-stopped 4.6 ms after the request"));
    insta::assert_snapshot!("top_line", lines.join("\n"));
}

#[test]
fn after_a_stop_in_a_repair_the_panel_says_what_the_top_line_says() {
    let mut app = session(false);
    executing(&mut app);
    stopped_during_a_repair(&mut app);
    let panel = super::super::views::exec::lines(&app, 78);
    assert_eq!(
        panel[0],
        "■ tree halted and robot safe-stopped 4.6 ms after the request"
    );
    let all = panel.join("\n");
    assert!(
        !all.contains("paused") && !all.contains("robot holds"),
        "{all}"
    );
    assert!(!all.contains("RUNNING"), "{all}");
    three_sizes("stopped_in_repair", &app);
}

#[test]
fn below_80x24_a_fallback_with_the_robot_the_action_and_the_stop_key() {
    let mut app = session(false);
    executing(&mut app);
    insta::assert_snapshot!("fallback_60x20", screen(&app, 60, 20).backend());
    insta::assert_snapshot!("fallback_40x8", screen(&app, 40, 8).backend());
    // The loop marks the screen small: Ctrl-S still stops, q still asks, and
    // a prompt's keys wait.
    app.small = true;
    app.prompt = Some(super::Prompt::from_request(
        super::super::operator::Request::ReviewTree {
            turn: 1,
            review: None,
        },
    ));
    assert!(key(&mut app, KeyEvent::from(KeyCode::Enter)).is_empty());
    assert!(app.prompt.is_some());
    let stop = key(
        &mut app,
        KeyEvent::new(KeyCode::Char('s'), KeyModifiers::CONTROL),
    );
    assert_eq!(stop, vec![Command::Stop]);
    key(&mut app, KeyEvent::from(KeyCode::Char('q')));
    let text = format!("{:?}", screen(&app, 60, 20).backend());
    assert!(text.contains("quit? y"), "{text}");
    assert!(text.contains("enlarge the terminal to answer"), "{text}");
    assert_eq!(
        key(&mut app, KeyEvent::from(KeyCode::Char('y'))),
        vec![Command::Stop, Command::Quit]
    );
}

#[test]
fn status_columns_stay_whole_at_every_size() {
    let mut app = session(false);
    executing(&mut app);
    three_sizes("running", &app);
    // The tree before it runs: its estimates in a column at the right.
    let mut planned = session(false);
    planned.view = super::View::Tree;
    three_sizes("planned", &planned);
    // The answers, their status before the text.
    let mut answers = session(false);
    answers.view = super::View::Dialogue;
    let t = format!("{:?}", screen(&answers, 80, 24).backend());
    assert!(t.contains("edited") && t.contains("given"), "{t}");
    three_sizes("answers", &answers);
}

#[test]
fn the_budget_counts_down_by_the_tick_and_loop_figures_show_in_real_time_only() {
    let mut app = session(false);
    let t0 = std::time::Instant::now();
    app.now = Some(t0);
    executing(&mut app);
    let budget = |app: &super::App| {
        super::super::views::exec::lines(app, 200)
            .into_iter()
            .find(|l| l.contains("budget"))
            .unwrap()
    };
    assert!(budget(&app).contains("budget 18.5 s left of 20 s"));
    app.now = Some(t0 + std::time::Duration::from_secs(3));
    assert!(
        budget(&app).contains("budget 15.5 s left"),
        "{}",
        budget(&app)
    );
    let lines = super::super::views::exec::lines(&app, 200).join("\n");
    assert!(lines.contains("loop 50.0 Hz"), "{lines}");
    // On the simulated clock: no loop figures.
    app.time_scale = Some(0.0);
    let lines = super::super::views::exec::lines(&app, 200).join("\n");
    assert!(
        !lines.contains("loop") && lines.contains("simulated"),
        "{lines}"
    );
}
