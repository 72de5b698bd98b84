//! Search, filters, review stepping and the keys behind `?`: keys into the
//! state, and snapshots on a `TestBackend` (a 200-node tree, the log by kind,
//! a review stepped back, `?` in each mode).

use super::nav::{self, LogKind};
use super::state::{App, Browse, Prompt, View};
use super::update::{update, AppEvent, Command};
use super::views;
use crate::bt::engine::{NodeEvent, Status};
use crate::dialogue::DialogueEvent;
use crate::exec::ExecEvent;
use crate::session::Event;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::backend::TestBackend;
use ratatui::Terminal;

fn press(app: &mut App, codes: &[KeyCode]) -> Vec<Command> {
    codes
        .iter()
        .flat_map(|c| update(app, AppEvent::Key(KeyEvent::new(*c, KeyModifiers::NONE))))
        .collect()
}

fn typed(app: &mut App, s: &str) {
    let codes: Vec<KeyCode> = s.chars().map(KeyCode::Char).collect();
    press(app, &codes);
}

/// The screen at each size, one snapshot each (`NAME_WxH`); below 80×24 the
/// console's compact screen is `tests/top.rs`'s.
fn sizes(name: &str, app: &App, at: &[(u16, u16)]) {
    for (w, h) in at {
        insta::assert_snapshot!(format!("{name}_{w}x{h}"), screen(app, *w, *h).backend());
    }
}

fn screen(app: &App, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| views::draw(f, app)).unwrap();
    t
}

fn text(app: &App, w: u16, h: u16) -> String {
    format!("{:?}", screen(app, w, h).backend())
}

/// A tree of exactly 200 nodes: a root Sequence, 20 steps of 9 leaves (the
/// last of 8); two of them blend a banana.
fn big_tree_xml() -> String {
    let mut x = String::from(
        "<root BTCPP_format=\"4\" main_tree_to_execute=\"Main\"><BehaviorTree ID=\"Main\"><Sequence name=\"all steps\">",
    );
    for g in 0..20 {
        x += &format!("<Sequence name=\"step {g}\">");
        for l in 0..(if g == 19 { 8 } else { 9 }) {
            let name = match (g, l) {
                (3, 4) | (17, 2) => "blend the banana".to_string(),
                _ => format!("pick fruit {g}.{l}"),
            };
            x += &format!("<PickFruit name=\"{name}\"/>");
        }
        x += "</Sequence>";
    }
    x + "</Sequence></BehaviorTree></root>"
}

pub(super) fn big_tree() -> App {
    let mut app = App::new("two hundred nodes", false, false);
    update(
        &mut app,
        AppEvent::Session(Event::Dialogue(DialogueEvent::Tree {
            turn: 0,
            version: 1,
            repairs: 0,
            path: Some("big.xml".into()),
            rows: crate::bt::TreeRows::of(&big_tree_xml(), "big.xml"),
            xml: big_tree_xml(),
        })),
    );
    app.view = View::Tree;
    assert_eq!(app.tree.nodes.len(), 200);
    app
}

fn uid_of(app: &App, name: &str) -> Vec<u32> {
    app.tree
        .nodes
        .iter()
        .filter(|n| n.display_name() == name)
        .map(|n| n.uid)
        .collect()
}

fn selected_uid(app: &App) -> u32 {
    views::tree::visible(&app.tree)[app.tree.selected]
}

