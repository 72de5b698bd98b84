//! The execution panel: the running action, its policy and instruction, the
//! budget countdown, the loop's rate and jitter, the last verdict, the tally.

use super::super::robot::Robot;
use super::super::state::App;
use super::fit;
use crate::bt::engine::Category;
use ratatui::layout::Rect;
use ratatui::widgets::{Block, Borders, Paragraph, Wrap};
use ratatui::Frame;

/// The panel's lines `width` wide: its first line the robot's state (as the
/// top line has it), then the action, the clock, the last verdict and the
/// tally, whose counts keep their column while a long name is cut.
pub fn lines(app: &App, width: usize) -> Vec<String> {
    let e = &app.exec;
    let robot = Robot::of(app);
    let moving = matches!(robot, Robot::Moving(_));
    let mut out = Vec::new();
    if !(moving && e.action.is_some()) {
        out.push(robot.long());
    }
    if let Some(by) = &e.hooks_by {
        out.push(format!(
            "⚠ {by} hooks on: it may hold the tree and replace results"
        ));
    }
    match &e.action {
        Some(a) => {
            let left = (a.budget_s - (now_t(app, moving) - a.started_t)).clamp(0.0, a.budget_s);
            let mut s = format!(
                "{}{} via {}",
                if moving { "▶ " } else { "  action: " },
                a.name,
                a.policy
            );
            let of = |n: i32| if n < 0 { "∞".into() } else { n.to_string() };
            if let Some((k, n)) = a.attempt {
                s += &format!(" · attempt {k}/{}", of(n));
            }
            if let Some((k, n)) = a.cycle {
                s += &format!(" · cycle {k}/{}", of(n));
            }
            out.push(s);
            out.push(format!(
                "  {} · budget {left:.1} s left of {:.0} s",
                a.id, a.budget_s
            ));
            if !a.instruction.is_empty() && a.instruction != a.name {
                out.push(format!("  told: \"{}\"", a.instruction));
            }
        }
        None => match (e.status, &robot) {
            (_, Robot::SafeStopped(_)) => {
                out.push("run stopped by the operator: the session is resumable".into())
            }
            (Some(s), Robot::Idle) => out.push(format!("run ended: {s}")),
            _ => {}
        },
    }
    out.push(clock(app));
    if let Some((id, verdict, reason, checker)) = &e.last_verdict {
        out.push(format!("? {id}: {verdict} ({reason}) [{checker}]"));
    }
    out.extend(tally(app, width));
    out
}

/// The run's time as of the last tick: the last event's, moved on by the
/// clock while the robot moves (a run's events may be seconds apart).
fn now_t(app: &App, moving: bool) -> f64 {
    let e = &app.exec;
    let rate = match app.time_scale {
        Some(s) if s > 0.0 => s,
        _ => app.speed,
    };
    if !moving || rate <= 0.0 {
        return e.t;
    }
    e.t + app.since(e.t_seen).as_secs_f64() * rate
}

/// The run's time; the loop's rate and jitter in real time only (on the
/// simulated clock they say nothing).
fn clock(app: &App) -> String {
    let e = &app.exec;
    match app.time_scale {
        Some(s) if s > 0.0 => format!(
            "t {:.2} s · loop {} · jitter p99 {}",
            e.t,
            e.rate_hz.map_or("–".into(), |r| format!("{r:.1} Hz")),
            e.jitter_p99_ms.map_or("–".into(), |j| format!("{j:.2} ms"))
        ),
        _ => format!("t {:.2} s (simulated clock)", e.t),
    }
}

/// This run's verdicts: the sum, then per condition (the most failed first),
/// the counts in a column of their own at the right.
fn tally(app: &App, width: usize) -> Vec<String> {
    let e = &app.exec;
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
    let mut out = vec![format!("conditions this run: {ok} held, {failed} did not")];
    let mut per = verdicts;
    per.sort_by_key(|(uid, ok, f)| (std::cmp::Reverse(*f), std::cmp::Reverse(*ok), *uid));
    for (uid, ok, f) in per.into_iter().take(4) {
        let name = app
            .tree
            .nodes
            .get((uid as usize).wrapping_sub(1))
            .map_or_else(|| format!("uid {uid}"), |n| n.display_name().to_string());
        let counts = format!("{ok:>3} ✔ {f:>3} ✘");
        let room = width.saturating_sub(counts.chars().count() + 3);
        out.push(format!("  {:<room$} {counts}", fit(&name, room)));
    }
    out
}

/// The rows the panel needs `width` columns wide (its borders included):
/// enough for its tally.
pub fn height(app: &App, width: u16) -> u16 {
    let inner = width.saturating_sub(2).max(1) as usize;
    let rows: usize = lines(app, inner)
        .iter()
        .map(|l| l.chars().count().div_ceil(inner).max(1))
        .sum();
    rows as u16 + 2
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
        Paragraph::new(lines(app, inner.width as usize).join("\n")).wrap(Wrap { trim: false }),
        inner,
    );
}
