//! The experts' answers to confirm: accept, reject or edit each, then send
//! them all at once.

use super::super::editor::Editor;
use super::super::keys::plain_enter;
use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::views::fit;
use super::{bounded, keys_line, Component, KeyOut};
use crate::dialogue::events::ProxyAnswer;
use crate::dialogue::run::Decision;
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Proxies {
    pub turn: u32,
    pub proxies: Vec<ProxyAnswer>,
    pub decisions: Vec<Decision>,
    pub focus: usize,
    /// Editing the focused proxy's text.
    pub editing: Option<Editor>,
}

impl Proxies {
    pub fn new(turn: u32, proxies: Vec<ProxyAnswer>) -> Proxies {
        Proxies {
            turn,
            decisions: vec![Decision::Accept; proxies.len()],
            proxies,
            focus: 0,
            editing: None,
        }
    }

    /// Keys while the focused answer is edited: Enter keeps the text (unless
    /// empty), Esc drops it.
    fn edit_key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut {
        let Some(e) = &mut self.editing else {
            return KeyOut::Unhandled;
        };
        match k.code {
            _ if plain_enter(k) => {
                let t = e.text.trim().to_string();
                if !t.is_empty() {
                    self.decisions[self.focus] = Decision::Edit(t);
                }
                self.editing = None;
            }
            KeyCode::Esc => self.editing = None,
            _ => {
                e.key(k, history);
            }
        }
        KeyOut::Taken
    }
}

impl Component for Proxies {
    fn typing(&self) -> bool {
        self.editing.is_some()
    }

    fn height(&self, _app: &App, area: Rect) -> u16 {
        bounded(2 * self.proxies.len() as u16 + 1, area)
    }

    fn title(&self, _width: u16) -> String {
        format!(
            " {}: confirm the experts' answers ",
            crate::session::recovery::turn_words(self.turn)
        )
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines = vec![keys_line(
            app,
            "the experts' answers: a accept · r reject · e edit · A accept all · Enter send",
            "a accept · r reject · e edit · A all · Enter send",
            w,
        )];
        for (k, (p, d)) in self.proxies.iter().zip(&self.decisions).enumerate() {
            let (mark, text) = match d {
                Decision::Accept => ("✔ accept", p.text.clone()),
                Decision::Reject => ("✗ reject", p.text.clone()),
                Decision::Edit(t) => ("✎ edited", t.clone()),
            };
            let focused = k == self.focus;
            let text = match (&self.editing, focused) {
                (Some(e), true) => format!("{}▏", e.text),
                _ => text,
            };
            let arrow = if focused { "▶" } else { " " };
            lines.push(Line::from(fit(
                &format!("{arrow} {}: {}", p.label, p.question),
                w,
            )));
            let mut style = Style::default();
            if focused {
                style = style.add_modifier(Modifier::REVERSED);
            }
            lines.push(Line::styled(
                fit(&format!("    {mark} [{}]: {text}", p.by), w),
                style,
            ));
        }
        lines
    }

    fn key(&mut self, k: &KeyEvent, history: &[String]) -> KeyOut {
        if self.editing.is_some() {
            return self.edit_key(k, history);
        }
        let focus = self.focus;
        match k.code {
            KeyCode::Char('A') => {
                KeyOut::Reply(Reply::Decisions(vec![Decision::Accept; self.proxies.len()]))
            }
            KeyCode::Enter => KeyOut::Reply(Reply::Decisions(self.decisions.clone())),
            KeyCode::Down | KeyCode::Char('j') => {
                self.focus = (focus + 1).min(self.proxies.len().saturating_sub(1));
                KeyOut::Taken
            }
            KeyCode::Up | KeyCode::Char('k') => {
                self.focus = focus.saturating_sub(1);
                KeyOut::Taken
            }
            KeyCode::Char('a') => {
                self.decisions[focus] = Decision::Accept;
                KeyOut::Taken
            }
            KeyCode::Char('r') => {
                self.decisions[focus] = Decision::Reject;
                KeyOut::Taken
            }
            KeyCode::Char('e') => {
                let current = match &self.decisions[focus] {
                    Decision::Edit(t) => t.clone(),
                    _ => self.proxies[focus].text.clone(),
                };
                self.editing = Some(Editor::with(&current));
                KeyOut::Taken
            }
            _ => KeyOut::Unhandled,
        }
    }

    fn paste(&mut self, text: &str) {
        if let Some(e) = &mut self.editing {
            e.paste(text);
        }
    }

    fn hint(&self) -> &'static str {
        if self.editing.is_some() {
            "Enter keep the edit · Esc drop it · Ctrl-W word"
        } else {
            "a/r/e accept reject edit · A all · Enter send"
        }
    }

    fn view(&self) -> Option<View> {
        Some(View::Dialogue)
    }
}
