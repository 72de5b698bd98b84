//! The operator's keys: the stop key and quit from anywhere, a search being
//! typed, the open prompt's own keys (each prompt's module has them), then
//! the search's and the views' keys; a recording's and the sessions
//! browser's keys. Pure, as `update` is.

use super::state::{App, View};
use super::update::Command;
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

pub fn ctrl(k: &KeyEvent, c: char) -> bool {
    k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char(c)
}

/// Enter without Alt (Alt-Enter is a line break).
pub fn plain_enter(k: &KeyEvent) -> bool {
    k.code == KeyCode::Enter && !k.modifiers.contains(KeyModifiers::ALT)
}

/// A recording's keys: step forward and back, jump to its failures, alerts
/// and repairs, play, jump to the end; views, folds, search and scrolling as
/// in a live session, never a reply. `n` steps unless a search is on (then
/// it goes to the next match, as Space and → step). The end panel, while it
/// is open, takes its keys first (Esc closes it). q and Esc go back to the
/// sessions browser when it opened the review, else quit; Ctrl-C quits.
pub fn review(app: &mut App, k: KeyEvent) -> Vec<Command> {
    let Some((at, n, _)) = app.review else {
        return Vec::new();
    };
    if let Some(cmds) = first_keys(app, &k) {
        return cmds;
    }
    // The end panel's keys first, as in a live run: Esc closes it.
    if let Some(cmds) = end_key(app, &k) {
        return cmds;
    }
    if let Some(cmds) = super::nav::review_key(app, &k) {
        return cmds;
    }
    match k.code {
        KeyCode::Char('q') | KeyCode::Esc if app.nav.from_browser => vec![Command::Back],
        KeyCode::Char('q') | KeyCode::Esc => vec![Command::Quit],
        KeyCode::Char(' ') | KeyCode::Char('n') => vec![Command::Step(1)],
        KeyCode::Char('p') => {
            if let Some((_, _, playing)) = &mut app.review {
                *playing = !*playing;
            }
            Vec::new()
        }
        KeyCode::Char('G') => vec![Command::Step(n.saturating_sub(at))],
        _ => {
            let cmds = key(app, k);
            app.confirm_quit = false;
            if cmds.contains(&Command::Quit) {
                vec![Command::Quit]
            } else {
                Vec::new()
            }
        }
    }
}

/// What a review and the browser take before their own keys: Ctrl-C quits,
/// any key closes the help, then a search's typing and its n N Esc.
fn first_keys(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    app.dirty = true;
    if ctrl(k, 'c') {
        return Some(vec![Command::Quit]);
    }
    if app.help {
        app.help = false;
        return Some(Vec::new());
    }
    if let Some(cmds) = super::nav::typing_key(app, k) {
        return Some(cmds);
    }
    super::nav::search_key(app, k).then(Vec::new)
}

/// The sessions browser's keys: its list's, search, help.
pub fn browse(app: &mut App, k: KeyEvent) -> Vec<Command> {
    if app.browse.is_none() {
        return Vec::new();
    }
    if let Some(cmds) = first_keys(app, &k) {
        return cmds;
    }
    match k.code {
        KeyCode::Char('?') => app.help = true,
        KeyCode::Char('/') => {
            super::nav::start(app);
        }
        _ => return browse_list(app, k),
    }
    Vec::new()
}

/// The browser's list keys: move, open, resume, quit.
fn browse_list(app: &mut App, k: KeyEvent) -> Vec<Command> {
    let Some(b) = &mut app.browse else {
        return Vec::new();
    };
    match k.code {
        KeyCode::Home => b.selected = 0,
        KeyCode::End => b.selected = b.rows.len().saturating_sub(1),
        _ => {
            let (selected, choice, quit) = super::sessions::key(k.code, &b.rows, b.selected);
            b.selected = selected;
            return match (choice, quit) {
                (_, true) => vec![Command::Quit],
                (Some(c), _) => vec![Command::Open(c)],
                (None, false) => Vec::new(),
            };
        }
    }
    Vec::new()
}

