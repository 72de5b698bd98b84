//! The key bar of the current mode, and behind `?` the current mode's keys
//! first (a prompt's, a review's, the browser's, then the view's), then the
//! ones of every screen.

use super::super::state::{App, Prompt, View};
use super::fit;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Clear, Paragraph};
use ratatui::Frame;

pub fn bar_text(app: &App) -> String {
    if app.confirm_quit {
        // Whole at 80 columns.
        return "quit? y: stop the robot and quit (resumable) · any other key: stay".into();
    }
    let search = super::super::nav::bar(app);
    if app.nav.typing.is_some() {
        return search.unwrap_or_default();
    }
    // The open prompt's keys, else the view's.
    let context = match (&app.prompt, app.view) {
        (Some(p), _) => p.component().hint().to_string(),
        (None, View::Tree) => "↑↓ Enter · / find · a active · f follow · z zoom".into(),
        (None, View::Log) => format!(
            "↑↓ PgUp PgDn Home End · / search · f {}",
            app.nav.log_kind.label()
        ),
        (None, View::Dialogue) => "o open/fold turns".into(),
        (None, _) => String::new(),
    };
    let context = match search {
        Some(s) => format!("{s} · {context}"),
        None => context,
    };
    format!("Ctrl-S STOP · q quit · ? keys │ {context}")
}

/// The bar of a recording under review.
fn review_bar(app: &App, at: usize, n: usize, playing: bool) -> String {
    let back = if app.nav.from_browser { "back" } else { "quit" };
    let keys = match (&app.nav.note, super::super::nav::bar(app)) {
        (Some(note), _) => note.clone(),
        (None, Some(s)) => s,
        (None, None) => format!(
            "← → step · [ ] fail/alert/repair · p {} · G end · ? keys · q {back}",
            if playing { "pause" } else { "play" }
        ),
    };
    format!(
        "review {at}/{n}{} │ {keys}",
        if playing { " playing" } else { "" }
    )
}

/// The sessions browser's bar.
pub fn browser_bar(app: &App) -> String {
    match super::super::nav::bar(app) {
        Some(s) if app.nav.typing.is_some() => s,
        Some(s) => format!("{s} · Enter review · r resume"),
        None => super::super::sessions::KEYS.into(),
    }
}

pub fn bar(f: &mut Frame, app: &App, area: Rect) {
    let text = match (&app.review, &app.finished) {
        (Some((at, n, playing)), _) => review_bar(app, *at, *n, *playing),
        (None, Some(end)) => format!("{end} │ q quit"),
        (None, None) => bar_text(app),
    };
    f.render_widget(
        Paragraph::new(fit(&text, area.width as usize))
            .style(Style::default().add_modifier(Modifier::REVERSED)),
        area,
    );
}

type Keys = &'static [(&'static str, &'static str)];

/// Keys of every screen of a session.
pub const GLOBAL: Keys = &[
    (
        "Ctrl-S, F12",
        "stop: halt the tree, safe-stop the robot (any view)",
    ),
    ("1 2 3 4, Tab", "dialogue, tree, plugins, log"),
    ("!", "every alert (the log, alerts only), acknowledged"),
    ("< > (- +)", "a simulated run's pace: ½×, 1×, 4×, max"),
    (
        "q, Ctrl-C",
        "quit (asks first; the session stays resumable)",
    ),
    ("?", "this help (any key closes it)"),
];

const REVIEW: Keys = &[
    (
        "→, Space, n",
        "the next event (n: the next match while a search is on)",
    ),
    (
        "←",
        "the event before (the recording applied again up to it)",
    ),
    ("[ ]", "the previous, next failure, alert or repair"),
    ("p, G", "play or pause; jump to the end"),
    ("q, Esc", "back to the sessions list (replay: quit)"),
    ("Ctrl-C", "quit"),
    ("1 2 3 4, Tab", "dialogue, tree, plugins, log"),
];

const BROWSER: Keys = &[
    ("↑ ↓, j k", "select a session"),
    ("Home End", "the newest, the oldest"),
    ("Enter", "review it (read-only); q there comes back here"),
    ("r", "resume it with the config it last ran with"),
    (
        "/ n N, Esc",
        "search the list; next, previous match; end it",
    ),
    ("q, Esc, Ctrl-C", "quit"),
];

const TREE: Keys = &[
    ("↑ ↓, j k, PgUp PgDn", "select a node (stops following)"),
    ("Home End", "the first, the last node"),
    ("Enter, Space", "fold or unfold the selected subtree"),
    (
        "/ n N, Esc",
        "search the nodes; next, previous match; end it",
    ),
    ("a", "active nodes only (running, ticked lately); again all"),
    ("f, z", "follow the running node; the tree alone"),
];

