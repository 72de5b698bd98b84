//! Finding and narrowing, as in k9s and lazygit: a `/` search with `n`/`N`
//! in the tree, the log and the sessions browser; the log by kind; the
//! recording's failures, alerts and repairs to jump to, and a step back by
//! applying the recording again from its start to a fresh state. Pure, as
//! `update` is.

use super::state::{App, View};
use super::update::{update, AppEvent, Command};
use crate::bt::engine::Status;
use crate::exec::ExecEvent;
use crate::session::{Event, SessionEvent};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};

/// The operator's search, filters and review marks.
#[derive(Debug, Clone, Default)]
pub struct Nav {
    /// The query being typed after `/` (None: not typing).
    pub typing: Option<String>,
    /// The search Enter confirmed (empty: none); `n`/`N` go to its matches.
    pub query: String,
    /// The kinds of log lines shown.
    pub log_kind: LogKind,
    /// The log line (of those shown) a search put in view; None: the log's
    /// own scroll.
    pub log_at: Option<usize>,
    /// The last search's or jump's word for the bar ("no match for …").
    pub note: Option<String>,
    /// A recording's events worth a jump (failures, alerts, repairs), by index.
    pub marks: Vec<usize>,
    /// The review was opened from the sessions browser: q and Esc go back to it.
    pub from_browser: bool,
}

impl Nav {
    /// The query matches are marked with: the one being typed, else the search's.
    pub fn shown_query(&self) -> &str {
        self.typing.as_deref().unwrap_or(&self.query)
    }

    /// A search is on (confirmed, not being typed).
    pub fn searching(&self) -> bool {
        self.typing.is_none() && !self.query.is_empty()
    }
}

/// The log lines by what they are about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LogKind {
    #[default]
    All,
    /// Alerts, warnings, stops.
    Alerts,
    /// The run: the tree's writes, breakpoints, plugins, recordings.
    Exec,
    /// Planning and repair: trees, rounds, resumes.
    Dialogue,
    /// Model calls.
    Llm,
    /// The console's own log file (`log:` lines).
    Console,
}

impl LogKind {
    pub fn next(self) -> LogKind {
        match self {
            LogKind::All => LogKind::Alerts,
            LogKind::Alerts => LogKind::Exec,
            LogKind::Exec => LogKind::Dialogue,
            LogKind::Dialogue => LogKind::Llm,
            LogKind::Llm => LogKind::Console,
            LogKind::Console => LogKind::All,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            LogKind::All => "all",
            LogKind::Alerts => "alerts",
            LogKind::Exec => "run",
            LogKind::Dialogue => "planning",
            LogKind::Llm => "model calls",
            LogKind::Console => "console log",
        }
    }

    /// What a log line is about, by the words the console writes it with.
    pub fn of(line: &str) -> LogKind {
        const ALERTS: &[&str] = &["ALERT ", "warning: ", "stop requested", "stopped: "];
        const DIALOGUE: &[&str] = &[
            "tree v",
            "planner repair",
            "repair round",
            "resumed at",
            "the run that did not end",
        ];
        if ALERTS.iter().any(|p| line.starts_with(p)) {
            LogKind::Alerts
        } else if line.starts_with("llm ") {
            LogKind::Llm
        } else if line.starts_with("log: ") {
            LogKind::Console
        } else if DIALOGUE.iter().any(|p| line.starts_with(p)) {
            LogKind::Dialogue
        } else {
            LogKind::Exec
        }
    }

    pub fn shows(self, line: &str) -> bool {
        self == LogKind::All || LogKind::of(line) == self
    }
}

/// The log lines the filter shows.
pub fn log_lines(app: &App) -> Vec<&str> {
    app.log
        .iter()
        .map(String::as_str)
        .filter(|l| app.nav.log_kind.shows(l))
        .collect()
}

/// Where a search looks: the screen shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Place {
    Tree,
    Log,
    Sessions,
}

