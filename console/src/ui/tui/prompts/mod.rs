//! What the operator is asked, one component per prompt: the turn's answers,
//! the steps to keep, the proxy answers to confirm, the planned tree to review, the tree to
//! accept, a repair to keep, a stopped run to go on with. Each module owns its
//! prompt's height, lines, keys and key hints; this one holds them together
//! (the `Prompt` the state keeps, the frame they are drawn in, the key
//! dispatch).

pub mod accept;
pub mod answers;
pub mod proxies;
pub mod repair;
pub mod resume;
pub mod review;
pub mod steps;

#[cfg(test)]
pub(super) mod tests;

use super::editor::Editor;
use super::keys::plain_enter;
use super::operator::{Reply, Request};
use super::state::{App, View};
use super::update::Command;
use super::views::{accent, fit};
use crate::session::operators::{StoppedRun, TreeReview};
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

pub use answers::Answers;
pub use proxies::Proxies;
pub use repair::Repair;
pub use review::Review;
pub use steps::Steps;

/// One prompt: how tall it is, what it shows, the keys it takes.
pub trait Component {
    /// The rows it takes of `area` (which the view above it shares), its
    /// borders included.
    fn height(&self, app: &App, area: Rect) -> u16;
    /// Its title in a box `width` columns wide.
    fn title(&self, width: u16) -> String;
    /// Its lines in `area` (inside its borders, two columns narrower).
    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>>;
    /// Where the terminal's cursor goes, when an input of it has focus.
    fn cursor(&self, _area: Rect) -> Option<(u16, u16)> {
        None
    }
    /// A key typed into it; `history` is this session's answers (Up/Down).
    fn key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut;
    /// An input of it has focus: letters are typed in, not keys (a search's
    /// n N Esc included).
    fn typing(&self) -> bool {
        false
    }
    /// Pasted text, for the input that has focus.
    fn paste(&mut self, _text: &str) {}
    /// Its keys, for the bar.
    fn hint(&self) -> &'static str;
    /// The view it opens on (none: the one shown stays).
    fn view(&self) -> Option<View> {
        None
    }
}

/// What a key did to the prompt it was typed into.
pub enum KeyOut {
    /// Not a key of this prompt.
    Unhandled,
    /// Taken; nothing to send.
    Taken,
    /// Taken, with these commands.
    Commands(Vec<Command>),
    /// The prompt is answered: it closes with these commands.
    Close(Vec<Command>),
    /// The prompt is answered with this reply.
    Reply(Reply),
    /// Look at the tree first.
    ShowTree,
}

/// What the operator is being asked now.
#[derive(Debug, Clone)]
pub enum Prompt {
    Answers(Answers),
    Confirm(Proxies),
    /// The steps the planner could not decide: a checklist, its guess ticked.
    Include(Steps),
    /// The planner is done: y runs the tree, `a` writes a note for another
    /// round, n declines it.
    Review(Review),
    AcceptTree(TreeReview),
    /// A run of the resumed session did not end: c goes on, r restarts, n leaves it.
    Restart(StoppedRun),
    /// A repair of the running tree: k keeps it, e writes a note, s stops.
    Repair(Repair),
}

impl Prompt {
    pub fn from_request(r: Request) -> Prompt {
        match r {
            Request::Answers { turn, questions } => Prompt::Answers(Answers::new(turn, questions)),
            Request::Confirm { turn, proxies } => Prompt::Confirm(Proxies::new(turn, proxies)),
            Request::Include { turn, questions } => Prompt::Include(Steps::new(turn, questions)),
            Request::ReviewTree { turn, review } => Prompt::Review(Review {
                turn,
                review,
                note: None,
            }),
            Request::AcceptTree(r) => Prompt::AcceptTree(r),
            Request::Restart(run) => Prompt::Restart(run),
            Request::Repair(review) => Prompt::Repair(Repair::new(review)),
        }
    }

    pub fn component(&self) -> &dyn Component {
        match self {
            Prompt::Answers(p) => p,
            Prompt::Confirm(p) => p,
            Prompt::Include(p) => p,
            Prompt::Review(p) => p,
            Prompt::AcceptTree(p) => p,
            Prompt::Restart(p) => p,
            Prompt::Repair(p) => p,
        }
    }

