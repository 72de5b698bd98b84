//! The planned tree, on one screen with its estimate and weakest steps: run
//! it (y, Enter), ask for another round with a note (a), or decline it (n).

use super::super::editor::Editor;
use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::views::{accent, fit};
use super::{bounded, keys_line, note_key, note_lines, Component, KeyOut};
use crate::session::operators::TreeReview;
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::text::{Line, Span};

/// The weakest steps named on the screen, at most.
const WEAKEST: usize = 3;

#[derive(Debug, Clone)]
pub struct Review {
    pub turn: u32,
    /// The tree with its estimate: then y runs it and n declines it here.
    /// Without it (the session did not estimate it first) Enter keeps it.
    pub review: Option<TreeReview>,
    /// The note for another round, while it is written.
    pub note: Option<Editor>,
}

impl Review {
    fn below(&self) -> bool {
        self.review.as_ref().is_some_and(|r| r.below_estimate)
    }
}

impl Component for Review {
    fn typing(&self) -> bool {
        self.note.is_some()
    }

    fn height(&self, _app: &App, area: Rect) -> u16 {
        let rows = match &self.note {
            Some(e) => 4 + e.text.matches('\n').count() as u16,
            None => 3 + u16::from(self.below()),
        };
        bounded(rows, area)
    }

    fn title(&self, _width: u16) -> String {
        " the tree as planned ".to_string()
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let version = self.review.as_ref().map_or(app.tree.version, |r| r.version);
        let mut lines = vec![
            Line::from(fit(&headline(app, version, self.review.as_ref()), w)),
            Line::from(fit(&weakest(app), w)),
        ];
        if self.below() {
            lines.push(Line::from(Span::styled(
                fit("⚠ below exec.min_estimate: only y runs it anyway", w),
                accent(app, Color::Red),
            )));
        }
        match (&self.note, &self.review) {
            (Some(e), _) => lines.extend(note_lines(
                e,
                "your note for another round (Enter sends, Esc cancels):",
                w,
            )),
            (None, Some(_)) => lines.push(keys_line(
                app,
                "y/Enter run it · a ask again with a note · n decline · t show the tree",
                "y run · a ask again · n decline · t tree",
                w,
            )),
            (None, None) => lines.push(keys_line(
                app,
                "Enter keep this tree · a ask again with a note · t show the tree",
                "Enter keep · a ask again · t tree",
                w,
            )),
        }
        lines
    }

    fn key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut {
        if self.note.is_some() {
            return note_key(&mut self.note, k, history);
        }
        let reviewed = self.review.is_some();
        match k.code {
            // Below the estimate only the explicit key runs it.
            KeyCode::Enter if self.below() => KeyOut::Taken,
            KeyCode::Enter | KeyCode::Char('y') if reviewed => KeyOut::Reply(Reply::Yes(true)),
            KeyCode::Char('n') if reviewed => KeyOut::Reply(Reply::Yes(false)),
            KeyCode::Enter => KeyOut::Reply(Reply::Note(None)),
            KeyCode::Char('a') => {
                self.note = Some(Editor::default());
                KeyOut::Taken
            }
            KeyCode::Char('t') => KeyOut::ShowTree,
            _ => KeyOut::Unhandled,
        }
    }

    fn hint(&self) -> &'static str {
        match (&self.note, &self.review) {
            (Some(_), _) => "Enter send the note · Esc cancel",
            (None, Some(_)) => "y run · a ask again · n decline · t tree",
            (None, None) => "Enter keep · a ask again · t tree",
        }
    }

    // The tree is what is being judged.
    fn view(&self) -> Option<View> {
        Some(View::Tree)
    }
}

/// "tree v2 · estimate 0.344 · updated after turn 1": what is
/// judged, how likely it is to succeed, where it came from (the turn as the
/// screen numbers it, not the review's own).
fn headline(app: &App, version: u32, review: Option<&TreeReview>) -> String {
    let est = match review.map(|r| r.estimate) {
        Some(Some(p)) => format!(" · estimate {p:.3}"),
        Some(None) => " · no estimate (no success rates)".to_string(),
        None => String::new(),
    };
    format!("tree v{version}{est} · {}", app.tree.origin(version))
}

/// The weakest steps (leaves below the estimate's threshold), lowest first.
fn weakest(app: &App) -> String {
    let mut weak: Vec<(f64, &str)> = app
        .tree
        .weak
        .iter()
        .filter_map(|(uid, p)| {
            let n = app.tree.nodes.iter().find(|n| n.uid == *uid)?;
            n.children.is_empty().then_some((*p, n.display_name()))
        })
        .collect();
    weak.sort_by(|a, b| a.0.total_cmp(&b.0));
    if weak.is_empty() {
        return match app.tree.estimate {
            Some((_, th)) => format!("no step is estimated below {th:.2}"),
            None => "no step estimates yet".to_string(),
        };
    }
    let named: Vec<String> = weak
        .iter()
        .take(WEAKEST)
        .map(|(p, name)| format!("{name} {p:.2}"))
        .collect();
    let more = weak.len().saturating_sub(WEAKEST);
    format!(
        "weakest: {}{}",
        named.join(" · "),
        if more > 0 {
            format!(" · +{more} more")
        } else {
            String::new()
        }
    )
}