#[test]
fn slash_finds_a_node_in_a_200_node_tree_opens_its_fold_and_n_goes_on() {
    let mut app = big_tree();
    let bananas = uid_of(&app, "blend the banana");
    assert_eq!(bananas.len(), 2);
    // The second banana's step is folded: the search opens it.
    let step17 = uid_of(&app, "step 17")[0];
    app.tree.folded.insert(step17);
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "BANANA");
    assert!(text(&app, 80, 24).contains("search: /BANANA▏ 2 matches"));
    press(&mut app, &[KeyCode::Enter]);
    assert_eq!(app.nav.query, "BANANA");
    assert_eq!(selected_uid(&app), bananas[0]);
    assert!(!app.tree.follow);
    assert_eq!(nav::count(&app), (Some(1), 2));
    press(&mut app, &[KeyCode::Char('n')]);
    assert_eq!(selected_uid(&app), bananas[1]);
    assert!(!app.tree.folded.contains(&step17));
    // Far down the tree, and in view, highlighted, with its place in the bar.
    let t = text(&app, 80, 24);
    assert!(t.contains("blend the banana"), "{t}");
    assert!(t.contains("/BANANA 2 of 2"), "{t}");
    sizes("tree_search_200", &app, &[(80, 24), (120, 40)]);
    // Round the end, and back.
    press(&mut app, &[KeyCode::Char('n')]);
    assert_eq!(selected_uid(&app), bananas[0]);
    press(&mut app, &[KeyCode::Char('N')]);
    assert_eq!(selected_uid(&app), bananas[1]);
    // Esc ends the search; a search for nothing there says so.
    press(&mut app, &[KeyCode::Esc]);
    assert!(app.nav.query.is_empty());
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "cherry");
    press(&mut app, &[KeyCode::Enter]);
    assert!(text(&app, 80, 24).contains("no match for “cherry”"));
    // Esc while typing cancels: the search before stays.
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "pick");
    press(&mut app, &[KeyCode::Esc]);
    assert_eq!(
        (app.nav.typing.as_deref(), app.nav.query.as_str()),
        (None, "cherry")
    );
}

#[test]
fn home_end_and_active_nodes_only_in_the_tree() {
    let mut app = big_tree();
    press(&mut app, &[KeyCode::End]);
    assert_eq!(selected_uid(&app), 200);
    press(&mut app, &[KeyCode::Home]);
    assert_eq!(selected_uid(&app), 1);
    // Before a run nothing is active.
    press(&mut app, &[KeyCode::Char('a')]);
    assert!(text(&app, 80, 24).contains("no active node now"));
    // A run: the root, step 2 and its third leaf run; step 1 just succeeded.
    app.tree.marks = Some(crate::bt::render::Marks::new(200));
    let step = |g: usize| uid_of(&app, &format!("step {g}"))[0];
    let leaf = uid_of(&app, "pick fruit 2.2")[0];
    let (s1, s2) = (step(1), step(2));
    for (uid, to) in [
        (1, Status::Running),
        (s1, Status::Success),
        (s2, Status::Running),
        (leaf, Status::Running),
    ] {
        update(
            &mut app,
            AppEvent::Session(Event::exec(
                1.0,
                ExecEvent::Node(NodeEvent::Transition {
                    uid,
                    id: String::new(),
                    from: Status::Idle,
                    to,
                }),
            )),
        );
    }
    assert_eq!(views::tree::visible(&app.tree), vec![1, s1, s2, leaf]);
    let t = text(&app, 80, 24);
    assert!(t.contains("active only"), "{t}");
    sizes("tree_active", &app, &[(80, 24), (120, 40)]);
    press(&mut app, &[KeyCode::Char('a')]);
    assert_eq!(views::tree::visible(&app.tree).len(), 200);
}

pub(super) fn log_app() -> App {
    let mut app = App::new("log", false, false);
    for l in [
        "llm planner-model plan 812 ms, 420 tokens",
        "tree v1 accepted",
        "✎ put one strawberry: count := 2",
        "ALERT staff needed: fetch bananas",
        "warning: expert smoothie: dropped second answers: Q2",
        "log: INFO moa_console::exec: run 1 started",
        "repair round 1: kept tree v3 (operator)",
        "stop requested by the operator",
        "stopped: tree halted and robot safe-stopped 4.6 ms after the request",
        "llm planner-model repair 640 ms, 210 tokens",
    ] {
        app.log_line(l.into());
    }
    app.view = View::Log;
    app
}