/// Pasted text goes to the input that has focus.
pub fn paste(app: &mut App, text: &str) {
    app.dirty = true;
    if let Some(p) = &mut app.prompt {
        p.component_mut().paste(text);
    }
}

/// A key. The stop key (Ctrl-S, or F12) works from every view and prompt.
pub fn key(app: &mut App, k: KeyEvent) -> Vec<Command> {
    app.dirty = true;
    if ctrl(&k, 's') || k.code == KeyCode::F(12) {
        app.stop_requested = true;
        app.log_line("stop requested by the operator".into());
        return vec![Command::Stop];
    }
    if ctrl(&k, 'c') {
        return quit(app);
    }
    if app.confirm_quit {
        app.confirm_quit = false;
        return match k.code {
            KeyCode::Char('y') => vec![Command::Stop, Command::Quit],
            _ => Vec::new(),
        };
    }
    if app.help {
        app.help = false;
        return Vec::new();
    }
    // The fallback screen takes the stop and quit keys only: a prompt's
    // keys wait until it can be seen.
    if app.small {
        return match k.code {
            KeyCode::Char('q') => quit(app),
            _ => Vec::new(),
        };
    }
    if let Some(cmds) = super::nav::typing_key(app, &k) {
        return cmds;
    }
    if let Some(cmds) = end_key(app, &k) {
        return cmds;
    }
    // While a search is on, n N and Esc are the search's in every mode (the
    // bar says so), before any prompt's: a prompt's `n` (decline, leave)
    // waits until Esc ends the search. Only an input being typed in keeps
    // them as letters.
    if super::nav::owns_keys(app) && super::nav::search_key(app, &k) {
        return Vec::new();
    }
    if let Some(cmds) = super::prompts::key(app, &k) {
        return cmds;
    }
    if super::nav::search_key(app, &k) {
        return Vec::new();
    }
    match k.code {
        KeyCode::Char('?') => app.help = true,
        KeyCode::Char('/') => {
            super::nav::start(app);
        }
        KeyCode::Char('q') => return quit(app),
        KeyCode::Char(c @ '1'..='4') => app.view = View::ALL[c as usize - '1' as usize],
        KeyCode::Tab => {
            let i = View::ALL.iter().position(|v| *v == app.view).unwrap_or(0);
            app.view = View::ALL[(i + 1) % View::ALL.len()];
        }
        KeyCode::Char('e') if app.end.is_some() => {
            if let Some(p) = &mut app.end {
                p.open = true;
            }
        }
        // Every alert, in the log filtered to alerts, and acknowledged.
        KeyCode::Char('!') => {
            for a in &mut app.alerts {
                a.acked = true;
            }
            app.view = View::Log;
            app.nav.log_kind = super::nav::LogKind::Alerts;
        }
        KeyCode::Char(c @ ('<' | '-' | '>' | '+')) => return speed(app, matches!(c, '>' | '+')),
        _ if app.view == View::Tree => tree_key(app, &k),
        _ if app.view == View::Dialogue => dialogue_key(app, &k),
        _ if app.view == View::Log => log_key(app, &k),
        _ => {}
    }
    Vec::new()
}

/// The speed keys: the next slower or faster pace for a simulated run; a run
/// on the wall clock keeps its time scale, and says so.
fn speed(app: &mut App, up: bool) -> Vec<Command> {
    if let Some(scale) = app.time_scale.filter(|s| *s > 0.0) {
        app.log_line(format!(
            "the run is on the wall clock (time scale {}): the speed keys pace simulated runs only",
            moa_plugin_api::diagnostics::number(scale)
        ));
        return Vec::new();
    }
    app.speed = crate::exec::watch::next_speed(app.speed, up);
    vec![Command::Speed(app.speed)]
}

/// The end panel's keys while it is open: scroll it, close it (`e` opens it
/// again); `q` leaves as anywhere.
fn end_key(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    let p = app.end.as_mut().filter(|p| p.open)?;
    match k.code {
        KeyCode::Up | KeyCode::Char('k') => p.scroll = p.scroll.saturating_sub(1),
        KeyCode::Down | KeyCode::Char('j') => p.scroll += 1,
        KeyCode::PageUp => p.scroll = p.scroll.saturating_sub(10),
        KeyCode::PageDown => p.scroll += 10,
        KeyCode::Home => p.scroll = 0,
        KeyCode::End => p.scroll = usize::MAX,
        KeyCode::Esc | KeyCode::Enter | KeyCode::Char('e') => p.open = false,
        _ => return None,
    }
    // The view shows the last screenful at most; past the end is the end.
    p.scroll = p.scroll.min(super::views::end::lines(&p.ended).len());
    Some(Vec::new())
}

