//! The planned tree's one review screen: its estimate and weakest steps, the
//! keys that run, decline or send it back, the word carried to the gate, the
//! versions said where they come from, zoom ended with the screen.

use super::super::operator::{Pending, Reply, Request, TuiOperator};
use super::super::update::Command;
use super::{d, keys, screen, session, smoothie};
use crate::dialogue::DialogueEvent;
use crate::session::operators::{SessionOperator, TreeReview};
use crate::session::Event;
use crossterm::event::KeyCode;

fn planned(below: bool) -> TreeReview {
    TreeReview {
        version: 2,
        path: "plans/s-test/v2.xml".into(),
        estimate: Some(if below { 0.02 } else { 0.344 }),
        below_estimate: below,
    }
}

/// The smoothie session at its review: v2 made after turn 1 (its output
/// fixed once to load), its estimate, the screen open.
pub(super) fn at_review(colour: bool, below: bool) -> super::App {
    let mut app = session(colour);
    super::apply(
        &mut app,
        &d(DialogueEvent::Tree {
            turn: 1,
            version: 2,
            repairs: 1,
            path: Some("plans/s-test/v2.xml".into()),
            xml: smoothie(),
            rows: crate::bt::TreeRows::of(&smoothie(), "plans/s-test/v2.xml"),
        }),
    );
    // The estimate comes after its tree (a new tree clears the old one's).
    app.tree.weak = session(false).tree.weak;
    app.tree.estimate = Some((0.344, 0.5));
    super::apply(
        &mut app,
        &Event::Session(crate::session::SessionEvent::SessionStatus {
            session: "s-test".into(),
            status: crate::session::SessionStatus::Planned,
            rho: Some(0.75),
            tree: None,
        }),
    );
    let shown = super::super::update::update(
        &mut app,
        super::super::update::AppEvent::Request(Request::ReviewTree {
            turn: 2,
            review: Some(planned(below)),
        }),
    );
    assert!(shown.is_empty(), "{shown:?}");
    app
}