#[test]
fn f_filters_the_log_by_kind_and_slash_finds_in_it() {
    assert_eq!(LogKind::of("ALERT x"), LogKind::Alerts);
    assert_eq!(LogKind::of("llm m p 1 ms"), LogKind::Llm);
    assert_eq!(LogKind::of("log: INFO"), LogKind::Console);
    assert_eq!(LogKind::of("repair round 2: kept"), LogKind::Dialogue);
    assert_eq!(LogKind::of("✎ a: b := c"), LogKind::Exec);
    let mut app = log_app();
    press(&mut app, &[KeyCode::Char('f')]);
    assert_eq!(app.nav.log_kind, LogKind::Alerts);
    assert_eq!(nav::log_lines(&app).len(), 4);
    let t = text(&app, 80, 24);
    assert!(
        t.contains("alerts only (f)") && !t.contains("llm planner"),
        "{t}"
    );
    sizes("log_alerts", &app, &[(80, 24), (120, 40)]);
    press(
        &mut app,
        &[KeyCode::Char('f'), KeyCode::Char('f'), KeyCode::Char('f')],
    );
    assert_eq!(app.nav.log_kind, LogKind::Llm);
    assert_eq!(nav::log_lines(&app).len(), 2);
    press(&mut app, &[KeyCode::Char('f'), KeyCode::Char('f')]);
    assert_eq!(app.nav.log_kind, LogKind::All);
    // A search from the newest line back; n goes on round the end.
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "tree");
    press(&mut app, &[KeyCode::Enter]);
    assert_eq!(app.nav.log_at, Some(8));
    press(&mut app, &[KeyCode::Char('N')]);
    assert_eq!(app.nav.log_at, Some(6));
    assert!(text(&app, 80, 24).contains("line 7 of 10"));
    press(&mut app, &[KeyCode::End]);
    assert_eq!(app.nav.log_at, None);
}

#[test]
fn the_browser_searches_its_list_and_home_end_go_to_its_ends() {
    let mut app = App::new("", false, false);
    let row = |id: &str, instruction: &str| crate::session::SessionRow {
        id: id.into(),
        created: "1797331234.567".into(),
        instruction: instruction.into(),
        status: "executed".into(),
        rho: Some(0.75),
        tree_path: None,
        config_path: None,
    };
    app.browse = Some(Browse {
        rows: vec![
            row("s3", "Make a smoothie"),
            row("s2", "Pour a kiwi juice"),
            row("s1", "Make a kiwi smoothie"),
        ],
        selected: 0,
    });
    press(&mut app, &[KeyCode::End]);
    assert_eq!(app.browse.as_ref().unwrap().selected, 2);
    press(&mut app, &[KeyCode::Home, KeyCode::Char('/')]);
    // Typed, `q` and `r` are letters of the query, never a quit or a resume.
    typed(&mut app, "qr");
    assert!(press(&mut app, &[KeyCode::Backspace, KeyCode::Backspace]).is_empty());
    typed(&mut app, "kiwi");
    press(&mut app, &[KeyCode::Enter]);
    assert_eq!(app.browse.as_ref().unwrap().selected, 1);
    press(&mut app, &[KeyCode::Char('n')]);
    assert_eq!(app.browse.as_ref().unwrap().selected, 2);
    let t = text(&app, 80, 24);
    assert!(t.contains("/kiwi 2 of 2"), "{t}");
    sizes("browser_search", &app, &[(80, 24), (120, 40), (60, 20)]);
    press(&mut app, &[KeyCode::Esc]);
    assert!(app.nav.query.is_empty());
    assert_eq!(press(&mut app, &[KeyCode::Esc]), [Command::Quit]);
}

/// A recording: a tree, warnings, an alert, a failed action, a repair.
pub(super) fn recording() -> Vec<Event> {
    let x = |t: f64, e: ExecEvent| Event::exec(t, e);
    let mut ev = vec![Event::Dialogue(DialogueEvent::Tree {
        turn: 0,
        version: 1,
        repairs: 0,
        path: Some("big.xml".into()),
        rows: crate::bt::TreeRows::of(&big_tree_xml(), "big.xml"),
        xml: big_tree_xml(),
    })];
    for i in 0..4 {
        ev.push(Event::warning(None, format!("warning {i}")));
    }
    ev.push(x(
        1.0,
        ExecEvent::OperatorAlert {
            uid: 3,
            name: "fetch bananas".into(),
        },
    ));
    ev.push(Event::warning(None, "warning 4"));
    ev.push(x(
        2.0,
        ExecEvent::PluginFault {
            uid: 4,
            error: "gripper lost".into(),
        },
    ));
    for i in 5..8 {
        ev.push(Event::warning(None, format!("warning {i}")));
    }
    ev
}

