//! The plugins panel and the log pane.

use super::super::state::App;
use super::fit;
use ratatui::layout::Rect;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

fn list(f: &mut Frame, title: &str, lines: &[String], area: Rect) {
    let block = Block::default()
        .borders(Borders::ALL)
        .title(title.to_string());
    let inner = block.inner(area);
    f.render_widget(block, area);
    let h = inner.height as usize;
    let w = inner.width as usize;
    let start = lines.len().saturating_sub(h);
    let text: Vec<String> = lines[start..].iter().map(|l| fit(l, w)).collect();
    f.render_widget(Paragraph::new(text.join("\n")), inner);
}

pub fn plugins(f: &mut Frame, app: &App, area: Rect) {
    list(f, " plugins ", &app.plugins, area);
}

pub fn log(f: &mut Frame, app: &App, area: Rect) {
    let lines: Vec<String> = app.log.iter().cloned().collect();
    list(f, " log ", &lines, area);
}
