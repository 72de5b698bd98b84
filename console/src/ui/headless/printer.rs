//! The printer: one subscriber of the session's bus that prints every event, as
//! JSON lines (`--json`) or as a readable trace, on its own thread, so a slow
//! terminal never holds the session up. It also tallies each run's nodes for
//! the closing table.

use crate::bt::engine::{path_in, Category, NodeEvent, PathStep};
use crate::bt::render;
use crate::dialogue::DialogueEvent;
use crate::exec::record::{NodeTally, Tallies};
use crate::exec::{ExecEvent, NodeRow};
use crate::session::{Bus, Event, SessionEvent};
use std::collections::BTreeMap;
use std::io::Write;
use std::thread::JoinHandle;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Json,
    /// Readable text; `exec_trace` false prints no per-event execution lines
    /// (multi-run summaries).
    Readable {
        exec_trace: bool,
    },
}

/// What the printer learned, handed back when it ends.
#[derive(Default)]
pub struct Printed {
    /// One tally per execution, in order.
    pub runs: Vec<Trace>,
    pub write_error: Option<std::io::Error>,
}

#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Kept as the io error, so that a closed pipe is told apart (exit 141).
    #[error("cannot write the output: {0}")]
    Write(#[source] std::io::Error),
    #[error("the output thread panicked")]
    Panicked,
}

pub struct Printer {
    thread: JoinHandle<Printed>,
}

impl Printer {
    /// Subscribes to `bus` now (before anything is emitted) and prints until it
    /// closes. When stdout can no longer be written (`| head`, a dead SSH pipe),
    /// `on_closed` is called once: a session nobody can follow is stopped.
    ///
    /// A readable trace on a terminal also shows the `calls` in flight as a
    /// progress line on stderr.
    pub fn start(
        bus: &Bus,
        style: Style,
        calls: Option<crate::session::InFlight>,
        on_closed: impl Fn() + Send + 'static,
    ) -> Printer {
        let sub = bus.subscribe_lossy("stdout", BACKLOG, display_only);
        let mut progress = match style {
            Style::Readable { .. } => calls.and_then(super::progress::CallLine::on_terminal),
            Style::Json => None,
        };
        let thread = std::thread::spawn(move || {
            let stdout = std::io::stdout();
            let mut out = std::io::LineWriter::new(stdout.lock());
            let mut printed = Printed::default();
            loop {
                let e = match sub.recv_timeout(PROGRESS_TICK) {
                    Ok(e) => e,
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                        if let Some(p) = &mut progress {
                            p.refresh();
                        }
                        continue;
                    }
                    Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => break,
                };
                if let Event::Exec(s) = &e.event {
                    if let ExecEvent::RunStarted { nodes, .. } = &s.event {
                        printed.runs.push(Trace::new(nodes));
                    }
                    if let Some(t) = printed.runs.last_mut() {
                        t.observe(s.t, &s.event);
                    }
                }
                if printed.write_error.is_some() {
                    continue;
                }
                let r = match style {
                    // The sanitiser's escapes are JSON's: the line stays the same JSON.
                    Style::Json => writeln!(
                        out,
                        "{}",
                        crate::secrets::for_terminal(&e.event.to_json_line())
                    ),
                    Style::Readable { exec_trace } => {
                        let labels = printed.runs.last();
                        match readable(&e.event, labels, exec_trace) {
                            Some(line) => {
                                let line = crate::secrets::for_terminal(&line);
                                match &progress {
                                    Some(p) => p.suspend(|| writeln!(out, "{line}")),
                                    None => writeln!(out, "{line}"),
                                }
                            }
                            None => Ok(()),
                        }
                    }
                };
                if let Err(err) = r {
                    tracing::warn!("stdout: {err}: stopping the session");
                    on_closed();
                    printed.write_error = Some(err);
                }
            }
            if let Some(p) = &mut progress {
                p.clear();
            }
            // Said, not silent: what a slow reader did not get, and where it is.
            let dropped = sub.dropped();
            if dropped > 0 && printed.write_error.is_none() {
                let w = Event::warning(
                    None,
                    format!(
                        "stdout was slower than the run: {dropped} display events (transitions, counters, blackboard writes, loop timing, plugin events) were not printed; the session store keeps every one (sessions replay)"
                    ),
                );
                let line = match style {
                    Style::Json => w.to_json_line(),
                    Style::Readable { .. } => readable(&w, None, true).unwrap_or_default(),
                };
                let _ = writeln!(out, "{line}");
            }
            let _ = out.flush();
            printed
        });
        Printer { thread }
    }

    /// Waits for the bus to close and everything to be printed.
    pub fn finish(self) -> Result<Printed, OutputError> {
        let mut p = self.thread.join().map_err(|_| OutputError::Panicked)?;
        if let Some(e) = p.write_error.take() {
            return Err(OutputError::Write(e));
        }
        Ok(p)
    }
}

