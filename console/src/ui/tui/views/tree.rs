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

pub fn draw_with_panel(f: &mut Frame, app: &App, area: Rect) {
    if app.tree.zoom {
        draw(f, app, area);
    } else if area.width >= 110 {
        let [tree, panel] =
            Layout::horizontal([Constraint::Min(60), Constraint::Length(44)]).areas(area);
        draw(f, app, tree);
        exec::draw(f, app, panel);
    } else {
        let [tree, panel] =
            Layout::vertical([Constraint::Min(5), Constraint::Length(7)]).areas(area);
        draw(f, app, tree);
        exec::draw(f, app, panel);
    }
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let t = &app.tree;
    let title = match t.estimate {
        Some((p, th)) => format!(
            " tree v{} · estimated success {p:.3} · ⚠ nodes below {th:.2} ",
            t.version
        ),
        None => format!(" tree v{} ", t.version),
    };
    let title = if t.active {
        format!("{title}· active only ")
    } else {
        title
    };
    let block = Block::default().borders(Borders::ALL).title(title);
    let inner = block.inner(area);
    f.render_widget(block, area);
    if t.nodes.is_empty() {
        f.render_widget(
            Paragraph::new("no tree yet: the planner is drafting one"),
            inner,
        );
        return;
    }
    let lines = crate::bt::render::render(&t.nodes, t.marks.as_ref());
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
    let out: Vec<Line> = shown
        .iter()
        .enumerate()
        .skip(top)
        .take(height)
        .map(|(row, uid)| {
            let i = (*uid as usize).wrapping_sub(1);
            let mut text = String::new();
            // The status first, so a long name cut at the edge never hides it.
            let status = t.marks.as_ref().map(|m| m.get(*uid).status);
            text.push(match status {
                Some(Status::Running) => '●',
                Some(Status::Success) => '✔',
                Some(Status::Failure) => '✘',
                _ => ' ',
            });
            text.push(if t.changed.contains(uid) { '+' } else { ' ' });
            text.push(if t.folded.contains(uid) { '▸' } else { ' ' });
            text.push_str(lines.get(i).map(String::as_str).unwrap_or_default());
            // This run's verdicts on the node.
            let condition = t.nodes.get(i).map(|n| n.category) == Some(Category::Condition);
            if let (Some(tally), true) = (app.exec.tallies.get(*uid), condition) {
                text.push_str(&format!(
                    "  [held {} · not {}]",
                    tally.successes, tally.failures
                ));
            }
            // Before it runs, every node's estimate; the weak ones flagged.
            match (t.weak.get(uid), t.p.get(uid), &t.marks) {
                (Some(p), _, _) => text.push_str(&format!("  ⚠ {p:.2}")),
                (None, Some(p), None) => text.push_str(&format!("  p {p:.2}")),
                _ => {}
            }
            let mut style = Style::default();
            if path.contains(uid) {
                style = style.add_modifier(Modifier::REVERSED);
            }
            if t.changed.contains(uid) {
                style = style.add_modifier(Modifier::BOLD);
            }
            if row == selected && !t.follow {
                style = style.add_modifier(Modifier::UNDERLINED);
            }
            if app.colour {
                style = match status {
                    Some(Status::Success) => style.fg(Color::Green),
                    Some(Status::Failure) => style.fg(Color::Red),
                    Some(Status::Running) => style.fg(Color::Yellow),
                    _ => style,
                };
            }
            super::super::nav::marked(fit(&text, width), query, style, app.colour)
        })
        .collect();
    f.render_widget(Paragraph::new(out), inner);
    if shown.len() > height {
        let note = format!(
            " {}-{} of {} ",
            top + 1,
            (top + height).min(shown.len()),
            shown.len()
        );
        let x = area.x + area.width.saturating_sub(note.chars().count() as u16 + 1);
        f.render_widget(
            Paragraph::new(note).style(accent(app, Color::Cyan)),
            Rect::new(x, area.y + area.height - 1, area.width.min(20), 1),
        );
    }
}
