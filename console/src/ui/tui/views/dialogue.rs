//! The cascade answer table: per turn, each question with one column per
//! expert in cascade order (✔ answered, · abstained, ✗ dropped, ! failed), then
//! who answered and the answer; ρ and the expert calls. Earlier turns fold.

use super::super::state::{App, Part, TurnRows};
use super::fit;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

/// The status column: as wide as its longest word ("confirmed").
const STATUS_W: usize = 9;

fn part(p: Option<&Part>) -> &'static str {
    match p {
        Some(Part::Answered) => "✔",
        Some(Part::Abstained) => "·",
        Some(Part::Dropped(_)) => "✗",
        Some(Part::Failed) => "!",
        None => " ",
    }
}

/// `n` and the noun, singular for one.
fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

fn summary(t: &TurnRows) -> String {
    format!(
        "turn {}: {}, {}, ρ {}",
        t.turn,
        count(t.rows.len(), "question"),
        count(t.expert_calls, "expert call"),
        t.rho.map_or("–".into(), |r| format!("{r:.2}"))
    )
}

pub fn lines(app: &App, width: usize) -> Vec<Line<'static>> {
    let mut out = vec![Line::from(fit(
        &format!("instruction: {}", app.instruction),
        width,
    ))];
    if app.turns.is_empty() {
        match app.resumed.as_deref() {
            // Nothing is planned again: the dialogue is in the store.
            Some("execution") => out.push(Line::from(fit(
                "resumed at the execution: the dialogue and the tree were recorded before (sessions replay shows them)",
                width,
            ))),
            _ if app.finished.is_none() && app.calls.is_empty() => {
                out.push(Line::from("the planner is drafting the tree…"))
            }
            _ => {}
        }
        working(app, width, &mut out);
        ending(app, width, &mut out);
        return out;
    }
    // Expert columns: 3 characters each, headed by their initials.
    let heads: String = app
        .experts
        .iter()
        .map(|e| format!("{:^3}", e.chars().take(2).collect::<String>()))
        .collect();
    for t in &app.turns {
        if !app.open_turns.contains(&t.turn) {
            out.push(Line::styled(
                fit(&format!("▸ {}", summary(t)), width),
                Style::default().add_modifier(Modifier::DIM),
            ));
            continue;
        }
        out.push(Line::styled(
            fit(&format!("▾ {}", summary(t)), width),
            Style::default().add_modifier(Modifier::BOLD),
        ));
        // The question column grows with the screen; the status keeps its
        // column before the answer, so it is never what is cut.
        let fixed = 2 + 4 + 1 + heads.chars().count() + 1 + 11 + 1 + STATUS_W + 1 + 1;
        let qw = (width.saturating_sub(fixed) * 11 / 20).max(16);
        out.push(Line::from(fit(
            &format!(
                "  {:<4} {:<qw$} {heads} {:<11} {:<STATUS_W$} answer",
                "", "question", "by", "status"
            ),
            width,
        )));
        for r in &t.rows {
            let cells: String = app
                .experts
                .iter()
                .map(|e| format!(" {} ", part(r.parts.get(e))))
                .collect();
            let (by, text, status) = match &r.answer {
                Some((by, text, st)) => (by.as_str(), text.as_str(), st.as_str()),
                None => ("", "", "waiting"),
            };
            let line = format!(
                "  {:<4} {:<qw$} {cells} {:<11} {status:<STATUS_W$} {text}",
                r.label,
                fit(&r.text, qw),
                fit(by, 11)
            );
            out.push(Line::from(fit(&line, width)));
            for (e, p) in &r.parts {
                if let Part::Dropped(why) = p {
                    out.push(Line::from(fit(&format!("        ✗ {e}: {why}"), width)));
                }
            }
        }
    }
    working(app, width, &mut out);
    ending(app, width, &mut out);
    out
}

/// What the session waits on now, one line each: the model calls in flight
/// (who, for what, how long, tokens so far and their rate, the retry) and the
/// expert being asked.
fn working(app: &App, width: usize, out: &mut Vec<Line<'static>>) {
    if app.finished.is_some() {
        return;
    }
    for c in &app.calls {
        out.push(Line::from(fit(&format!("⋯ {}", c.line()), width)));
    }
    if let Some((expert, labels, since)) = &app.asking {
        out.push(Line::from(fit(
            &format!(
                "⋯ asking the {expert} expert about {} ({:.1} s)",
                labels.join(", "),
                app.since(*since).as_secs_f64()
            ),
            width,
        )));
    }
}

/// How the session ended, in full: the status bar has room for its start only,
/// and a failure's line names the place and the way to resume.
fn ending(app: &App, width: usize, out: &mut Vec<Line<'static>>) {
    if let Some(end) = &app.finished {
        out.push(Line::from(""));
        for l in textwrap::wrap(end, width.max(1)) {
            out.push(Line::styled(
                l.into_owned(),
                Style::default().add_modifier(Modifier::BOLD),
            ));
        }
    }
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let block = Block::default().borders(Borders::ALL).title(" dialogue ");
    let inner = block.inner(area);
    f.render_widget(block, area);
    let all = lines(app, inner.width as usize);
    // The newest lines stay in view.
    let skip = all.len().saturating_sub(inner.height as usize);
    f.render_widget(Paragraph::new(all[skip..].to_vec()), inner);
}

#[cfg(test)]
mod tests {
    #[test]
    fn one_is_singular() {
        assert_eq!(super::count(1, "question"), "1 question");
        assert_eq!(super::count(0, "expert call"), "0 expert calls");
        assert_eq!(super::count(2, "question"), "2 questions");
    }
}
