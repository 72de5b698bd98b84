//! The watch screen drawn: its header (what is watched, where a replay is),
//! the tree (every node, the marks, glyphs and colours of the console's own
//! tree view, folds, running times), the panes and the key bar. Only the
//! rows in view are formatted, so a frame costs the same for 20 nodes or
//! 2,000.

use super::state::Watch;
use crate::bt::engine::Status;
use crate::monitor::remote::HookMode;
use crate::ui::tui::views::{fit, tree as tree_view, MIN};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

/// From this width on the running list and the pane stand beside the tree.
pub const BESIDE: u16 = 110;

/// Rows of the pane below the tree on a narrow screen.
const PANE_ROWS: u16 = 9;

pub fn draw(f: &mut Frame, w: &Watch) {
    let area = f.area();
    let [top, body, bar] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(3),
        Constraint::Length(1),
    ])
    .areas(area);
    f.render_widget(
        Paragraph::new(fit(&header(w), top.width as usize))
            .style(Style::default().add_modifier(Modifier::BOLD)),
        top,
    );
    if area.width >= BESIDE {
        let [tree, side] =
            Layout::horizontal([Constraint::Min(60), Constraint::Length(56)]).areas(body);
        let [running, pane] =
            Layout::vertical([Constraint::Length(body.height / 3), Constraint::Min(3)]).areas(side);
        draw_tree(f, w, tree);
        super::panes::draw(f, w, super::state::Pane::Running, running);
        super::panes::draw(f, w, w.pane_shown(), pane);
    } else {
        let rows = PANE_ROWS.min(body.height / 2);
        let [tree, pane] =
            Layout::vertical([Constraint::Min(3), Constraint::Length(rows)]).areas(body);
        draw_tree(f, w, tree);
        super::panes::draw(f, w, w.pane_shown(), pane);
    }
    f.render_widget(Paragraph::new(super::bar::text(w, bar.width as usize)), bar);
    if w.help && area.width >= MIN.0 && area.height >= MIN.1 {
        crate::ui::tui::views::help::keys_box(f, &super::bar::sections(w), area);
    }
}

/// What is watched and where: a replay's transition and time and its play,
/// a live executor's clock; how the run ended.
pub fn header(w: &Watch) -> String {
    let mut s = format!(" {}", w.title);
    match &w.place {
        Some(p) => {
            s += &format!(" · transition {} of {}, t = {:.3} s", p.k, p.n, p.t);
            s += &match p.playing {
                true => format!(" · ▶ {}", p.speed),
                false => format!(" · ⏸ {}", p.speed),
            };
        }
        None => s += &format!(" · live · t = {:.1} s", w.clock),
    }
    let running = w.live.since.iter().flatten().count();
    s += &format!(" · {running} running");
    if let Some(held) = w.held {
        s += &format!(" · HELD at uid {held}");
    }
    if let Some(end) = w.live.ended {
        s += &format!(" · run ended {}", end.as_str());
    }
    s
}

/// A node's right-hand column: its hooks, its status (with how long it has
/// been RUNNING), else what it was last time.
fn right(w: &Watch, uid: u32) -> String {
    let mut parts: Vec<String> = Vec::new();
    let u = uid as u16;
    for h in w.hooks.iter().filter(|h| u32::from(h.uid) == uid) {
        parts.push(match h.mode {
            HookMode::Breakpoint => "⏸".into(),
            HookMode::Replace(s) => format!("→{}", s.as_str()),
        });
    }
    if w.held == Some(u) {
        parts.push("HELD".into());
    }
    let Some(m) = w.live.marks.as_ref().map(|m| m.get(uid)) else {
        return parts.join(" ");
    };
    let mut status = tree_view::status_words(&m);
    if m.status == Status::Running {
        if let Some(since) = w.live.since.get(uid as usize - 1).copied().flatten() {
            status += &format!(" {}", super::panes::duration(w.clock - since));
        }
    }
    parts.push(status);
    parts.join(" ")
}

/// The status column's width: wide enough for `(last time: SUCCESS)`.
const STATUS_W: usize = 22;

fn draw_tree(f: &mut Frame, w: &Watch, area: Rect) {
    let t = &w.live.tree;
    let path = w
        .selected_uid()
        .and_then(|u| t.paths.get(u as usize - 1))
        .map(|p| format!(" {p} "))
        .unwrap_or_default();
    let block = Block::default()
        .borders(Borders::ALL)
        .title(format!(" tree · {} nodes ", t.len()))
        .title_bottom(Line::from(fit(
            &path,
            area.width.saturating_sub(24) as usize,
        )));
    let inner = block.inner(area);
    f.render_widget(block, area);
    if t.is_empty() {
        f.render_widget(
            Paragraph::new("no tree yet: waiting for the executor's"),
            inner,
        );
        return;
    }
    let shown = w.visible();
    let height = inner.height as usize;
    let selected = w.selected.min(shown.len().saturating_sub(1));
    let top = selected
        .saturating_sub(height.saturating_sub(1) / 2)
        .min(shown.len().saturating_sub(height));
    let width = inner.width as usize;
    let query = w.search.shown();
    let rows: Vec<(usize, u32, String)> = shown
        .iter()
        .enumerate()
        .skip(top)
        .take(height)
        .map(|(row, uid)| (row, *uid, right(w, *uid)))
        .collect();
    let right_w = rows
        .iter()
        .map(|r| r.2.chars().count())
        .max()
        .unwrap_or(0)
        .max(STATUS_W)
        .min(width / 2);
    let left_w = width.saturating_sub(right_w + 1);
    let marks = w.live.marks.as_ref();
    let lines: Vec<Line> = rows
        .into_iter()
        .map(|(row, uid, r)| {
            let status = marks.map(|m| m.get(uid).status);
            let mut text = tree_view::lead(status, false, w.folded.contains(&uid));
            text += t.lines.get(uid as usize - 1).map_or("", String::as_str);
            let text = format!("{:<left_w$} {}", fit(&text, left_w), fit(&r, right_w));
            let mut style = Style::default();
            if status == Some(Status::Running) {
                style = style.add_modifier(Modifier::REVERSED);
            }
            if row == selected {
                style = style.add_modifier(Modifier::UNDERLINED);
            }
            style = tree_view::status_colour(style, status, w.colour);
            crate::ui::tui::nav::marked(text, query, style, w.colour)
        })
        .collect();
    f.render_widget(Paragraph::new(lines), inner);
    tree_view::scroll_note(f, area, top, height, shown.len(), Style::default());
}