/// Events waiting for stdout past which display-only ones are dropped.
const BACKLOG: usize = 10_000;

/// What a reader slower than the run may miss: the tree's per-node detail, the
/// loop's timing, checkpoints, and plugins' own events. Never a prompt, an
/// action, a verdict, an alert, a stop, a run's start or end, or the dialogue.
fn display_only(e: &Event) -> bool {
    match e {
        Event::Exec(s) => matches!(
            s.event,
            ExecEvent::Node(_)
                | ExecEvent::Loop { .. }
                | ExecEvent::Checkpoint { .. }
                | ExecEvent::StepDone { .. }
                | ExecEvent::Clamped { .. }
        ),
        Event::Plugin(_) => true,
        _ => false,
    }
}

/// How often the progress line is redrawn while a call is under way.
const PROGRESS_TICK: std::time::Duration = std::time::Duration::from_millis(100);

/// Text from outside (a model, a server, a plugin) as one line of the trace:
/// no line breaks or escapes of its own, and cut when it is long.
fn one_line(s: &str) -> String {
    use moa_plugin_api::diagnostics::{cut, printable};
    cut(&printable(s), MAX_FIELD).into_owned()
}

/// The most of one outside text a trace line shows.
const MAX_FIELD: usize = 2000;

/// One run as the closing table shows it: each node's label and tally.
#[derive(Default)]
pub struct Trace {
    labels: BTreeMap<u32, String>,
    pub tallies: Tallies,
    /// The tallies of trees a repair swapped out, by label (their uids are
    /// not the running tree's).
    earlier: Vec<(String, NodeTally)>,
    /// Each swap's time and the labels of the tree it replaced.
    swaps: Vec<(f64, BTreeMap<u32, String>)>,
}

/// Leaves by name, other nodes by their path (as `Tree::path` writes it).
fn labels(nodes: &[NodeRow]) -> BTreeMap<u32, String> {
    let by_uid: BTreeMap<u32, &NodeRow> = nodes.iter().map(|n| (n.uid, n)).collect();
    nodes
        .iter()
        .map(|n| {
            let glyph = render::glyph_of(n.kind, &n.id);
            let label = if matches!(n.kind, Category::Action | Category::Condition) {
                n.name.clone().unwrap_or_else(|| n.id.clone())
            } else {
                path_in(n.uid, nodes.len(), |u| {
                    by_uid.get(&u).map(|r| PathStep {
                        parent: r.parent,
                        category: r.kind,
                        id: &r.id,
                        name: r.name.as_deref(),
                    })
                })
            };
            (n.uid, format!("{glyph} {label}"))
        })
        .collect()
}

impl Trace {
    pub fn new(nodes: &[NodeRow]) -> Trace {
        Trace {
            labels: labels(nodes),
            ..Trace::default()
        }
    }

    fn label(&self, uid: u32) -> String {
        self.labels
            .get(&uid)
            .cloned()
            .unwrap_or_else(|| format!("uid {uid}"))
    }

    pub fn observe(&mut self, t: f64, e: &ExecEvent) {
        if let ExecEvent::RunResumed { nodes, .. } = e {
            if !nodes.is_empty() {
                let before = std::mem::take(&mut self.tallies.nodes);
                for (uid, tally) in before {
                    self.earlier.push((self.label(uid), tally));
                }
                let old = std::mem::replace(&mut self.labels, labels(nodes));
                self.swaps.push((t, old));
            }
        }
        self.tallies.observe(e);
    }

