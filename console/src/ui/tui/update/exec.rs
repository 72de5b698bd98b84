//! The execution's events folded into the state: the run and its action,
//! the tree's marks, verdicts, the robot edge and the plugins, a monitor's
//! breakpoints and hooks, a failed step's repair. Alerts ring the bell.

use super::super::state::{ActionNow, Alert, App, View};
use super::Command;
use crate::bt::engine::NodeEvent;
use crate::bt::render::Marks;
use crate::exec::{ExecEvent, Stamped};
use crate::ui::nodes;

/// An engine event: the tree's marks, and a log line for each blackboard write
/// (so a script's decision is visible).
fn apply_node(app: &mut App, n: &NodeEvent) {
    if let Some(m) = &mut app.tree.marks {
        m.apply(n);
    }
    // While a repair is made, the round's trees are shown; the running one's
    // marks go on being kept for the swap.
    if let Some(m) = app
        .tree
        .before_repair
        .as_mut()
        .and_then(|b| b.marks.as_mut())
    {
        m.apply(n);
    }
    if let NodeEvent::BlackboardWrite {
        uid,
        id,
        key,
        value,
    } = n
    {
        let who = (*uid as usize)
            .checked_sub(1)
            .and_then(|i| app.tree.nodes.get(i))
            .map_or(id.as_str(), |i| i.display_name())
            .to_string();
        app.log_line(match value {
            Some(v) => format!("✎ {who}: {key} := {v}"),
            None => format!("✎ {who}: {key} unset"),
        });
    }
}

/// An alert: logged, listed until acknowledged, and a bell when enabled.
/// A result a monitor's hook gave: one alert per node and result, its count
/// kept up to date while it is not acknowledged (a hook may act every tick).
#[allow(clippy::too_many_arguments)]
fn replaced(
    app: &mut App,
    out: &mut Vec<Command>,
    uid: u32,
    id: &str,
    kind: crate::bt::engine::HookKind,
    status: crate::bt::engine::Status,
    by: &str,
    times: u32,
) {
    let n = app.exec.replaced.entry((uid, status)).or_insert(0);
    *n = n.saturating_add(times);
    let text = crate::ui::hooks::hook_applied(id, kind, status, by, *n);
    let key = crate::ui::hooks::hook_applied(id, kind, status, by, 1);
    match app
        .alerts
        .iter_mut()
        .rev()
        .find(|a| !a.acked && a.text.starts_with(&key))
    {
        Some(a) => a.text = text,
        None => alert(app, out, text),
    }
}

fn alert(app: &mut App, out: &mut Vec<Command>, text: String) {
    app.log_line(format!("ALERT {text}"));
    app.alerts.push(Alert { text, acked: false });
    if app.bell {
        out.push(Command::Bell);
    }
}

