//! The console's logic without a terminal: an event or a key changes the state
//! and may give commands (a reply to the session, a stop, a bell, quit). Pure:
//! no I/O, no clock, so tests drive it directly.

use super::editor::Editor;
use super::operator::{Reply, Request};
use super::sessions::Choice;
use super::state::{ActionNow, Alert, App, Part, Prompt, QuestionRow, TurnRows, View};
use crate::bt::engine::NodeEvent;
use crate::bt::render::Marks;
use crate::dialogue::run::Decision;
use crate::dialogue::DialogueEvent;
use crate::exec::{ExecEvent, Stamped};
use crate::session::{Event, SessionEvent};
use crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// A run's node table as the tree view's nodes (names, kinds, nesting; no ports),
/// when the rows are in uid order with each parent before its children; else none.
fn nodes_of(rows: &[crate::exec::events::NodeRow]) -> Vec<crate::bt::engine::NodeInfo> {
    let mut out: Vec<crate::bt::engine::NodeInfo> = Vec::with_capacity(rows.len());
    for (k, r) in rows.iter().enumerate() {
        let parent = r.parent.and_then(|p| (p as usize).checked_sub(1));
        if r.uid as usize != k + 1 || parent.is_some_and(|p| p >= k) || (k > 0) != parent.is_some()
        {
            return Vec::new();
        }
        let depth = parent.map_or(0, |p| out[p].depth + 1);
        if let Some(p) = parent {
            out[p].children.push(r.uid);
        }
        out.push(crate::bt::engine::NodeInfo {
            uid: r.uid,
            id: r.id.clone(),
            tag: None,
            name: r.name.clone(),
            category: r.kind,
            parent: r.parent,
            children: Vec::new(),
            depth,
            span: crate::bt::Span::new(r.line, 1),
            ports: Vec::new(),
        });
    }
    out
}

/// An engine event: the tree's marks, and a log line for each blackboard write
/// (so a script's decision is visible).
fn apply_node(app: &mut App, n: &NodeEvent) {
    if let Some(m) = &mut app.tree.marks {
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

/// Everything that changes the console, from any of its sources: one stream
/// into [`update`], for a live session, a recording under review and the
/// sessions browser alike.
#[derive(Debug, Clone)]
pub enum AppEvent {
    Key(KeyEvent),
    Paste(String),
    /// The terminal changed size.
    Resize,
    /// An event of the session's stream (live, or the recording's next one).
    Session(Event),
    /// The session asks the operator (the loop keeps the reply's channel).
    Request(Request),
    /// The slow tick: the log's new lines, the display queue's drops so far,
    /// and (live) the model calls under way.
    Tick {
        log: Vec<String>,
        dropped: u64,
        calls: Option<Vec<crate::session::CallView>>,
    },
    /// The session ended, with the bar's closing line.
    End(String),
    /// The terminal went away or a signal came: stop and leave.
    Gone,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// The operator's reply to the pending request.
    Reply(Reply),
    /// One of the turn's questions answered (recorded at once; the prompt stays).
    Answered(usize, String),
    /// Halt the tree and safe-stop the robot; cancel the dialogue.
    Stop,
    Bell,
    Quit,
    /// Review: show the recording's next `n` events.
    Step(usize),
    /// Browser: open this session.
    Open(Choice),
    /// Watch the simulated run at this speed (0: max).
    Speed(f64),
}

/// Events a playing review shows per tick (100 a second).
pub const PLAY: usize = 10;

/// The console's one state change: whatever happened, the state it leaves and
/// what the loop must do (reply, stop, ring, quit, step, open).
pub fn update(app: &mut App, e: AppEvent) -> Vec<Command> {
    match e {
        AppEvent::Key(k) if app.browse.is_some() => browse_key(app, k),
        AppEvent::Key(k) if app.review.is_some() => review_key_event(app, k),
        AppEvent::Key(k) => key(app, k),
        AppEvent::Paste(text) => {
            paste(app, &text);
            Vec::new()
        }
        AppEvent::Resize => {
            app.dirty = true;
            Vec::new()
        }
        AppEvent::Session(e) => {
            let out = apply(app, &e);
            if let Some((at, n, playing)) = &mut app.review {
                *at += 1;
                if *at >= *n {
                    *playing = false;
                }
            }
            out
        }
        AppEvent::Request(r) => {
            match &r {
                Request::Answers { .. } | Request::Confirm { .. } => app.view = View::Dialogue,
                // The tree is what is being judged.
                Request::ReviewTree { .. } => app.view = View::Tree,
                // The tree the run that did not end ran, as it left it.
                Request::Restart(run) => {
                    if let Some((version, xml, file)) = &run.tree {
                        set_tree(app, *version, xml, file);
                    }
                    app.view = View::Tree;
                }
                _ => {}
            }
            app.prompt = Some(Prompt::from_request(r));
            app.dirty = true;
            Vec::new()
        }
        AppEvent::Tick {
            log,
            dropped,
            calls,
        } => {
            app.dirty |= !log.is_empty();
            if let Some(calls) = calls {
                // Shown to a tenth of a second: redraw when that moves.
                app.dirty |= !calls.is_empty() || !app.calls.is_empty();
                app.calls = calls;
            }
            app.dirty |= app.asking.is_some();
            for l in log {
                app.log_line(l);
            }
            if app.dropped != dropped {
                app.dropped = dropped;
                app.dirty = true;
            }
            match app.review {
                Some((_, _, true)) => vec![Command::Step(PLAY)],
                _ => Vec::new(),
            }
        }
        AppEvent::End(line) => {
            app.finished = Some(line);
            app.dirty = true;
            Vec::new()
        }
        AppEvent::Gone => vec![Command::Stop, Command::Quit],
    }
}

/// A recording's keys: step, play, jump to the end; views, folds and
/// scrolling as in a live session, never a reply.
fn review_key_event(app: &mut App, k: KeyEvent) -> Vec<Command> {
    let Some((at, n, playing)) = &mut app.review else {
        return Vec::new();
    };
    app.dirty = true;
    match k.code {
        KeyCode::Char('q') | KeyCode::Esc => vec![Command::Quit],
        KeyCode::Char(' ') | KeyCode::Char('n') => vec![Command::Step(1)],
        KeyCode::Char('p') => {
            *playing = !*playing;
            Vec::new()
        }
        KeyCode::Char('G') => vec![Command::Step(n.saturating_sub(*at))],
        _ => {
            let cmds = key(app, k);
            app.confirm_quit = false;
            if cmds.contains(&Command::Quit) {
                vec![Command::Quit]
            } else {
                Vec::new()
            }
        }
    }
}

/// The sessions browser's keys.
fn browse_key(app: &mut App, k: KeyEvent) -> Vec<Command> {
    let Some(b) = &mut app.browse else {
        return Vec::new();
    };
    app.dirty = true;
    if ctrl(&k, 'c') {
        return vec![Command::Quit];
    }
    let (selected, choice, quit) = super::sessions::key(k.code, &b.rows, b.selected);
    b.selected = selected;
    match (choice, quit) {
        (_, true) => vec![Command::Quit],
        (Some(c), _) => vec![Command::Open(c)],
        (None, false) => Vec::new(),
    }
}

fn turn_mut(app: &mut App, turn: u32) -> &mut TurnRows {
    let i = match app.turns.iter().position(|t| t.turn == turn) {
        Some(i) => i,
        None => {
            app.turns.push(TurnRows {
                turn,
                ..TurnRows::default()
            });
            app.turns.len() - 1
        }
    };
    &mut app.turns[i]
}

fn row_mut<'a>(app: &'a mut App, turn: u32, label: &str) -> Option<&'a mut QuestionRow> {
    turn_mut(app, turn)
        .rows
        .iter_mut()
        .find(|r| r.label == label)
}

