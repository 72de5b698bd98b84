//! The tree: the same lines as `bt render`, with the running path in reverse
//! video, new nodes of this version marked `+`, nodes estimated below the
//! threshold flagged, folds, scrolling and follow-the-running-node.

use super::super::state::{App, TreeState};
use super::{accent, exec, fit};
use crate::bt::engine::{Category, Status};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::Line;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;
use std::collections::BTreeSet;

/// With the active filter on: the nodes that are not IDLE (running, or
/// ticked lately and not yet reset) and their ancestors; none before a run.
pub fn active(t: &TreeState) -> Option<BTreeSet<u32>> {
    if !t.active {
        return None;
    }
    let mut set = BTreeSet::new();
    let Some(m) = &t.marks else {
        return Some(set);
    };
    for n in &t.nodes {
        if m.get(n.uid).status == Status::Idle || set.contains(&n.uid) {
            continue;
        }
        let mut at = Some(n.uid);
        for _ in 0..t.nodes.len() {
            let Some(u) = at.filter(|u| set.insert(*u)) else {
                break;
            };
            at = t
                .nodes
                .get((u as usize).wrapping_sub(1))
                .and_then(|n| n.parent);
        }
    }
    Some(set)
}

/// The uids shown, in order: folded subtrees hide their descendants; the
/// active filter hides the nodes it leaves out.
pub fn visible(t: &TreeState) -> Vec<u32> {
    let mut out = Vec::with_capacity(t.nodes.len());
    let only = active(t);
    let mut hidden_under: Option<(u32, u32)> = None; // (uid, depth) of a folded node
    for n in &t.nodes {
        if let Some((_, d)) = hidden_under {
            if n.depth > d {
                continue;
            }
            hidden_under = None;
        }
        if only.as_ref().is_some_and(|s| !s.contains(&n.uid)) {
            continue;
        }
        out.push(n.uid);
        if t.folded.contains(&n.uid) {
            hidden_under = Some((n.uid, n.depth));
        }
    }
    out
}

/// The ancestors of the running node, itself included.
fn running_path(t: &TreeState) -> BTreeSet<u32> {
    let mut path = BTreeSet::new();
    let mut at = t.running;
    for _ in 0..t.nodes.len() {
        let Some(u) = at else { break };
        path.insert(u);
        // A uid from a recording may be anything: 0 finds no node.
        at = t
            .nodes
            .get((u as usize).wrapping_sub(1))
            .and_then(|n| n.parent);
    }
    path
}

/// The fewest rows the tree is drawn in under a prompt: its frame and three
/// nodes.
pub const TREE_ROWS: u16 = 5;

/// The fewest rows the execution panel is drawn in below the tree: its frame
/// and its first line.
pub const PANEL_ROWS: u16 = 3;

/// From this width on the execution panel stands beside the tree.
pub const PANEL_BESIDE: u16 = 110;

/// The panel does not fit below the tree in `area` (see `draw_with_panel`).
pub fn no_room_for_panel(width: u16, height: u16) -> bool {
    width < PANEL_BESIDE && height < TREE_ROWS + PANEL_ROWS
}

pub fn draw_with_panel(f: &mut Frame, app: &App, area: Rect) {
    if app.tree.zoom {
        draw(f, app, area);
    } else if no_room_for_panel(area.width, area.height) {
        // Under a tall prompt (a repair's diff at 80×24): an empty frame
        // would be noise, and the panel's first line, the robot's state, is
        // on the top line already; the prompt takes these rows (its diff is
        // what the operator decides on), the tree the rest.
        draw(f, app, area);
    } else if area.width >= PANEL_BESIDE {
        let [tree, panel] =
            Layout::horizontal([Constraint::Min(60), Constraint::Length(44)]).areas(area);
        draw(f, app, tree);
        exec::draw(f, app, panel);
    } else {
        // Tall enough for the panel's tally, the tree keeping half at least.
        let rows = exec::height(app, area.width).clamp(7, (area.height / 2).max(7));
        let [tree, panel] =
            Layout::vertical([Constraint::Min(5), Constraint::Length(rows)]).areas(area);
        draw(f, app, tree);
        exec::draw(f, app, panel);
    }
}