/// One event of the execution, at its time.
pub(super) fn apply(app: &mut App, s: &Stamped, out: &mut Vec<Command>) {
    app.exec.t = s.t;
    app.exec.t_seen = app.now;
    app.exec.tallies.observe(&s.event);
    match &s.event {
        ExecEvent::RunStarted { .. } => run_started(app, &s.event),
        ExecEvent::ActionStarted {
            uid,
            id,
            name,
            policy,
            attempt,
            cycle,
            budget_s,
            instruction,
        } => {
            app.exec.action = Some(ActionNow {
                uid: *uid,
                id: id.clone(),
                name: name.clone(),
                policy: policy.clone(),
                instruction: instruction.clone(),
                budget_s: *budget_s,
                started_t: s.t,
                attempt: *attempt,
                cycle: *cycle,
            });
            app.tree.running = Some(*uid);
        }
        ExecEvent::ActionEnded { uid, .. } => {
            if app.exec.action.as_ref().is_some_and(|a| a.uid == *uid) {
                app.exec.action = None;
            }
        }
        ExecEvent::Verdict {
            id,
            checker,
            verdict,
            reason,
            ..
        } => {
            app.exec.last_verdict = Some((
                id.clone(),
                verdict.to_string(),
                reason.clone(),
                checker.clone(),
            ));
        }
        ExecEvent::OperatorAlert { name, .. } => alert(app, out, format!("staff needed: {name}")),
        ExecEvent::PluginFault { error, .. } => alert(app, out, format!("plugin fault: {error}")),
        ExecEvent::Refused { .. }
        | ExecEvent::Clamped { .. }
        | ExecEvent::PolicyLate { .. }
        | ExecEvent::PluginStatus { .. } => apply_edge(app, &s.event, out),
        ExecEvent::Loop {
            rate_hz,
            jitter_p99_ms,
            ..
        } => {
            app.exec.rate_hz = Some(*rate_hz);
            app.exec.jitter_p99_ms = Some(*jitter_p99_ms);
        }
        ExecEvent::BreakpointHeld { .. }
        | ExecEvent::BreakpointReleased { .. }
        | ExecEvent::MonitorHooks { .. }
        | ExecEvent::HookSet { .. }
        | ExecEvent::HookRemoved { .. }
        | ExecEvent::HookApplied { .. } => apply_monitor(app, &s.event, out),
        ExecEvent::RecoveryStarted { .. } | ExecEvent::RunResumed { .. } => {
            apply_recovery(app, &s.event, out)
        }
        ExecEvent::Node(n) => apply_node(app, n),
        ExecEvent::Stopped { latency_ms } => {
            app.exec.stopped_ms = Some(*latency_ms);
            app.log_line(format!(
                "stopped: tree halted and robot safe-stopped {latency_ms:.1} ms after the request"
            ))
        }
        ExecEvent::Checkpoint { .. } | ExecEvent::StepDone { .. } => {}
        ExecEvent::RunEnded { status, .. } => {
            // A run that ends in a repair round (stopped at its prompt) ran
            // the tree before it.
            back_to_running(app);
            app.executing = false;
            app.exec.status = Some(*status);
            app.exec.action = None;
            app.tree.running = None;
        }
    }
}

