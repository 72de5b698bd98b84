//! A tree as compact unicode lines: a glyph per node kind, decorator parameters,
//! retry/repeat counters and a status mark per node. Plain text, no colour, so it
//! reads the same with NO_COLOR, in a log and in the TUI (which reuses these lines).

use super::engine::{Category, Counter, CounterKind, NodeEvent, NodeInfo, Status};

/// What is known about one node at render time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Mark {
    pub status: Status,
    /// The last SUCCESS/FAILURE/RUNNING it had, shown dimmed as "was" once it is IDLE again.
    pub last: Option<Status>,
    pub counter: Option<Counter>,
    /// The furthest its counter got since the run began: BT.CPP resets a
    /// counter when its node completes, and a finished run shows this instead.
    pub reached: Option<Counter>,
    pub halted: bool,
}

/// Marks for every node, rebuilt from an event stream.
#[derive(Debug, Clone)]
pub struct Marks(pub Vec<Mark>);

impl Marks {
    pub fn new(nodes: usize) -> Self {
        Marks(vec![Mark::default(); nodes])
    }

    pub fn apply(&mut self, e: &NodeEvent) {
        let slot = |uid: u32| (uid as usize).checked_sub(1);
        match *e {
            NodeEvent::Transition { uid, to, .. } => {
                if let Some(m) = slot(uid).and_then(|i| self.0.get_mut(i)) {
                    m.status = to;
                    if to != Status::Idle {
                        m.last = Some(to);
                        m.halted = false;
                    }
                }
            }
            NodeEvent::Halted { uid, .. } => {
                if let Some(m) = slot(uid).and_then(|i| self.0.get_mut(i)) {
                    m.halted = true;
                }
            }
            NodeEvent::Counter { uid, counter, .. } => {
                if let Some(m) = slot(uid).and_then(|i| self.0.get_mut(i)) {
                    m.counter = Some(counter);
                    if counter.done > 0 {
                        m.reached = Some(counter);
                    }
                }
            }
            NodeEvent::Skipped { uid, .. } => {
                if let Some(m) = slot(uid).and_then(|i| self.0.get_mut(i)) {
                    m.last = Some(Status::Skipped);
                    m.halted = false;
                }
            }
            NodeEvent::LeafTick { .. } | NodeEvent::BlackboardWrite { .. } => {}
        }
    }

    pub fn get(&self, uid: u32) -> Mark {
        (uid as usize)
            .checked_sub(1)
            .and_then(|i| self.0.get(i))
            .copied()
            .unwrap_or_default()
    }
}

pub fn glyph(info: &NodeInfo) -> &'static str {
    glyph_of(info.category, &info.id)
}

/// The glyph of a node of `category` registered as `id`: a built-in's from
/// the schema's catalogue.
pub fn glyph_of(category: Category, id: &str) -> &'static str {
    match category {
        Category::Action => "■",
        Category::Condition => "◆",
        Category::SubTree => "▣",
        Category::Control => super::schema::builtin(id).map_or("⋔", |b| b.glyph),
        Category::Decorator => super::schema::builtin(id).map_or("◷", |b| b.glyph),
    }
}

pub fn status_mark(s: Status) -> &'static str {
    match s {
        Status::Idle => "",
        Status::Running => "● RUNNING",
        Status::Success => "✔ SUCCESS",
        Status::Failure => "✘ FAILURE",
        Status::Skipped => "- SKIPPED",
    }
}

/// "Repeat 2 cycles", "RetryUntilSuccessful 3 attempts", a leaf's name and ID.
pub fn label(info: &NodeInfo) -> String {
    let params = match info.id.as_str() {
        "Repeat" => info.port("num_cycles").map(|n| {
            if n == "-1" {
                "forever".to_string()
            } else {
                format!("×{n}")
            }
        }),
        "RetryUntilSuccessful" => info.port("num_attempts").map(|n| {
            if n == "-1" {
                "until success".to_string()
            } else {
                format!("{n} attempts")
            }
        }),
        "Delay" => info.port("delay_msec").map(|n| format!("{n} ms")),
        "Timeout" | "Sleep" => info.port("msec").map(|n| format!("{n} ms")),
        "Parallel" => Some(format!(
            "success {} failure {}",
            info.port("success_count").unwrap_or("-1"),
            info.port("failure_count").unwrap_or("1")
        )),
        "ParallelAll" => Some(format!(
            "max_failures {}",
            info.port("max_failures").unwrap_or("1")
        )),
        id if id.starts_with("Switch") => info.port("variable").map(|v| format!("on {v}")),
        "Script" | "ScriptCondition" => info.port("code").map(|c| format!("[{c}]")),
        "Precondition" => info.port("if").map(|c| format!("if [{c}]")),
        "SetBlackboard" => Some(format!(
            "{} ← {}",
            info.port("output_key").unwrap_or("?"),
            info.port("value").unwrap_or("")
        )),
        "UnsetBlackboard" => info.port("key").map(str::to_string),
        "WasEntryUpdated" | "SkipUnlessUpdated" | "WaitValueUpdate" => {
            info.port("entry").map(str::to_string)
        }
        id if id.starts_with("Loop") => info.port("queue").map(|q| format!("over {q}")),
        _ => None,
    };
    let shown_id = info.tag.filter(|t| *t == "Selector").unwrap_or(&info.id);
    let mut s = match &info.name {
        Some(name) if name != shown_id => format!("{name} ({shown_id})"),
        _ => shown_id.to_string(),
    };
    // A name that already says the count (`… x2`) is not told it twice.
    let said = |n: &str| {
        info.name.as_deref().is_some_and(|name| {
            name.split(' ')
                .any(|w| w == format!("x{n}") || w == format!("×{n}"))
        })
    };
    let params = params.filter(|p| !(info.id == "Repeat" && said(p.trim_start_matches('×'))));
    if let Some(p) = params {
        s.push(' ');
        s.push_str(&p);
    }
    // Pre/post conditions decide whether and how the node runs: show them.
    for key in crate::bt::schema::SCRIPT_ATTRS {
        if let Some(code) = info.port(key) {
            s.push_str(&format!(" {key}[{code}]"));
        }
    }
    s
}