/// Labels of the tree's nodes in order, for "what changed" between versions.
fn labels(nodes: &[crate::bt::engine::NodeInfo]) -> Vec<(u32, String)> {
    nodes
        .iter()
        .map(|n| {
            (
                n.uid,
                format!("{}|{}", n.depth, crate::bt::render::label(n)),
            )
        })
        .collect()
}

/// The uids of `nodes` whose labels `before` does not have (none when there
/// is nothing before).
fn changed(
    before: &[crate::bt::engine::NodeInfo],
    nodes: &[crate::bt::engine::NodeInfo],
) -> std::collections::BTreeSet<u32> {
    if before.is_empty() {
        return Default::default();
    }
    let old: std::collections::BTreeSet<String> =
        labels(before).into_iter().map(|(_, l)| l).collect();
    labels(nodes)
        .into_iter()
        .filter(|(_, l)| !old.contains(l))
        .map(|(u, _)| u)
        .collect()
}

fn set_tree(app: &mut App, version: u32, xml: &str, file: &str) {
    match crate::bt::tree_nodes(xml, file) {
        Ok(nodes) => {
            let before = app
                .tree
                .before_repair
                .as_ref()
                .map_or(&app.tree.nodes, |b| &b.nodes);
            app.tree.changed = changed(before, &nodes);
            app.tree.version = version;
            app.tree.nodes = nodes;
            app.tree.marks = None;
            app.tree.folded.clear();
            app.tree.weak.clear();
            app.tree.p.clear();
        }
        Err(e) => app.log_line(format!("tree v{version} cannot be shown: {e}")),
    }
}

/// Applies one event of the session's stream. Returns a bell when an alert came.
pub fn apply(app: &mut App, e: &Event) -> Vec<Command> {
    app.dirty = true;
    let mut out = Vec::new();
    match e {
        Event::Stream(h) => app.session = h.session.clone(),
        Event::Warning(w) => app.log_line(format!("warning: {}", w.message)),
        Event::LlmStarted(c) => {
            if !app.calls.iter().any(|v| v.call == c.call) {
                app.calls.push(crate::session::CallView {
                    call: c.call,
                    model: c.model.clone(),
                    purpose: c.purpose.clone(),
                    elapsed: std::time::Duration::ZERO,
                    tokens: 0,
                    retries: 0,
                });
            }
        }
        Event::Llm(c) => {
            app.calls.retain(|v| v.call != c.call);
            llm_line(app, c);
        }
        Event::Plugin(p) => app.log_line(format!("{} {}: {}", p.plugin, p.kind, p.payload)),
        Event::DryRun(_) => {}
        Event::Session(s) => apply_session(app, s),
        Event::Dialogue(d) => apply_dialogue(app, d),
        Event::Exec(s) => apply_exec(app, s, &mut out),
    }
    out
}

