//! The console's logic without a terminal: an event changes the state and
//! may give commands (a reply to the session, a stop, a bell, quit). Pure: no
//! I/O, no clock (the tick brings the time), so tests drive it directly. The
//! keys are in `keys` and each prompt's module; the execution's events in
//! `exec`.

mod exec;
#[cfg(test)]
mod tests;

pub use super::keys::{key, paste};
use super::operator::{Reply, Request};
use super::sessions::Choice;
use super::state::{App, Part, Prompt, QuestionRow, TurnRows};
use crate::dialogue::DialogueEvent;
use crate::session::{Event, SessionEvent};
use crate::ui::nodes;
use crossterm::event::KeyEvent;
use std::time::Instant;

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
    /// The slow tick: its time (the console's clock), the log's new lines,
    /// the display queue's drops so far, and (live) the model calls under way.
    Tick {
        now: Instant,
        log: Vec<String>,
        dropped: u64,
        calls: Option<Vec<crate::calls::CallView>>,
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
    /// Review: show the recording's first `k` events (back: applied again
    /// from the start).
    Seek(usize),
    /// Review opened from the sessions browser: back to it.
    Back,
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
        AppEvent::Key(k) => on_key(app, k),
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
            // The tree the run that did not end ran, as it left it.
            if let Request::Restart(run) = &r {
                if let Some((version, rows)) = &run.tree {
                    set_tree(app, *version, rows);
                }
            }
            let prompt = Prompt::from_request(r);
            if let Some(v) = prompt.component().view() {
                app.view = v;
            }
            app.prompt = Some(prompt);
            app.dirty = true;
            Vec::new()
        }
        AppEvent::Tick {
            now,
            log,
            dropped,
            calls,
        } => {
            app.now = Some(now);
            app.dirty |= !log.is_empty();
            if let Some(calls) = calls {
                // Shown to a tenth of a second: redraw when that moves.
                app.dirty |= !calls.is_empty() || !app.calls.is_empty();
                app.calls = calls;
            }
            // The asking timer and a running action's budget count down.
            app.dirty |= app.asking.is_some() || app.exec.action.is_some();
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

/// A key to the screen that has it: the browser, a recording, or a session.
fn on_key(app: &mut App, k: KeyEvent) -> Vec<Command> {
    if app.browse.is_some() {
        super::keys::browse(app, k)
    } else if app.review.is_some() {
        super::keys::review(app, k)
    } else {
        key(app, k)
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

fn set_tree(app: &mut App, version: u32, rows: &crate::bt::TreeRows) {
    match rows.get() {
        None => app.log_line(format!(
            "tree v{version} cannot be shown: it came without its rows"
        )),
        Some(Err(e)) => app.log_line(format!("tree v{version} cannot be shown: {e}")),
        Some(Ok(nodes)) => {
            let nodes = nodes.to_vec();
            let before = app
                .tree
                .before_repair
                .as_ref()
                .map_or(&app.tree.nodes, |b| &b.nodes);
            app.tree.changed = nodes::changed(before, &nodes);
            app.tree.version = version;
            app.tree.nodes = nodes;
            app.tree.marks = None;
            app.tree.folded.clear();
            app.tree.weak.clear();
            app.tree.p.clear();
        }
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
            let t = &mut app.call_tally;
            if !t.numbers.contains_key(&c.call) {
                t.started += 1;
                t.numbers.insert(c.call, t.started);
            }
            if !app.calls.iter().any(|v| v.call == c.call) {
                app.calls.push(crate::calls::CallView {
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
            if app.call_tally.numbers.remove(&c.call).is_some() {
                app.call_tally.finished_s += c.latency_ms / 1000.0;
            }
            llm_line(app, c);
        }
        Event::Plugin(p) => app.log_line(format!("{} {}: {}", p.plugin, p.kind, p.payload)),
        Event::DryRun(_) => {}
        Event::Session(s) => apply_session(app, s),
        Event::Dialogue(d) => apply_dialogue(app, d),
        Event::Exec(s) => exec::apply(app, s, &mut out),
    }
    out
}

/// A finished model call in the log: what, how long, its tokens and retries.
fn llm_line(app: &mut App, c: &crate::session::event::LlmCall) {
    let mut s = format!("llm {} {} {:.0} ms", c.model, c.purpose, c.latency_ms);
    if let Some(n) = c.completion_tokens {
        s += &format!(", {n} token{}", if n == 1 { "" } else { "s" });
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

fn apply_session(app: &mut App, s: &SessionEvent) {
    match s {
        SessionEvent::SessionEnded(e) => super::views::end::open(app, e),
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
        } => {
            if !app.files.contains(path) {
                app.files.push(path.clone());
            }
            app.log_line(format!("run {} recorded in {path} ({kind})", run + 1))
        }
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
        } => {
            // Not kept and the run stops: the view shows the tree that ran,
            // where the stop's halted statuses land.
            if decision == "stop" {
                exec::back_to_running(app);
            }
            app.log_line(format!(
                "{}{}",
                crate::session::recovery::decision_words(*round, decision, *version, by),
                why.as_ref().map(|w| format!(": {w}")).unwrap_or_default()
            ))
        }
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
        } => app.asking = Some((expert.clone(), questions.clone(), app.now)),
        DialogueEvent::Tree {
            turn,
            version,
            repairs,
            rows,
            ..
        } => {
            app.tree.versions.insert(*version, (*turn, *repairs));
            // Versions are counted across the session (a repair round makes
            // two): each said where it came from, so no jump goes unexplained.
            let said = format!("tree v{version}: {}", app.tree.origin(*version));
            app.log_line(said);
            set_tree(app, *version, rows)
        }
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
        | DialogueEvent::Confirm { .. }
        | DialogueEvent::Include { .. } => {}
    }
}