fn quit(app: &mut App) -> Vec<Command> {
    if app.finished.is_some() {
        return vec![Command::Quit];
    }
    // A run in progress, or a question open: ask first.
    app.confirm_quit = true;
    Vec::new()
}

fn dialogue_key(app: &mut App, k: &KeyEvent) {
    let Some(last) = app.turns.last().map(|t| t.turn) else {
        return;
    };
    if k.code == KeyCode::Char('o') {
        // Open or fold every earlier turn.
        if app.open_turns.len() > 1 {
            app.open_turns = [last].into();
        } else {
            app.open_turns = app.turns.iter().map(|t| t.turn).collect();
        }
    }
}

/// Scrolling back through the log (by wrapped lines, roughly: a page is 10;
/// from a line a search went to, by lines); `f` the next kind of lines.
fn log_key(app: &mut App, k: &KeyEvent) {
    if k.code == KeyCode::Char('f') {
        app.nav.log_kind = app.nav.log_kind.next();
        app.nav.log_at = None;
        app.log_scroll = 0;
        return;
    }
    if let Some(at) = app.nav.log_at {
        let last = super::nav::log_lines(app).len().saturating_sub(1);
        app.nav.log_at = match k.code {
            KeyCode::Up | KeyCode::Char('k') => Some(at.saturating_sub(1)),
            KeyCode::Down | KeyCode::Char('j') => Some((at + 1).min(last)),
            KeyCode::PageUp => Some(at.saturating_sub(10)),
            KeyCode::PageDown => Some((at + 10).min(last)),
            KeyCode::End | KeyCode::Home => None,
            _ => return,
        };
    }
    let most = app.log.len() * 4;
    app.log_scroll = match k.code {
        KeyCode::Up | KeyCode::Char('k') => app.log_scroll + 1,
        KeyCode::Down | KeyCode::Char('j') => app.log_scroll.saturating_sub(1),
        KeyCode::PageUp => app.log_scroll + 10,
        KeyCode::PageDown => app.log_scroll.saturating_sub(10),
        KeyCode::End => 0,
        KeyCode::Home => most,
        _ => return,
    }
    .min(most);
}

fn tree_key(app: &mut App, k: &KeyEvent) {
    if k.code == KeyCode::Char('z') {
        app.tree.zoom = !app.tree.zoom;
        return;
    }
    if k.code == KeyCode::Char('a') {
        app.tree.active = !app.tree.active;
        app.tree.selected = 0;
        return;
    }
    let n = super::views::tree::visible(&app.tree).len();
    if n == 0 {
        return;
    }
    let t = &mut app.tree;
    match k.code {
        KeyCode::Home => {
            t.follow = false;
            t.selected = 0;
        }
        KeyCode::End => {
            t.follow = false;
            t.selected = n - 1;
        }
        KeyCode::Down | KeyCode::Char('j') => {
            t.follow = false;
            t.selected = (t.selected + 1).min(n - 1);
        }
        KeyCode::Up | KeyCode::Char('k') => {
            t.follow = false;
            t.selected = t.selected.saturating_sub(1);
        }
        KeyCode::PageDown => {
            t.follow = false;
            t.selected = (t.selected + 10).min(n - 1);
        }
        KeyCode::PageUp => {
            t.follow = false;
            t.selected = t.selected.saturating_sub(10);
        }
        KeyCode::Char('f') => t.follow = !t.follow,
        KeyCode::Enter | KeyCode::Char(' ') => {
            if let Some(uid) = super::views::tree::visible(t).get(t.selected).copied() {
                if !t.folded.remove(&uid) {
                    t.folded.insert(uid);
                }
            }
        }
        _ => {}
    }
}
