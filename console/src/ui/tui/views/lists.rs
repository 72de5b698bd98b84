//! The plugins panel and the log pane.

use super::super::state::App;
use super::fit;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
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
/// at the bottom unless scrolled back (↑↓ PgUp PgDn, End follows again) or a
/// search put a line in view; only the kind the filter shows (f), the
/// search's matches marked.
pub fn log(f: &mut Frame, app: &App, area: Rect) {
    let probe = Block::default().borders(Borders::ALL);
    let inner = probe.inner(area);
    let w = (inner.width as usize).max(1);
    let shown = super::super::nav::log_lines(app);
    // Each wrapped row, with the log line it belongs to.
    let mut rows: Vec<(usize, String)> = Vec::new();
    for (i, l) in shown.iter().enumerate() {
        rows.extend(
            textwrap::wrap(l, w)
                .into_iter()
                .map(|r| (i, r.into_owned())),
        );
    }
    let h = inner.height as usize;
    let most = rows.len().saturating_sub(h);
    let kind = app.nav.log_kind;
    let filter = match kind {
        super::super::nav::LogKind::All => String::new(),
        k => format!(" · {} only (f)", k.label()),
    };
    // A line a search went to: in the middle of the pane.
    let at = app.nav.log_at.filter(|i| *i < shown.len());
    let back = match at {
        Some(i) => {
            let first = rows.iter().position(|(l, _)| *l == i).unwrap_or(0);
            let start = first.saturating_sub(h.saturating_sub(1) / 2).min(most);
            rows.len() - h.min(rows.len()) - start
        }
        // Scrolled back at most to the first page.
        None => app.log_scroll.min(most),
    };
    let title = match (at, back) {
        (Some(i), _) => format!(
            " log{filter} · line {} of {} · End follows ",
            i + 1,
            shown.len()
        ),
        (None, 0) => format!(" log{filter} "),
        (None, n) => format!(" log{filter} · {n} lines back · End follows "),
    };
    f.render_widget(probe.title(title), area);
    if shown.is_empty() && kind != super::super::nav::LogKind::All {
        f.render_widget(
            Paragraph::new(format!(
                "no {} lines yet: f shows the next kind",
                kind.label()
            )),
            inner,
        );
        return;
    }
    let end = rows.len() - back;
    let start = end.saturating_sub(h);
    let q = app.nav.shown_query();
    let out: Vec<Line> = rows[start..end]
        .iter()
        .map(|(i, r)| {
            let style = if Some(*i) == at {
                Style::default().add_modifier(Modifier::UNDERLINED)
            } else {
                Style::default()
            };
            super::super::nav::marked(r.clone(), q, style, app.colour)
        })
        .collect();
    f.render_widget(Paragraph::new(out), inner);
}
