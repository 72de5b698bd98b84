//! The screens issue 39 added, in one table of screens × sizes, with and
//! without colour: each snapshot is the screen's text and then its styled
//! cells (colour and modifiers, run by run), so a colour that goes, or a
//! state shown by colour alone, shows in the diff. The plain screens other
//! tests already snapshot at a size are not written again.

use super::super::nav_tests::big_tree;
use super::super::state::{App, Browse};
use super::{executing, keys, screen, session};
use crossterm::event::KeyCode;
use ratatui::buffer::Buffer;
use ratatui::style::{Color, Modifier, Style};

const SIZES: &[(u16, u16)] = &[(80, 24), (120, 40), (60, 20)];

/// One screen: its name, how it is reached, the sizes it is drawn at and
/// those another test snapshots it at without colour.
struct Screen {
    name: &'static str,
    build: fn() -> App,
    sizes: &'static [(u16, u16)],
    plain_elsewhere: &'static [(u16, u16)],
}

fn table() -> Vec<Screen> {
    let s = |name, build, sizes, plain_elsewhere| Screen {
        name,
        build,
        sizes,
        plain_elsewhere,
    };
    vec![
        s(
            "end_panel",
            super::super::views::end::tests::app,
            SIZES,
            SIZES,
        ),
        // Below 80×24 only: at 80×24 the full console is drawn.
        s(
            "compact",
            running,
            &[(60, 20), (40, 8)],
            &[(60, 20), (40, 8)],
        ),
        // A search begun at full size, open on the compact screen.
        s("compact_search", compact_search, &[(60, 20), (40, 8)], &[]),
        s("repair_diff", repair, SIZES, &[]),
        s("planned_review", review, SIZES, SIZES),
        s("alerts", alerts, SIZES, &[]),
        s("top_monitors", monitors, SIZES, &[]),
        s("tree_search", tree_search, SIZES, &[(80, 24), (120, 40)]),
        s("browser_search", browser_search, SIZES, SIZES),
        s("sessions", sessions, SIZES, &[]),
        // Key bars that did not fit 80 columns: whole, the least needed keys
        // left out (below 80×24, the compact screen's bar).
        s(
            "review_search_bar",
            review_search,
            &[(80, 24), (60, 20)],
            &[],
        ),
        s("replay_bar", replay, &[(80, 24), (60, 20)], &[]),
    ]
}

/// The review screen with `/kiwi` on.
fn review_search() -> App {
    super::review::searching_at_review()
}

/// A recording under review (`replay FILE`), four events in, on the tree.
fn replay() -> App {
    use super::super::nav_tests::{recording, reviewing, run};
    let events = recording();
    let mut app = reviewing(&events, false);
    run(
        &mut app,
        &events,
        vec![super::super::update::Command::Step(4)],
    );
    app.view = super::super::state::View::Tree;
    app
}

/// No key bar is cut, down to 60 columns: what does not fit is left out,
/// least needed first, and `? keys` (which lists every key) and the quit or
/// back key stay (at 40, too; there only the mode's state may be shortened).
#[test]
fn no_key_bar_is_cut_and_each_keeps_its_keys_and_quit() {
    use super::super::views::help::bar_line;
    let mut browser = browser_search();
    let plain_browser = sessions();
    let mut quitting = running();
    keys(&mut quitting, &[KeyCode::Char('q')]);
    let apps = [
        ("review search", review_search(), "q quit"),
        ("replay", replay(), "q quit"),
        ("run", running(), "q quit"),
        ("repair", repair(), "q quit"),
        ("review", review(), "q quit"),
    ];
    for w in [120, 80, 60, 40] {
        for (name, app, quit) in &apps {
            let bar = bar_line(app, w);
            assert!(bar.chars().count() <= w, "{name} at {w}: {bar}");
            assert!(w < 60 || !bar.contains('…'), "{name} at {w} is cut: {bar}");
            assert!(
                bar.contains("? keys") && bar.contains(quit),
                "{name} at {w}: {bar}"
            );
        }
        for (name, b) in [
            ("browser search", &mut browser),
            ("browser", &mut plain_browser.clone()),
        ] {
            let bar = super::super::views::help::browser_bar(b, w);
            assert!(
                !bar.contains('…') && bar.chars().count() <= w,
                "{name} at {w}: {bar}"
            );
            assert!(
                bar.contains("? keys") && bar.contains("q quit"),
                "{name} at {w}: {bar}"
            );
        }
        let bar = bar_line(&quitting, w);
        assert!(bar.starts_with("quit? y"), "{bar}");
    }
    // At 80 columns the search keeps its keys and the review its first one;
    // the replay leaves out its last key, not `? keys` or quit.
    let bar = bar_line(&review_search(), 80);
    assert!(
        bar.contains("/kiwi") && bar.contains("n N next prev · Esc ends"),
        "{bar}"
    );
    assert!(bar.contains("y run"), "{bar}");
    // A repair prompt with a search on keeps its first key.
    let mut holding = repair();
    holding.view = super::super::state::View::Tree;
    keys(&mut holding, &[KeyCode::Char('/')]);
    typed(&mut holding, "banana");
    keys(&mut holding, &[KeyCode::Enter]);
    let bar = bar_line(&holding, 80);
    assert!(
        bar.contains("/banana") && bar.contains("n N next prev"),
        "{bar}"
    );
    assert!(bar.contains("k keep"), "{bar}");
    let bar = bar_line(&replay(), 80);
    assert!(
        bar.starts_with("review 4/") && bar.contains("← → step"),
        "{bar}"
    );
    assert!(!bar.contains("G end"), "{bar}");
    assert!(bar_line(&replay(), 120).contains("G end"));
}