pub fn place(app: &App) -> Option<Place> {
    if app.browse.is_some() {
        return Some(Place::Sessions);
    }
    match app.view {
        View::Tree => Some(Place::Tree),
        View::Log => Some(Place::Log),
        _ => None,
    }
}

/// The first case-blind match of `q` in `text`, in characters: (start, end).
pub fn hit(text: &str, q: &str) -> Option<(usize, usize)> {
    let q: Vec<char> = q.chars().flat_map(char::to_lowercase).collect();
    if q.is_empty() {
        return None;
    }
    let t: Vec<char> = text
        .chars()
        .map(|c| c.to_lowercase().next().unwrap_or(c))
        .collect();
    (0..=t.len().checked_sub(q.len())?)
        .find(|i| t[*i..*i + q.len()] == q[..])
        .map(|i| (i, i + q.len()))
}

/// `text` in `base`, its first match of `q` marked: reverse video flipped and
/// bold (readable without colour), black on yellow with colour.
pub fn marked(text: String, q: &str, base: Style, colour: bool) -> Line<'static> {
    let Some((a, b)) = hit(&text, q) else {
        return Line::styled(text, base);
    };
    let mark = if colour {
        base.bg(Color::Yellow)
            .fg(Color::Black)
            .add_modifier(Modifier::BOLD)
    } else if base.add_modifier.contains(Modifier::REVERSED) {
        base.remove_modifier(Modifier::REVERSED)
            .add_modifier(Modifier::BOLD)
    } else {
        base.add_modifier(Modifier::REVERSED | Modifier::BOLD)
    };
    let part = |from: usize, to: usize| text.chars().skip(from).take(to - from).collect::<String>();
    let n = text.chars().count();
    Line::from(vec![
        Span::styled(part(0, a), base),
        Span::styled(part(a, b), mark),
        Span::styled(part(b, n), base),
    ])
}

/// The lines a search looks through in `place`, and where it stands in them.
fn haystack(app: &App, place: Place) -> (Vec<String>, Option<usize>) {
    match place {
        Place::Tree => {
            let t = &app.tree;
            let lines = crate::bt::render::render(&t.nodes, t.marks.as_ref());
            let shown = super::views::tree::visible(t);
            let at = (!t.follow)
                .then(|| shown.get(t.selected))
                .flatten()
                .map(|u| (*u as usize).saturating_sub(1));
            let only = super::views::tree::active(t);
            // Hidden by the active filter: never a match (folds open instead).
            let lines = lines
                .into_iter()
                .enumerate()
                .map(|(i, l)| match &only {
                    Some(set) if !set.contains(&(i as u32 + 1)) => String::new(),
                    _ => l,
                })
                .collect();
            (lines, at)
        }
        Place::Log => {
            let lines: Vec<String> = log_lines(app).into_iter().map(String::from).collect();
            (lines, app.nav.log_at)
        }
        Place::Sessions => match &app.browse {
            Some(b) => (
                b.rows.iter().map(super::sessions::row_text).collect(),
                Some(b.selected),
            ),
            None => (Vec::new(), None),
        },
    }
}

/// The matches of the query where the operator is: (the current one's
/// number from 1 when it is on one, how many).
pub fn count(app: &App) -> (Option<usize>, usize) {
    let q = app.nav.shown_query();
    let Some(place) = place(app) else {
        return (None, 0);
    };
    let (lines, at) = haystack(app, place);
    let hits: Vec<usize> = (0..lines.len())
        .filter(|i| hit(&lines[*i], q).is_some())
        .collect();
    let here = at.and_then(|a| hits.iter().position(|h| *h == a).map(|k| k + 1));
    (here, hits.len())
}

/// Which way a search goes from where the operator is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dir {
    /// The first match from here on, here included (Enter).
    Here,
    Next,
    Previous,
}