/// A finished model call in the log: what, how long, its tokens and retries.
fn llm_line(app: &mut App, c: &crate::session::event::LlmCall) {
    let mut s = format!("llm {} {} {:.0} ms", c.model, c.purpose, c.latency_ms);
    if let Some(n) = c.completion_tokens {
        s += &format!(", {n} tokens");
    }
    if c.retries > 0 {
        s += &format!(", {} retries", c.retries);
    }
    if c.memoized {
        s += " (recorded)";
    }
    if let Some(e) = &c.error {
        s += &format!(": {e}");
    }
    app.log_line(s);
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

fn apply_session(app: &mut App, s: &SessionEvent) {
    match s {
        SessionEvent::SessionStatus {
            session, status, ..
        } => {
            app.session = Some(session.clone());
            app.status = Some(*status);
        }
        SessionEvent::Estimate {
            p,
            threshold,
            weak,
            nodes,
            ..
        } => {
            app.tree.estimate = Some((*p, *threshold));
            app.tree.weak = weak.iter().map(|w| (w.uid, w.p)).collect();
            app.tree.p = nodes.iter().copied().collect();
        }
        SessionEvent::TreeDecision {
            version, accepted, ..
        } => app.log_line(format!(
            "tree v{version} {}",
            if *accepted { "accepted" } else { "declined" }
        )),
        SessionEvent::Resumed {
            step, instruction, ..
        } => {
            if app.instruction.is_empty() {
                app.instruction = instruction.clone();
            }
            app.resumed = Some(step.clone());
            app.log_line(format!("resumed at the {step}"))
        }
        SessionEvent::Recording {
            run, kind, path, ..
        } => app.log_line(format!("run {} recorded in {path} ({kind})", run + 1)),
        SessionEvent::Plugins { plugins } => {
            for p in plugins {
                app.plugins.push(match (&p.refused, &p.name) {
                    (Some(why), _) => format!("refused  {}: {why}", p.file),
                    (None, name) => format!(
                        "loaded   {:<12} {:<8} {:<20} {}",
                        name.as_deref().unwrap_or_default(),
                        p.version.as_deref().unwrap_or_default(),
                        p.kinds.join(", "),
                        p.file
                    ),
                });
            }
        }
        SessionEvent::RecoveryDecided {
            round,
            decision,
            version,
            by,
            why,
        } => app.log_line(format!(
            "repair round {}: {decision} tree v{version} ({by}){}",
            round + 1,
            why.as_ref().map(|w| format!(": {w}")).unwrap_or_default()
        )),
        SessionEvent::ResumeDecided { choice, done } => app.log_line(match choice.as_str() {
            "continue" => format!("the run that did not end ({done}) goes on from its stop"),
            "restart" => {
                format!("the run that did not end ({done}) runs again from its first step")
            }
            _ => format!("the run that did not end ({done}) is left as it was"),
        }),
        SessionEvent::AcceptTree { .. }
        | SessionEvent::AskRestart { .. }
        | SessionEvent::AcceptRepair { .. } => {}
    }
}

fn apply_dialogue(app: &mut App, d: &DialogueEvent) {
    if !matches!(d, DialogueEvent::ExpertAsked { .. }) {
        app.asking = None;
    }
    match d {
        DialogueEvent::ExpertAsked {
            expert, questions, ..
        } => app.asking = Some((expert.clone(), questions.clone(), std::time::Instant::now())),
        DialogueEvent::Tree {
            version, xml, path, ..
        } => set_tree(app, *version, xml, path.as_deref().unwrap_or("tree.xml")),
        DialogueEvent::Question {
            turn, label, text, ..
        } => {
            let t = turn_mut(app, *turn);
            if !t.rows.iter().any(|r| r.label == *label) {
                t.rows.push(QuestionRow {
                    label: label.clone(),
                    text: text.clone(),
                    parts: Default::default(),
                    answer: None,
                });
            }
            app.open_turns = [*turn].into();
        }
        DialogueEvent::ExpertReplied {
            turn,
            expert,
            answered,
            abstained,
            dropped,
            failed,
        } => {
            if !app.experts.contains(expert) {
                app.experts.push(expert.clone());
            }
            let mut set = |label: &str, part: Part| {
                if let Some(r) = row_mut(app, *turn, label) {
                    r.parts.insert(expert.clone(), part);
                }
            };
            for l in answered {
                set(l, Part::Answered);
            }
            for l in abstained {
                set(
                    l,
                    if failed.is_some() {
                        Part::Failed
                    } else {
                        Part::Abstained
                    },
                );
            }
            for d in dropped {
                set(&d.label, Part::Dropped(d.why.clone()));
            }
            turn_mut(app, *turn).expert_calls += 1;
        }
        DialogueEvent::Answer {
            turn,
            label,
            by,
            text,
            status,
        } => {
            if let Some(r) = row_mut(app, *turn, label) {
                r.answer = Some((by.clone(), text.clone(), *status));
            }
            if by == "operator" && !app.history.contains(text) {
                app.history.push(text.clone());
            }
        }
        DialogueEvent::Turn {
            turn,
            rho,
            expert_calls,
            ..
        } => {
            let t = turn_mut(app, *turn);
            t.rho = Some(*rho);
            t.expert_calls = *expert_calls;
        }
        DialogueEvent::PlannerRepair {
            attempt, errors, ..
        } => app.log_line(format!(
            "planner repair {attempt}: {}",
            errors.first().map(String::as_str).unwrap_or_default()
        )),
        DialogueEvent::NeedOperator { .. }
        | DialogueEvent::Done { .. }
        | DialogueEvent::Proposed { .. }
        | DialogueEvent::OperatorPending { .. }
        | DialogueEvent::Ask { .. }
        | DialogueEvent::Confirm { .. } => {}
    }
}

fn apply_exec(app: &mut App, s: &Stamped, out: &mut Vec<Command>) {
    app.exec.t = s.t;
    app.exec.tallies.observe(&s.event);
    match &s.event {
        ExecEvent::RunStarted {
            robot,
            time_scale,
            nodes,
            continues,
            ..
        } => {
            // An `exec` stream has no planned tree: its node table stands in;
            // a run that goes on with a stopped one runs the tree it ran
            // (repaired, perhaps).
            if app.tree.nodes.is_empty() || continues.is_some() {
                app.tree.nodes = nodes_of(nodes);
            }
            if let Some(c) = continues {
                app.log_line(format!(
                    "the run goes on from {:.1} s, where it stopped; finished steps stay done{}",
                    c.stopped_at,
                    match c.restarted.as_slice() {
                        [] => String::new(),
                        r => format!(
                            " ({} starts again)",
                            r.iter()
                                .map(|(_, id)| id.as_str())
                                .collect::<Vec<_>>()
                                .join(", ")
                        ),
                    }
                ));
            }
            app.executing = true;
            app.time_scale = Some(*time_scale);
            app.exec = Default::default();
            app.exec.robot = Some(robot.clone());
            app.tree.marks = Some(Marks::new(app.tree.nodes.len()));
            app.view = View::Tree;
        }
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
        ExecEvent::Stopped { latency_ms } => app.log_line(format!(
            "stopped: tree halted and robot safe-stopped {latency_ms:.1} ms after the request"
        )),
        ExecEvent::Checkpoint { .. } | ExecEvent::StepDone { .. } => {}
        ExecEvent::RunEnded { status, .. } => {
            app.executing = false;
            app.exec.status = Some(*status);
            app.exec.action = None;
            app.tree.running = None;
        }
    }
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
                    "{}: the plan is being repaired at {} (the robot holds)",
                    failure.summary(),
                    failure.path
                ),
            );
            app.exec.paused = Some((failure.path.clone(), "recovery".into()));
            app.tree.before_repair = Some(super::state::Shown {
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
                    app.tree.nodes = nodes_of(nodes);
                }
                if *version > 0 {
                    app.tree.version = *version;
                }
                app.tree.changed = before
                    .as_ref()
                    .map_or_else(Default::default, |b| changed(&b.nodes, &app.tree.nodes));
                app.tree.marks = Some(Marks::new(app.tree.nodes.len()));
                app.exec.tallies = Default::default();
                app.log_line(format!(
                    "repaired (tree v{version}): the run goes on at {}",
                    at.path
                ));
            } else {
                // The run goes on with the tree it had: the round's proposals
                // leave the view.
                if let Some(b) = before {
                    app.tree.version = b.version;
                    app.tree.nodes = b.nodes;
                    app.tree.marks = b.marks;
                    app.tree.changed = b.changed;
                }
                let why = note.as_deref().unwrap_or("no repair");
                app.log_line(format!("{why}; the run goes on at {}", at.path));
            }
        }
        _ => {}
    }
}