pub fn counter_text(c: Counter, running: bool) -> String {
    let total = if c.total < 0 {
        "∞".to_string()
    } else {
        c.total.to_string()
    };
    match (c.kind, running) {
        (CounterKind::Retry, true) => format!("attempt {}/{total}", c.done + 1),
        (CounterKind::Retry, false) => format!("{} of {total} attempts failed", c.done),
        (CounterKind::Repeat, true) => format!("cycle {}/{total}", c.done + 1),
        (CounterKind::Repeat, false) => format!("{} of {total} cycles done", c.done),
    }
}

/// One line per node, depth-first, with box-drawing guides.
pub fn render(infos: &[NodeInfo], marks: Option<&Marks>) -> Vec<String> {
    let mut lines = Vec::with_capacity(infos.len());
    if infos.is_empty() {
        return lines;
    }
    // Iterative walk: (uid, guide prefix, is_last)
    let mut stack: Vec<(u32, String, bool, bool)> = vec![(infos[0].uid, String::new(), true, true)];
    while let Some((uid, prefix, last, is_root)) = stack.pop() {
        let Some(info) = infos.get(uid as usize - 1) else {
            continue;
        };
        let mut line = prefix.clone();
        if !is_root {
            line.push_str(if last { "└─ " } else { "├─ " });
        }
        line.push_str(glyph(info));
        line.push(' ');
        line.push_str(&label(info));
        if let Some(m) = marks.map(|m| m.get(uid)) {
            // While it runs, its counter as it is; after, the last value it
            // reached rather than BT.CPP's reset.
            let counter = match (m.status, m.counter, m.reached) {
                (Status::Running, c, _) => c,
                (_, Some(c), Some(r)) if c.done == 0 => Some(r),
                (_, c, _) => c,
            };
            if let Some(c) = counter {
                line.push_str("  [");
                line.push_str(&counter_text(c, m.status == Status::Running));
                line.push(']');
            }
            if m.status != Status::Idle {
                line.push_str("  ");
                line.push_str(status_mark(m.status));
            } else if m.halted {
                line.push_str("  ◌ halted");
            } else if let Some(was) = m.last {
                line.push_str("  (was ");
                line.push_str(was.as_str());
                line.push(')');
            }
        }
        lines.push(line);
        let child_prefix = if is_root {
            String::new()
        } else {
            format!("{prefix}{}", if last { "   " } else { "│  " })
        };
        let n = info.children.len();
        for (k, &c) in info.children.iter().enumerate().rev() {
            stack.push((c, child_prefix.clone(), k + 1 == n, false));
        }
    }
    lines
}

#[cfg(test)]
mod counter_tests {
    use super::*;
    use crate::bt::engine::Category;

    fn node(uid: u32, id: &str, parent: Option<u32>, children: Vec<u32>) -> NodeInfo {
        NodeInfo {
            uid,
            id: id.into(),
            tag: None,
            name: None,
            category: if children.is_empty() {
                Category::Action
            } else {
                Category::Decorator
            },
            parent,
            children,
            depth: u32::from(parent.is_some()),
            span: Default::default(),
            ports: vec![("num_cycles".into(), "2".into())],
        }
    }

    #[test]
    fn a_finished_run_shows_the_counter_it_reached_not_the_reset() {
        let infos = vec![
            node(1, "Repeat", None, vec![2]),
            node(2, "Act", Some(1), vec![]),
        ];
        let mut marks = Marks::new(2);
        let counter = |done| NodeEvent::Counter {
            uid: 1,
            id: "Repeat".into(),
            counter: Counter {
                kind: CounterKind::Repeat,
                done,
                total: 2,
            },
        };
        let to = |to| NodeEvent::Transition {
            uid: 1,
            id: "Repeat".into(),
            from: Status::Idle,
            to,
        };
        marks.apply(&to(Status::Running));
        marks.apply(&counter(1));
        assert!(render(&infos, Some(&marks))[0].contains("[cycle 2/2]"));
        marks.apply(&counter(2));
        marks.apply(&counter(0));
        // Running again (an outer loop): the reset counter, as it is.
        assert!(render(&infos, Some(&marks))[0].contains("[cycle 1/2]"));
        marks.apply(&to(Status::Success));
        marks.apply(&to(Status::Idle));
        let line = &render(&infos, Some(&marks))[0];
        assert!(
            line.contains("[2 of 2 cycles done]") && line.contains("(was SUCCESS)"),
            "{line}"
        );
    }
}
