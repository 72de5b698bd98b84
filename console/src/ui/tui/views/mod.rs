//! One file per view; `draw` lays them out. Every state is readable without
//! colour: symbols and bold/reverse carry it, colour only adds to it.

pub mod dialogue;
pub mod end;
pub mod exec;
pub mod help;
pub mod lists;
pub mod tree;

use super::prompts;
use super::robot::Robot;
use super::state::{App, View};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::Paragraph;
use ratatui::Frame;

/// The smallest screen the views are laid out for.
pub const MIN: (u16, u16) = (80, 24);

/// Emphasis that survives NO_COLOR: a modifier always, a colour when allowed.
pub fn accent(app: &App, colour: Color) -> Style {
    let s = Style::default().add_modifier(Modifier::BOLD);
    if app.colour {
        s.fg(colour)
    } else {
        s
    }
}

pub fn draw(f: &mut Frame, app: &App) {
    let area = f.area();
    if let Some(b) = &app.browse {
        let bar = help::browser_bar(app, area.width as usize);
        super::sessions::draw_with(f, &b.rows, b.selected, &app.nav, &bar, app.colour);
        if app.help && area.width >= MIN.0 && area.height >= MIN.1 {
            help::overlay(f, app, area);
        }
        return;
    }
    if area.width < MIN.0 || area.height < MIN.1 {
        return fallback(f, app, area);
    }
    let alerts = app.unacked_alerts().count();
    let [top, main, alert, bar] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(5),
        Constraint::Length(u16::from(alerts > 0)),
        Constraint::Length(1),
    ])
    .areas(area);
    header(f, app, top);
    let body = match &app.prompt {
        Some(_) => {
            let [body, prompt] = Layout::vertical([
                Constraint::Min(3),
                Constraint::Length(prompts::height(app, main)),
            ])
            .areas(main);
            prompts::draw(f, app, prompt);
            body
        }
        None => main,
    };
    match app.view {
        View::Dialogue => dialogue::draw(f, app, body),
        View::Tree => tree::draw_with_panel(f, app, body),
        View::Plugins => lists::plugins(f, app, body),
        View::Log => lists::log(f, app, body),
    }
    if alerts > 0 {
        let last = app
            .unacked_alerts()
            .last()
            .map(|a| a.text.as_str())
            .unwrap_or_default();
        // The count and the key stay; the alert's text is cut.
        let tail = format!(" · {} · ! all", alert_count(alerts));
        let room = (alert.width as usize).saturating_sub(tail.chars().count() + 2);
        f.render_widget(
            Paragraph::new(format!("! {}{tail}", fit(last, room)))
                .style(accent(app, Color::Red).add_modifier(Modifier::REVERSED)),
            alert,
        );
    }
    help::bar(f, app, bar);
    end::draw(f, app, main);
    if app.help {
        help::overlay(f, app, main);
    }
}

/// The alert line's count: alerts, never steps (a staff hand-off is one
/// kind of alert; the hand-offs are counted as steps, by the end panel).
fn alert_count(n: usize) -> String {
    format!("{n} alert{}", if n == 1 { "" } else { "s" })
}

/// The top line: the session, the robot's state (a fixed field, never cut),
/// the session's status, the monitors and recordings on, the run's clock and
/// the views. What does not fit goes, least needed first: the views' names
/// (their numbers stay), the clock, the monitors' ports, the status.
fn header(f: &mut Frame, app: &App, area: Rect) {
    let width = area.width as usize;
    let session = format!(" {} ", app.session.as_deref().unwrap_or("moa-console"));
    let robot = format!(" {} ", Robot::of(app).short());
    // No status said: the session is starting, or it ended before it was
    // opened (a resume refused as open in another console): then "ended",
    // as the end panel says, never "starting".
    let unsaid = if app.end.is_some() || app.finished.is_some() || dialogue::reviewed(app) {
        "ended"
    } else {
        "starting"
    };
    // The planned tree waits on the operator's word: the status says so
    // (the session's is still "planning").
    let status = match (&app.prompt, app.status) {
        (Some(prompts::Prompt::Review(_) | prompts::Prompt::AcceptTree(_)), _) => {
            "plan awaits review"
        }
        (_, s) => s.map_or(unsaid, |s| s.as_str()),
    };
    let status = format!(" {status} ");
    // The run's clock: the pace a simulated run is watched at, or the wall's scale.
    let clock = match app.time_scale {
        Some(s) if s > 0.0 => format!(" wall ×{} ", moa_plugin_api::diagnostics::number(s)),
        _ => format!(" sim {} ", crate::exec::watch::label(app.speed)),
    };
    let full = app.monitors.join(" · ");
    let bare = app
        .monitors
        .iter()
        .map(|m| m.split(' ').next().unwrap_or_default())
        .collect::<Vec<_>>()
        .join(" · ");
    let dropped = match app.dropped {
        0 => String::new(),
        n => format!("  ({n} updates dropped)"),
    };
    // (status, monitors, clock, view names) in the order they are given up.
    let tries = [
        (true, full.as_str(), true, true),
        (true, full.as_str(), true, false),
        (true, full.as_str(), false, false),
        (true, bare.as_str(), false, false),
        (false, bare.as_str(), false, false),
        (false, "", false, false),
    ];
    let spans = tries
        .iter()
        .map(|&(st, mon, cl, names)| {
            let mut spans = vec![
                Span::styled(
                    session.clone(),
                    Style::default().add_modifier(Modifier::REVERSED),
                ),
                Span::styled(robot.clone(), robot_style(app)),
            ];
            if st {
                spans.push(Span::raw(status.clone()));
            }
            if !mon.is_empty() {
                spans.push(Span::raw(format!("│ {mon} ")));
            }
            if cl {
                spans.push(Span::raw(clock.clone()));
            }
            spans.push(Span::raw("│"));
            for v in View::ALL {
                let s = if v == app.view {
                    Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
                } else {
                    Style::default()
                };
                let title = if names { v.title() } else { &v.title()[..1] };
                spans.push(Span::raw(" "));
                spans.push(Span::styled(title.to_string(), s));
            }
            spans.push(Span::raw(dropped.clone()));
            spans
        })
        .find(|spans| {
            spans
                .iter()
                .map(|s| s.content.chars().count())
                .sum::<usize>()
                <= width
        })
        .unwrap_or_else(|| {
            vec![
                Span::styled(
                    fit(&session, width.saturating_sub(robot.chars().count())),
                    Style::default().add_modifier(Modifier::REVERSED),
                ),
                Span::styled(robot.clone(), robot_style(app)),
            ]
        });
    f.render_widget(Paragraph::new(Line::from(spans)), area);
}

