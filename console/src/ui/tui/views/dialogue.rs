//! The cascade answer table: per turn, each question with one column per
//! expert in cascade order (✔ answered, · abstained, ✗ dropped, ! failed), then
//! who answered and the answer; how many the experts answered (the paper's
//! ρ) and the expert calls. Earlier turns fold.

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

/// `turn 1: 5 questions, answered by experts 80 %, 2 expert calls` (the
/// paper's ρ, in words).
fn summary(t: &TurnRows) -> String {
    format!(
        "{}: {}, {}, {}",
        crate::session::recovery::turn_words(t.turn),
        count(t.rows.len(), "question"),
        t.rho.map_or("no answers yet".into(), |r| format!(
            "answered by experts {:.0} %",
            r * 100.0
        )),
        count(t.expert_calls, "expert call"),
    )
}

/// What the expert columns' initials and marks mean, once above the turns
/// (the marks only where the line has room for them whole).
fn legend(experts: &[String], width: usize) -> String {
    let names: Vec<String> = experts
        .iter()
        .map(|e| format!("{} {e}", e.chars().take(2).collect::<String>()))
        .collect();
    let names = format!("experts: {}", names.join(" · "));
    let full = format!("{names} — ✔ answered · abstained ✗ dropped ! failed");
    if full.chars().count() <= width {
        full
    } else {
        format!("{names} (✔ answered)")
    }
}

/// Who an unanswered question waits on: the operator's confirmation of an
/// expert's answer, the cascade while an expert is being asked, else the
/// operator's own answer.
fn waiting_on(app: &App, r: &super::super::state::QuestionRow) -> &'static str {
    if r.parts.values().any(|p| matches!(p, Part::Answered)) {
        "confirm?"
    } else if app.asking.is_some() {
        "experts…"
    } else {
        "for you"
    }
}

/// A recording under review shown to its end.
pub fn reviewed(app: &App) -> bool {
    app.review.is_some_and(|(at, n, _)| at >= n)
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
            // A tree with no planning dialogue: one given to the run (an
            // `exec`, a recording of one), or a plan that asked nothing.
            _ if !app.tree.versions.is_empty() => {
                out.push(Line::from("the planner drafted the tree without questions"))
            }
            _ if !app.tree.nodes.is_empty() => out.push(Line::from(fit(
                "no planning in this session: it ran a tree it was given",
                width,
            ))),
            _ if app.finished.is_none() && app.calls.is_empty() && !reviewed(app) => {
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
    if !app.experts.is_empty() {
        out.push(Line::styled(
            fit(&legend(&app.experts, width), width),
            Style::default().add_modifier(Modifier::DIM),
        ));
    }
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
                None => ("", "", waiting_on(app, r)),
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
    let t = &app.call_tally;
    for c in &app.calls {
        // `call 3 · 2.1 s (8.4 s in all)`: the count and the total go on
        // across the planner's calls, so the line never seems to go back.
        let line = match t.numbers.get(&c.call) {
            Some(n) if t.started > 1 => format!(
                "⋯ call {n}: {} ({:.1} s in all)",
                c.line(),
                t.finished_s
                    + app
                        .calls
                        .iter()
                        .map(|c| c.elapsed.as_secs_f64())
                        .sum::<f64>()
            ),
            _ => format!("⋯ {}", c.line()),
        };
        out.push(Line::from(fit(&line, width)));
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
    use super::super::super::state::{App, QuestionRow, TurnRows};

    /// An open question says whom it waits on: the cascade while an expert
    /// is asked, then the operator; a repair's turn is named as one.
    #[test]
    fn an_open_question_says_whom_it_waits_on() {
        let mut app = App::new("t", false, false);
        app.experts = vec!["robot".into(), "recipe".into()];
        app.turns.push(TurnRows {
            turn: 1250,
            rows: vec![QuestionRow {
                label: "Q1".into(),
                text: "How many kiwis?".into(),
                ..Default::default()
            }],
            rho: Some(0.5),
            expert_calls: 1,
        });
        app.open_turns.insert(1250);
        let text = |app: &App| {
            super::lines(app, 100)
                .iter()
                .map(|l| l.to_string())
                .collect::<Vec<_>>()
        };
        app.asking = Some(("recipe".into(), vec!["Q1".into()], None));
        let asking = text(&app);
        assert!(
            asking[1].starts_with("experts: ro robot · re recipe — ✔ answered"),
            "{asking:?}"
        );
        assert!(
            asking[2].contains("repair round 1, note 1: 1 question, answered by experts 50 %"),
            "{asking:?}"
        );
        let row = |lines: &[String]| lines.iter().find(|l| l.contains("Q1")).cloned().unwrap();
        assert!(row(&asking).contains("experts…"), "{asking:?}");
        app.asking = None;
        let yours = text(&app);
        assert!(row(&yours).contains("for you") && !row(&yours).contains("experts…"));
        // An expert answered it: the operator's confirmation is what it waits on.
        app.turns[0].rows[0]
            .parts
            .insert("recipe".into(), super::Part::Answered);
        assert!(row(&text(&app)).contains("confirm?"));
    }

    /// The planner's third call counts on from the two before it.
    #[test]
    fn a_call_line_counts_on_across_the_planners_calls() {
        let mut app = App::new("t", false, false);
        app.call_tally.started = 3;
        app.call_tally.finished_s = 6.3;
        app.call_tally.numbers.insert(7, 3);
        app.calls.push(crate::calls::CallView {
            call: 7,
            model: "planner".into(),
            purpose: "analyze".into(),
            elapsed: std::time::Duration::from_millis(2100),
            tokens: 0,
            retries: 0,
        });
        let lines: Vec<String> = super::lines(&app, 100)
            .iter()
            .map(|l| l.to_string())
            .collect();
        assert!(
            lines.iter().any(|l| l
                == "⋯ call 3: planner (finding what is still open) 2.1 s (8.4 s in all)"),
            "{lines:?}"
        );
    }

    #[test]
    fn one_is_singular() {
        assert_eq!(super::count(1, "question"), "1 question");
        assert_eq!(super::count(0, "expert call"), "0 expert calls");
        assert_eq!(super::count(2, "question"), "2 questions");
    }
}