const LOG: Keys = &[
    ("↑ ↓, PgUp PgDn", "scroll back (lines wrap)"),
    ("Home End", "the oldest, the newest line (End follows)"),
    ("/ n N, Esc", "search the log; next, previous match; end it"),
    (
        "f",
        "show all, alerts, run, planning, model calls, console log",
    ),
];

const DIALOGUE: Keys = &[("o", "open or fold the earlier turns")];

const REPAIR: Keys = &[
    ("k", "keep the repair: the run goes on with it"),
    ("e", "write a note for another repair round"),
    ("s", "stop: halt the tree, safe-stop the robot"),
    ("t", "the tree in full, and back to the diff"),
    ("Enter, Esc", "in a note: send it; back to the repair"),
];

const ANSWERS: Keys = &[
    ("Enter", "submit the answer"),
    ("Tab, Shift-Tab", "the next or previous question"),
    ("↑ ↓", "the choices, or earlier answers"),
    ("Ctrl-J, Alt-Enter", "a line break in an answer"),
    ("← → Home End", "move in an answer; Ctrl/Alt-← → by word"),
    ("Ctrl-W, Alt-Backspace", "delete the word before the cursor"),
];

const PROXIES: Keys = &[
    ("a r e", "accept, reject, edit the selected proxy answer"),
    ("A", "accept all"),
    ("↑ ↓", "select an answer"),
    ("Enter", "send the batch"),
];

const PLANNED: Keys = &[
    (
        "y, Enter",
        "run the planned tree on the robot (below the estimate: y)",
    ),
    ("a", "ask again, with a note"),
    ("n", "decline it: nothing runs"),
    ("t", "look at the tree"),
    ("Enter, Esc", "in a note: send it; back to the tree"),
];

const ACCEPT: Keys = &[
    ("y, n", "run the tree; do not run it"),
    ("t", "look at the tree"),
    ("n N, Esc", "while a search is on: its matches; end it"),
];

const RESTART: Keys = &[
    ("c", "go on from where the run stopped"),
    ("r", "run it again from its first step"),
    ("n", "leave it as it was"),
    ("t", "look at the tree"),
];

/// The sections behind `?`: the mode's keys first, the view's, the rest.
pub fn sections(app: &App) -> Vec<(&'static str, Keys)> {
    if app.browse.is_some() {
        return vec![("sessions list", BROWSER)];
    }
    let mut out = Vec::new();
    match (&app.prompt, &app.review) {
        (Some(p), _) => out.push(match p {
            Prompt::Repair(_) => ("repair prompt", REPAIR),
            Prompt::Answers(_) => ("questions", ANSWERS),
            Prompt::Confirm(_) => ("proxy answers", PROXIES),
            Prompt::Review(_) => ("planned tree", PLANNED),
            Prompt::AcceptTree(_) => ("run the tree?", ACCEPT),
            Prompt::Restart(_) => ("the stopped run", RESTART),
        }),
        (None, Some(_)) => out.push(("review of a recording", REVIEW)),
        (None, None) => {}
    }
    match app.view {
        View::Tree => out.push(("tree", TREE)),
        View::Log => out.push(("log", LOG)),
        View::Dialogue => out.push(("dialogue", DIALOGUE)),
        View::Plugins => {}
    }
    if app.review.is_none() {
        out.push(("every screen", GLOBAL));
    }
    out
}

pub fn overlay(f: &mut Frame, app: &App, area: Rect) {
    let w = area.width.min(78);
    let inner = w as usize - 2;
    let mut lines: Vec<Line> = Vec::new();
    for (title, keys) in sections(app) {
        lines.push(Line::styled(
            fit(title, inner),
            Style::default().add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
        ));
        let kw = if inner < 70 { 16 } else { 22 };
        for (k, what) in keys {
            lines.push(Line::from(fit(&format!("{k:<kw$} {what}"), inner)));
        }
    }
    let room = area.height.saturating_sub(2) as usize;
    if lines.len() > room {
        lines.truncate(room.saturating_sub(1));
        lines.push(Line::from(fit("… more on a taller terminal", inner)));
    }
    let h = (lines.len() as u16 + 2).min(area.height);
    let r = Rect::new(area.x + (area.width - w) / 2, area.y, w, h);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(
            Block::default()
                .borders(Borders::ALL)
                .title(" keys · any key closes "),
        ),
        r,
    );
}