/// The robot's field: bold always (reversed when it is not moving), coloured
/// when allowed.
fn robot_style(app: &App) -> Style {
    let (colour, still) = match Robot::of(app) {
        Robot::Moving(_) => (Color::Green, false),
        Robot::Holding(_) => (Color::Yellow, true),
        Robot::Stopping | Robot::SafeStopped(_) => (Color::Red, true),
        Robot::Idle => (Color::Reset, false),
    };
    let s = accent(app, colour);
    if still {
        s.add_modifier(Modifier::REVERSED)
    } else {
        s
    }
}

/// Below the smallest layout: what matters still shows (the robot's state,
/// the action, the stop key), never a blank screen; the keys work as ever,
/// except a prompt's, which wait until it can be seen.
fn fallback(f: &mut Frame, app: &App, area: Rect) {
    let w = area.width as usize;
    let robot = Robot::of(app);
    let mut lines = vec![
        Line::styled(
            fit(
                &format!(" {} ", app.session.as_deref().unwrap_or("moa-console")),
                w,
            ),
            Style::default().add_modifier(Modifier::REVERSED),
        ),
        Line::styled(fit(&robot.long(), w), robot_style(app)),
    ];
    if let Some(a) = &app.exec.action {
        lines.push(Line::from(fit(
            &format!("action: {} via {}", a.name, a.policy),
            w,
        )));
    }
    // The end line whole, over lines: its counts are never cut.
    if let Some(end) = &app.finished {
        lines.extend(end::wrap(end, w).into_iter().map(Line::from));
    }
    if let Some(a) = app.unacked_alerts().last() {
        lines.push(Line::from(fit(&format!("! {}", a.text), w)));
    }
    if app.prompt.is_some() {
        lines.push(Line::from(fit(
            "a question waits: enlarge the terminal to answer",
            w,
        )));
    }
    // A search begun at full size stays open: the keys after the resize are
    // its again once the console is whole.
    let (mw, mh) = MIN;
    if let Some(q) = &app.nav.typing {
        lines.push(Line::from(fit(
            &format!("search /{q}▏ open (type on at {mw}×{mh})"),
            w,
        )));
    } else if app.nav.searching() && super::nav::place(app).is_some() {
        lines.push(Line::from(fit(
            &format!("search /{} on (n N Esc at {mw}×{mh})", app.nav.query),
            w,
        )));
    }
    lines.push(Line::from(fit(
        &format!(
            "terminal {}×{}: the full console needs {}×{}",
            area.width, area.height, MIN.0, MIN.1
        ),
        w,
    )));
    // A recording has no robot to stop: its place and the way out.
    let bar = match (app.confirm_quit, app.review) {
        (true, _) => "quit? y: stop the robot and quit · other key: stay".to_string(),
        (false, Some((at, n, _))) => help::fit_bar(
            vec![
                vec![help::state(format!("review {at}/{n}"))],
                vec![help::kept(match app.nav.from_browser {
                    true => "q back",
                    false => "q quit",
                })],
            ],
            w,
        ),
        (false, None) => "Ctrl-S STOP · q quit".to_string(),
    };
    let keep = (area.height as usize).saturating_sub(1);
    lines.truncate(keep);
    while lines.len() < keep {
        lines.push(Line::from(""));
    }
    lines.push(Line::styled(
        fit(&bar, w),
        Style::default().add_modifier(Modifier::REVERSED),
    ));
    f.render_widget(Paragraph::new(lines), area);
}

/// `s` cut to `n` characters, with … when cut.
pub fn fit(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        return s.to_string();
    }
    let mut t: String = s.chars().take(n.saturating_sub(1)).collect();
    t.push('…');
    t
}