fn ctrl(k: &KeyEvent, c: char) -> bool {
    k.modifiers.contains(KeyModifiers::CONTROL) && k.code == KeyCode::Char(c)
}

/// Keys every editor shares. Returns false when the key is not an editing key.
fn edit(e: &mut Editor, k: &KeyEvent, history: &[String]) -> bool {
    let alt = k.modifiers.contains(KeyModifiers::ALT);
    match k.code {
        KeyCode::Char('w') if ctrl(k, 'w') => e.delete_word(),
        KeyCode::Char('a') if ctrl(k, 'a') => e.home(),
        KeyCode::Char('e') if ctrl(k, 'e') => e.end(),
        // A line break: Ctrl-J or Alt-Enter (Shift-Enter needs the kitty protocol).
        KeyCode::Char('j') if ctrl(k, 'j') => e.insert('\n'),
        KeyCode::Enter if alt => e.insert('\n'),
        KeyCode::Char(c) if !k.modifiers.contains(KeyModifiers::CONTROL) => e.insert(c),
        KeyCode::Backspace if alt => e.delete_word(),
        KeyCode::Backspace => e.backspace(),
        KeyCode::Delete => e.delete(),
        KeyCode::Left if k.modifiers.contains(KeyModifiers::CONTROL) || alt => e.word_left(),
        KeyCode::Right if k.modifiers.contains(KeyModifiers::CONTROL) || alt => e.word_right(),
        KeyCode::Left => e.left(),
        KeyCode::Right => e.right(),
        KeyCode::Home => e.home(),
        KeyCode::End => e.end(),
        KeyCode::Up => e.history(history, true),
        KeyCode::Down => e.history(history, false),
        _ => return false,
    }
    true
}

/// Pasted text goes to the input that has focus.
pub fn paste(app: &mut App, text: &str) {
    app.dirty = true;
    match &mut app.prompt {
        Some(Prompt::Answers { editors, focus, .. }) => {
            if let Some(e) = editors.get_mut(*focus) {
                e.paste(text);
            }
        }
        Some(Prompt::Confirm {
            editing: Some(e), ..
        }) => e.paste(text),
        _ => {}
    }
}

/// A key. The stop key (Ctrl-S, or F12) works from every view and prompt.
pub fn key(app: &mut App, k: KeyEvent) -> Vec<Command> {
    app.dirty = true;
    if ctrl(&k, 's') || k.code == KeyCode::F(12) {
        app.stop_requested = true;
        app.log_line("stop requested by the operator".into());
        return vec![Command::Stop];
    }
    if ctrl(&k, 'c') {
        return quit(app);
    }
    if app.confirm_quit {
        app.confirm_quit = false;
        return match k.code {
            KeyCode::Char('y') => vec![Command::Stop, Command::Quit],
            _ => Vec::new(),
        };
    }
    if app.help {
        app.help = false;
        return Vec::new();
    }
    if let Some(cmds) = prompt_key(app, &k) {
        return cmds;
    }
    match k.code {
        KeyCode::Char('?') => app.help = true,
        KeyCode::Char('q') => return quit(app),
        KeyCode::Char(c @ '1'..='4') => app.view = View::ALL[c as usize - '1' as usize],
        KeyCode::Tab => {
            let i = View::ALL.iter().position(|v| *v == app.view).unwrap_or(0);
            app.view = View::ALL[(i + 1) % View::ALL.len()];
        }
        KeyCode::Char('!') => {
            for a in &mut app.alerts {
                a.acked = true;
            }
        }
        KeyCode::Char(c @ ('<' | '-' | '>' | '+')) => return speed(app, matches!(c, '>' | '+')),
        _ if app.view == View::Tree => tree_key(app, &k),
        _ if app.view == View::Dialogue => dialogue_key(app, &k),
        _ if app.view == View::Log => log_key(app, &k),
        _ => {}
    }
    Vec::new()
}

/// The speed keys: the next slower or faster pace for a simulated run; a run
/// on the wall clock keeps its time scale, and says so.
fn speed(app: &mut App, up: bool) -> Vec<Command> {
    if let Some(scale) = app.time_scale.filter(|s| *s > 0.0) {
        app.log_line(format!(
            "the run is on the wall clock (time scale {}): the speed keys pace simulated runs only",
            moa_plugin_api::diagnostics::number(scale)
        ));
        return Vec::new();
    }
    app.speed = crate::exec::watch::next_speed(app.speed, up);
    vec![Command::Speed(app.speed)]
}