fn running() -> App {
    let mut app = session(false);
    executing(&mut app);
    app
}

/// `/banana` typed during a run, and the terminal then made small.
fn compact_search() -> App {
    let mut app = running();
    keys(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "banana");
    app
}

/// The banana step failed during the run: the robot holds, the repair's
/// diff asks for a word.
fn repair() -> App {
    let mut app = running();
    let failure: crate::exec::recovery::FailureContext =
        serde_json::from_value(serde_json::json!({
            "uid": 3, "id": "Fallback", "path": "banana_or_staff", "line": 9, "col": 7,
            "staff_uid": 9, "attempts": [], "succeeded": [], "blackboard": []
        }))
        .unwrap();
    let started = crate::exec::ExecEvent::RecoveryStarted { failure };
    super::super::update::apply(&mut app, &crate::session::Event::exec(5.0, started));
    super::super::prompts::tests::open_repair(&mut app);
    app
}

fn review() -> App {
    super::review::at_review(false, false)
}

/// `!` pressed during a run: every alert, in the log filtered to alerts.
fn alerts() -> App {
    let mut app = running();
    keys(&mut app, &[KeyCode::Char('!')]);
    app
}

/// A run under way with Groot2, Foxglove and an MCAP recording on.
fn monitors() -> App {
    let mut app = running();
    app.monitors = vec![
        "groot2 :1667".into(),
        "foxglove :8765".into(),
        "mcap run.mcap".into(),
    ];
    app
}

fn typed(app: &mut App, s: &str) {
    let codes: Vec<KeyCode> = s.chars().map(KeyCode::Char).collect();
    keys(app, &codes);
}

/// `/banana` in a 200-node tree, at its second match (a fold opened).
fn tree_search() -> App {
    let mut app = big_tree();
    keys(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "banana");
    keys(&mut app, &[KeyCode::Enter, KeyCode::Char('n')]);
    app
}

fn sessions() -> App {
    let mut app = App::new("", false, false);
    let row =
        |id: &str, created: &str, instruction: &str, status: &str| crate::session::SessionRow {
            id: id.into(),
            created: created.into(),
            instruction: instruction.into(),
            status: status.into(),
            rho: Some(0.75),
            tree_path: None,
            config_path: None,
        };
    app.browse = Some(Browse {
        rows: vec![
            row("s3", "1797331234.567", "Make a smoothie", "executed"),
            row("s2", "1797327634.0", "Pour a kiwi juice", "stopped"),
            row("s1", "1797324034.0", "Make a kiwi smoothie", "waiting"),
        ],
        selected: 0,
    });
    app
}

fn browser_search() -> App {
    let mut app = sessions();
    keys(&mut app, &[KeyCode::Char('/')]);
    typed(&mut app, "kiwi");
    keys(&mut app, &[KeyCode::Enter]);
    app
}

/// The screen's text, then each run of cells with a style of its own:
/// `row 3, 0–17: Cyan on Reset, REVERSED`.
fn styled(b: &Buffer) -> String {
    let mut out: Vec<String> = (0..b.area.height)
        .map(|y| (0..b.area.width).map(|x| b[(x, y)].symbol()).collect())
        .collect();
    out.push("--- styled cells ---".into());
    let style = |x, y| {
        let c = &b[(x, y)];
        Style::default().fg(c.fg).bg(c.bg).add_modifier(c.modifier)
    };
    let plain = Style::default().fg(Color::Reset).bg(Color::Reset);
    for y in 0..b.area.height {
        let mut x = 0;
        while x < b.area.width {
            let s = style(x, y);
            let start = x;
            while x < b.area.width && style(x, y) == s {
                x += 1;
            }
            if s != plain {
                out.push(format!("row {y}, {start}–{}: {}", x - 1, describe(s)));
            }
        }
    }
    out.join("\n")
}