/// A run's start: its tree (the stream's node table where there is no
/// planned one), its marks, its panel afresh, the tree view.
fn run_started(app: &mut App, e: &ExecEvent) {
    let ExecEvent::RunStarted {
        robot,
        time_scale,
        nodes,
        continues,
        ..
    } = e
    else {
        return;
    };
    // An `exec` stream has no planned tree: its node table stands in; a run
    // that goes on with a stopped one runs the tree it ran (repaired, perhaps).
    if app.tree.nodes.is_empty() || continues.is_some() {
        app.tree.nodes = nodes::infos(nodes);
    }
    if let Some(c) = continues {
        let again = match c.restarted.as_slice() {
            [] => String::new(),
            r => format!(
                " ({} starts again)",
                r.iter()
                    .map(|(_, id)| id.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        };
        app.log_line(format!(
            "the run goes on from {:.1} s, where it stopped; finished steps stay done{again}",
            c.stopped_at
        ));
    }
    app.executing = true;
    app.time_scale = Some(*time_scale);
    app.exec = Default::default();
    app.exec.robot = Some(robot.clone());
    app.tree.marks = Some(Marks::new(app.tree.nodes.len()));
    app.view = View::Tree;
}

/// A monitor's breakpoints and hooks: the pause, and an alert for each hook
/// set and each result it gave.
fn apply_monitor(app: &mut App, e: &ExecEvent, out: &mut Vec<Command>) {
    match e {
        ExecEvent::BreakpointHeld { id, by, .. } => {
            app.log_line(format!(
                "paused at breakpoint by {by}: {id}; the robot holds"
            ));
            app.exec.paused = Some((id.clone(), by.clone()));
        }
        ExecEvent::BreakpointReleased { by, why, .. } => {
            match why {
                None => app.log_line(format!("breakpoint released by {by}; the run goes on")),
                Some(why) => alert(app, out, format!("{by}'s breakpoint let go: {why}")),
            }
            app.exec.paused = None;
        }
        ExecEvent::MonitorHooks { by, hold_s } => {
            app.log_line(format!(
                "{by} may hold the tree at breakpoints (at most {hold_s:.0} s each) and replace node results: the operator allowed its hooks"
            ));
            app.exec.hooks_by = Some(by.clone());
        }
        ExecEvent::HookSet {
            id,
            kind,
            position,
            status,
            by,
            ..
        } => alert(
            app,
            out,
            crate::ui::hooks::hook_set(id, *kind, *position, *status, by),
        ),
        ExecEvent::HookRemoved {
            id, kind, why, by, ..
        } => app.log_line(format!(
            "{by}'s {} on {id} removed: {why}",
            crate::ui::hooks::hook_kind(*kind)
        )),
        ExecEvent::HookApplied {
            uid,
            id,
            kind,
            status,
            by,
            times,
        } => replaced(app, out, *uid, id, *kind, *status, by, *times),
        _ => {}
    }
}

/// What the robot edge and the plugins report: refusals, clamps, late
/// policies, instances that stopped or came back.
fn apply_edge(app: &mut App, e: &ExecEvent, out: &mut Vec<Command>) {
    match e {
        ExecEvent::Refused { id, reason, .. } => {
            alert(app, out, format!("robot edge refused {id}: {reason}"))
        }
        ExecEvent::Clamped {
            joint,
            wanted,
            sent,
            why,
            ..
        } => app.log_line(format!(
            "robot edge: {joint} {wanted:.3} clamped to {sent:.3} ({why})"
        )),
        ExecEvent::PolicyLate { policy, held, .. } => app.log_line(format!(
            "policy '{policy}' late: the robot held {held} periods"
        )),
        ExecEvent::PluginStatus {
            instance,
            state,
            reason,
            ..
        } => {
            let line = format!("{instance} {state:?}: {reason}").to_lowercase();
            app.plugins.push(line.clone());
            alert(app, out, line);
        }
        _ => {}
    }
}

/// A failed step's repair: the alert while the robot holds, and the new tree
/// (its uids from then on) when the run goes on with it.
fn apply_recovery(app: &mut App, e: &ExecEvent, out: &mut Vec<Command>) {
    match e {
        ExecEvent::RecoveryStarted { failure } => {
            alert(
                app,
                out,
                format!(
                    "{}: a repair was asked for at {}",
                    failure.summary(),
                    failure.path
                ),
            );
            app.exec.paused = Some((failure.path.clone(), "recovery".into()));
            app.tree.before_repair = Some(super::super::state::Shown {
                version: app.tree.version,
                nodes: app.tree.nodes.clone(),
                marks: app.tree.marks.clone(),
                changed: app.tree.changed.clone(),
            });
        }
        ExecEvent::RunResumed {
            at,
            replaced,
            nodes,
            note,
            version,
            ..
        } => {
            app.exec.paused = None;
            let before = app.tree.before_repair.take();
            if replaced.is_some() && !nodes.is_empty() {
                // The repaired tree: its uids from here on; its new lines
                // marked against the tree that ran before. The round's last
                // tree (read from its document, with its ports) is kept when
                // it is the one the run resumed with.
                let same = app.tree.nodes.len() == nodes.len()
                    && app
                        .tree
                        .nodes
                        .iter()
                        .zip(nodes)
                        .all(|(n, r)| n.uid == r.uid && n.id == r.id && n.name == r.name);
                if !same {
                    app.tree.nodes = nodes::infos(nodes);
                }
                if *version > 0 {
                    app.tree.version = *version;
                }
                let replaced = replaced.unwrap_or_default();
                let map = carry(app, before.as_ref(), replaced);
                app.tree.changed = before.as_ref().map_or_else(Default::default, |b| {
                    added(&b.nodes, replaced, &app.tree.nodes, &map, at.uid)
                });
                app.log_line(format!(
                    "repaired (tree v{version}): the run goes on at {}",
                    at.path
                ));
            } else {
                // The run goes on with the tree it had: the round's proposals
                // leave the view.
                app.tree.before_repair = before;
                back_to_running(app);
                let why = note.as_deref().unwrap_or("no repair");
                app.log_line(format!("{why}; the run goes on at {}", at.path));
            }
        }
        _ => {}
    }
}

/// No repair went in (none offered, or the operator kept none and the run
/// goes on or stops): the round's trees leave the view and the running tree
/// comes back, with its statuses (kept for it the while).
pub(super) fn back_to_running(app: &mut App) {
    if let Some(b) = app.tree.before_repair.take() {
        app.tree.version = b.version;
        app.tree.nodes = b.nodes;
        app.tree.marks = b.marks;
        app.tree.changed = b.changed;
    }
}

/// The subtree at `uid` in a table (it first, its descendants after it).
fn subtree(nodes: &[crate::bt::engine::NodeInfo], uid: u32) -> &[crate::bt::engine::NodeInfo] {
    let Some(i) = nodes.iter().position(|n| n.uid == uid) else {
        return &[];
    };
    let depth = nodes[i].depth;
    let end = nodes[i + 1..]
        .iter()
        .position(|n| n.depth <= depth)
        .map_or(nodes.len(), |k| i + 1 + k);
    &nodes[i..end]
}

/// The nodes a kept repair added, as its diff counted them
/// (`recovery::diff`, by meaning: `Selector` ≡ `Fallback`, names, ports): the
/// replaced subtree against the nodes that took its place (those the swap
/// carried nothing to; the subtree at the resume point when the map is
/// empty). Nodes outside the repair are never new.
fn added(
    before: &[crate::bt::engine::NodeInfo],
    replaced: u32,
    now: &[crate::bt::engine::NodeInfo],
    map: &[(u32, u32)],
    at: u32,
) -> std::collections::BTreeSet<u32> {
    use crate::session::recovery::diff::{diff_nodes, Side};
    let new: Vec<_> = if map.is_empty() {
        subtree(now, at).to_vec()
    } else {
        let carried: std::collections::BTreeSet<u32> = map.iter().map(|m| m.1).collect();
        now.iter()
            .filter(|n| !carried.contains(&n.uid))
            .cloned()
            .collect()
    };
    diff_nodes(subtree(before, replaced), &new)
        .lines
        .into_iter()
        .filter(|l| l.side == Side::Added)
        .map(|l| l.uid)
        .collect()
}

/// A swap's new tree takes over the marks and tallies of every node outside
/// the replaced subtree (`replaced`, an old uid), in its new uids; the
/// replacement starts afresh. The engine's carried statuses follow as events.
/// Returns the uid map (old, new).
fn carry(
    app: &mut App,
    before: Option<&super::super::state::Shown>,
    replaced: u32,
) -> Vec<(u32, u32)> {
    let mut marks = Marks::new(app.tree.nodes.len());
    let map = before.map_or_else(Vec::new, |b| {
        nodes::carried(&b.nodes, &app.tree.nodes, replaced)
    });
    if let Some(old) = before.and_then(|b| b.marks.as_ref()) {
        for &(from, to) in &map {
            if let Some(slot) = (to as usize)
                .checked_sub(1)
                .and_then(|i| marks.0.get_mut(i))
            {
                *slot = old.get(from);
            }
        }
    }
    app.tree.marks = Some(marks);
    let tallies = std::mem::take(&mut app.exec.tallies.nodes);
    app.exec.tallies.nodes = map
        .iter()
        .filter_map(|(from, to)| Some((*to, *tallies.get(from)?)))
        .collect();
    map
}