fn quit(app: &mut App) -> Vec<Command> {
    if app.finished.is_some() {
        return vec![Command::Quit];
    }
    // A run in progress, or a question open: ask first.
    app.confirm_quit = true;
    Vec::new()
}

fn dialogue_key(app: &mut App, k: &KeyEvent) {
    let Some(last) = app.turns.last().map(|t| t.turn) else {
        return;
    };
    if k.code == KeyCode::Char('o') {
        // Open or fold every earlier turn.
        if app.open_turns.len() > 1 {
            app.open_turns = [last].into();
        } else {
            app.open_turns = app.turns.iter().map(|t| t.turn).collect();
        }
    }
}

/// Scrolling back through the log (by wrapped lines, roughly: a page is 10).
fn log_key(app: &mut App, k: &KeyEvent) {
    let most = app.log.len() * 4;
    app.log_scroll = match k.code {
        KeyCode::Up | KeyCode::Char('k') => app.log_scroll + 1,
        KeyCode::Down | KeyCode::Char('j') => app.log_scroll.saturating_sub(1),
        KeyCode::PageUp => app.log_scroll + 10,
        KeyCode::PageDown => app.log_scroll.saturating_sub(10),
        KeyCode::End => 0,
        KeyCode::Home => most,
        _ => return,
    }
    .min(most);
}

fn tree_key(app: &mut App, k: &KeyEvent) {
    if k.code == KeyCode::Char('z') {
        app.tree.zoom = !app.tree.zoom;
        return;
    }
    let n = app.tree.nodes.len();
    if n == 0 {
        return;
    }
    let t = &mut app.tree;
    match k.code {
        KeyCode::Down | KeyCode::Char('j') => {
            t.follow = false;
            t.selected = (t.selected + 1).min(n - 1);
        }
        KeyCode::Up | KeyCode::Char('k') => {
            t.follow = false;
            t.selected = t.selected.saturating_sub(1);
        }
        KeyCode::PageDown => {
            t.follow = false;
            t.selected = (t.selected + 10).min(n - 1);
        }
        KeyCode::PageUp => {
            t.follow = false;
            t.selected = t.selected.saturating_sub(10);
        }
        KeyCode::Char('f') => t.follow = !t.follow,
        KeyCode::Enter | KeyCode::Char(' ') => {
            if let Some(uid) = super::views::tree::visible(t).get(t.selected).copied() {
                if !t.folded.remove(&uid) {
                    t.folded.insert(uid);
                }
            }
        }
        _ => {}
    }
}

/// Keys while the operator is asked something; None when the key is not for it.
/// What a key did to the prompt it was typed into.
enum KeyOut {
    /// Not a key of this prompt.
    Unhandled,
    /// Taken; nothing to send.
    Taken,
    /// Taken, with these commands.
    Commands(Vec<Command>),
    /// The prompt is answered: it closes with these commands.
    Close(Vec<Command>),
    /// The prompt is answered with this reply.
    Reply(Reply),
    /// Look at the tree first.
    ShowTree,
}

fn prompt_key(app: &mut App, k: &KeyEvent) -> Option<Vec<Command>> {
    let history = app.history.clone();
    let out = match app.prompt.as_mut()? {
        Prompt::Answers {
            questions,
            editors,
            given,
            focus,
            refused,
            ..
        } => answers_key(
            AnswerInputs {
                questions,
                editors,
                given,
                focus,
                refused,
            },
            k,
            &history,
        ),
        Prompt::Confirm {
            proxies,
            decisions,
            focus,
            editing,
            ..
        } => confirm_key(proxies, decisions, focus, editing, k, &history),
        Prompt::Review { note, .. } => review_key(note, k, &history),
        Prompt::Repair { note, folded, .. } => repair_key(note, folded, k, &history),
        Prompt::AcceptTree(_) => match k.code {
            KeyCode::Char('y') => KeyOut::Reply(Reply::Yes(true)),
            KeyCode::Char('n') => KeyOut::Reply(Reply::Yes(false)),
            KeyCode::Char('t') => KeyOut::ShowTree,
            _ => KeyOut::Unhandled,
        },
        Prompt::Restart(run) => {
            use crate::session::operators::ResumeChoice;
            match k.code {
                KeyCode::Char('c') if run.cannot_continue.is_none() => {
                    KeyOut::Reply(Reply::Resume(ResumeChoice::Continue))
                }
                KeyCode::Char('r') => KeyOut::Reply(Reply::Resume(ResumeChoice::Restart)),
                KeyCode::Char('n') => KeyOut::Reply(Reply::Resume(ResumeChoice::Leave)),
                KeyCode::Char('t') => KeyOut::ShowTree,
                _ => KeyOut::Unhandled,
            }
        }
    };
    Some(match out {
        KeyOut::Unhandled => return None,
        KeyOut::Taken => Vec::new(),
        KeyOut::Commands(c) => c,
        KeyOut::Close(c) => {
            app.prompt = None;
            c
        }
        KeyOut::Reply(r) => {
            app.prompt = None;
            vec![Command::Reply(r)]
        }
        KeyOut::ShowTree => {
            app.view = View::Tree;
            Vec::new()
        }
    })
}

fn plain_enter(k: &KeyEvent) -> bool {
    k.code == KeyCode::Enter && !k.modifiers.contains(KeyModifiers::ALT)
}

/// The answers prompt's parts a key may change.
struct AnswerInputs<'a> {
    questions: &'a [crate::dialogue::Question],
    editors: &'a mut [Editor],
    given: &'a mut [Option<String>],
    focus: &'a mut usize,
    refused: &'a mut Option<String>,
}

