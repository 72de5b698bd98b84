//! The turn's questions, an input each: Enter records the focused answer
//! (refused in one line when it is outside what the question allows, the text
//! kept) and moves to the next open one; the last one closes the prompt with
//! every answer. ↑↓ on a question with choices steps through them.

use super::super::editor::Editor;
use super::super::keys::plain_enter;
use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::update::Command;
use super::super::views::fit;
use super::{bounded, title_fit, Component, KeyOut};
use crate::dialogue::Question;
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Answers {
    pub turn: u32,
    pub questions: Vec<Question>,
    pub editors: Vec<Editor>,
    /// Answers already submitted (each is kept as soon as it is).
    pub given: Vec<Option<String>>,
    pub focus: usize,
    /// Why the focused answer was refused (outside what its question allows).
    pub refused: Option<String>,
}

impl Answers {
    pub fn new(turn: u32, questions: Vec<Question>) -> Answers {
        Answers {
            turn,
            editors: vec![Editor::default(); questions.len()],
            given: vec![None; questions.len()],
            questions,
            focus: 0,
            refused: None,
        }
    }

    /// The focused question's choices (none: it takes any text).
    fn choices(&self) -> &[String] {
        self.questions
            .get(self.focus)
            .and_then(|q| q.allowed.as_ref())
            .map_or(&[][..], |a| a.choices())
    }

    /// Enter: the focused answer recorded, unless it is empty or refused.
    fn submit(&mut self) -> KeyOut {
        let text = self.editors[self.focus].text.trim().to_string();
        if text.is_empty() {
            return KeyOut::Taken;
        }
        let allowed = self.questions[self.focus].allowed.as_ref();
        if let Some(Err(why)) = allowed.map(|a| a.check(&text)) {
            self.refused = Some(why);
            return KeyOut::Taken;
        }
        self.given[self.focus] = Some(text.clone());
        let submitted = Command::Answered(self.focus, text);
        match self.given.iter().position(Option::is_none) {
            Some(next) => {
                self.focus = next;
                KeyOut::Commands(vec![submitted])
            }
            None => KeyOut::Close(vec![
                submitted,
                Command::Reply(Reply::Answers(self.given.clone())),
            ]),
        }
    }

    /// ↑↓ on a question with choices: the next or the previous one.
    fn choose(&mut self, down: bool) {
        let choices = self.choices();
        let now = choices
            .iter()
            .position(|c| *c == self.editors[self.focus].text);
        let n = choices.len();
        let next = match (now, down) {
            (None, true) => 0,
            (None, false) => n - 1,
            (Some(i), true) => (i + 1) % n,
            (Some(i), false) => (i + n - 1) % n,
        };
        self.editors[self.focus] = Editor::with(&choices[next]);
    }

    /// One question's lines: itself, what it allows, its input.
    fn question(&self, k: usize, w: usize, lines: &mut Vec<Line<'static>>) {
        let q = &self.questions[k];
        let mark = if self.given[k].is_some() {
            "✔"
        } else if k == self.focus {
            "▶"
        } else {
            " "
        };
        let style = if k == self.focus {
            Style::default().add_modifier(Modifier::BOLD)
        } else {
            Style::default()
        };
        lines.push(Line::styled(
            fit(&format!("{mark} {}: {}", q.label, q.text), w),
            style,
        ));
        if let Some(a) = &q.allowed {
            let keys = if a.choices().is_empty() {
                ""
            } else {
                " · ↑↓ choose"
            };
            let line = match self.refused.as_ref().filter(|_| k == self.focus) {
                Some(why) => format!("  ✗ refused: {why}"),
                None => format!("  ({}{keys})", a.hint()),
            };
            lines.push(Line::from(fit(&line, w)));
        }
        let text = self.given[k]
            .clone()
            .unwrap_or_else(|| self.editors[k].text.clone());
        for (i, l) in text.split('\n').enumerate() {
            let prefix = if i == 0 { "  > " } else { "    " };
            lines.push(Line::from(fit(&format!("{prefix}{l}"), w)));
        }
    }
}

/// A question's rows: itself, what it allows (when the vocabulary says), its input.
fn rows(q: &Question, e: &Editor) -> u16 {
    2 + u16::from(q.allowed.is_some()) + e.text.matches('\n').count() as u16
}

impl Component for Answers {
    // Every key goes to the focused answer.
    fn typing(&self) -> bool {
        true
    }

    fn height(&self, _app: &App, area: Rect) -> u16 {
        let rows = self
            .questions
            .iter()
            .zip(&self.editors)
            .map(|(q, e)| rows(q, e))
            .sum::<u16>();
        bounded(rows, area)
    }

    fn title(&self, width: u16) -> String {
        let turn = crate::session::recovery::turn_words(self.turn);
        title_fit(
            format!(" {turn}: your answers · Enter submits one · Tab moves · Ctrl-J new line "),
            format!(" {turn}: your answers "),
            width,
        )
    }

    fn lines(&self, _app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines = Vec::new();
        for k in 0..self.questions.len() {
            self.question(k, w, &mut lines);
        }
        lines
    }

    fn cursor(&self, area: Rect) -> Option<(u16, u16)> {
        let above: u16 = self
            .questions
            .iter()
            .zip(&self.editors)
            .take(self.focus)
            .map(|(q, e)| rows(q, e))
            .sum();
        let hint = u16::from(self.questions.get(self.focus)?.allowed.is_some());
        let (line, col) = self.editors[self.focus].cursor_line_col();
        let y = area.y + 1 + above + 1 + hint + line as u16;
        let x = area.x + 1 + 4 + col as u16;
        (y < area.y + area.height - 1 && x < area.x + area.width - 1).then_some((x, y))
    }

    fn key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut {
        self.refused = None;
        match k.code {
            _ if plain_enter(k) => self.submit(),
            KeyCode::Tab | KeyCode::BackTab => {
                let n = self.editors.len();
                self.focus = if k.code == KeyCode::Tab {
                    (self.focus + 1) % n
                } else {
                    (self.focus + n - 1) % n
                };
                KeyOut::Commands(Vec::new())
            }
            KeyCode::Up | KeyCode::Down if !self.choices().is_empty() => {
                self.choose(k.code == KeyCode::Down);
                KeyOut::Commands(Vec::new())
            }
            KeyCode::Esc => KeyOut::Taken,
            _ if self.editors[self.focus].key(k, history) => KeyOut::Commands(Vec::new()),
            _ => KeyOut::Unhandled,
        }
    }

    fn paste(&mut self, text: &str) {
        if let Some(e) = self.editors.get_mut(self.focus) {
            e.paste(text);
        }
    }

    fn hint(&self) -> &'static str {
        if self.choices().is_empty() {
            "Enter submit · Tab next · ↑↓ history · Ctrl-W word"
        } else {
            "Enter · Tab · ↑↓ choose"
        }
    }

    fn view(&self) -> Option<View> {
        Some(View::Dialogue)
    }
}
