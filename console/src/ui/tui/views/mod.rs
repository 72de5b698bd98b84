//! One file per view; `draw` lays them out. Every state is readable without
//! colour: symbols and bold/reverse carry it, colour only adds to it.

pub mod dialogue;
pub mod exec;
pub mod help;
pub mod lists;
pub mod tree;

use super::prompts;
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
        let bar = help::browser_bar(app);
        super::sessions::draw_with(f, &b.rows, b.selected, &app.nav, &bar, app.colour);
        if app.help && area.width >= MIN.0 && area.height >= MIN.1 {
            help::overlay(f, app, area);
        }
        return;
    }
    if area.width < MIN.0 || area.height < MIN.1 {
        f.render_widget(
            Paragraph::new(format!(
                "terminal is {}×{}; moa-console needs at least {}×{}",
                area.width, area.height, MIN.0, MIN.1
            )),
            area,
        );
        // The keys read at any size.
        if app.help {
            help::overlay(f, app, area);
        }
        return;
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
        let more = if alerts > 1 {
            format!(" (+{} more)", alerts - 1)
        } else {
            String::new()
        };
        f.render_widget(
            Paragraph::new(format!("! {last}{more} — ! to acknowledge"))
                .style(accent(app, Color::Red).add_modifier(Modifier::REVERSED)),
            alert,
        );
    }
    help::bar(f, app, bar);
    if app.help {
        help::overlay(f, app, main);
    }
}

fn header(f: &mut Frame, app: &App, area: Rect) {
    let mut spans = vec![Span::styled(
        format!(" {} ", app.session.as_deref().unwrap_or("moa-console")),
        Style::default().add_modifier(Modifier::REVERSED),
    )];
    spans.push(Span::raw(format!(
        " {} ",
        app.status.map(|s| s.as_str()).unwrap_or("starting")
    )));
    // The run's clock: the pace a simulated run is watched at, or the wall's scale.
    spans.push(Span::raw(match app.time_scale {
        Some(s) if s > 0.0 => format!(" wall ×{} ", moa_plugin_api::diagnostics::number(s)),
        _ => format!(" sim {} ", crate::exec::watch::label(app.speed)),
    }));
    for v in View::ALL {
        let s = if v == app.view {
            Style::default().add_modifier(Modifier::REVERSED | Modifier::BOLD)
        } else {
            Style::default()
        };
        spans.push(Span::raw(" "));
        spans.push(Span::styled(v.title(), s));
    }
    if app.dropped > 0 {
        spans.push(Span::raw(format!("  ({} updates dropped)", app.dropped)));
    }
    f.render_widget(Paragraph::new(Line::from(spans)), area);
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