    /// The run's verified outcomes; one decided by a swap's time (the robot
    /// holds from the failure to the swap) is counted under its label in the
    /// tree it ran in.
    pub fn add_outcomes(&mut self, outcomes: &[crate::exec::record::Outcome]) {
        let mut now = Vec::new();
        for o in outcomes {
            match self.swaps.iter().find(|(t, _)| o.t_s <= *t) {
                Some((_, labels)) => {
                    let label = labels
                        .get(&o.uid)
                        .cloned()
                        .unwrap_or_else(|| format!("uid {}", o.uid));
                    let mut tally = NodeTally {
                        time_s: o.duration_s,
                        ..NodeTally::default()
                    };
                    tally.count(o.success);
                    self.earlier.push((label, tally));
                }
                None => now.push(o.clone()),
            }
        }
        self.tallies.add_outcomes(&now);
    }

    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<50} {:>5} {:>3} {:>5} {:>7}\n",
            "node (action ok = verified)", "calls", "ok", "fail", "time"
        );
        // One row per label: a step's tally before a swap and after it add up.
        let mut rows: Vec<(String, NodeTally)> = Vec::new();
        let now = self
            .tallies
            .nodes
            .iter()
            .map(|(uid, t)| (self.label(*uid), *t));
        for (label, t) in self.earlier.iter().cloned().chain(now) {
            match rows.iter_mut().find(|(l, _)| *l == label) {
                Some((_, r)) => r.add(&t),
                None => rows.push((label, t)),
            }
        }
        for (label, t) in &rows {
            s += &format!(
                "{:<50} {:>5} {:>3} {:>5} {:>6.2}s",
                label.chars().take(50).collect::<String>(),
                t.attempts,
                t.successes,
                t.failures,
                t.time_s
            );
            if t.skipped > 0 {
                s += &format!("  skipped {}", t.skipped);
            }
            s.push('\n');
        }
        // What a monitor's hooks did, under the table: no row says it.
        let by = self.tallies.hooks_by.as_deref().unwrap_or("monitor");
        for (label, t) in &rows {
            if t.replaced > 0 {
                s += &format!(
                    "{label}: result replaced by a {by} hook {}\n",
                    count(t.replaced as usize, "time")
                );
            }
            if t.held > 0 {
                s += &format!(
                    "{label}: held at a {by} breakpoint {}\n",
                    count(t.held as usize, "time")
                );
            }
        }
        s
    }
}

