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

/// How an item of a key bar gives way when the bar is short.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rank {
    /// Always there, whole: the stop key, `? keys` (it lists every key) and
    /// the quit or back key.
    Kept,
    /// The mode's state (the review's place, the search's matches, the end
    /// line): always there, its text shortened only when the kept items and
    /// it alone do not fit.
    State,
    /// A key that goes when the bar is short: the highest first, of equal
    /// ones the later.
    Drop(u16),
}

/// One item of a key bar: a key and its word, or the mode's state.
#[derive(Debug, Clone)]
pub struct Item {
    pub text: String,
    pub rank: Rank,
}

pub fn kept(text: &str) -> Item {
    Item {
        text: text.into(),
        rank: Rank::Kept,
    }
}

pub fn state(text: String) -> Item {
    Item {
        text,
        rank: Rank::State,
    }
}

/// A hint's keys (`a b · c d`, most needed first) from rank `from` on.
/// While a search owns n N Esc, a key on `n` waits for the search's end,
/// and says so.
pub fn hint_items(hint: &str, from: u16, search_owns: bool) -> Vec<Item> {
    hint.split(" · ")
        .filter(|t| !t.is_empty())
        .enumerate()
        .map(|(i, t)| Item {
            text: match search_owns && t.starts_with("n ") {
                true => format!("Esc then {t}"),
                false => t.to_string(),
            },
            rank: Rank::Drop(from + i as u16),
        })
        .collect()
}

fn joined(groups: &[Vec<Item>]) -> String {
    groups
        .iter()
        .filter(|g| !g.is_empty())
        .map(|g| {
            g.iter()
                .map(|i| i.text.as_str())
                .collect::<Vec<_>>()
                .join(" · ")
        })
        .collect::<Vec<_>>()
        .join(" │ ")
}

/// The one rule of every key bar (the bottom line and a prompt's key line):
/// never cut. Its groups are joined by │, their items by ·; when they do not
/// fit in `width`, the keys go least needed first ([`Rank::Drop`]); the kept
/// keys and the state stay, and only when they alone do not fit is the
/// state's text shortened (with …).
pub fn fit_bar(mut groups: Vec<Vec<Item>>, width: usize) -> String {
    loop {
        let s = joined(&groups);
        if s.chars().count() <= width {
            return s;
        }
        let least = groups
            .iter()
            .enumerate()
            .flat_map(|(g, items)| {
                items
                    .iter()
                    .enumerate()
                    .filter_map(move |(i, it)| match it.rank {
                        Rank::Drop(r) => Some((r, g, i)),
                        _ => None,
                    })
            })
            .max();
        let Some((_, g, i)) = least else { break };
        groups[g].remove(i);
    }
    let over = joined(&groups).chars().count().saturating_sub(width);
    if let Some(st) = groups.iter_mut().flatten().find(|i| i.rank == Rank::State) {
        let n = st.text.chars().count();
        st.text = fit(&st.text, n.saturating_sub(over).max(1));
    }
    fit(&joined(&groups), width)
}

