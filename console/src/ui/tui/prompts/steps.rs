//! The turn's inclusion questions as one checklist: each step the planner
//! could not decide, ticked where its guess keeps it; Space toggles the
//! focused one, Enter keeps the ticked steps and leaves the rest out.

use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::views::fit;
use super::{bounded, keys_line, Component, KeyOut};
use crate::dialogue::questions::Allowed;
use crate::dialogue::Question;
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;

#[derive(Debug, Clone)]
pub struct Steps {
    pub turn: u32,
    pub questions: Vec<Question>,
    /// Whether each step stays in the plan; the planner's guess to begin with.
    pub keep: Vec<bool>,
    pub focus: usize,
}

impl Steps {
    pub fn new(turn: u32, questions: Vec<Question>) -> Steps {
        let keep = questions
            .iter()
            .map(|q| match &q.allowed {
                Some(Allowed::Include { guess, .. }) => *guess,
                // Not an inclusion question (never sent here): keep the step.
                _ => true,
            })
            .collect();
        Steps {
            turn,
            questions,
            keep,
            focus: 0,
        }
    }

    fn reply(&self) -> Reply {
        Reply::Answers(
            self.keep
                .iter()
                .map(|&k| Some(if k { "yes" } else { "no" }.to_string()))
                .collect(),
        )
    }
}

impl Component for Steps {
    fn height(&self, _app: &App, area: Rect) -> u16 {
        bounded(self.questions.len() as u16 + 1, area)
    }

    fn title(&self, _width: u16) -> String {
        format!(
            " {}: which steps does the task need? ",
            crate::session::recovery::turn_words(self.turn)
        )
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines = vec![keys_line(
            app,
            "the planner's guess is ticked: Space toggle · a all · n none · Enter keep the ticked",
            "Space toggle · a all · n none · Enter keep",
            w,
        )];
        // Only the rows that fit, scrolled to keep the focused one in view.
        let rows = usize::from(area.height.saturating_sub(3)).max(1);
        let first = self.focus.saturating_sub(rows.saturating_sub(1));
        for (k, q) in self.questions.iter().enumerate().skip(first).take(rows) {
            let focused = k == self.focus;
            let mark = if self.keep[k] { "[x]" } else { "[ ]" };
            let arrow = if focused { "▶" } else { " " };
            // The step's action and what it does; the question's own words
            // where they are not the planner's form.
            let text = match moa_plugin_api::inclusion::step_of(&q.text) {
                Some((what, action)) => format!("{arrow} {mark} {action}: {what}"),
                None => format!("{arrow} {mark} {}", q.text),
            };
            let mut style = Style::default();
            if focused {
                style = style.add_modifier(Modifier::REVERSED);
            }
            lines.push(Line::styled(fit(&text, w), style));
        }
        lines
    }

    fn key(&mut self, k: &KeyEvent, _history: &[String]) -> KeyOut {
        let last = self.questions.len().saturating_sub(1);
        match k.code {
            KeyCode::Enter => KeyOut::Reply(self.reply()),
            KeyCode::Char(' ') | KeyCode::Char('x') => {
                if let Some(keep) = self.keep.get_mut(self.focus) {
                    *keep = !*keep;
                }
                KeyOut::Taken
            }
            KeyCode::Char('a') => {
                self.keep.iter_mut().for_each(|k| *k = true);
                KeyOut::Taken
            }
            KeyCode::Char('n') => {
                self.keep.iter_mut().for_each(|k| *k = false);
                KeyOut::Taken
            }
            KeyCode::Down | KeyCode::Char('j') => {
                self.focus = (self.focus + 1).min(last);
                KeyOut::Taken
            }
            KeyCode::Up | KeyCode::Char('k') => {
                self.focus = self.focus.saturating_sub(1);
                KeyOut::Taken
            }
            _ => KeyOut::Unhandled,
        }
    }

    fn hint(&self) -> &'static str {
        "Space toggle · a all · n none · Enter keep the ticked"
    }

    fn view(&self) -> Option<View> {
        Some(View::Dialogue)
    }
}