/// As the loop carries out a review's commands.
pub(super) fn run(app: &mut App, events: &[Event], cmds: Vec<Command>) {
    for c in cmds {
        let at = app.review.map_or(0, |r| r.0);
        match c {
            Command::Step(n) => nav::seek(app, events, at + n),
            Command::Seek(k) => nav::seek(app, events, k),
            _ => {}
        }
    }
}

pub(super) fn reviewing(events: &[Event], from_browser: bool) -> App {
    let mut app = App::new("review of session s-1", false, false);
    app.review = Some((0, events.len(), false));
    app.nav.marks = nav::marks(events);
    app.nav.from_browser = from_browser;
    app.view = View::Log;
    app
}

#[test]
fn review_steps_back_and_forth_and_jumps_to_failures_alerts_and_repairs() {
    let events = recording();
    assert_eq!(nav::marks(&events), vec![5, 7]);
    let mut app = reviewing(&events, true);
    for _ in 0..9 {
        let c = press(&mut app, &[KeyCode::Right]);
        run(&mut app, &events, c);
    }
    assert_eq!(app.review.unwrap().0, 9);
    let c = press(&mut app, &[KeyCode::Left, KeyCode::Left]);
    assert_eq!(c, [Command::Seek(8), Command::Seek(8)]);
    let c = press(&mut app, &[KeyCode::Left]);
    run(&mut app, &events, c);
    let c = press(&mut app, &[KeyCode::Left]);
    run(&mut app, &events, c);
    assert_eq!(app.review.unwrap().0, 7);
    // Stepped back, the state is what the first 7 events make: the fault is
    // not shown yet, its alert neither.
    let mut fresh = reviewing(&events, true);
    run(&mut fresh, &events, vec![Command::Step(7)]);
    assert_eq!(text(&app, 80, 24), text(&fresh, 80, 24));
    assert!(!app.log.iter().any(|l| l.contains("gripper lost")));
    assert_eq!(app.view, View::Log);
    sizes("review_stepped_back", &app, &[(80, 24), (120, 40)]);
    // [ ] go to just after the previous or next mark; none further says so.
    let c = press(&mut app, &[KeyCode::Char(']')]);
    assert_eq!(c, [Command::Seek(8)]);
    run(&mut app, &events, c);
    assert!(app.log.iter().any(|l| l.contains("gripper lost")));
    assert!(press(&mut app, &[KeyCode::Char(']')]).is_empty());
    assert!(text(&app, 80, 24).contains("no later failure, alert or repair"));
    let c = press(&mut app, &[KeyCode::Char('[')]);
    assert_eq!(c, [Command::Seek(6)]);
    run(&mut app, &events, c);
    assert_eq!(press(&mut app, &[KeyCode::Char('[')]), []);
    // n steps, unless a search is on; Esc ends the search first, then goes
    // back to the browser.
    assert_eq!(press(&mut app, &[KeyCode::Char('n')]), [Command::Step(1)]);
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "warning");
    press(&mut app, &[KeyCode::Enter]);
    assert!(press(&mut app, &[KeyCode::Char('n')]).is_empty());
    assert!(press(&mut app, &[KeyCode::Esc]).is_empty());
    assert_eq!(press(&mut app, &[KeyCode::Esc]), [Command::Back]);
    assert_eq!(press(&mut app, &[KeyCode::Char('q')]), [Command::Back]);
    // Opened by `replay`: q quits; Ctrl-C quits either way.
    let mut app = reviewing(&events, false);
    assert_eq!(press(&mut app, &[KeyCode::Char('q')]), [Command::Quit]);
    let ctrl_c = KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL);
    assert_eq!(update(&mut app, AppEvent::Key(ctrl_c)), [Command::Quit]);
}