/// `n` and the noun, singular for one.
pub fn count(n: usize, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

fn readable(e: &Event, trace: Option<&Trace>, exec_trace: bool) -> Option<String> {
    let label = |uid: u32| {
        trace
            .map(|t| t.label(uid))
            .unwrap_or_else(|| format!("uid {uid}"))
    };
    Some(match e {
        // A call in flight is the terminal's progress line, not a printed one.
        Event::Stream(_) | Event::Llm(_) | Event::LlmStarted(_) | Event::DryRun(_) => return None,
        // The headless stdin protocol is JSON whatever the style.
        Event::Dialogue(DialogueEvent::Ask { .. } | DialogueEvent::Confirm { .. })
        | Event::Session(SessionEvent::AcceptTree { .. } | SessionEvent::AskRestart { .. }) => {
            e.to_json_line()
        }
        Event::Warning(w) => format!("  ! {}", one_line(&w.message)),
        Event::Dialogue(d) => match d {
            DialogueEvent::ExpertAsked { .. } => return None,
            DialogueEvent::Tree {
                turn,
                version,
                path,
                ..
            } => format!(
                "turn {turn}: tree v{version} → {}",
                path.as_deref().unwrap_or("(not written)")
            ),
            DialogueEvent::Question {
                label,
                text,
                allowed,
                ..
            } => match allowed {
                Some(a) => format!("  ? {label}: {} ({})", one_line(text), one_line(&a.hint())),
                None => format!("  ? {label}: {}", one_line(text)),
            },
            DialogueEvent::Answer {
                label,
                by,
                text,
                status,
                ..
            } => format!("  → {label} [{by}, {status}]: {}", one_line(text)),
            DialogueEvent::Turn {
                turn,
                questions,
                proxy,
                rho,
                expert_calls,
            } => format!(
                "turn {turn}: {}, {proxy} answered by experts ({}), ρ = {rho:.2}",
                count(*questions, "question"),
                count(*expert_calls, "call")
            ),
            DialogueEvent::PlannerRepair { attempt, errors, .. } => format!(
                "  ! the planner's tree does not load; repair {attempt}: {}",
                one_line(errors.first().map(String::as_str).unwrap_or_default())
            ),
            DialogueEvent::NeedOperator {
                session,
                turn,
                questions,
            } => {
                let mut s = format!("turn {turn}: the operator must answer (resume with --resume {session} --answers FILE):");
                for q in questions {
                    s += &format!("\n  {}: {}", q.label, one_line(&q.text));
                }
                s
            }
            DialogueEvent::Done {
                session,
                rho,
                turns,
                tree,
                turn_cap: false,
            } => {
                let rho = rho.map_or("no questions asked".to_string(), |r| format!("ρ = {r:.2}"));
                format!("planned in {}, {rho}: {tree} (session {session})", count(*turns as usize, "turn"))
            }
            DialogueEvent::Done {
                session,
                turns,
                tree,
                turn_cap: true,
                ..
            } => format!(
                "stopped at the turn cap ({turns} turns, planner.max_turns) with questions still coming; last tree: {tree} (session {session})"
            ),
            // One row of the turn's cascade table: what each expert took and passed on.
            DialogueEvent::ExpertReplied {
                expert,
                answered,
                abstained,
                dropped,
                failed,
                ..
            } => {
                let list = |v: &[String]| if v.is_empty() { "–".to_string() } else { v.join(" ") };
                let mut row = format!(
                    "  | {expert:<12} answered {:<12} forwarded {}",
                    list(answered),
                    list(abstained)
                );
                if !dropped.is_empty() {
                    let d: Vec<String> = dropped.iter().map(|d| format!("{} ({})", d.label, d.why)).collect();
                    row += &format!("  dropped {}", d.join(", "));
                }
                if let Some(f) = failed {
                    row += &format!("  failed: {f}");
                }
                row
            }
            DialogueEvent::Proposed { .. }
            | DialogueEvent::OperatorPending { .. }
            | DialogueEvent::Ask { .. }
            | DialogueEvent::Confirm { .. } => return None,
        },
        Event::Session(s) => match s {
            SessionEvent::Estimate {
                p,
                threshold,
                min_estimate,
                weak,
                ..
            } => {
                let mut s = format!("estimated end-to-end success: {p:.3}");
                if *p < *min_estimate {
                    s += &format!(" (below exec.min_estimate {min_estimate:.2}: runs only on explicit confirmation)");
                }
                if !weak.is_empty() {
                    s += &format!("\nnodes below {threshold:.2}, weakest first:");
                    for n in weak {
                        s += &format!("\n  {:.3}  uid {:>3} {} ({}, line {})", n.p, n.uid, n.name, n.id, n.line);
                    }
                }
                s
            }
            SessionEvent::TreeDecision {
                version, accepted, ..
            } => format!(
                "tree v{version} {}",
                if *accepted {
                    "accepted by the operator"
                } else {
                    "declined by the operator"
                }
            ),
            SessionEvent::Resumed { session, step, .. } => {
                format!("resuming session {session} at the {step}")
            }
            SessionEvent::ResumeDecided { choice, done } => match choice.as_str() {
                "continue" => format!("the run that did not end ({}) goes on from its stop", one_line(done)),
                "restart" => format!("the run that did not end ({}) runs again from its first step", one_line(done)),
                // Said once, by the closing line (exit 5) that tells how to go on.
                _ => return None,
            },
            SessionEvent::Recording { run, kind, path, .. } => {
                format!("run {} recorded in {} ({kind})", run + 1, one_line(path))
            }
            SessionEvent::RecoveryDecided {
                round,
                decision,
                version,
                by,
                why,
            } => {
                let mut s = match decision.as_str() {
                    "accept" => format!("repair round {}: tree v{version} kept ({by}); the run goes on with it", round + 1),
                    "stop" => format!("repair round {}: tree v{version} not kept ({by}); the run stops", round + 1),
                    "edit" => format!("repair round {}: tree v{version} sent back with a note ({by})", round + 1),
                    _ => format!("repair round {}: no repair offered", round + 1),
                };
                if let Some(w) = why {
                    s += &format!(": {}", one_line(w));
                }
                s
            }
            SessionEvent::SessionStatus { .. }
            | SessionEvent::Plugins { .. }
            | SessionEvent::AcceptTree { .. }
            | SessionEvent::AcceptRepair { .. }
            | SessionEvent::AskRestart { .. } => return None,
        },
        Event::Plugin(p) if exec_trace => {
            format!(
                "{:>8.2}s  · {} {}: {}",
                p.t,
                p.plugin,
                p.kind,
                one_line(&p.payload.to_string())
            )
        }
        Event::Plugin(_) => return None,
        Event::Exec(_) if !exec_trace => return None,
        Event::Exec(s) => {
            let t = s.t;
            match &s.event {
                ExecEvent::RunStarted {
                    tree: file,
                    seed,
                    robot,
                    rate_hz,
                    time_scale,
                    continues,
                    ..
                } => format!(
                    "running {file} on {robot} at {rate_hz} Hz (seed {seed}, {}){}",
                    if *time_scale == 0.0 {
                        "simulated clock".to_string()
                    } else {
                        format!("time scale {time_scale}")
                    },
                    continues.as_ref().map(continued).unwrap_or_default()
                ),
                ExecEvent::ActionStarted {
                    id,
                    name,
                    policy,
                    attempt,
                    ..
                } => format!(
                    "{t:>8.2}s  ▶ {name} [{id} via {policy}]{}",
                    attempt
                        .map(|(k, n)| if n < 0 {
                            format!(" attempt {k}")
                        } else {
                            format!(" attempt {k}/{n}")
                        })
                        .unwrap_or_default()
                ),
                ExecEvent::ActionEnded {
                    id,
                    status,
                    end,
                    steps,
                    duration_s,
                    held,
                    clamps,
                    ..
                } => format!(
                    "{t:>8.2}s  ■ {id} → {status} ({}, {steps} steps, {duration_s:.2} s{}{})",
                    serde_json::to_value(end)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default(),
                    if *held > 0 {
                        format!(", held {held} periods for late chunks")
                    } else {
                        String::new()
                    },
                    if *clamps > 0 {
                        format!(", {clamps} targets clamped")
                    } else {
                        String::new()
                    }
                ),
                ExecEvent::Clamped {
                    joint,
                    wanted,
                    sent,
                    why,
                    ..
                } => format!(
                    "{t:>8.2}s  ⚠ robot edge: {joint} {wanted:.3} clamped to {sent:.3} ({why})"
                ),
                ExecEvent::Refused { id, reason, .. } => {
                    format!(
                        "{t:>8.2}s  ✗ robot edge refused {id}: {}; the robot holds",
                        one_line(reason)
                    )
                }
                ExecEvent::PolicyLate { policy, held, .. } => format!(
                    "{t:>8.2}s  ⚠ policy '{policy}' was late: the robot held its last target {held} periods"
                ),
                ExecEvent::Verdict {
                    id,
                    verdict,
                    reason,
                    status,
                    ..
                } => format!("{t:>8.2}s  ? {id}: {verdict} ({}) → {status}", one_line(reason)),
                ExecEvent::OperatorAlert { name, .. } => {
                    format!("{t:>8.2}s  ! OPERATOR ALERT: {name}")
                }
                ExecEvent::PluginFault { uid, error } => {
                    format!("{t:>8.2}s  ✗ {}: {}", label(*uid), one_line(error))
                }
                ExecEvent::PluginStatus {
                    instance, state, ..
                } => format!(
                    "{t:>8.2}s  ✗ {instance}: {}",
                    serde_json::to_value(state)
                        .ok()
                        .and_then(|v| v.as_str().map(str::to_string))
                        .unwrap_or_default()
                ),
                ExecEvent::Node(NodeEvent::Counter { uid, counter, .. }) if counter.done > 0 => format!(
                    "{t:>8.2}s  ↻ {} {}",
                    label(*uid),
                    render::counter_text(*counter, false)
                ),
                ExecEvent::Node(NodeEvent::Skipped { uid, .. }) => {
                    format!("{t:>8.2}s  - {} skipped", label(*uid))
                }
                ExecEvent::Node(NodeEvent::BlackboardWrite { uid, key, value, .. }) => match value {
                    Some(v) => format!("{t:>8.2}s  ✎ {}: {} := {}", label(*uid), one_line(key), one_line(v)),
                    None => format!("{t:>8.2}s  ✎ {}: {} unset", label(*uid), one_line(key)),
                },
                ExecEvent::BreakpointHeld { uid, by, .. } => format!(
                    "{t:>8.2}s  ⏸ paused at breakpoint by {}: {}; the robot holds",
                    one_line(by),
                    label(*uid)
                ),
                ExecEvent::BreakpointReleased { uid, by, why: None } => format!(
                    "{t:>8.2}s  ▷ breakpoint at {} released by {}",
                    label(*uid),
                    one_line(by)
                ),
                ExecEvent::BreakpointReleased { uid, by, why: Some(why) } => format!(
                    "{t:>8.2}s  ▷ {}'s breakpoint at {} let go: {}",
                    one_line(by),
                    label(*uid),
                    one_line(why)
                ),
                ExecEvent::MonitorHooks { by, hold_s } => format!(
                    "{t:>8.2}s  ⚠ {} may hold the tree at breakpoints (at most {hold_s:.0} s each) and replace node results: the operator allowed its hooks",
                    one_line(by)
                ),
                ExecEvent::HookSet { uid, kind, position, status, by, .. } => format!(
                    "{t:>8.2}s  ⚠ {}",
                    super::super::hooks::hook_set(&label(*uid), *kind, *position, *status, &one_line(by))
                ),
                ExecEvent::HookRemoved { uid, kind, by, why, .. } => format!(
                    "{t:>8.2}s  - {}'s {} on {} removed: {}",
                    one_line(by),
                    super::super::hooks::hook_kind(*kind),
                    label(*uid),
                    one_line(why)
                ),
                ExecEvent::HookApplied { uid, kind, status, by, times, .. } => format!(
                    "{t:>8.2}s  ⚠ {}",
                    super::super::hooks::hook_applied(&label(*uid), *kind, *status, &one_line(by), *times)
                ),
                ExecEvent::RecoveryStarted { failure } => format!(
                    "{t:>8.2}s  ⚠ {}: the robot holds while the plan is repaired at {}",
                    one_line(&failure.summary()),
                    one_line(&failure.path)
                ),
                ExecEvent::RunResumed { at, replaced, version, note, .. } => match (replaced, note) {
                    (Some(_), _) => format!(
                        "{t:>8.2}s  ↻ resumed at {} in the repaired tree v{version}",
                        one_line(&at.path)
                    ),
                    (None, note) => format!(
                        "{t:>8.2}s  ↻ resumed at {} ({})",
                        one_line(&at.path),
                        one_line(note.as_deref().unwrap_or("no repair"))
                    ),
                },
                ExecEvent::Stopped { latency_ms } => format!(
                    "{t:>8.2}s  stopped by the operator: tree halted and robot stopped {latency_ms:.1} ms after the request"
                ),
                _ => return None,
            }
        }
    })
}

/// What a continued run's RUN_STARTED adds: where it takes up the stopped one.
fn continued(c: &crate::exec::Continues) -> String {
    let again = if c.restarted.is_empty() {
        String::new()
    } else {
        let ids: Vec<&str> = c.restarted.iter().map(|(_, id)| id.as_str()).collect();
        format!("; {} starts again", one_line(&ids.join(", ")))
    };
    format!(
        ", going on from {:.1} s with the tree as its checkpoint at {:.1} s left it{again}",
        c.stopped_at, c.checkpoint_at
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bt::engine::{HookKind, Status};

    #[test]
    fn the_closing_table_says_under_its_rows_what_a_monitors_hooks_did() {
        let row = |uid, kind, id: &str, name: Option<&str>| NodeRow {
            uid,
            parent: None,
            kind,
            id: id.into(),
            name: name.map(str::to_string),
            line: uid,
        };
        let nodes = [
            row(
                1,
                Category::Condition,
                "IsBlenderLidClosed",
                Some("lid_closed"),
            ),
            row(2, Category::Action, "CloseBlenderLid", None),
        ];
        let mut t = Trace::new(&nodes);
        for k in 0..3 {
            t.observe(
                f64::from(k),
                &ExecEvent::HookApplied {
                    uid: 1,
                    id: "IsBlenderLidClosed".into(),
                    kind: HookKind::Replace,
                    status: Status::Success,
                    by: "Groot2".into(),
                    times: 1,
                },
            );
        }
        t.observe(
            4.0,
            &ExecEvent::BreakpointHeld {
                uid: 2,
                id: "CloseBlenderLid".into(),
                by: "Groot2".into(),
            },
        );
        let table = t.table();
        assert!(
            table.contains("lid_closed: result replaced by a Groot2 hook 3 times\n"),
            "{table}"
        );
        assert!(
            table.contains("CloseBlenderLid: held at a Groot2 breakpoint 1 time\n"),
            "{table}"
        );
        assert!(
            !Trace::new(&nodes).table().contains("Groot2"),
            "no hook, no line"
        );
    }
}