fn describe(s: Style) -> String {
    let colour = |c: Option<Color>| format!("{:?}", c.unwrap_or(Color::Reset));
    let mut d = format!("{} on {}", colour(s.fg), colour(s.bg));
    let m = s.add_modifier;
    if m != Modifier::empty() {
        let names: Vec<&str> = m.iter_names().map(|(n, _)| n).collect();
        d += &format!(", {}", names.join(" | "));
    }
    d
}

/// Cells with a colour of their own: NO_COLOR allows none.
fn coloured(b: &Buffer) -> usize {
    b.content()
        .iter()
        .filter(|c| c.fg != Color::Reset || c.bg != Color::Reset)
        .count()
}

/// No box is drawn as a bare frame: a top border straight over a bottom one
/// (a panel given no row) is noise.
fn assert_no_empty_box(b: &Buffer, name: &str) {
    for y in 1..b.area.height {
        for x in 0..b.area.width {
            let (above, here) = (b[(x, y - 1)].symbol(), b[(x, y)].symbol());
            assert!(
                !(above == "┌" && here == "└"),
                "{name}: an empty box at row {}, column {x}",
                y - 1
            );
        }
    }
}

/// The compact screen keeps the robot's state, the action and the stop and
/// quit keys in view, and says a search is open (its keys wait for the
/// full console), down to 40×8.
#[test]
fn the_compact_screen_says_a_search_is_open() {
    let app = compact_search();
    for (w, h) in [(60, 20), (40, 8)] {
        let t = screen(&app, w, h);
        let b = t.backend().buffer();
        let rows: Vec<String> = (0..h)
            .map(|y| (0..w).map(|x| b[(x, y)].symbol()).collect())
            .collect();
        let has = |s: &str| rows.iter().any(|r| r.starts_with(s));
        assert!(has("▶ the robot moves"), "{w}×{h}: {rows:#?}");
        assert!(has("action: put one"), "{w}×{h}: {rows:#?}");
        assert!(has("search /banana▏ open"), "{w}×{h}: {rows:#?}");
        assert!(rows[h as usize - 1].starts_with("Ctrl-S STOP · q quit"));
    }
    // Confirmed, it says it is on.
    let mut app = compact_search();
    keys(&mut app, &[KeyCode::Enter]);
    let t = screen(&app, 60, 20);
    assert!(format!("{:?}", t.backend()).contains("search /banana on (n N Esc at 80×24)"));
}

/// The sessions list's statuses in the colours the tree and the top line
/// give the same states; none under NO_COLOR.
#[test]
fn the_sessions_list_colours_statuses_as_the_other_screens() {
    let mut app = sessions();
    app.colour = true;
    let t = screen(&app, 120, 40);
    let b = t.backend().buffer();
    // Rows 2, 3, 4: executed, stopped, waiting.
    for (y, want) in [(2, Color::Green), (3, Color::Red), (4, Color::Yellow)] {
        let row: String = (0..120).map(|x| b[(x, y)].symbol()).collect();
        assert_eq!(b[(30, y)].fg, want, "{row}");
    }
    app.colour = false;
    let t = screen(&app, 120, 40);
    assert_eq!(coloured(t.backend().buffer()), 0);
}

#[test]
fn every_new_screen_at_three_sizes_with_and_without_colour() {
    let mut with_colour = 0;
    for s in table() {
        for &(w, h) in s.sizes {
            for colour in [false, true] {
                if !colour && s.plain_elsewhere.contains(&(w, h)) {
                    continue;
                }
                let mut app = (s.build)();
                app.colour = colour;
                let t = screen(&app, w, h);
                let b = t.backend().buffer();
                let name = format!("{}{}_{w}x{h}", s.name, if colour { "_colour" } else { "" });
                assert_no_empty_box(b, &name);
                // NO_COLOR: none at all (the states are words, marks and
                // modifiers); with colour, what a screen has.
                match colour {
                    true => with_colour += coloured(b),
                    false => assert_eq!(coloured(b), 0, "{name}: NO_COLOR has no colour"),
                }
                insta::assert_snapshot!(name, styled(b));
            }
        }
    }
    assert!(with_colour > 0, "colour where it is allowed");
}