#[test]
fn with_a_search_on_n_is_the_searchs_even_in_a_prompt_that_takes_n_for_no() {
    let mut app = big_tree();
    app.prompt = Some(Prompt::AcceptTree(crate::session::operators::TreeReview {
        version: 1,
        path: "big.xml".into(),
        estimate: None,
        below_estimate: false,
    }));
    press(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "banana");
    press(&mut app, &[KeyCode::Enter]);
    assert!(press(&mut app, &[KeyCode::Char('n')]).is_empty());
    assert!(app.prompt.is_some());
    assert!(text(&app, 80, 24).contains("/banana 2 of 2"));
    // Esc ends the search; n is "no" again.
    press(&mut app, &[KeyCode::Esc]);
    let c = press(&mut app, &[KeyCode::Char('n')]);
    assert!(matches!(c.as_slice(), [Command::Reply(_)]), "{c:?}");
}

#[test]
fn help_shows_the_current_modes_keys_first() {
    // The tree, live: its keys, then every screen's.
    let mut app = big_tree();
    press(&mut app, &[KeyCode::Char('?')]);
    let t = text(&app, 80, 24);
    let (tree, global) = (t.find("active nodes only"), t.find("every screen"));
    assert!(tree.is_some() && global.is_some() && tree < global, "{t}");
    insta::assert_snapshot!("help_tree_80x24", screen(&app, 80, 24).backend());
    insta::assert_snapshot!("help_tree_60x20", screen(&app, 60, 20).backend());
    // The log.
    let mut log = log_app();
    press(&mut log, &[KeyCode::Char('?')]);
    insta::assert_snapshot!("help_log_80x24", screen(&log, 80, 24).backend());
    // A repair prompt: its keys before the view's.
    app.prompt = Some(Prompt::from_request(super::operator::Request::Repair(
        crate::session::operators::RepairReview {
            round: 1,
            failure: "banana step failed".into(),
            path: "step 3".into(),
            old: vec!["<Sequence name=\"step 3\"/>".into()],
            new: vec!["<Sequence name=\"kiwi instead\"/>".into()],
            estimate_old: Some(0.3),
            estimate_new: Some(0.4),
            version: 2,
            tree: "v2.xml".into(),
            caution: None,
        },
    )));
    let t = text(&app, 80, 24);
    let (repair, tree) = (t.find("repair prompt"), t.find("select a node"));
    assert!(repair.is_some() && repair < tree, "{t}");
    insta::assert_snapshot!("help_repair_80x24", screen(&app, 80, 24).backend());
    // A review.
    let events = recording();
    let mut review = reviewing(&events, true);
    press(&mut review, &[KeyCode::Char('?')]);
    assert!(review.help);
    insta::assert_snapshot!("help_review_80x24", screen(&review, 80, 24).backend());
    // Any key closes it, and does nothing else.
    assert!(press(&mut review, &[KeyCode::Char(' ')]).is_empty());
    assert!(!review.help);
    // The browser.
    let mut b = App::new("", false, false);
    b.browse = Some(Browse {
        rows: Vec::new(),
        selected: 0,
    });
    press(&mut b, &[KeyCode::Char('?')]);
    insta::assert_snapshot!("help_browser_80x24", screen(&b, 80, 24).backend());
}

/// A replay that reached its end: the end panel is open, and Esc closes it
/// as in a live run (the panel says `Esc close`); then Esc and q quit.
#[test]
fn esc_on_a_replays_end_panel_closes_it_and_does_not_quit() {
    let mut app = super::views::end::tests::app();
    app.review = Some((3, 3, false));
    assert!(app.end.as_ref().is_some_and(|p| p.open));
    assert!(press(&mut app, &[KeyCode::Esc]).is_empty());
    assert!(app.end.as_ref().is_some_and(|p| !p.open), "Esc closed it");
    // `e` opens it again, Enter closes it; with it closed Esc quits.
    assert!(press(&mut app, &[KeyCode::Char('e')]).is_empty());
    assert!(app.end.as_ref().is_some_and(|p| p.open));
    assert!(press(&mut app, &[KeyCode::Enter]).is_empty());
    assert_eq!(press(&mut app, &[KeyCode::Esc]), [Command::Quit]);
    // From the browser: Esc closes the panel, then goes back.
    let mut app = super::views::end::tests::app();
    app.review = Some((3, 3, false));
    app.nav.from_browser = true;
    assert!(press(&mut app, &[KeyCode::Esc]).is_empty());
    assert_eq!(press(&mut app, &[KeyCode::Esc]), [Command::Back]);
}
