//! A run of the resumed session that did not end: c goes on from its stop,
//! r runs it again from its first step, n leaves it as it was.

use super::super::operator::Reply;
use super::super::state::{App, View};
use super::super::views::fit;
use super::{bounded, keys_line, Component, KeyOut};
use crate::session::operators::{ResumeChoice, StoppedRun};
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::text::Line;

/// What the run had done, wrapped to `w` (three rows at most).
fn summary(run: &StoppedRun, w: usize) -> Vec<String> {
    textwrap::wrap(
        &format!("session {}'s run did not end: {}", run.session, run.summary),
        w,
    )
    .into_iter()
    .take(3)
    .map(|l| l.into_owned())
    .collect()
}

/// The columns the summary is wrapped to in `area`.
fn width(area: Rect) -> usize {
    area.width.saturating_sub(2).max(20) as usize
}

impl Component for StoppedRun {
    fn height(&self, _app: &App, area: Rect) -> u16 {
        let rows =
            summary(self, width(area)).len() as u16 + 1 + u16::from(self.cannot_continue.is_some());
        bounded(rows, area)
    }

    fn title(&self, _width: u16) -> String {
        " the run did not end ".to_string()
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let mut lines: Vec<Line> = summary(self, width(area))
            .into_iter()
            .map(Line::from)
            .collect();
        match &self.cannot_continue {
            None => lines.push(keys_line(
                app,
                "c go on from the stop · r run it again from the first step · n leave it",
                "c go on · r restart · n leave · t tree",
                w,
            )),
            Some(why) => {
                lines.push(Line::from(fit(
                    &format!("it cannot go on from the stop: {why}"),
                    w,
                )));
                lines.push(keys_line(
                    app,
                    "r run it again from the first step · n leave it",
                    "r restart · n leave · t tree",
                    w,
                ));
            }
        }
        lines
    }

    fn key(&mut self, k: &KeyEvent, _history: &[String]) -> KeyOut {
        match k.code {
            KeyCode::Char('c') if self.cannot_continue.is_none() => {
                KeyOut::Reply(Reply::Resume(ResumeChoice::Continue))
            }
            KeyCode::Char('r') => KeyOut::Reply(Reply::Resume(ResumeChoice::Restart)),
            KeyCode::Char('n') => KeyOut::Reply(Reply::Resume(ResumeChoice::Leave)),
            KeyCode::Char('t') => KeyOut::ShowTree,
            _ => KeyOut::Unhandled,
        }
    }

    fn hint(&self) -> &'static str {
        if self.cannot_continue.is_none() {
            "c go on · r restart · n leave · t tree"
        } else {
            "r restart · n leave · t tree"
        }
    }

    // The tree the run that did not end ran, as it left it.
    fn view(&self) -> Option<View> {
        Some(View::Tree)
    }
}