/// A node's marks for the right-hand columns: its counter, this run's
/// verdicts on it and its estimate; its status in words.
fn columns(app: &App, uid: u32) -> [String; 2] {
    let t = &app.tree;
    let mut extra: Vec<String> = Vec::new();
    let mut status = String::new();
    if let Some(m) = t.marks.as_ref().map(|m| m.get(uid)) {
        // While it runs, its counter as it is; after, the last value it
        // reached rather than BT.CPP's reset.
        let counter = match (m.status, m.counter, m.reached) {
            (Status::Running, c, _) => c,
            (_, Some(c), Some(r)) if c.done == 0 => Some(r),
            (_, c, _) => c,
        };
        if let Some(c) = counter {
            let text = crate::bt::render::counter_text(c, m.status == Status::Running);
            extra.push(format!("[{text}]"));
        }
        status = status_words(&m);
    }
    // This run's verdicts on a condition.
    let i = (uid as usize).wrapping_sub(1);
    let condition = t.nodes.get(i).map(|n| n.category) == Some(Category::Condition);
    if let (Some(tally), true) = (app.exec.tallies.get(uid), condition) {
        extra.push(format!(
            "[held {} · not {}]",
            tally.successes, tally.failures
        ));
    }
    // Before it runs, every node's estimate; the weak ones flagged.
    match (t.weak.get(&uid), t.p.get(&uid), &t.marks) {
        (Some(p), _, _) => extra.push(format!("⚠ {p:.2}")),
        (None, Some(p), None) => extra.push(format!("p {p:.2}")),
        _ => {}
    }
    [extra.join("  "), status]
}

/// A node's status in words for the status column: as it is now, else
/// halted, else how it ended the last time it ran (history, not its result
/// now: its counter may be the furthest it got in another cycle).
pub fn status_words(m: &crate::bt::render::Mark) -> String {
    if m.status != Status::Idle {
        crate::bt::render::status_mark(m.status).to_string()
    } else if m.halted {
        "◌ halted".into()
    } else if let Some(was) = m.last {
        format!("(last time: {})", was.as_str())
    } else {
        String::new()
    }
}

/// A row's first three characters: its status mark (so it reads at a glance
/// down the left edge), `+` when the node is new, `▸` when it is folded.
pub fn lead(status: Option<Status>, new: bool, folded: bool) -> String {
    let mut text = String::with_capacity(8);
    text.push(match status {
        Some(Status::Running) => '●',
        Some(Status::Success) => '✔',
        Some(Status::Failure) => '✘',
        _ => ' ',
    });
    text.push(if new { '+' } else { ' ' });
    text.push(if folded { '▸' } else { ' ' });
    text
}

/// A row's colour by its node's status, when colour is allowed (the mark
/// carries the status without it).
pub fn status_colour(style: Style, status: Option<Status>, colour: bool) -> Style {
    match (colour, status) {
        (true, Some(Status::Success)) => style.fg(Color::Green),
        (true, Some(Status::Failure)) => style.fg(Color::Red),
        (true, Some(Status::Running)) => style.fg(Color::Yellow),
        _ => style,
    }
}

/// The fewest characters of a node's guides and name the marks leave it.
const NAME_MIN: usize = 16;

/// The marks' and the status's widths: each column as wide as its widest
/// cell in the tree shown (not only the rows in view, so a column stays put
/// as the view scrolls): counters and statuses whole, the name cut instead;
/// the marks give way only where the name would keep fewer than `NAME_MIN`
/// characters.
fn column_widths(cells: &[[String; 2]], width: usize) -> (usize, usize) {
    let wide = |k: usize| {
        cells
            .iter()
            .map(|c| c[k].chars().count())
            .max()
            .unwrap_or(0)
    };
    let status_w = wide(1);
    let extra_w = wide(0).min(width.saturating_sub(status_w + 2 + NAME_MIN));
    (extra_w, status_w)
}