/// Goes to the query's next match in the screen shown (round the end);
/// says so when there is none.
pub fn find(app: &mut App, dir: Dir) {
    let Some(place) = place(app) else { return };
    let q = app.nav.query.clone();
    let (lines, at) = haystack(app, place);
    let n = lines.len();
    app.nav.note = None;
    if n == 0 || q.is_empty() {
        return;
    }
    let start = at.unwrap_or(match dir {
        Dir::Previous => 0,
        _ => n - 1,
    });
    let order: Vec<usize> = match dir {
        // The log stands at its newest line: from there back.
        Dir::Here if at.is_none() && place == Place::Log => (0..n).rev().collect(),
        Dir::Here if at.is_none() => (0..n).collect(),
        Dir::Here => (0..n).map(|k| (start + k) % n).collect(),
        Dir::Next => (1..=n).map(|k| (start + k) % n).collect(),
        Dir::Previous => (1..=n).map(|k| (start + n - k) % n).collect(),
    };
    let Some(i) = order.into_iter().find(|i| hit(&lines[*i], &q).is_some()) else {
        app.nav.note = Some(format!("no match for “{q}”"));
        return;
    };
    go(app, place, i);
}

/// Puts line `i` of `place` in view and selects it.
fn go(app: &mut App, place: Place, i: usize) {
    match place {
        Place::Tree => {
            let t = &mut app.tree;
            // Open the folds above it, so that it can be seen.
            let mut up = t.nodes.get(i).and_then(|n| n.parent);
            for _ in 0..t.nodes.len() {
                let Some(u) = up else { break };
                t.folded.remove(&u);
                up = t
                    .nodes
                    .get((u as usize).wrapping_sub(1))
                    .and_then(|n| n.parent);
            }
            let uid = i as u32 + 1;
            if let Some(row) = super::views::tree::visible(t)
                .iter()
                .position(|u| *u == uid)
            {
                t.follow = false;
                t.selected = row;
            }
        }
        Place::Log => app.nav.log_at = Some(i),
        Place::Sessions => {
            if let Some(b) = &mut app.browse {
                b.selected = i;
            }
        }
    }
}

/// Starts typing a search (in the tree, the log and the browser).
pub fn start(app: &mut App) -> bool {
    if place(app).is_none() {
        return false;
    }
    app.nav.typing = Some(String::new());
    app.nav.note = None;
    true
}

/// A key while the search is typed: Enter confirms it (and goes to its first
/// match), Esc cancels it, the rest edit it. None when no search is typed.
pub fn typing_key(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    let q = app.nav.typing.as_mut()?;
    match k.code {
        KeyCode::Esc => app.nav.typing = None,
        KeyCode::Enter => {
            app.nav.query = std::mem::take(q);
            app.nav.typing = None;
            find(app, Dir::Here);
        }
        KeyCode::Backspace => {
            q.pop();
        }
        KeyCode::Char(c)
            if !k
                .modifiers
                .intersects(KeyModifiers::CONTROL | KeyModifiers::ALT) =>
        {
            q.push(c);
        }
        _ => {}
    }
    Some(Vec::new())
}

/// A search is on where the operator is, and n N Esc are its: no input of
/// the open prompt is being typed in (there they are letters and the
/// input's Esc).
pub fn owns_keys(app: &App) -> bool {
    app.nav.searching()
        && place(app).is_some()
        && !app.prompt.as_ref().is_some_and(|p| p.component().typing())
}

/// `n`, `N` and Esc while a search is on: the next or previous match, or the
/// search's end. False for any other key, or with no search on.
pub fn search_key(app: &mut App, k: &KeyEvent) -> bool {
    if !app.nav.searching() || place(app).is_none() {
        return false;
    }
    match k.code {
        KeyCode::Char('n') => find(app, Dir::Next),
        KeyCode::Char('N') => find(app, Dir::Previous),
        KeyCode::Esc => {
            app.nav.query.clear();
            app.nav.note = None;
        }
        _ => return false,
    }
    true
}

