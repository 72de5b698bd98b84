//! The execution panel: the running action, its policy and instruction, the
//! budget countdown, the loop's rate and jitter, the last verdict, the tally.

use super::super::state::App;
use super::fit;
use crate::bt::engine::Category;
use ratatui::layout::Rect;
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

pub fn lines(app: &App, width: usize) -> Vec<String> {
    let e = &app.exec;
    let mut out = Vec::new();
    if let Some((id, by)) = &e.paused {
        out.push(format!(
            "⏸ paused at breakpoint by {by}: {id} (the robot holds)"
        ));
    }
    if let Some(by) = &e.hooks_by {
        out.push(format!(
            "⚠ {by} hooks on: it may hold the tree and replace results"
        ));
    }
    match &e.action {
        Some(a) => {
            let left = (a.budget_s - (e.t - a.started_t)).max(0.0);
            let mut s = format!("▶ {} via {}", a.name, a.policy);
            if let Some((k, n)) = a.attempt {
                s += &format!(
                    " · attempt {k}/{}",
                    if n < 0 { "∞".into() } else { n.to_string() }
                );
            }
            if let Some((k, n)) = a.cycle {
                s += &format!(
                    " · cycle {k}/{}",
                    if n < 0 { "∞".into() } else { n.to_string() }
                );
            }
            out.push(s);
            out.push(format!(
                "  {} · budget {left:.1} s of {:.0} s",
                a.id, a.budget_s
            ));
            if !a.instruction.is_empty() && a.instruction != a.name {
                out.push(format!("  told: \"{}\"", a.instruction));
            }
        }
        None => out.push(match (e.status, app.executing) {
            (Some(s), false) => format!("run ended: {s}"),
            _ if app.executing => "between actions".to_string(),
            _ => "not running".to_string(),
        }),
    }
    out.push(format!(
        "t {:.2} s · loop {} · jitter p99 {}",
        e.t,
        e.rate_hz.map_or("–".into(), |r| format!("{r:.1} Hz")),
        e.jitter_p99_ms.map_or("–".into(), |j| format!("{j:.2} ms"))
    ));
    if let Some((id, verdict, reason, checker)) = &e.last_verdict {
        out.push(format!("? {id}: {verdict} ({reason}) [{checker}]"));
    }
    // Conditions only: their tallies are verdicts (an alert's is not).
    let is_condition = |uid: u32| {
        app.tree
            .nodes
            .get((uid as usize).wrapping_sub(1))
            .is_some_and(|n| n.category == Category::Condition)
    };
    let verdicts: Vec<(u32, u32, u32)> = e
        .tallies
        .nodes
        .iter()
        .filter(|(uid, _)| is_condition(**uid))
        .map(|(uid, t)| (*uid, t.successes, t.failures))
        .collect();
    let (ok, failed) = verdicts
        .iter()
        .fold((0, 0), |(a, b), (_, o, f)| (a + o, b + f));
    out.push(format!("conditions this run: {ok} held, {failed} did not"));
    // Per node, the most failed first.
    let mut per = verdicts;
    per.sort_by_key(|(uid, ok, f)| (std::cmp::Reverse(*f), std::cmp::Reverse(*ok), *uid));
    for (uid, ok, f) in per.into_iter().take(4) {
        let name = app
            .tree
            .nodes
            .get((uid as usize).wrapping_sub(1))
            .map_or_else(|| format!("uid {uid}"), |n| n.display_name().to_string());
        out.push(format!("  {name}: {ok} ✔ {f} ✘"));
    }
    out.into_iter().map(|l| fit(&l, width)).collect()
}

pub fn draw(f: &mut Frame, app: &App, area: Rect) {
    let block = Block::default().borders(Borders::ALL).title(format!(
        " execution{} ",
        app.exec
            .robot
            .as_deref()
            .map(|r| format!(" · {r}"))
            .unwrap_or_default()
    ));
    let inner = block.inner(area);
    f.render_widget(block, area);
    // Wrapped, not cut: the panel is narrow beside a wide tree.
    f.render_widget(
        Paragraph::new(lines(app, usize::MAX).join("\n")).wrap(Wrap { trim: false }),
        inner,
    );
}