/// The turn's questions: Enter records the focused answer (refused in one line
/// when it is outside what the question allows, the text kept) and moves to the
/// next open one; the last one closes the prompt with every answer. ↑↓ on a
/// question with choices steps through them.
fn answers_key(a: AnswerInputs<'_>, k: &KeyEvent, history: &[String]) -> KeyOut {
    let AnswerInputs {
        questions,
        editors,
        given,
        focus,
        refused,
    } = a;
    *refused = None;
    let allowed = questions.get(*focus).and_then(|q| q.allowed.as_ref());
    let choices = allowed.map_or(&[][..], |a| a.choices());
    match k.code {
        _ if plain_enter(k) => {
            let text = editors[*focus].text.trim().to_string();
            if text.is_empty() {
                return KeyOut::Taken;
            }
            if let Some(Err(why)) = allowed.map(|a| a.check(&text)) {
                *refused = Some(why);
                return KeyOut::Taken;
            }
            given[*focus] = Some(text.clone());
            let submitted = Command::Answered(*focus, text);
            match given.iter().position(Option::is_none) {
                Some(next) => {
                    *focus = next;
                    KeyOut::Commands(vec![submitted])
                }
                None => KeyOut::Close(vec![
                    submitted,
                    Command::Reply(Reply::Answers(given.to_vec())),
                ]),
            }
        }
        KeyCode::Tab | KeyCode::BackTab => {
            let n = editors.len();
            *focus = if k.code == KeyCode::Tab {
                (*focus + 1) % n
            } else {
                (*focus + n - 1) % n
            };
            KeyOut::Commands(Vec::new())
        }
        KeyCode::Up | KeyCode::Down if !choices.is_empty() => {
            let now = choices.iter().position(|c| *c == editors[*focus].text);
            let n = choices.len();
            let next = match (now, k.code == KeyCode::Down) {
                (None, true) => 0,
                (None, false) => n - 1,
                (Some(i), true) => (i + 1) % n,
                (Some(i), false) => (i + n - 1) % n,
            };
            editors[*focus] = Editor::with(&choices[next]);
            KeyOut::Commands(Vec::new())
        }
        KeyCode::Esc => KeyOut::Taken,
        _ if edit(&mut editors[*focus], k, history) => KeyOut::Commands(Vec::new()),
        _ => KeyOut::Unhandled,
    }
}

/// The proxy answers: accept, reject or edit each, then send all at once.
fn confirm_key(
    proxies: &[crate::dialogue::events::ProxyAnswer],
    decisions: &mut [Decision],
    focus: &mut usize,
    editing: &mut Option<Editor>,
    k: &KeyEvent,
    history: &[String],
) -> KeyOut {
    if let Some(e) = editing {
        match k.code {
            _ if plain_enter(k) => {
                let t = e.text.trim().to_string();
                if !t.is_empty() {
                    decisions[*focus] = Decision::Edit(t);
                }
                *editing = None;
            }
            KeyCode::Esc => *editing = None,
            _ => {
                edit(e, k, history);
            }
        }
        return KeyOut::Taken;
    }
    match k.code {
        KeyCode::Char('A') => {
            KeyOut::Reply(Reply::Decisions(vec![Decision::Accept; proxies.len()]))
        }
        KeyCode::Enter => KeyOut::Reply(Reply::Decisions(decisions.to_vec())),
        KeyCode::Down | KeyCode::Char('j') => {
            *focus = (*focus + 1).min(proxies.len().saturating_sub(1));
            KeyOut::Taken
        }
        KeyCode::Up | KeyCode::Char('k') => {
            *focus = focus.saturating_sub(1);
            KeyOut::Taken
        }
        KeyCode::Char('a') => {
            decisions[*focus] = Decision::Accept;
            KeyOut::Taken
        }
        KeyCode::Char('r') => {
            decisions[*focus] = Decision::Reject;
            KeyOut::Taken
        }
        KeyCode::Char('e') => {
            let current = match &decisions[*focus] {
                Decision::Edit(t) => t.clone(),
                _ => proxies[*focus].text.clone(),
            };
            *editing = Some(Editor::with(&current));
            KeyOut::Taken
        }
        _ => KeyOut::Unhandled,
    }
}

/// The finished tree: keep it (Enter), or ask for another round with a note.
fn review_key(note: &mut Option<Editor>, k: &KeyEvent, history: &[String]) -> KeyOut {
    match note {
        Some(e) => match k.code {
            _ if plain_enter(k) => {
                let t = e.text.trim().to_string();
                if t.is_empty() {
                    return KeyOut::Taken;
                }
                KeyOut::Reply(Reply::Note(Some(t)))
            }
            KeyCode::Esc => {
                *note = None;
                KeyOut::Taken
            }
            _ => {
                edit(e, k, history);
                KeyOut::Taken
            }
        },
        None => match k.code {
            KeyCode::Enter => KeyOut::Reply(Reply::Note(None)),
            KeyCode::Char('a') => {
                *note = Some(Editor::default());
                KeyOut::Taken
            }
            KeyCode::Char('t') => KeyOut::ShowTree,
            _ => KeyOut::Unhandled,
        },
    }
}

