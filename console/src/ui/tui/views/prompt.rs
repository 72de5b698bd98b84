//! What the operator is asked: the turn's questions with an input each, the
//! batch of proxy answers, the tree before it runs, a restart.

use super::super::state::{App, Prompt};
use super::{accent, fit};
use crate::dialogue::run::Decision;
use ratatui::layout::Rect;
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

pub fn height(app: &App, area: Rect) -> u16 {
    let want = match &app.prompt {
        Some(Prompt::Answers {
            questions, editors, ..
        }) => questions
            .iter()
            .zip(editors)
            .map(|(q, e)| rows(q, e))
            .sum::<u16>(),
        Some(Prompt::Confirm { proxies, .. }) => 2 * proxies.len() as u16 + 1,
        Some(Prompt::Review { note: Some(e), .. }) => 3 + e.text.matches('\n').count() as u16,
        Some(Prompt::Repair {
            folded: true,
            note: None,
            ..
        }) => (FAILURE_ROWS + 2) as u16,
        Some(Prompt::Repair { review, note, .. }) => {
            let want = (2 + FAILURE_ROWS + review.old.len() + review.new.len()) as u16
                + note
                    .as_ref()
                    .map_or(0, |e| 1 + e.text.matches('\n').count() as u16)
                + 2;
            // The tree and the held robot stay in view above a long diff.
            return want.min(area.height * 2 / 3).max(6);
        }
        Some(Prompt::Restart(run)) => {
            let w = area.width.saturating_sub(2).max(20) as usize;
            restart_text(run, w).len() as u16 + 1 + u16::from(run.cannot_continue.is_some())
        }
        Some(_) => 3,
        None => 0,
    } + 2;
    want.min(area.height.saturating_sub(3)).max(4)
}

/// What a run that did not end had done, wrapped to `w` (three rows at most).
fn restart_text(run: &crate::session::operators::StoppedRun, w: usize) -> Vec<String> {
    textwrap::wrap(
        &format!("session {}'s run did not end: {}", run.session, run.summary),
        w,
    )
    .into_iter()
    .take(3)
    .map(|l| l.into_owned())
    .collect()
}