fn text(app: &super::App, w: u16, h: u16) -> String {
    let t = screen(app, w, h);
    let b = t.backend().buffer();
    (0..b.area.height)
        .map(|y| {
            (0..b.area.width)
                .map(|x| b[(x, y)].symbol())
                .collect::<String>()
        })
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn one_screen_shows_the_tree_its_estimate_its_weakest_step_and_every_key() {
    let app = at_review(false, false);
    for (w, h) in [(80, 24), (120, 40), (60, 20)] {
        insta::assert_snapshot!(
            format!("planned_review_{w}x{h}"),
            screen(&app, w, h).backend()
        );
    }
    let t = text(&app, 80, 24);
    assert!(t.contains("tree v2 · estimate 0.344"), "{t}");
    // The turn the screen showed, not the review's own (turn 2).
    assert!(
        t.contains("after turn 1"),
        "the version's origin counts turns as shown\n{t}"
    );
    assert!(t.contains("weakest: "), "{t}");
    assert!(
        t.contains("y/Enter run it · a ask again with a note · n decline · t show the tree"),
        "{t}"
    );
    // At 120 columns the planner's fix of output that did not load is said too.
    let wide = text(&app, 120, 40);
    assert!(
        wide.contains("updated after turn 1, fixed once to load"),
        "{wide}"
    );
    // Below 80×24 the fallback says a question waits.
    let small = text(&app, 60, 20);
    assert!(small.contains("a question waits"), "{small}");
    // The bar is this screen's.
    assert!(
        t.contains("y run · a ask again · n decline · t tree"),
        "{t}"
    );
    let coloured = at_review(true, false);
    insta::assert_snapshot!(
        "planned_review_colour_80x24",
        screen(&coloured, 80, 24).backend()
    );
}

#[test]
fn y_and_enter_run_n_declines_a_sends_a_note_and_below_the_estimate_only_y_runs() {
    let yes = vec![Command::Reply(Reply::Yes(true))];
    assert_eq!(
        keys(&mut at_review(false, false), &[KeyCode::Char('y')]),
        yes
    );
    assert_eq!(keys(&mut at_review(false, false), &[KeyCode::Enter]), yes);
    assert_eq!(
        keys(&mut at_review(false, false), &[KeyCode::Char('n')]),
        vec![Command::Reply(Reply::Yes(false))]
    );
    let mut app = at_review(false, false);
    keys(&mut app, &[KeyCode::Char('a')]);
    // The bar is the note's while it is written.
    let t = text(&app, 80, 24);
    assert!(t.contains("Enter send the note · Esc cancel"), "{t}");
    let typed: Vec<KeyCode> = "two bananas".chars().map(KeyCode::Char).collect();
    keys(&mut app, &typed);
    assert_eq!(
        keys(&mut app, &[KeyCode::Enter]),
        vec![Command::Reply(Reply::Note(Some("two bananas".into())))]
    );

    let mut below = at_review(false, true);
    let t = text(&below, 80, 24);
    assert!(t.contains("only y runs it anyway"), "{t}");
    assert!(keys(&mut below, &[KeyCode::Enter]).is_empty());
    assert!(
        below.prompt.is_some(),
        "Enter does not run a tree below the estimate"
    );
    assert_eq!(keys(&mut below, &[KeyCode::Char('y')]), yes);
}

#[test]
fn zoom_set_on_the_review_ends_with_it() {
    let mut app = at_review(false, false);
    keys(&mut app, &[KeyCode::Char('z')]);
    assert!(app.tree.zoom, "z zooms the tree under review");
    keys(&mut app, &[KeyCode::Char('y')]);
    assert!(app.prompt.is_none());
    assert!(
        !app.tree.zoom,
        "the run starts with the execution panel shown"
    );
}

#[test]
fn each_version_says_where_it_came_from_so_a_jump_is_explained() {
    let mut app = at_review(false, false);
    for (turn, version) in [(1000, 3), (1000, 4)] {
        super::apply(
            &mut app,
            &d(DialogueEvent::Tree {
                turn,
                version,
                repairs: 0,
                path: None,
                xml: smoothie(),
                rows: crate::bt::TreeRows::of(&smoothie(), "v.xml"),
            }),
        );
    }
    let log = app.log.iter().cloned().collect::<Vec<_>>().join("\n");
    assert!(log.contains("tree v1: the planner's draft"), "{log}");
    assert!(
        log.contains("tree v2: updated after turn 1, fixed once to load"),
        "{log}"
    );
    assert!(
        log.contains("tree v3: repair round 1: the planner's proposal for the failed step, alone"),
        "{log}"
    );
    assert!(
        log.contains("tree v4: repair round 1: its proposal spliced into the running tree"),
        "{log}"
    );
}

/// The TUI's operator on its own thread, a screen that answers `replies` in
/// turn; what it was asked.
fn answered(
    replies: Vec<Reply>,
    ask: impl FnOnce(&mut TuiOperator) + Send + 'static,
) -> Vec<Request> {
    let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel::<Pending>();
    let session = std::thread::spawn(move || ask(&mut TuiOperator::new(tx)));
    let mut asked = Vec::new();
    let mut replies = replies.into_iter();
    while let Some((request, back)) = rx.blocking_recv() {
        asked.push(request);
        back.send(replies.next().unwrap_or(Reply::Gone)).unwrap();
    }
    session.join().unwrap();
    asked
}

#[test]
fn the_word_on_the_review_screen_answers_the_gate_without_asking_again() {
    // y on the review: kept, and the gate's question answered from it.
    let asked = answered(vec![Reply::Yes(true)], |op| {
        assert_eq!(op.review_planned(2, "<root/>", &planned(false)), Ok(None));
        assert_eq!(op.accept_tree(&planned(false)), Ok(true));
    });
    assert_eq!(asked.len(), 1, "one screen, not two: {asked:?}");
    // n: kept as planned (nothing more to plan), declined at the gate.
    let asked = answered(vec![Reply::Yes(false)], |op| {
        assert_eq!(op.review_planned(2, "<root/>", &planned(false)), Ok(None));
        assert_eq!(op.accept_tree(&planned(false)), Ok(false));
    });
    assert_eq!(asked.len(), 1);
    // A note goes to the planner; the next version is asked about anew.
    let asked = answered(
        vec![Reply::Note(Some("two bananas".into())), Reply::Yes(true)],
        |op| {
            assert_eq!(
                op.review_planned(2, "<root/>", &planned(false)),
                Ok(Some("two bananas".into()))
            );
            let v3 = TreeReview {
                version: 3,
                ..planned(false)
            };
            assert_eq!(op.accept_tree(&v3), Ok(true));
        },
    );
    assert!(matches!(asked[1], Request::AcceptTree(_)), "{asked:?}");
    // Said above the estimate, found below it at the gate: asked again.
    let asked = answered(vec![Reply::Yes(true), Reply::Yes(false)], |op| {
        op.review_planned(2, "<root/>", &planned(false)).unwrap();
        assert_eq!(op.accept_tree(&planned(true)), Ok(false));
    });
    assert_eq!(asked.len(), 2, "{asked:?}");
}

/// The review screen with `/kiwi` found in the tree (as an operator does
/// before deciding).
pub(super) fn searching_at_review() -> super::App {
    let mut app = at_review(false, false);
    let mut codes = vec![KeyCode::Char('/')];
    codes.extend("kiwi".chars().map(KeyCode::Char));
    codes.push(KeyCode::Enter);
    keys(&mut app, &codes);
    assert!(app.nav.searching());
    app
}

/// While a search is on, n and N are the search's on the review screen as
/// in every mode: n goes to the next match and declines nothing; the bar and
/// the prompt's key line say that n declines once Esc has ended the search.
/// A note being written takes n as a letter.
#[test]
fn with_a_search_on_n_on_the_review_screen_goes_to_the_next_match_and_declines_nothing() {
    let mut app = searching_at_review();
    let first = app.tree.selected;
    assert!(keys(&mut app, &[KeyCode::Char('n')]).is_empty());
    assert!(app.prompt.is_some(), "n declined the tree");
    assert_ne!(app.tree.selected, first, "n goes to the next match");
    assert!(keys(&mut app, &[KeyCode::Char('N')]).is_empty());
    assert_eq!(app.tree.selected, first, "N goes back");
    let t = text(&app, 80, 24);
    let bar = t.lines().last().unwrap();
    assert!(
        bar.contains("/kiwi") && bar.contains("n N next prev"),
        "{bar}"
    );
    assert!(!bar.contains("· n decline"), "{bar}");
    assert!(t.contains("Esc then n decline"), "{t}");
    // Esc ends the search; n declines again.
    assert!(keys(&mut app, &[KeyCode::Esc]).is_empty());
    assert!(app.prompt.is_some());
    assert_eq!(
        keys(&mut app, &[KeyCode::Char('n')]),
        vec![Command::Reply(Reply::Yes(false))]
    );
    // A note open: n is a letter of it, Esc closes the note.
    let mut app = searching_at_review();
    keys(&mut app, &[KeyCode::Char('a'), KeyCode::Char('n')]);
    match &app.prompt {
        Some(super::super::state::Prompt::Review(r)) => {
            assert_eq!(r.note.as_ref().map(|e| e.text.as_str()), Some("n"))
        }
        other => panic!("{other:?}"),
    }
    // The stopped run's `n leave` waits for the search's end as well.
    let mut app = searching_at_review();
    app.prompt = Some(super::super::state::Prompt::Restart(
        crate::session::operators::StoppedRun {
            session: "s-test".into(),
            summary: "3 of 9 steps".into(),
            cannot_continue: None,
            tree: None,
        },
    ));
    assert!(keys(&mut app, &[KeyCode::Char('n')]).is_empty());
    assert!(app.prompt.is_some(), "n left the stopped run");
}