/// A repair: k keeps it, e opens a note for another round (Enter sends it,
/// Esc closes it), s stops the run, t folds the diff away and back.
fn repair_key(
    note: &mut Option<Editor>,
    folded: &mut bool,
    k: &KeyEvent,
    history: &[String],
) -> KeyOut {
    use crate::session::operators::RepairChoice;
    match note {
        Some(_) => match review_key(note, k, history) {
            KeyOut::Reply(Reply::Note(Some(t))) => {
                KeyOut::Reply(Reply::Repair(RepairChoice::Note(t)))
            }
            other => other,
        },
        None => match k.code {
            KeyCode::Char('k') => KeyOut::Reply(Reply::Repair(RepairChoice::Keep)),
            KeyCode::Char('s') => KeyOut::Reply(Reply::Repair(RepairChoice::Stop)),
            KeyCode::Char('e') => {
                *note = Some(Editor::default());
                KeyOut::Taken
            }
            // The tree in full while the robot holds, and back to the diff.
            KeyCode::Char('t') => {
                *folded = !*folded;
                KeyOut::ShowTree
            }
            _ => KeyOut::Unhandled,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialogue::events::{Dropped, ProxyAnswer};
    use crate::dialogue::{AnswerStatus, Question};

    fn press(code: KeyCode) -> KeyEvent {
        KeyEvent::new(code, KeyModifiers::NONE)
    }

    fn typed(app: &mut App, s: &str) {
        for c in s.chars() {
            key(app, press(KeyCode::Char(c)));
        }
    }

    fn q(label: &str) -> Question {
        Question::new(label, format!("question {label}"))
    }

    #[test]
    fn one_update_serves_a_live_session_a_review_and_the_browser() {
        // Live: a request opens its prompt on its view; the end is said; a
        // hang-up stops and quits.
        let mut app = App::new("smoothie", false, false);
        app.view = View::Tree;
        let r = Request::Answers {
            turn: 1,
            questions: vec![q("Q1")],
        };
        assert!(update(&mut app, AppEvent::Request(r)).is_empty());
        assert_eq!(app.view, View::Dialogue);
        assert!(matches!(app.prompt, Some(Prompt::Answers { .. })));
        update(
            &mut app,
            AppEvent::Tick {
                log: vec!["log: one".into()],
                dropped: 3,
                calls: None,
            },
        );
        assert_eq!(
            (app.log.back().map(String::as_str), app.dropped),
            (Some("log: one"), 3)
        );
        update(&mut app, AppEvent::End("run ended: SUCCESS".into()));
        assert_eq!(app.finished.as_deref(), Some("run ended: SUCCESS"));
        assert_eq!(
            update(&mut app, AppEvent::Gone),
            [Command::Stop, Command::Quit]
        );

        // Review: space steps, p plays (a tick steps a batch), the last event stops play.
        let mut app = App::new("recording", false, false);
        app.review = Some((0, 2, false));
        let space = AppEvent::Key(press(KeyCode::Char(' ')));
        assert_eq!(update(&mut app, space), [Command::Step(1)]);
        update(&mut app, AppEvent::Key(press(KeyCode::Char('p'))));
        let tick = || AppEvent::Tick {
            log: Vec::new(),
            dropped: 0,
            calls: None,
        };
        assert_eq!(update(&mut app, tick()), [Command::Step(PLAY)]);
        for _ in 0..2 {
            update(&mut app, AppEvent::Session(Event::warning(None, "w")));
        }
        assert_eq!(app.review, Some((2, 2, false)));
        assert!(update(&mut app, tick()).is_empty());
        assert_eq!(
            update(&mut app, AppEvent::Key(press(KeyCode::Char('q')))),
            [Command::Quit]
        );

        // Browse: move down, open, resume.
        let row = |id: &str| crate::session::SessionRow {
            id: id.into(),
            created: "0".into(),
            instruction: "i".into(),
            status: "executed".into(),
            rho: None,
            tree_path: None,
            config_path: None,
        };
        let mut app = App::new("", false, false);
        app.browse = Some(super::super::state::Browse {
            rows: vec![row("s2"), row("s1")],
            selected: 0,
        });
        update(&mut app, AppEvent::Key(press(KeyCode::Down)));
        assert_eq!(
            update(&mut app, AppEvent::Key(press(KeyCode::Enter))),
            [Command::Open(Choice::Review("s1".into()))]
        );
        assert_eq!(
            update(&mut app, AppEvent::Key(press(KeyCode::Char('r')))),
            [Command::Open(Choice::Resume("s1".into()))]
        );
    }

    #[test]
    fn the_cascade_table_shows_each_experts_part() {
        let mut app = App::new("Make a smoothie", false, false);
        for l in ["Q1", "Q2"] {
            apply(
                &mut app,
                &Event::Dialogue(DialogueEvent::Question {
                    turn: 1,
                    label: l.into(),
                    text: format!("question {l}"),
                    allowed: None,
                }),
            );
        }
        apply(
            &mut app,
            &Event::Dialogue(DialogueEvent::ExpertReplied {
                turn: 1,
                expert: "robot".into(),
                answered: vec!["Q2".into()],
                abstained: vec!["Q1".into()],
                dropped: vec![Dropped {
                    label: "Q9".into(),
                    why: "not in its residual".into(),
                }],
                failed: None,
            }),
        );
        apply(
            &mut app,
            &Event::Dialogue(DialogueEvent::Answer {
                turn: 1,
                label: "Q1".into(),
                by: "operator".into(),
                text: "two".into(),
                status: AnswerStatus::Given,
            }),
        );
        let rows = &app.turns[0].rows;
        assert_eq!(rows[0].parts["robot"], Part::Abstained);
        assert_eq!(rows[1].parts["robot"], Part::Answered);
        assert_eq!(rows[0].answer.as_ref().unwrap().1, "two");
        assert_eq!(app.experts, vec!["robot"]);
        assert_eq!(app.history, vec!["two"]);
    }

    #[test]
    fn all_pending_questions_are_answered_in_one_reply() {
        let mut app = App::new("x", false, false);
        app.prompt = Some(Prompt::from_request(Request::Answers {
            turn: 1,
            questions: vec![q("Q1"), q("Q3")],
        }));
        typed(&mut app, "two");
        assert_eq!(
            key(&mut app, press(KeyCode::Enter)),
            vec![Command::Answered(0, "two".into())]
        );
        // An empty answer is not submitted.
        assert_eq!(key(&mut app, press(KeyCode::Enter)), vec![]);
        typed(&mut app, "the tall glass");
        let cmds = key(&mut app, press(KeyCode::Enter));
        assert_eq!(
            cmds,
            vec![
                Command::Answered(1, "the tall glass".into()),
                Command::Reply(Reply::Answers(vec![
                    Some("two".into()),
                    Some("the tall glass".into())
                ]))
            ]
        );
        assert!(app.prompt.is_none());
    }

    #[test]
    fn a_proxy_can_be_edited_or_rejected_before_the_batch_goes() {
        let mut app = App::new("x", false, false);
        let p = |l: &str| ProxyAnswer {
            label: l.into(),
            question: "q".into(),
            by: "robot".into(),
            text: "yes".into(),
        };
        app.prompt = Some(Prompt::from_request(Request::Confirm {
            turn: 1,
            proxies: vec![p("Q1"), p("Q2"), p("Q3")],
        }));
        key(&mut app, press(KeyCode::Char('r')));
        key(&mut app, press(KeyCode::Down));
        key(&mut app, press(KeyCode::Char('e')));
        key(
            &mut app,
            KeyEvent::new(KeyCode::Char('w'), KeyModifiers::CONTROL),
        );
        typed(&mut app, "with the left arm");
        key(&mut app, press(KeyCode::Enter));
        let cmds = key(&mut app, press(KeyCode::Enter));
        assert_eq!(
            cmds,
            vec![Command::Reply(Reply::Decisions(vec![
                Decision::Reject,
                Decision::Edit("with the left arm".into()),
                Decision::Accept
            ]))]
        );
    }

    #[test]
    fn the_tree_is_kept_or_sent_back_with_a_note() {
        let mut app = App::new("x", false, false);
        app.prompt = Some(Prompt::from_request(Request::ReviewTree { turn: 2 }));
        assert_eq!(
            key(&mut app, press(KeyCode::Enter)),
            vec![Command::Reply(Reply::Note(None))]
        );
        app.prompt = Some(Prompt::from_request(Request::ReviewTree { turn: 2 }));
        key(&mut app, press(KeyCode::Char('a')));
        typed(&mut app, "use two bananas");
        assert_eq!(
            key(&mut app, press(KeyCode::Enter)),
            vec![Command::Reply(Reply::Note(Some("use two bananas".into())))]
        );
        assert!(app.prompt.is_none());
    }

    #[test]
    fn the_stop_key_works_from_any_view_and_quit_asks_first() {
        let mut app = App::new("x", false, false);
        app.prompt = Some(Prompt::from_request(Request::Answers {
            turn: 1,
            questions: vec![q("Q1")],
        }));
        let cmds = key(
            &mut app,
            KeyEvent::new(KeyCode::Char('s'), KeyModifiers::CONTROL),
        );
        assert_eq!(cmds, vec![Command::Stop]);
        app.prompt = None;
        assert_eq!(key(&mut app, press(KeyCode::Char('q'))), vec![]);
        assert!(app.confirm_quit);
        assert_eq!(key(&mut app, press(KeyCode::Char('n'))), vec![]);
        key(&mut app, press(KeyCode::Char('q')));
        assert_eq!(
            key(&mut app, press(KeyCode::Char('y'))),
            vec![Command::Stop, Command::Quit]
        );
    }

    #[test]
    fn alerts_stay_until_acknowledged_and_ring_the_bell() {
        let mut app = App::new("x", false, true);
        let cmds = apply(
            &mut app,
            &Event::exec(
                3.0,
                ExecEvent::OperatorAlert {
                    uid: 9,
                    name: "ask staff: strawberry".into(),
                },
            ),
        );
        assert_eq!(cmds, vec![Command::Bell]);
        assert_eq!(app.unacked_alerts().count(), 1);
        key(&mut app, press(KeyCode::Char('!')));
        assert_eq!(app.unacked_alerts().count(), 0);
    }

    #[test]
    fn groot2_hooks_are_alerts_and_a_result_replaced_tick_after_tick_is_one() {
        use crate::bt::engine::{HookKind, HookPosition, Status};
        let mut app = App::new("x", false, true);
        let on = ExecEvent::MonitorHooks {
            by: "Groot2".into(),
            hold_s: 60.0,
        };
        apply(&mut app, &Event::exec(0.0, on));
        assert!(super::super::views::exec::lines(&app, 80)
            .iter()
            .any(|l| l.contains("Groot2 hooks on")));
        let set = ExecEvent::HookSet {
            uid: 3,
            id: "IsBlenderLidClosed".into(),
            kind: HookKind::Replace,
            position: HookPosition::Before,
            status: Status::Success,
            by: "Groot2".into(),
        };
        assert_eq!(apply(&mut app, &Event::exec(0.5, set)), vec![Command::Bell]);
        let applied = ExecEvent::HookApplied {
            uid: 3,
            id: "IsBlenderLidClosed".into(),
            kind: HookKind::Replace,
            status: Status::Success,
            by: "Groot2".into(),
            times: 1,
        };
        let bells: usize = (0..3)
            .map(|k| apply(&mut app, &Event::exec(1.0 + f64::from(k), applied.clone())).len())
            .sum();
        assert_eq!(bells, 1, "one bell for the first");
        let alerts: Vec<&str> = app.unacked_alerts().map(|a| a.text.as_str()).collect();
        assert_eq!(
            alerts,
            [
                "Groot2 set a replace hook on IsBlenderLidClosed (before its tick): SUCCESS instead of its result",
                "IsBlenderLidClosed: result replaced by a Groot2 hook: SUCCESS, 3 ticks",
            ]
        );
    }

    #[test]
    fn a_groot2_breakpoint_shows_in_the_execution_panel_until_released() {
        let mut app = App::new("x", false, true);
        let held = ExecEvent::BreakpointHeld {
            uid: 3,
            id: "PutOneStrawberryInBlender".into(),
            by: "Groot2".into(),
        };
        apply(&mut app, &Event::exec(1.0, held));
        let lines = super::super::views::exec::lines(&app, 80);
        assert_eq!(
            lines[0],
            "⏸ paused at breakpoint by Groot2: PutOneStrawberryInBlender (the robot holds)"
        );
        let released = ExecEvent::BreakpointReleased {
            uid: 3,
            by: "Groot2".into(),
            why: None,
        };
        apply(&mut app, &Event::exec(2.0, released));
        assert!(!super::super::views::exec::lines(&app, 80)[0].contains("paused"));
    }
}