/// A question's lines: itself, what it allows (when the vocabulary says), its input.
fn rows(q: &crate::dialogue::Question, e: &super::super::editor::Editor) -> u16 {
    2 + u16::from(q.allowed.is_some()) + e.text.matches('\n').count() as u16
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let Some(p) = &app.prompt else { return };
    let w = area.width.saturating_sub(2) as usize;
    let (title, lines): (String, Vec<Line>) = match p {
        Prompt::Answers {
            turn,
            questions,
            editors,
            given,
            focus,
            refused,
        } => {
            let mut lines = Vec::new();
            for (k, q) in questions.iter().enumerate() {
                let mark = if given[k].is_some() {
                    "✔"
                } else if k == *focus {
                    "▶"
                } else {
                    " "
                };
                lines.push(Line::styled(
                    fit(&format!("{mark} {}: {}", q.label, q.text), w),
                    if k == *focus {
                        Style::default().add_modifier(Modifier::BOLD)
                    } else {
                        Style::default()
                    },
                ));
                if let Some(a) = &q.allowed {
                    let keys = if a.choices().is_empty() {
                        ""
                    } else {
                        " · ↑↓ choose"
                    };
                    let line = match refused.as_ref().filter(|_| k == *focus) {
                        Some(why) => format!("  ✗ refused: {why}"),
                        None => format!("  ({}{keys})", a.hint()),
                    };
                    lines.push(Line::from(fit(&line, w)));
                }
                let text = given[k].clone().unwrap_or_else(|| editors[k].text.clone());
                for (i, l) in text.split('\n').enumerate() {
                    let prefix = if i == 0 { "  > " } else { "    " };
                    lines.push(Line::from(fit(&format!("{prefix}{l}"), w)));
                }
            }
            (
                format!(
                    " turn {turn}: your answers · Enter submits one · Tab moves · Ctrl-J new line "
                ),
                lines,
            )
        }
        Prompt::Confirm {
            turn,
            proxies,
            decisions,
            focus,
            editing,
        } => {
            let mut lines = vec![Line::from(
                "the experts' answers: a accept · r reject · e edit · A accept all · Enter send",
            )];
            for (k, (p, d)) in proxies.iter().zip(decisions).enumerate() {
                let (mark, text) = match d {
                    Decision::Accept => ("✔ accept", p.text.clone()),
                    Decision::Reject => ("✗ reject", p.text.clone()),
                    Decision::Edit(t) => ("✎ edited", t.clone()),
                };
                let text = match (editing, k == *focus) {
                    (Some(e), true) => format!("{}▏", e.text),
                    _ => text,
                };
                let focused = k == *focus;
                lines.push(Line::from(fit(
                    &format!(
                        "{} {}: {}",
                        if focused { "▶" } else { " " },
                        p.label,
                        p.question
                    ),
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
            (format!(" turn {turn}: confirm the proxy answers "), lines)
        }
        Prompt::Review { turn, note } => {
            let mut lines = vec![Line::from(fit(
                &format!(
                    "the planner has no more questions after turn {turn}; tree v{} is its answer",
                    app.tree.version
                ),
                w,
            ))];
            match note {
                Some(e) => {
                    lines.push(Line::from(
                        "your note for another round (Enter sends, Esc cancels):",
                    ));
                    for (i, l) in e.text.split('\n').enumerate() {
                        let prefix = if i == 0 { "  > " } else { "    " };
                        lines.push(Line::from(fit(&format!("{prefix}{l}▏"), w)));
                    }
                }
                None => lines.push(Line::from(
                    "Enter keep this tree · a ask again with a note · t show the tree",
                )),
            }
            (" the tree as planned ".to_string(), lines)
        }
        Prompt::AcceptTree(r) => {
            let est = r
                .estimate
                .map_or("no estimate".to_string(), |p| format!("estimate {p:.3}"));
            let mut lines = vec![Line::from(fit(
                &format!("tree v{} ({est}) from {}", r.version, r.path),
                w,
            ))];
            if r.below_estimate {
                lines.push(Line::from(Span::styled(
                    "⚠ below exec.min_estimate: y runs it anyway",
                    accent(app, Color::Red),
                )));
            }
            lines.push(Line::from(
                "y run it on the robot · n decline · t show the tree",
            ));
            (" accept the tree? ".to_string(), lines)
        }
        Prompt::Repair {
            review,
            note,
            folded,
        } => {
            let est = |p: Option<f64>| p.map_or("–".to_string(), |p| format!("{p:.3}"));
            // The failure whole where it fits in two rows (its reason is last).
            let what = format!("{} at {}", review.failure, review.path);
            let wrapped = textwrap::wrap(&what, w.max(1));
            let mut lines: Vec<Line> = wrapped
                .iter()
                .take(FAILURE_ROWS)
                .enumerate()
                .map(|(k, l)| {
                    if k + 1 == FAILURE_ROWS && wrapped.len() > FAILURE_ROWS {
                        Line::from(fit(&format!("{l} {}", wrapped[k + 1..].join(" ")), w))
                    } else {
                        Line::from(l.to_string())
                    }
                })
                .collect();
            lines.push(Line::from(fit(
                &format!(
                    "tree v{}: estimate {} → {}",
                    review.version,
                    est(review.estimate_old),
                    est(review.estimate_new)
                ),
                w,
            )));
            let head = lines.len();
            let tail = note.as_ref().map_or(1, |e| 1 + e.text.split('\n').count());
            let room = (area.height as usize).saturating_sub(2 + head + tail);
            let (old, new) = diff_rows(review.old.len(), review.new.len(), room);
            let side = |lines: &mut Vec<Line>, all: &[String], shown: usize, sign: &str, c| {
                let cut = shown < all.len();
                let keep = if cut { shown.saturating_sub(1) } else { shown };
                for l in &all[..keep] {
                    lines.push(Line::styled(fit(&format!("{sign} {l}"), w), accent(app, c)));
                }
                if cut && shown > 0 {
                    lines.push(Line::styled(
                        fit(
                            &format!(
                                "{sign} … {} more lines (t shows the tree)",
                                all.len() - keep
                            ),
                            w,
                        ),
                        accent(app, c),
                    ));
                }
            };
            if !*folded || note.is_some() {
                side(&mut lines, &review.old, old, "-", Color::Red);
                side(&mut lines, &review.new, new, "+", Color::Green);
            }
            match note {
                Some(e) => {
                    lines.push(Line::from(
                        "your note for another round (Enter sends, Esc back):",
                    ));
                    for (i, l) in e.text.split('\n').enumerate() {
                        let prefix = if i == 0 { "  > " } else { "    " };
                        lines.push(Line::from(fit(&format!("{prefix}{l}▏"), w)));
                    }
                }
                None if *folded => lines.push(Line::from(
                    "k keep it and go on · e another round with a note · s stop · t the diff",
                )),
                None => lines.push(Line::from(
                    "k keep it and go on · e another round with a note · s stop · t tree",
                )),
            }
            (
                format!(" repair round {}: the robot holds ", review.round + 1),
                lines,
            )
        }
        Prompt::Restart(run) => {
            let mut lines: Vec<Line> = restart_text(run, w.max(20))
                .into_iter()
                .map(Line::from)
                .collect();
            match &run.cannot_continue {
                None => lines.push(Line::from(fit(
                    "c go on from the stop · r run it again from the first step · n leave it",
                    w,
                ))),
                Some(why) => {
                    lines.push(Line::from(fit(
                        &format!("it cannot go on from the stop: {why}"),
                        w,
                    )));
                    lines.push(Line::from(fit(
                        "r run it again from the first step · n leave it",
                        w,
                    )));
                }
            }
            (" the run did not end ".to_string(), lines)
        }
    };
    let block = Block::default()
        .borders(Borders::ALL)
        .title(Span::styled(title, accent(app, Color::Yellow)));
    f.render_widget(Paragraph::new(lines).block(block), area);
    // The terminal's cursor sits in the focused input.
    if let Some(Prompt::Answers {
        editors,
        focus,
        questions,
        ..
    }) = &app.prompt
    {
        let above: u16 = questions
            .iter()
            .zip(editors)
            .take(*focus)
            .map(|(q, e)| rows(q, e))
            .sum();
        let hint = u16::from(questions[*focus].allowed.is_some());
        let (line, col) = editors[*focus].cursor_line_col();
        let y = area.y + 1 + above + 1 + hint + line as u16;
        let x = area.x + 1 + 4 + col as u16;
        if y < area.y + area.height - 1 && x < area.x + area.width - 1 {
            f.set_cursor_position((x, y));
        }
    }
}

/// Rows the failure of a repair prompt takes at most.
const FAILURE_ROWS: usize = 2;

/// How many of a diff's removed and added lines fit in `room` rows: all when
/// they fit, else each side at least one and the added side (the proposal)
/// the larger share.
fn diff_rows(old: usize, new: usize, room: usize) -> (usize, usize) {
    if old + new <= room {
        return (old, new);
    }
    let o = old.min((room / 3).max(1));
    (o, new.min(room.saturating_sub(o)))
}
