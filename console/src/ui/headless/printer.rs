//! The printer: one subscriber of the session's bus that prints every event, as
//! JSON lines (`--json`) or as a readable trace, on its own thread, so a slow
//! terminal never holds the session up. It also tallies each run's nodes for
//! the closing table.

use crate::bt::engine::{Call, NodeEvent};
use crate::bt::render;
use crate::dialogue::DialogueEvent;
use crate::exec::record::{NodeTally, Tallies};
use crate::exec::{ExecEvent, Stamped};
use crate::session::event::{DryRunEvent, DryRunLine};
use crate::session::{Bus, Event, SessionEvent};
use crate::ui::nodes::{labels, Label, TableNode};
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
        calls: Option<crate::calls::InFlight>,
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
                let r = match line(&e.event, style, printed.runs.last()) {
                    Some(line) => match &progress {
                        Some(p) => p.suspend(|| writeln!(out, "{line}")),
                        None => writeln!(out, "{line}"),
                    },
                    None => Ok(()),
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
/// (The store records every event; the tests compare what it kept with this.)
pub fn display_only(e: &Event) -> bool {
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
    labels: BTreeMap<u32, Label>,
    pub tallies: Tallies,
    /// The tallies of trees a repair swapped out, by label (their uids are
    /// not the running tree's).
    earlier: Vec<(String, NodeTally)>,
    /// Each swap's time and the labels of the tree it replaced.
    swaps: Vec<(f64, BTreeMap<u32, Label>)>,
}

impl Trace {
    /// A run of the tree whose table is `nodes` (a stream's rows, or the
    /// engine's nodes for `bt run`).
    pub fn new<N: TableNode>(nodes: &[N]) -> Trace {
        Trace {
            labels: labels(nodes),
            ..Trace::default()
        }
    }

    /// A node as the trace names it: leaves by name, other nodes by path.
    fn label(&self, uid: u32) -> String {
        self.labels
            .get(&uid)
            .map_or_else(|| format!("uid {uid}"), Label::short)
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
                        .map_or_else(|| format!("uid {}", o.uid), Label::short);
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

/// One event as the printer writes it in `style` (none: not printed), the
/// run's `trace` naming its nodes; made safe for a terminal. The session's
/// printer and `bt run` write every line through here.
pub fn line(e: &Event, style: Style, trace: Option<&Trace>) -> Option<String> {
    let line = match style {
        // The sanitiser's escapes are JSON's: the line stays the same JSON.
        Style::Json => e.to_json_line(),
        Style::Readable { exec_trace } => readable(e, trace, exec_trace)?,
    };
    Some(crate::secrets::for_terminal(&line).into_owned())
}

/// A BT.CPP log's event as `replay` prints it: each transition at its time,
/// with its uid (a live run leaves them to the tree view), and the root's last
/// status at the end; every other event as [`line`] prints it.
pub fn log_line(e: &Event, style: Style, trace: Option<&Trace>) -> Option<String> {
    let (Style::Readable { .. }, Event::Exec(s)) = (style, e) else {
        return line(e, style, trace);
    };
    let text = match &s.event {
        ExecEvent::Node(NodeEvent::Transition { uid, from, to, .. }) => {
            let label = trace.map_or_else(|| format!("uid {uid}"), |t| t.label(*uid));
            format!("{:>8.2}s  uid {uid:>3} {label}  {from} → {to}", s.t)
        }
        ExecEvent::RunEnded { status, .. } => {
            format!(
                "{:>8.2}s  end of the log: the root last returned {status}",
                s.t
            )
        }
        _ => return line(e, style, trace),
    };
    Some(crate::secrets::for_terminal(&text).into_owned())
}

/// The readable trace's line for one event, by family.
fn readable(e: &Event, trace: Option<&Trace>, exec_trace: bool) -> Option<String> {
    Some(match e {
        // A call in flight is the terminal's progress line, not a printed one.
        Event::Stream(_) | Event::Llm(_) | Event::LlmStarted(_) => return None,
        // The headless stdin protocol is JSON whatever the style.
        Event::Dialogue(
            DialogueEvent::Ask { .. }
            | DialogueEvent::Confirm { .. }
            | DialogueEvent::Include { .. },
        )
        | Event::Session(SessionEvent::AcceptTree { .. } | SessionEvent::AskRestart { .. }) => {
            e.to_json_line()
        }
        Event::Warning(w) => format!("  ! {}", one_line(&w.message)),
        Event::Dialogue(d) => return dialogue(d),
        Event::Session(s) => return session(s),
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
            let label = |uid: u32| {
                trace
                    .map(|t| t.label(uid))
                    .unwrap_or_else(|| format!("uid {uid}"))
            };
            return exec(s, &label);
        }
        Event::DryRun(d) => return dry_run(d, trace),
    })
}

/// The dialogue: the planner's trees, the questions and who answered them,
/// each turn's cascade and its end.
fn dialogue(d: &DialogueEvent) -> Option<String> {
    Some(match d {
        DialogueEvent::Tree {
            turn,
            version,
            path,
            ..
        } => format!(
            "{}: tree v{version} → {}",
            crate::session::recovery::turn_words(*turn),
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
            "{}: {}, {proxy} answered by experts ({}), ρ = {rho:.2}",
            crate::session::recovery::turn_words(*turn),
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
            format!(
                "planned in {}, {rho}: {tree} (session {session})",
                count(*turns as usize, "turn")
            )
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
        DialogueEvent::ExpertReplied { .. } => cascade_row(d)?,
        DialogueEvent::ExpertAsked { .. }
        | DialogueEvent::Proposed { .. }
        | DialogueEvent::OperatorPending { .. }
        | DialogueEvent::Ask { .. }
        | DialogueEvent::Confirm { .. }
        | DialogueEvent::Include { .. } => return None,
    })
}

/// One row of the turn's cascade table: what an expert took and passed on.
fn cascade_row(d: &DialogueEvent) -> Option<String> {
    let DialogueEvent::ExpertReplied {
        expert,
        answered,
        abstained,
        dropped,
        failed,
        ..
    } = d
    else {
        return None;
    };
    let list = |v: &[String]| {
        if v.is_empty() {
            "–".to_string()
        } else {
            v.join(" ")
        }
    };
    let mut row = format!(
        "  | {expert:<12} answered {:<12} forwarded {}",
        list(answered),
        list(abstained)
    );
    if !dropped.is_empty() {
        let d: Vec<String> = dropped
            .iter()
            .map(|d| format!("{} ({})", d.label, d.why))
            .collect();
        row += &format!("  dropped {}", d.join(", "));
    }
    if let Some(f) = failed {
        row += &format!("  failed: {f}");
    }
    Some(row)
}

/// The session's own events: the estimate, the operator's decisions, a
/// resume, a recording, a repair round's outcome.
fn session(s: &SessionEvent) -> Option<String> {
    Some(match s {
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
                    s += &format!(
                        "\n  {:.3}  uid {:>3} {} ({}, line {})",
                        n.p, n.uid, n.name, n.id, n.line
                    );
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
            "continue" => format!(
                "the run that did not end ({}) goes on from its stop",
                one_line(done)
            ),
            "restart" => format!(
                "the run that did not end ({}) runs again from its first step",
                one_line(done)
            ),
            // Said once, by the closing line (exit 5) that tells how to go on.
            _ => return None,
        },
        SessionEvent::Recording {
            run, kind, path, ..
        } => {
            format!("run {} recorded in {} ({kind})", run + 1, one_line(path))
        }
        SessionEvent::RecoveryDecided { .. } => recovery_decided(s)?,
        SessionEvent::SessionEnded(e) => ended(e),
        SessionEvent::SessionStatus { .. }
        | SessionEvent::Plugins { .. }
        | SessionEvent::AcceptTree { .. }
        | SessionEvent::AcceptRepair { .. }
        | SessionEvent::AskRestart { .. } => return None,
    })
}

/// The session's last event: its result and exit code, each step planned
/// against verified, and the files written (the run's end line, with the
/// same facts, closes the trace).
fn ended(e: &crate::session::SessionEnded) -> String {
    let mut s = format!("session ended: {} (exit {})", e.result, e.exit);
    if let Some(err) = &e.error {
        s += &format!(": {}", one_line(err));
    }
    if !e.steps.is_empty() {
        s += "\nsteps, planned against verified:";
        for r in &e.steps {
            s += &format!("\n  {}", one_line(&r.line()));
        }
    }
    for f in e.file_lines() {
        s += &format!("\n{}", one_line(&f));
    }
    s
}

/// A repair round's outcome: kept, not kept, sent back, or none offered.
fn recovery_decided(s: &SessionEvent) -> Option<String> {
    let SessionEvent::RecoveryDecided {
        round,
        decision,
        version,
        by,
        why,
    } = s
    else {
        return None;
    };
    let mut s = crate::session::recovery::decision_words(*round, decision, *version, by);
    if let Some(w) = why {
        s += &format!(": {}", one_line(w));
    }
    Some(s)
}

/// An execution's event, by family; `label` names a node by its uid.
fn exec(s: &Stamped, label: &dyn Fn(u32) -> String) -> Option<String> {
    let t = s.t;
    let what = match &s.event {
        ExecEvent::RunStarted { .. }
        | ExecEvent::ActionStarted { .. }
        | ExecEvent::ActionEnded { .. }
        | ExecEvent::Stopped { .. } => run(&s.event)?,
        ExecEvent::Clamped { .. }
        | ExecEvent::Refused { .. }
        | ExecEvent::PolicyLate { .. }
        | ExecEvent::Verdict { .. }
        | ExecEvent::OperatorAlert { .. }
        | ExecEvent::PluginFault { .. }
        | ExecEvent::PluginStatus { .. } => edge(&s.event, label)?,
        ExecEvent::Node(n) => node(n, label)?,
        ExecEvent::BreakpointHeld { .. }
        | ExecEvent::BreakpointReleased { .. }
        | ExecEvent::MonitorHooks { .. }
        | ExecEvent::HookSet { .. }
        | ExecEvent::HookRemoved { .. }
        | ExecEvent::HookApplied { .. } => monitor(&s.event, label)?,
        ExecEvent::RecoveryStarted { .. } | ExecEvent::RunResumed { .. } => recovery(&s.event)?,
        _ => return None,
    };
    // A run's start is its heading; every other line is at its time.
    Some(match &s.event {
        ExecEvent::RunStarted { .. } => what,
        _ => format!("{t:>8.2}s  {what}"),
    })
}

/// A run's start and stop, and each action it runs.
fn run(e: &ExecEvent) -> Option<String> {
    Some(match e {
        // A BT.CPP log read back (`replay FILE.btlog`) has no rate.
        ExecEvent::RunStarted {
            tree: file,
            robot,
            rate_hz,
            ..
        } if *rate_hz == 0.0 => format!("replaying {file}, as {robot} recorded it"),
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
            "▶ {name} [{id} via {policy}]{}",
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
            "■ {id} → {status} ({}, {steps} steps, {duration_s:.2} s{}{})",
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
        ExecEvent::Stopped { latency_ms } => format!(
            "stopped by the operator: tree halted and robot stopped {latency_ms:.1} ms after the request"
        ),
        _ => return None,
    })
}

/// What the robot edge, the checkers and the plugins report.
fn edge(e: &ExecEvent, label: &dyn Fn(u32) -> String) -> Option<String> {
    Some(match e {
        ExecEvent::Clamped {
            joint,
            wanted,
            sent,
            why,
            ..
        } => format!("⚠ robot edge: {joint} {wanted:.3} clamped to {sent:.3} ({why})"),
        ExecEvent::Refused { id, reason, .. } => format!(
            "✗ robot edge refused {id}: {}; the robot holds",
            one_line(reason)
        ),
        ExecEvent::PolicyLate { policy, held, .. } => {
            format!("⚠ policy '{policy}' was late: the robot held its last target {held} periods")
        }
        ExecEvent::Verdict {
            id,
            verdict,
            reason,
            status,
            ..
        } => format!("? {id}: {verdict} ({}) → {status}", one_line(reason)),
        ExecEvent::OperatorAlert { name, .. } => format!("! OPERATOR ALERT: {name}"),
        ExecEvent::PluginFault { uid, error } => {
            format!("✗ {}: {}", label(*uid), one_line(error))
        }
        ExecEvent::PluginStatus {
            instance, state, ..
        } => format!(
            "✗ {instance}: {}",
            serde_json::to_value(state)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_default()
        ),
        _ => return None,
    })
}

/// The tree's own events a session's trace shows: a retry or repeat that
/// moved on, a skip, a blackboard write.
fn node(n: &NodeEvent, label: &dyn Fn(u32) -> String) -> Option<String> {
    Some(match n {
        NodeEvent::Counter { uid, counter, .. } if counter.done > 0 => format!(
            "↻ {} {}",
            label(*uid),
            render::counter_text(*counter, false)
        ),
        NodeEvent::Skipped { uid, .. } => format!("- {} skipped", label(*uid)),
        NodeEvent::BlackboardWrite {
            uid, key, value, ..
        } => match value {
            Some(v) => format!("✎ {}: {} := {}", label(*uid), one_line(key), one_line(v)),
            None => format!("✎ {}: {} unset", label(*uid), one_line(key)),
        },
        _ => return None,
    })
}

/// A monitor's breakpoints and hooks.
fn monitor(e: &ExecEvent, label: &dyn Fn(u32) -> String) -> Option<String> {
    use super::super::hooks;
    Some(match e {
        ExecEvent::BreakpointHeld { uid, by, .. } => format!(
            "⏸ paused at breakpoint by {}: {}; the robot holds",
            one_line(by),
            label(*uid)
        ),
        ExecEvent::BreakpointReleased { uid, by, why: None } => format!(
            "▷ breakpoint at {} released by {}",
            label(*uid),
            one_line(by)
        ),
        ExecEvent::BreakpointReleased {
            uid,
            by,
            why: Some(why),
        } => format!(
            "▷ {}'s breakpoint at {} let go: {}",
            one_line(by),
            label(*uid),
            one_line(why)
        ),
        ExecEvent::MonitorHooks { by, hold_s } => format!(
            "⚠ {} may hold the tree at breakpoints (at most {hold_s:.0} s each) and replace node results: the operator allowed its hooks",
            one_line(by)
        ),
        ExecEvent::HookSet {
            uid,
            kind,
            position,
            status,
            by,
            ..
        } => format!(
            "⚠ {}",
            hooks::hook_set(&label(*uid), *kind, *position, *status, &one_line(by))
        ),
        ExecEvent::HookRemoved {
            uid, kind, by, why, ..
        } => format!(
            "- {}'s {} on {} removed: {}",
            one_line(by),
            hooks::hook_kind(*kind),
            label(*uid),
            one_line(why)
        ),
        ExecEvent::HookApplied {
            uid,
            kind,
            status,
            by,
            times,
            ..
        } => format!(
            "⚠ {}",
            hooks::hook_applied(&label(*uid), *kind, *status, &one_line(by), *times)
        ),
        _ => return None,
    })
}

/// A failed step's repair: the hold, and where the run goes on.
fn recovery(e: &ExecEvent) -> Option<String> {
    Some(match e {
        ExecEvent::RecoveryStarted { failure } => format!(
            "⚠ {}: the robot holds while the plan is repaired at {}",
            one_line(&failure.summary()),
            one_line(&failure.path)
        ),
        ExecEvent::RunResumed {
            at,
            replaced: Some(_),
            version,
            ..
        } => format!(
            "↻ resumed at {} in the repaired tree v{version}",
            one_line(&at.path)
        ),
        ExecEvent::RunResumed { at, note, .. } => format!(
            "↻ resumed at {} ({})",
            one_line(&at.path),
            one_line(note.as_deref().unwrap_or("no repair"))
        ),
        _ => return None,
    })
}

/// A `bt run` line: each tree event at its tick, the node by uid, glyph and
/// path; what the root returned. A counter back at 0 is a reset, not shown.
fn dry_run(d: &DryRunLine, trace: Option<&Trace>) -> Option<String> {
    let n = match &d.event {
        DryRunEvent::Root { status } => return Some(format!("  root → {status}")),
        DryRunEvent::Node(n) => n,
    };
    let printable = moa_plugin_api::diagnostics::printable;
    let what = match n {
        NodeEvent::LeafTick { call, returns, .. } => format!(
            "{} → {returns}",
            match call {
                Call::Start => "start",
                Call::Tick => "tick",
            }
        ),
        NodeEvent::Halted { .. } => "halted".to_string(),
        NodeEvent::Counter { counter, .. } if counter.done == 0 => return None,
        NodeEvent::Counter { counter, .. } => render::counter_text(*counter, false),
        NodeEvent::Transition { from, to, .. } => format!("{from} → {to}"),
        NodeEvent::Skipped { .. } => "skipped".to_string(),
        NodeEvent::BlackboardWrite { key, value, .. } => match value {
            Some(v) => format!("{} := {}", printable(key), printable(v)),
            None => format!("{} unset", printable(key)),
        },
    };
    let (t, uid) = (d.tick, n.uid());
    Some(match trace.and_then(|tr| tr.labels.get(&uid)) {
        Some(l) => format!("tick {t:>3}  uid {uid:>3} {}  {what}", l.full()),
        None => format!("tick {t:>3}  uid {uid:>3}  {what}"),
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
    use crate::bt::engine::{Category, HookKind, Status};
    use crate::exec::NodeRow;

    #[test]
    fn the_closing_table_says_under_its_rows_what_a_monitors_hooks_did() {
        let row = |uid, kind, id: &str, name: Option<&str>| NodeRow {
            uid,
            parent: None,
            kind,
            id: id.into(),
            name: name.map(str::to_string),
            line: uid,
            num_cycles: None,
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
