//! The panes beside the tree: the nodes running now (path, since when), the
//! transitions (all, or the selected node's), the selected node's tree
//! instance's blackboard (collapsed to a line a value until expanded), the
//! executor's hooks.

use super::state::{Pane, Watch};
use crate::monitor::remote::{HookMode, HookPosition};
use crate::ui::tui::views::fit;
use ratatui::layout::Rect;
use ratatui::widgets::{Block, Borders, Paragraph};
use ratatui::Frame;

pub fn draw(f: &mut Frame, w: &Watch, pane: Pane, area: Rect) {
    let (title, rows, from_end) = match pane {
        Pane::Running => running(w),
        Pane::Transitions => transitions(w),
        Pane::Blackboard => blackboard(w),
        Pane::Hooks => hooks(w),
    };
    let block = Block::default().borders(Borders::ALL).title(title);
    let inner = block.inner(area);
    f.render_widget(block, area);
    let (h, width) = (inner.height as usize, inner.width as usize);
    // The transitions from their newest back; the others from their top.
    let most = rows.len.saturating_sub(h);
    let scroll = w.scroll.min(most);
    let first = if from_end { most - scroll } else { scroll };
    let shown: Vec<ratatui::text::Line> = (first..rows.len.min(first + h))
        .map(|i| ratatui::text::Line::from(fit(&(rows.line)(i), width)))
        .collect();
    f.render_widget(Paragraph::new(shown), inner);
}

/// A pane's lines, formatted only when in view: a thousand RUNNING nodes or
/// the transitions' whole record cost a frame only the rows it shows.
struct Rows<'a> {
    len: usize,
    line: Box<dyn Fn(usize) -> String + 'a>,
}

impl<'a> From<Vec<String>> for Rows<'a> {
    fn from(lines: Vec<String>) -> Self {
        Rows {
            len: lines.len(),
            line: Box::new(move |i| lines[i].clone()),
        }
    }
}

/// Seconds as the panes write them: 0.4 s, 12.0 s, 3 min 4 s.
pub fn duration(s: f64) -> String {
    let s = s.max(0.0);
    if s < 60.0 {
        format!("{s:.1} s")
    } else {
        format!("{} min {} s", (s / 60.0) as u64, (s % 60.0) as u64)
    }
}

type Lines<'a> = (String, Rows<'a>, bool);

fn name(w: &Watch, uid: u32) -> String {
    w.live
        .tree
        .node(uid)
        .map_or(format!("uid {uid}"), |n| n.display_name().to_string())
}

fn running(w: &Watch) -> Lines<'_> {
    let now = w.live.running();
    let title = format!(" running now ({}) ", now.len());
    if now.is_empty() {
        return (title, vec!["no node is RUNNING".to_string()].into(), false);
    }
    let rows = Rows {
        len: now.len(),
        line: Box::new(move |i| {
            let (uid, since) = now[i];
            let path = w.live.tree.paths.get(uid as usize - 1);
            format!(
                "{:>8}  since {:>8.3} s  {}",
                duration(w.clock - since),
                since,
                path.map_or("", String::as_str)
            )
        }),
    };
    (title, rows, false)
}

fn transitions(w: &Watch) -> Lines<'_> {
    let all = w.transitions();
    let title = match (w.filter, w.selected_uid()) {
        (true, Some(u)) => format!(" transitions of {} ({}) · f all ", name(w, u), all.len()),
        _ => format!(" transitions ({}) · f this node's ", all.len()),
    };
    if all.is_empty() {
        return (title, vec!["none yet".to_string()].into(), true);
    }
    let rows = Rows {
        len: all.len(),
        line: Box::new(move |i| {
            let t = &all[i];
            format!(
                "{:>9.3} s  uid {:>4} {}  {} → {}",
                t.t,
                t.uid,
                name(w, t.uid),
                t.from.as_str(),
                t.to.as_str()
            )
        }),
    };
    (title, rows, true)
}

/// A JSON value's type, as the pane says it.
pub fn kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "bool",
        serde_json::Value::Number(n) if n.is_f64() => "number",
        serde_json::Value::Number(_) => "integer",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Array(_) => "array",
        serde_json::Value::Object(_) => "object",
    }
}

fn blackboard(w: &Watch) -> Lines<'_> {
    let Some(b) = &w.board else {
        return (
            " blackboard ".into(),
            vec!["r fetches the selected node's".to_string()].into(),
            false,
        );
    };
    let entries = match &b.entries {
        Ok(e) => e,
        Err(e) => {
            return (
                format!(" blackboard of {} ", b.instance),
                vec![e.clone()].into(),
                false,
            )
        }
    };
    let how = if w.board_open {
        "e collapses"
    } else {
        "e expands"
    };
    let title = format!(" blackboard of {} ({}) · {how} ", b.instance, entries.len());
    let mut lines = Vec::new();
    for e in entries {
        let kind = kind(&e.value);
        if w.board_open {
            lines.push(format!("{} ({kind}):", e.key));
            let pretty = serde_json::to_string_pretty(&e.value).unwrap_or_default();
            lines.extend(pretty.lines().map(|l| format!("  {l}")));
        } else {
            lines.push(format!("{}  {kind}  {}", e.key, e.value));
        }
    }
    if lines.is_empty() {
        lines.push("no entries".into());
    }
    (title, lines.into(), false)
}

fn hooks(w: &Watch) -> Lines<'_> {
    let mut lines = Vec::new();
    if let Some(u) = w.held {
        lines.push(format!(
            "HELD at uid {u} {} · c continues",
            name(w, u.into())
        ));
    }
    for h in &w.hooks {
        let pos = match h.position {
            HookPosition::Before => "before",
            HookPosition::After => "after",
        };
        let mode = match h.mode {
            HookMode::Breakpoint => "breakpoint".to_string(),
            HookMode::Replace(s) => format!("replace with {}", s.as_str()),
        };
        let mine = w
            .ours
            .iter()
            .any(|(u, p, _)| *u == h.uid && *p == h.position);
        lines.push(format!(
            "uid {:>4} {}  {pos}  {mode}{}{}{}",
            h.uid,
            name(w, h.uid.into()),
            if h.enabled { "" } else { " · off" },
            if h.once { " · once" } else { "" },
            if mine { " · ours" } else { "" },
        ));
    }
    if w.hooks.is_empty() {
        lines.push("none: b a break before/after · R replace".into());
    }
    (
        format!(" hooks ({}) · ours go at quit ", w.hooks.len()),
        lines.into(),
        false,
    )
}
