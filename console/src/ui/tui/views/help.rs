//! The key bar of the current view, and every key behind `?`.

use super::super::state::{App, View};
use super::fit;
use ratatui::layout::Rect;
use ratatui::style::{Modifier, Style};
use ratatui::widgets::{Block, Borders, Clear, Paragraph};
use ratatui::Frame;

pub fn bar_text(app: &App) -> String {
    if app.confirm_quit {
        // Whole at 80 columns.
        return "quit? y: stop the robot and quit (resumable) · any other key: stay".into();
    }
    // The open prompt's keys, else the view's.
    let context = match (&app.prompt, app.view) {
        (Some(p), _) => p.component().hint(),
        (None, View::Tree) => "↑↓ Enter fold · f follow · z zoom · < > speed",
        (None, View::Log) => "↑↓ PgUp PgDn scroll · End newest",
        (None, View::Dialogue) => "o open/fold turns",
        (None, _) => "",
    };
    format!("Ctrl-S STOP · q quit · ? keys │ {context}")
}

pub fn bar(f: &mut Frame, app: &App, area: Rect) {
    let text = match (&app.review, &app.finished) {
        (Some((at, n, playing)), _) => format!(
            "review: event {at} of {n}{} │ Space next · p {} · G end · 1-4 views · q quit",
            if *playing { " (playing)" } else { "" },
            if *playing { "pause" } else { "play" }
        ),
        (None, Some(end)) => format!("{end} │ q quit"),
        (None, None) => bar_text(app),
    };
    f.render_widget(
        Paragraph::new(fit(&text, area.width as usize))
            .style(Style::default().add_modifier(Modifier::REVERSED)),
        area,
    );
}

pub const KEYS: &[(&str, &str)] = &[
    (
        "Ctrl-S, F12",
        "stop: halt the tree, safe-stop the robot (any view)",
    ),
    ("1 2 3 4, Tab", "dialogue, tree, plugins, log"),
    ("?", "this help (any key closes it)"),
    ("!", "acknowledge the alerts"),
    (
        "q, Ctrl-C",
        "quit (asks first; the session stays resumable)",
    ),
    ("Enter", "questions: submit one; proxies: send the batch"),
    ("Tab, Shift-Tab", "questions: the next or previous input"),
    ("Ctrl-J, Alt-Enter", "a line break in an answer"),
    ("← → Home End", "move in an answer; Ctrl/Alt-← → by word"),
    ("Ctrl-W, Alt-Backspace", "delete the word before the cursor"),
    ("↑ ↓", "answers: choices or earlier answers; tree: select"),
    ("a r e A", "proxies: accept, reject, edit, accept all"),
    (
        "y n · c r · t",
        "accept the tree; a stopped run: go on, restart",
    ),
    (
        "Enter, a",
        "the planned tree: keep it, or ask again with a note",
    ),
    ("Enter, Space", "tree: fold or unfold the selected subtree"),
    ("f, z", "tree: follow the running node; the tree alone"),
    (
        "↑↓ PgUp PgDn End",
        "log: scroll back (lines wrap); End: the newest",
    ),
    ("< > (- +)", "a simulated run's pace: ½×, 1×, 4×, max"),
    ("o", "dialogue: open or fold the earlier turns"),
];

pub fn overlay(f: &mut Frame, _app: &App, area: Rect) {
    let w = area.width.min(76);
    let h = (KEYS.len() as u16 + 2).min(area.height);
    let r = Rect::new(area.x + (area.width - w) / 2, area.y, w, h);
    let lines: Vec<String> = KEYS
        .iter()
        .map(|(k, what)| fit(&format!("{k:<22} {what}"), w as usize - 2))
        .collect();
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines.join("\n"))
            .block(Block::default().borders(Borders::ALL).title(" keys ")),
        r,
    );
}
