//! The stored sessions, newest first: open one to review it read-only (its
//! recorded events through the same views) or to resume it.

use crate::session::SessionRow;
use crossterm::event::KeyCode;
use ratatui::layout::{Constraint, Layout};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Choice {
    Review(String),
    Resume(String),
}

/// `1797331234.567` (seconds since the epoch) as `2026-12-15 10:31 UTC`.
pub fn date(created: &str) -> String {
    let Some(secs) = created
        .split('.')
        .next()
        .and_then(|s| s.parse::<i64>().ok())
    else {
        return created.to_string();
    };
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1_460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60
    )
}

pub fn draw(f: &mut Frame, rows: &[SessionRow], selected: usize) {
    draw_with(f, rows, selected, &Default::default(), KEYS, false);
}

/// The list with a search's matches marked, and `bar_text` in its bar.
pub fn draw_with(
    f: &mut Frame,
    rows: &[SessionRow],
    selected: usize,
    nav: &super::nav::Nav,
    bar_text: &str,
    colour: bool,
) {
    let area = f.area();
    if area.width < super::views::MIN.0 || area.height < super::views::MIN.1 {
        // No robot here: the list's size and the way out, not the run's
        // compact screen.
        let (w, h) = super::views::MIN;
        let lines = [
            format!("{} in the store", count(rows.len())),
            format!(
                "terminal {}×{}: the sessions list needs {w}×{h}",
                area.width, area.height
            ),
            "q quit".to_string(),
        ];
        let text: Vec<Line> = lines
            .iter()
            .map(|l| Line::from(super::views::fit(l, area.width as usize)))
            .collect();
        f.render_widget(Paragraph::new(text), area);
        return;
    }
    let [list, bar] = Layout::vertical([Constraint::Min(3), Constraint::Length(1)]).areas(area);
    let block = Block::default()
        .borders(Borders::ALL)
        .title(format!(" sessions ({}) ", rows.len()));
    let inner = block.inner(list);
    f.render_widget(block, list);
    let h = inner.height as usize;
    let top = selected.saturating_sub(h.saturating_sub(1));
    let w = inner.width as usize;
    let mut lines = vec![Line::styled(
        super::views::fit(
            &format!(
                "  {:<20} {:<20} {:<10} {:>7}  instruction",
                "session", "created", "status", "experts"
            ),
            w,
        ),
        Style::default().add_modifier(Modifier::BOLD),
    )];
    if rows.is_empty() {
        lines.push(Line::from(
            "  no sessions in the store yet: moa-console run SESSION.toml --instruction \"…\"",
        ));
    }
    for (k, r) in rows.iter().enumerate().skip(top).take(h.saturating_sub(1)) {
        let text = format!("{} {}", if k == selected { "▶" } else { " " }, row_text(r));
        let mut style = if k == selected {
            Style::default().add_modifier(Modifier::REVERSED)
        } else {
            Style::default()
        };
        if let Some(c) = colour.then(|| status_colour(&r.status)).flatten() {
            style = style.fg(c);
        }
        lines.push(super::nav::marked(
            super::views::fit(&text, w),
            nav.shown_query(),
            style,
            colour,
        ));
    }
    f.render_widget(Paragraph::new(lines), inner);
    f.render_widget(
        Paragraph::new(super::views::fit(bar_text, bar.width as usize))
            .style(Style::default().add_modifier(Modifier::REVERSED)),
        bar,
    );
}

/// A stored status's colour, as the other screens colour the same state: done
/// green (the tree's SUCCESS), failed and stopped red (FAILURE, the robot's
/// safe stop), under way or awaiting an answer yellow (RUNNING, the robot
/// holding); the rest none. The status is in words too: colour only adds.
fn status_colour(status: &str) -> Option<Color> {
    use crate::session::SessionStatus as S;
    match S::parse(status)? {
        S::Executed => Some(Color::Green),
        S::Failed | S::Stopped => Some(Color::Red),
        S::Planning | S::Executing | S::Waiting => Some(Color::Yellow),
        S::Planned | S::TurnCap | S::Accepted | S::Declined => None,
    }
}

/// The browser's keys, for its bar.
pub const KEYS: &str =
    "↑↓ select · Enter review (read-only) · r resume · / search · ? keys · q quit";

/// A session's row as listed (and searched): id, date, status, ρ, instruction.
pub fn row_text(r: &SessionRow) -> String {
    format!(
        "{:<20} {:<20} {:<10} {:>7}  {}",
        r.id,
        date(&r.created),
        r.status,
        // The share of questions the experts answered (the paper's ρ).
        r.rho.map_or("–".into(), |v| format!("{:.0} %", v * 100.0)),
        r.instruction
    )
}

/// The browser's keys: (new selection, the choice when one was made, quit).
pub fn key(code: KeyCode, rows: &[SessionRow], selected: usize) -> (usize, Option<Choice>, bool) {
    let n = rows.len();
    match code {
        KeyCode::Down | KeyCode::Char('j') => {
            ((selected + 1).min(n.saturating_sub(1)), None, false)
        }
        KeyCode::Up | KeyCode::Char('k') => (selected.saturating_sub(1), None, false),
        KeyCode::Enter if n > 0 => (
            selected,
            Some(Choice::Review(rows[selected].id.clone())),
            false,
        ),
        KeyCode::Char('r') if n > 0 => (
            selected,
            Some(Choice::Resume(rows[selected].id.clone())),
            false,
        ),
        KeyCode::Char('q') | KeyCode::Esc => (selected, None, true),
        _ => (selected, None, false),
    }
}

/// `1 session`, `3 sessions`.
fn count(n: usize) -> String {
    format!("{n} session{}", if n == 1 { "" } else { "s" })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(id: &str) -> SessionRow {
        SessionRow {
            id: id.into(),
            created: "1797331234.567".into(),
            instruction: "Make a smoothie".into(),
            status: "executed".into(),
            rho: Some(0.75),
            tree_path: None,
            config_path: None,
        }
    }

    #[test]
    fn dates_are_civil_utc() {
        assert_eq!(date("0.000"), "1970-01-01 00:00 UTC");
        assert_eq!(date("951782400"), "2000-02-29 00:00 UTC");
        // Python: datetime.utcfromtimestamp(1797331234) = 2026-12-15 10:40:34.
        assert_eq!(date("1797331234.567"), "2026-12-15 10:40 UTC");
        assert_eq!(date("garbage"), "garbage");
    }

    #[test]
    fn the_list_moves_and_opens_and_resumes() {
        let rows = vec![row("s2"), row("s1")];
        assert_eq!(key(KeyCode::Down, &rows, 0).0, 1);
        assert_eq!(key(KeyCode::Down, &rows, 1).0, 1);
        assert_eq!(
            key(KeyCode::Enter, &rows, 1).1,
            Some(Choice::Review("s1".into()))
        );
        assert_eq!(
            key(KeyCode::Char('r'), &rows, 0).1,
            Some(Choice::Resume("s2".into()))
        );
        assert!(key(KeyCode::Char('q'), &rows, 0).2);
        assert_eq!(key(KeyCode::Enter, &[], 0).1, None);
        let mut t = ratatui::Terminal::new(ratatui::backend::TestBackend::new(80, 24)).unwrap();
        t.draw(|f| draw(f, &rows, 1)).unwrap();
        insta::assert_snapshot!("sessions_80x24", t.backend());
    }
}
