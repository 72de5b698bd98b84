//! The watch screen's key bar (never cut: the least needed keys go first)
//! and its keys behind `?`.

use super::state::{Confirm, Watch};
use crate::ui::tui::views::help::{fit_bar, kept, state, Item, Keys, Rank};

fn key(text: &str, rank: u16) -> Item {
    Item {
        text: text.into(),
        rank: Rank::Drop(rank),
    }
}

fn node(w: &Watch, uid: u32) -> String {
    w.live.tree.node(uid).map_or(format!("uid {uid}"), |n| {
        format!("‘{}’ (uid {uid})", n.display_name())
    })
}

pub fn text(w: &Watch, width: usize) -> String {
    match w.confirm {
        Some(Confirm::Choose(uid)) => {
            return fit_bar(
                vec![
                    vec![state(format!("replace the result of {}:", node(w, uid)))],
                    vec![
                        kept("s SUCCESS"),
                        kept("f FAILURE"),
                        kept("k SKIPPED"),
                        kept("Esc no"),
                    ],
                ],
                width,
            )
        }
        Some(Confirm::Replace(uid, to)) => {
            return fit_bar(
                vec![
                    vec![state(format!(
                        "replace {}'s result with {}?",
                        node(w, uid),
                        to.as_str()
                    ))],
                    vec![kept("y yes"), kept("any other key no")],
                ],
                width,
            )
        }
        None => {}
    }
    let mut status = Vec::new();
    if let Some(q) = &w.search.typing {
        let n = w.hits().len();
        status.push(state(format!(
            "/{q}▏ {n} match{}",
            if n == 1 { "" } else { "es" }
        )));
        status.push(kept("Enter go"));
        status.push(kept("Esc cancel"));
    } else if let Some(note) = w.note.as_ref().or(w.notice.as_ref()) {
        status.push(state(note.clone()));
    } else if !w.search.query.is_empty() {
        let hits = w.hits();
        let here = w
            .selected_uid()
            .and_then(|u| hits.iter().position(|h| *h == u))
            .map_or("–".to_string(), |k| (k + 1).to_string());
        status.push(state(format!(
            "/{} {here} of {}",
            w.search.query,
            hits.len()
        )));
        status.push(key("n N next prev", 1));
        status.push(key("Esc ends", 2));
    }
    let mut keys = Vec::new();
    if w.place.is_some() {
        keys.extend([key("← → step", 3), key("space play", 4), key("p speed", 6)]);
        keys.extend([
            key("[ ] ±1 s", 8),
            key("{ } ±10 s", 12),
            key("Home End", 13),
        ]);
    }
    if w.remote {
        keys.extend([
            key("b a break", 5),
            key("c continue", 7),
            key("R replace", 10),
        ]);
    }
    keys.extend([key("z fold", 9), key("/ search", 11), key("Tab pane", 14)]);
    keys.extend([key("Z fold all", 15), key("f filter", 16)]);
    fit_bar(
        vec![vec![kept("? keys"), kept("q quit")], status, keys],
        width,
    )
}

const TREE: Keys = &[
    ("↑ ↓  j k", "select a node"),
    ("PgUp PgDn  g G", "a page; the first, the last node"),
    ("z", "fold or unfold the selected node"),
    ("Z", "fold every SubTree, or unfold them all"),
    (
        "/  n N  Esc",
        "search names, IDs, paths; next, previous; end",
    ),
    (
        "Tab",
        "next pane: running, transitions, (blackboard, hooks)",
    ),
    ("J K", "scroll the pane"),
    ("f", "transitions: the selected node's only, or all"),
    ("? q", "these keys; quit (hooks set here are removed)"),
];

const TIMELINE: Keys = &[
    ("← →", "step back, forward one transition"),
    ("[ ]  { }", "jump back, forward 1 s; 10 s"),
    ("Home End", "to the start, to the end"),
    ("space", "play or pause"),
    ("p", "speed: 1×, 4×, max"),
];

const REMOTE: Keys = &[
    ("e  r", "blackboard: expand or collapse; fetch again"),
    ("b a", "breakpoint before, after the selected node"),
    ("c  C", "continue the held node; continue all"),
    ("x", "remove the selected node's hooks"),
    ("R", "replace its result: s f k, then y"),
];

pub fn sections(w: &Watch) -> Vec<(&'static str, Keys)> {
    let mut out = vec![("watch", TREE)];
    if w.place.is_some() {
        out.push(("timeline", TIMELINE));
    }
    if w.remote {
        out.push(("executor", REMOTE));
    }
    out
}