/// The panel's title: the version, its estimate, whether only active nodes show.
fn title(t: &TreeState) -> String {
    let title = match t.estimate {
        Some((p, th)) => format!(
            " tree v{} · estimated success {p:.3} · ⚠ nodes below {th:.2} ",
            t.version
        ),
        None => format!(" tree v{} ", t.version),
    };
    if t.active {
        format!("{title}· active only ")
    } else {
        title
    }
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let t = &app.tree;
    let block = Block::default().borders(Borders::ALL).title(title(t));
    let inner = block.inner(area);
    f.render_widget(block, area);
    if t.nodes.is_empty() {
        f.render_widget(
            Paragraph::new("no tree yet: the planner is drafting one"),
            inner,
        );
        return;
    }
    // The tree's own lines (guides, glyph, name) without marks: the marks go
    // to fixed columns at the right, and the name is cut instead of them.
    let lines = crate::bt::render::render(&t.nodes, None);
    let shown = visible(t);
    if shown.is_empty() {
        f.render_widget(
            Paragraph::new("no active node now (none is running or ticked lately): a shows all"),
            inner,
        );
        return;
    }
    let query = app.nav.shown_query();
    let path = running_path(t);
    let height = inner.height as usize;
    let selected = t.selected.min(shown.len().saturating_sub(1));
    let focus = if t.follow {
        t.running
            .and_then(|r| shown.iter().position(|u| *u == r))
            .unwrap_or(selected)
    } else {
        selected
    };
    let top = focus.saturating_sub(height.saturating_sub(1) / 2);
    let top = top.min(shown.len().saturating_sub(height));
    let width = inner.width as usize;
    let cells: Vec<[String; 2]> = shown.iter().map(|uid| columns(app, *uid)).collect();
    let (extra_w, status_w) = column_widths(&cells, width);
    let rows: Vec<(usize, u32, [String; 2])> = shown
        .iter()
        .zip(cells)
        .enumerate()
        .skip(top)
        .take(height)
        .map(|(row, (uid, c))| (row, *uid, c))
        .collect();
    let right_w = extra_w + status_w + usize::from(extra_w > 0 && status_w > 0);
    let left_w = width.saturating_sub(right_w + 1);
    let out: Vec<Line> = rows
        .into_iter()
        .map(|(row, uid, [extra, status_text])| {
            let i = (uid as usize).wrapping_sub(1);
            let status = t.marks.as_ref().map(|m| m.get(uid).status);
            let mut text = lead(status, t.changed.contains(&uid), t.folded.contains(&uid));
            text.push_str(lines.get(i).map(String::as_str).unwrap_or_default());
            let text = if right_w == 0 {
                fit(&text, width)
            } else {
                let mut right = format!("{:>extra_w$}", fit(&extra, extra_w));
                if status_w > 0 {
                    if extra_w > 0 {
                        right.push(' ');
                    }
                    right += &format!("{status_text:<status_w$}");
                }
                format!("{:<left_w$} {right}", fit(&text, left_w))
            };
            let mut style = Style::default();
            if path.contains(&uid) {
                style = style.add_modifier(Modifier::REVERSED);
            }
            if t.changed.contains(&uid) {
                style = style.add_modifier(Modifier::BOLD);
            }
            if row == selected && !t.follow {
                style = style.add_modifier(Modifier::UNDERLINED);
            }
            style = status_colour(style, status, app.colour);
            super::super::nav::marked(text, query, style, app.colour)
        })
        .collect();
    f.render_widget(Paragraph::new(out), inner);
    scroll_note(f, area, top, height, shown.len(), accent(app, Color::Cyan));
}

/// Where a list taller than its box stands (" 41-62 of 2000 "), on the box's
/// bottom border at the right; nothing when every row is in view.
pub fn scroll_note(f: &mut Frame, area: Rect, top: usize, height: usize, len: usize, style: Style) {
    if len <= height {
        return;
    }
    let note = format!(" {}-{} of {len} ", top + 1, (top + height).min(len));
    let x = area.x + area.width.saturating_sub(note.chars().count() as u16 + 1);
    f.render_widget(
        Paragraph::new(note).style(style),
        Rect::new(x, area.y + area.height - 1, area.width.min(20), 1),
    );
}