/// The bar of a live session: stop, quit and `? keys` kept; then the
/// search's state and keys; then the open prompt's keys, else the view's.
/// Least needed first go the mode's keys (a prompt's after its first), then
/// the search's (`Esc ends`, then `n N`), then a prompt's first.
pub fn bar_text(app: &App, width: usize) -> String {
    if app.confirm_quit {
        // Whole at 80 columns.
        return fit_bar(
            vec![vec![
                state("quit? y: stop the robot and quit (resumable)".into()),
                Item {
                    text: "any other key: stay".into(),
                    rank: Rank::Drop(1),
                },
            ]],
            width,
        );
    }
    let owns = super::super::nav::owns_keys(app);
    let typing = app.prompt.as_ref().is_some_and(|p| p.component().typing());
    let search = search_items(app).filter(|_| !typing);
    if app.nav.typing.is_some() {
        return fit_bar(vec![search.unwrap_or_default()], width);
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
    // A prompt's first key stays before the search's keys: its keys never
    // all go for the search's (k keep, y run).
    let mut keys = hint_items(&context, 10, owns);
    if let (Some(first), Some(_)) = (keys.first_mut(), &app.prompt) {
        first.rank = Rank::Drop(1);
    }
    let mut mode = search.unwrap_or_default();
    mode.extend(keys);
    fit_bar(
        vec![
            vec![kept("Ctrl-S STOP"), kept("q quit"), kept("? keys")],
            mode,
        ],
        width,
    )
}

/// The search's items for a bar: its state kept, its keys (ranks 2 on)
/// before the mode's others.
fn search_items(app: &App) -> Option<Vec<Item>> {
    let s = super::super::nav::bar(app)?;
    let mut parts = s.split(" · ");
    let mut items = vec![state(parts.next().unwrap_or_default().to_string())];
    items.extend(parts.enumerate().map(|(i, t)| Item {
        text: t.to_string(),
        rank: Rank::Drop(2 + i as u16),
    }));
    Some(items)
}

/// The bar of a recording under review.
fn review_bar(app: &App, at: usize, n: usize, playing: bool, width: usize) -> String {
    let back = if app.nav.from_browser {
        "q back"
    } else {
        "q quit"
    };
    let place = state(format!(
        "review {at}/{n}{}",
        if playing { " playing" } else { "" }
    ));
    let keys = match (&app.nav.note, search_items(app)) {
        (Some(note), _) => vec![state(note.clone())],
        (None, Some(s)) => s,
        (None, None) => hint_items(
            &format!(
                "← → step · [ ] fail/alert/repair · p {} · G end",
                if playing { "pause" } else { "play" }
            ),
            10,
            false,
        ),
    };
    let mut keys = keys;
    if app.nav.typing.is_none() {
        keys.extend([kept("? keys"), kept(back)]);
    }
    fit_bar(vec![vec![place], keys], width)
}

/// The sessions browser's bar.
pub fn browser_bar(app: &App, width: usize) -> String {
    let keys = match search_items(app) {
        Some(s) if app.nav.typing.is_some() => s,
        Some(mut s) => {
            s.extend(hint_items("Enter review · r resume", 10, false));
            s.extend([kept("? keys"), kept("q quit")]);
            s
        }
        None => {
            let mut s = hint_items(super::super::sessions::KEYS, 10, false);
            for i in s.iter_mut().rev().take(2) {
                i.rank = Rank::Kept;
            }
            s
        }
    };
    fit_bar(vec![keys], width)
}

/// The bottom line of a session's screen, `width` columns wide: a review's,
/// the end's, or the live bar.
pub fn bar_line(app: &App, width: usize) -> String {
    match (&app.review, &app.finished) {
        (Some((at, n, playing)), _) => review_bar(app, *at, *n, *playing, width),
        (None, Some(end)) => fit_bar(
            vec![
                vec![state(end.clone())],
                vec![kept("? keys"), kept("q quit")],
            ],
            width,
        ),
        (None, None) => bar_text(app, width),
    }
}

pub fn bar(f: &mut Frame, app: &App, area: Rect) {
    let text = bar_line(app, area.width as usize);
    f.render_widget(
        Paragraph::new(text).style(Style::default().add_modifier(Modifier::REVERSED)),
        area,
    );
}

pub type Keys = &'static [(&'static str, &'static str)];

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
    ("K", "keep a risky repair (the prompt says why; k does not)"),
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

const STEPS: Keys = &[
    ("Space, x", "tick or untick the selected step"),
    ("a n", "tick all; untick all"),
    ("↑ ↓", "select a step"),
    ("Enter", "keep the ticked steps, leave the others out"),
];

const PLANNED: Keys = &[
    (
        "y, Enter",
        "run the planned tree on the robot (below the estimate: y)",
    ),
    ("a", "ask again, with a note"),
    ("n", "decline it: nothing runs"),
    ("t", "look at the tree"),
    (
        "n N, Esc",
        "while a search is on: its matches; end it (then n)",
    ),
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
    (
        "n N, Esc",
        "while a search is on: its matches; end it (then n)",
    ),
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
            Prompt::Include(_) => ("steps to keep", STEPS),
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
    keys_box(f, &sections(app), area);
}

/// The keys of `sections` in a box over the screen's top (cut, and said so,
/// when the screen is too short for them).
pub fn keys_box(f: &mut Frame, sections: &[(&str, Keys)], area: Rect) {
    let w = area.width.min(78);
    let inner = w as usize - 2;
    let mut lines: Vec<Line> = Vec::new();
    for (title, keys) in sections {
        lines.push(Line::styled(
            fit(title, inner),
            Style::default().add_modifier(Modifier::BOLD | Modifier::UNDERLINED),
        ));
        let kw = if inner < 70 { 16 } else { 22 };
        for (k, what) in keys.iter() {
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
