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

/// The log, each line wrapped to the width so that it reads whole; the newest
/// at the bottom unless scrolled back (↑↓ PgUp PgDn, End follows again).
pub fn log(f: &mut Frame, app: &App, area: Rect) {
    let probe = Block::default().borders(Borders::ALL);
    let inner = probe.inner(area);
    let w = (inner.width as usize).max(1);
    let rows: Vec<String> = app
        .log
        .iter()
        .flat_map(|l| {
            textwrap::wrap(l, w)
                .into_iter()
                .map(|r| r.into_owned())
                .collect::<Vec<_>>()
        })
        .collect();
    let h = inner.height as usize;
    // Scrolled back at most to the first page.
    let back = app.log_scroll.min(rows.len().saturating_sub(h));
    let title = match back {
        0 => " log ".to_string(),
        n => format!(" log · {n} lines back · End follows "),
    };
    f.render_widget(probe.title(title), area);
    let end = rows.len() - back;
    let start = end.saturating_sub(h);
    f.render_widget(Paragraph::new(rows[start..end].join("\n")), inner);
}