    pub fn component_mut(&mut self) -> &mut dyn Component {
        match self {
            Prompt::Answers(p) => p,
            Prompt::Confirm(p) => p,
            Prompt::Include(p) => p,
            Prompt::Review(p) => p,
            Prompt::AcceptTree(p) => p,
            Prompt::Restart(p) => p,
            Prompt::Repair(p) => p,
        }
    }
}

/// The rows the open prompt takes of `area` (none without one).
pub fn height(app: &App, area: Rect) -> u16 {
    app.prompt
        .as_ref()
        .map_or(0, |p| p.component().height(app, area))
}

/// The open prompt in its box, the cursor in its focused input.
pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let Some(p) = &app.prompt else { return };
    let c = p.component();
    let block = Block::default().borders(Borders::ALL).title(Span::styled(
        c.title(area.width),
        accent(app, Color::Yellow),
    ));
    f.render_widget(Paragraph::new(c.lines(app, area)).block(block), area);
    if let Some(at) = c.cursor(area) {
        f.set_cursor_position(at);
    }
}

/// Keys while the operator is asked something; None when the key is not for
/// the open prompt (or none is open).
pub fn key(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    let out = app.prompt.as_mut()?.component_mut().key(k, &app.history);
    Some(match out {
        KeyOut::Unhandled => return None,
        KeyOut::Taken => Vec::new(),
        KeyOut::Commands(c) => c,
        KeyOut::Close(c) => {
            closed(app);
            c
        }
        KeyOut::Reply(r) => {
            closed(app);
            vec![Command::Reply(r)]
        }
        KeyOut::ShowTree => {
            app.view = View::Tree;
            Vec::new()
        }
    })
}

/// The prompt is answered: its mode ends, and what was set for looking at
/// it (the tree zoomed to the whole screen) ends with it.
fn closed(app: &mut App) {
    app.prompt = None;
    app.tree.zoom = false;
}

/// A prompt's height from the rows its lines want: its borders added, the
/// view above it kept three rows, four rows at least.
fn bounded(rows: u16, area: Rect) -> u16 {
    (rows + 2).min(area.height.saturating_sub(3)).max(4)
}

/// A prompt's key line: in full where it fits in `w` columns, else the
/// bar's short form, as every key bar is fitted (`help::fit_bar`: never
/// cut, the last keys go first). While a search owns n N Esc, a key on `n`
/// says it waits for the search's end.
fn keys_line(app: &App, long: &'static str, short: &'static str, w: usize) -> Line<'static> {
    let owns = super::nav::owns_keys(app);
    let items = |s: &str| super::views::help::hint_items(s, 0, owns);
    let long = super::views::help::fit_bar(vec![items(long)], usize::MAX);
    if long.chars().count() <= w {
        Line::from(long)
    } else {
        Line::from(super::views::help::fit_bar(vec![items(short)], w))
    }
}

/// A title in full where it fits in a box `width` wide, else `short`.
fn title_fit(long: String, short: String, width: u16) -> String {
    if long.chars().count() <= usize::from(width.saturating_sub(2)) {
        long
    } else {
        short
    }
}

/// A note for another round: what it is for, then its lines with the cursor mark.
fn note_lines(e: &Editor, lead: &'static str, w: usize) -> Vec<Line<'static>> {
    let mut lines = vec![Line::from(fit(lead, w))];
    for (i, l) in e.text.split('\n').enumerate() {
        let prefix = if i == 0 { "  > " } else { "    " };
        lines.push(Line::from(fit(&format!("{prefix}{l}▏"), w)));
    }
    lines
}

/// The keys of an open note: Enter sends it (not when empty), Esc closes it,
/// the rest edit it.
fn note_key(note: &mut Option<Editor>, k: &KeyEvent, history: &[String]) -> KeyOut {
    let Some(e) = note else {
        return KeyOut::Unhandled;
    };
    match k.code {
        _ if plain_enter(k) => {
            let t = e.text.trim().to_string();
            if t.is_empty() {
                return KeyOut::Taken;
            }
            KeyOut::Reply(Reply::Note(Some(t)))
        }
        KeyCode::Esc => {
            *note = None;
            KeyOut::Taken
        }
        _ => {
            e.key(k, history);
            KeyOut::Taken
        }
    }
}
