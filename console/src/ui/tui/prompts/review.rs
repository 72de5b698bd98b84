//! The planned tree: keep it (Enter), or ask for another round with a note.

use super::super::editor::Editor;
use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::views::fit;
use super::{bounded, keys_line, note_key, note_lines, Component, KeyOut};
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Review {
    pub turn: u32,
    /// The note for another round, while it is written.
    pub note: Option<Editor>,
}

impl Component for Review {
    fn height(&self, _app: &App, area: Rect) -> u16 {
        let rows = match &self.note {
            Some(e) => 3 + e.text.matches('\n').count() as u16,
            None => 3,
        };
        bounded(rows, area)
    }

    fn title(&self, _width: u16) -> String {
        " the tree as planned ".to_string()
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines = vec![Line::from(fit(
            &format!(
                "the planner has no more questions after turn {}; tree v{} is its answer",
                self.turn, app.tree.version
            ),
            w,
        ))];
        match &self.note {
            Some(e) => lines.extend(note_lines(
                e,
                "your note for another round (Enter sends, Esc cancels):",
                w,
            )),
            None => lines.push(keys_line(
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
        match k.code {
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
        "Enter keep · a ask again · t tree"
    }

    // The tree is what is being judged.
    fn view(&self) -> Option<View> {
        Some(View::Tree)
    }
}