/// The bar's words for the search: being typed, or on.
pub fn bar(app: &App) -> Option<String> {
    if let Some(q) = &app.nav.typing {
        let (_, n) = count(app);
        return Some(format!(
            "search: /{q}▏ {n} match{} · Enter go · Esc cancel",
            if n == 1 { "" } else { "es" }
        ));
    }
    if let Some(note) = &app.nav.note {
        return Some(format!("{note} · Esc ends the search"));
    }
    if !app.nav.searching() || place(app).is_none() {
        return None;
    }
    let (here, n) = count(app);
    let here = here.map_or("–".to_string(), |h| h.to_string());
    Some(format!(
        "/{} {here} of {n} · n N next prev · Esc ends",
        app.nav.query
    ))
}

/// A recorded event worth a jump: a failed action or run, an alert, a repair.
pub fn is_mark(e: &Event) -> bool {
    match e {
        Event::Exec(s) => matches!(
            &s.event,
            ExecEvent::ActionEnded {
                status: Status::Failure,
                ..
            } | ExecEvent::RunEnded {
                status: Status::Failure,
                ..
            } | ExecEvent::OperatorAlert { .. }
                | ExecEvent::PluginFault { .. }
                | ExecEvent::Refused { .. }
                | ExecEvent::HookSet { .. }
                | ExecEvent::HookApplied { .. }
                | ExecEvent::BreakpointReleased { why: Some(_), .. }
                | ExecEvent::RecoveryStarted { .. }
                | ExecEvent::Stopped { .. }
        ),
        Event::Session(s) => matches!(s, SessionEvent::RecoveryDecided { .. }),
        _ => false,
    }
}

pub fn marks(events: &[Event]) -> Vec<usize> {
    (0..events.len()).filter(|i| is_mark(&events[*i])).collect()
}

/// Review: where `[` (back) or `]` goes, in events shown: just past the
/// previous or next mark.
pub fn jump(app: &App, forward: bool) -> Option<usize> {
    let (at, _, _) = app.review?;
    let m = &app.nav.marks;
    if forward {
        m.iter().find(|i| **i >= at).map(|i| i + 1)
    } else {
        m.iter().rev().find(|i| **i + 1 < at).map(|i| i + 1)
    }
}

/// Review: the recording's first `k` events shown. Forward it applies the
/// next ones; back it applies the first `k` again to a fresh state, and the
/// operator's place (view, search, filters, folds) stays.
pub fn seek(app: &mut App, recording: &[Event], k: usize) {
    let Some((at, n, _)) = app.review else { return };
    let k = k.min(n);
    if k >= at {
        for e in recording.iter().skip(at).take(k - at).cloned() {
            update(app, AppEvent::Session(e));
        }
        return;
    }
    let mut fresh = App::new(&app.instruction, app.colour, app.bell);
    fresh.review = Some((0, n, false));
    for e in recording.iter().take(k).cloned() {
        update(&mut fresh, AppEvent::Session(e));
    }
    fresh.view = app.view;
    fresh.nav = std::mem::take(&mut app.nav);
    fresh.nav.log_at = None;
    fresh.now = app.now;
    fresh.log_scroll = 0;
    let (old, t) = (&app.tree, &mut fresh.tree);
    t.zoom = old.zoom;
    t.active = old.active;
    t.follow = old.follow;
    if old.version == t.version && old.nodes.len() == t.nodes.len() {
        t.folded = old.folded.clone();
        t.selected = old.selected;
    }
    *app = fresh;
}

/// Review keys of this module: ← → step, `[` `]` jump. None for others.
pub fn review_key(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    let (at, _, _) = app.review?;
    app.nav.note = None;
    let forward = match k.code {
        KeyCode::Right => return Some(vec![Command::Step(1)]),
        KeyCode::Left if at > 0 => return Some(vec![Command::Seek(at - 1)]),
        KeyCode::Left => return Some(Vec::new()),
        KeyCode::Char('[') => false,
        KeyCode::Char(']') => true,
        _ => return None,
    };
    Some(match jump(app, forward) {
        Some(to) => vec![Command::Seek(to)],
        None => {
            app.nav.note = Some(format!(
                "no {} failure, alert or repair",
                if forward { "later" } else { "earlier" }
            ));
            Vec::new()
        }
    })
}
