//! The tree before it runs on the robot: y runs it, n declines it.

use super::super::operator::Reply;
use super::super::state::App;
use super::super::views::{accent, fit};
use super::{bounded, keys_line, Component, KeyOut};
use crate::session::operators::TreeReview;
use crossterm::event::{KeyCode, KeyEvent};
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::text::{Line, Span};

impl Component for TreeReview {
    fn height(&self, _app: &App, area: Rect) -> u16 {
        bounded(3, area)
    }

    fn title(&self, _width: u16) -> String {
        " accept the tree? ".to_string()
    }

    fn lines(&self, app: &App, area: Rect) -> Vec<Line<'static>> {
        let w = area.width.saturating_sub(2) as usize;
        let est = self
            .estimate
            .map_or("no estimate".to_string(), |p| format!("estimate {p:.3}"));
        let mut lines = vec![Line::from(fit(
            &format!("tree v{} ({est}) from {}", self.version, self.path),
            w,
        ))];
        if self.below_estimate {
            lines.push(Line::from(Span::styled(
                fit("⚠ below exec.min_estimate: y runs it anyway", w),
                accent(app, Color::Red),
            )));
        }
        lines.push(keys_line(
            app,
            "y run it on the robot · n decline · t show the tree",
            "y run it · n decline · t tree",
            w,
        ));
        lines
    }

    fn key(&mut self, k: &KeyEvent, _history: &[String]) -> KeyOut {
        match k.code {
            KeyCode::Char('y') => KeyOut::Reply(Reply::Yes(true)),
            KeyCode::Char('n') => KeyOut::Reply(Reply::Yes(false)),
            KeyCode::Char('t') => KeyOut::ShowTree,
            _ => KeyOut::Unhandled,
        }
    }

    fn hint(&self) -> &'static str {
        "y yes · n no · t tree"
    }
}
