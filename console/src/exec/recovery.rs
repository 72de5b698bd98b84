//! Recovery at a failed node: when a step's retries are spent and its staff
//! fallback (`InformStaffProblem` under a Fallback) is about to run, or a step
//! that no staff fallback catches has failed so that the run would end, the
//! run holds there (the robot in its safe state, holding its last target), gathers
//! what a planner needs ([`FailureContext`]) and asks its [`Recovery`] for a
//! decision: a repaired tree to go on with, the staff fallback as planned, or a
//! stop. The executor swaps the tree without redoing finished work
//! (`Tree::resume_from`).

use super::events::ExecEvent;
use crate::bt::engine::{HookVerdict, Status, TickHooks, Tree};
use crate::bt::Document;
use std::collections::HashSet;
use std::sync::{Arc, Mutex};

pub use super::events::{Attempt, FailureContext, ImageRef, VerdictLine};

/// The decision on a failure.
#[derive(Debug, Clone)]
pub enum RecoveryDecision {
    /// Go on with this tree, which replaces the failed subtree: `version` is
    /// the session's tree version (0 when none), for the record.
    Swap { doc: Box<Document>, version: u32 },
    /// Go on as planned: the staff fallback runs.
    Decline { why: String },
    /// Stop the run (the robot safe-stops).
    Stop,
}

/// The session's side: whether a failure is offered for repair, and, while
/// the robot holds, the decision once there is one. Called on the control
/// loop's thread between ticks, after the robot was told to hold its last
/// target; in real time the watchdog keeps it held if a call takes longer
/// than two periods, and a stop ends the run once the call returns.
pub trait Recovery {
    /// A failure was found; true when a repair is under way for it (the run
    /// holds until `poll` decides), false to let the staff fallback run.
    fn begin(&mut self, failure: &FailureContext, tree_file: &str) -> bool;
    /// The decision, if there is one yet; waits at most `wait` for it.
    fn poll(&mut self, wait: std::time::Duration) -> Option<RecoveryDecision>;
}

/// Holds the run before each staff fallback, and after each step whose failure
/// would end the run, until the executor releases it.
#[derive(Default)]
pub(super) struct StaffHold {
    pub staff: Mutex<HashSet<u32>>,
    /// Steps whose FAILURE would end the run (`fatal_points`).
    fatal: Mutex<HashSet<u32>>,
    released: Mutex<HashSet<u32>>,
}

impl StaffHold {
    pub fn arm(&self, tree: &Tree) {
        let staff: HashSet<u32> = staff_points(tree).into_iter().map(|(s, _)| s).collect();
        *lock(&self.staff) = staff;
        *lock(&self.fatal) = fatal_points(tree).into_iter().collect();
        lock(&self.released).clear();
    }

    pub fn release(&self, uid: u32) {
        lock(&self.released).insert(uid);
    }

    pub fn is_point(&self, uid: u32) -> bool {
        lock(&self.staff).contains(&uid) || self.is_fatal(uid)
    }

    /// A step held after it failed (not a staff fallback about to run).
    pub fn is_fatal(&self, uid: u32) -> bool {
        lock(&self.fatal).contains(&uid)
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl TickHooks for StaffHold {
    fn armed(&self) -> bool {
        true
    }
    fn before(&self, uid: u32) -> HookVerdict {
        if lock(&self.staff).contains(&uid) && !lock(&self.released).contains(&uid) {
            HookVerdict::Hold
        } else {
            HookVerdict::Go
        }
    }
    fn after(&self, uid: u32, status: Status) -> HookVerdict {
        // A step that would end the run holds, its FAILURE kept, until the
        // recovery decides; released once, the FAILURE goes up as it came.
        if status == Status::Failure && self.is_fatal(uid) {
            return if lock(&self.released).remove(&uid) {
                HookVerdict::Go
            } else {
                HookVerdict::Hold
            };
        }
        // Released for one run of the fallback: the next failure asks again.
        if status.is_completed() {
            lock(&self.released).remove(&uid);
        }
        HookVerdict::Go
    }
}

/// Several monitors' hooks on one tree: the first that does not say Go decides.
pub(super) struct Chain(pub Vec<Arc<dyn TickHooks>>);

impl TickHooks for Chain {
    fn armed(&self) -> bool {
        self.0.iter().any(|h| h.armed())
    }
    fn before(&self, uid: u32) -> HookVerdict {
        self.0
            .iter()
            .filter(|h| h.armed())
            .map(|h| h.before(uid))
            .find(|v| *v != HookVerdict::Go)
            .unwrap_or(HookVerdict::Go)
    }
    fn after(&self, uid: u32, status: Status) -> HookVerdict {
        let mut verdict = HookVerdict::Go;
        for h in self.0.iter().filter(|h| h.armed()) {
            let v = h.after(uid, status);
            if verdict == HookVerdict::Go {
                verdict = v;
            }
        }
        verdict
    }
    fn take_notes(&self) -> Vec<crate::bt::engine::HookNote> {
        self.0.iter().flat_map(|h| h.take_notes()).collect()
    }
    fn release_hold(&self, uid: u32, why: &str) {
        for h in &self.0 {
            h.release_hold(uid, why);
        }
    }
}

/// Each staff fallback of the tree with the Fallback it is the last child of:
/// (staff uid, fallback uid).
pub fn staff_points(tree: &Tree) -> Vec<(u32, u32)> {
    tree.infos()
        .iter()
        .filter(|i| i.id == super::INFORM_STAFF)
        .filter_map(|i| {
            let p = tree.info(i.parent?)?;
            let fallback = matches!(p.id.as_str(), "Fallback" | "ReactiveFallback" | "Selector");
            (fallback && p.children.last() == Some(&i.uid) && p.children.len() > 1)
                .then_some((i.uid, p.uid))
        })
        .collect()
}

/// The steps whose FAILURE would end the run, where no staff fallback catches
/// it: the children of the root's Sequence (and of Sequences that Repeats and
/// SubTrees hold under it), each a step however deep it is (a Sequence of a
/// precondition and a retry is one step). A step that fails there is held
/// after its tick, its FAILURE kept, and repaired as a staff fallback's is.
pub fn fatal_points(tree: &Tree) -> Vec<u32> {
    let sequence = |i: &crate::bt::engine::NodeInfo| {
        matches!(
            i.id.as_str(),
            "Sequence" | "ReactiveSequence" | "SequenceWithMemory"
        )
    };
    let passes = |i: &crate::bt::engine::NodeInfo| {
        i.id == "Repeat" || i.category == crate::bt::engine::Category::SubTree
    };
    let mut out = Vec::new();
    // (node, whether it is on the root's chain of Sequences)
    let mut stack = vec![(1u32, true)];
    // A tree's nodes are visited once each: the loop is bounded by its size.
    while let Some((uid, top)) = stack.pop() {
        let Some(i) = tree.info(uid) else { continue };
        if passes(i) {
            stack.extend(i.children.iter().map(|c| (*c, top)));
        } else if top && sequence(i) {
            stack.extend(i.children.iter().map(|c| (*c, false)));
        } else {
            out.push(uid);
        }
    }
    out.sort_unstable();
    out
}

/// The run's events a failure context is gathered from, the newest last, each
/// with its number; when each node was last entered (from IDLE), so a failure
/// is told with the attempts of its step's last entry only (cycle 2 of a
/// `Repeat`, not cycle 1's success).
#[derive(Default)]
pub(super) struct History {
    events: std::collections::VecDeque<(u64, ExecEvent)>,
    seq: u64,
    entered: std::collections::HashMap<u32, u64>,
    /// Actions that ended SUCCESS in trees swapped out by a repair.
    done_before: Vec<String>,
}

/// Enough for a few steps' attempts; older ones are of no use to a repair.
const HISTORY: usize = 512;

impl History {
    pub fn push(&mut self, e: &ExecEvent) {
        self.seq += 1;
        if let ExecEvent::Node(crate::bt::engine::NodeEvent::Transition {
            uid,
            from: Status::Idle,
            ..
        }) = e
        {
            self.entered.insert(*uid, self.seq);
            return;
        }
        let keep = matches!(
            e,
            ExecEvent::ActionStarted { .. }
                | ExecEvent::ActionEnded { .. }
                | ExecEvent::Verdict { .. }
                | ExecEvent::PluginFault { .. }
                | ExecEvent::Refused { .. }
        );
        if keep {
            if self.events.len() == HISTORY {
                self.events.pop_front();
            }
            self.events.push_back((self.seq, e.clone()));
        }
    }

    /// A repaired tree replaces the running one: its uids are new, so what
    /// happened before is kept only as the actions that succeeded.
    pub fn rebase(&mut self) {
        let done = self.succeeded();
        for id in done {
            if !self.done_before.contains(&id) {
                self.done_before.push(id);
            }
        }
        self.events.clear();
        self.entered.clear();
    }

    fn succeeded(&self) -> Vec<String> {
        let mut out = self.done_before.clone();
        for (_, e) in &self.events {
            if let ExecEvent::ActionEnded {
                id,
                status: Status::Success,
                ..
            } = e
            {
                if !out.contains(id) {
                    out.push(id.clone());
                }
            }
        }
        out
    }

    /// The failure at `fallback` (holding `staff`) as a planner is told it.
    pub fn context(
        &self,
        tree: &Tree,
        fallback: u32,
        staff: u32,
        images: Vec<ImageRef>,
    ) -> FailureContext {
        let since = self.entered.get(&fallback).copied().unwrap_or(0);
        let inside = |seq: u64, uid: u32| seq >= since && within(tree, uid, fallback);
        let mut attempts: Vec<Attempt> = Vec::new();
        let mut checks: Vec<VerdictLine> = Vec::new();
        for (seq, e) in &self.events {
            let seq = *seq;
            match e {
                ExecEvent::ActionStarted {
                    uid,
                    id,
                    policy,
                    attempt,
                    ..
                } if inside(seq, *uid) => attempts.push(Attempt {
                    uid: *uid,
                    action: id.clone(),
                    policy: policy.clone(),
                    attempt: *attempt,
                    end: None,
                    status: None,
                    verdicts: Vec::new(),
                    fault: None,
                }),
                ExecEvent::ActionEnded {
                    uid, status, end, ..
                } if inside(seq, *uid) => {
                    if let Some(a) = attempts.iter_mut().rev().find(|a| a.uid == *uid) {
                        a.end = Some(*end);
                        a.status = Some(*status);
                    }
                }
                ExecEvent::Verdict {
                    uid,
                    id,
                    checker,
                    verdict,
                    reason,
                    ..
                } if inside(seq, *uid) => {
                    let line = VerdictLine {
                        condition: id.clone(),
                        checker: checker.clone(),
                        verdict: *verdict,
                        reason: reason.clone(),
                    };
                    match attempts.last_mut() {
                        Some(a) => a.verdicts.push(line),
                        None => checks.push(line),
                    }
                }
                ExecEvent::PluginFault { uid, error } if inside(seq, *uid) => {
                    if let Some(a) = attempts.last_mut() {
                        a.fault = Some(error.clone());
                    }
                }
                ExecEvent::Refused { uid, reason, .. } if inside(seq, *uid) => {
                    if let Some(a) = attempts.last_mut() {
                        a.fault = Some(format!("refused at the robot edge: {reason}"));
                    }
                }
                _ => {}
            }
        }
        // What ended SUCCESS (in this step's last entry too: the policy's part
        // was done even where its check then failed).
        let succeeded = self.succeeded();
        let info = tree.info(fallback);
        FailureContext {
            uid: fallback,
            id: info.map(|i| i.id.clone()).unwrap_or_default(),
            path: tree.path(fallback),
            line: info.map_or(0, |i| i.span.line),
            col: info.map_or(0, |i| i.span.col),
            staff_uid: staff,
            failed_action: attempts.last().map(|a| a.action.clone()),
            attempts,
            checks,
            succeeded,
            blackboard: tree.root_entries(),
            images,
        }
    }
}

fn within(tree: &Tree, uid: u32, top: u32) -> bool {
    let mut u = Some(uid);
    for _ in 0..=tree.len() {
        match u {
            Some(x) if x == top => return true,
            Some(x) => u = tree.info(x).and_then(|i| i.parent),
            None => return false,
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tree(xml: &str) -> Tree {
        let doc = crate::bt::parse_document(xml, "t.xml").unwrap();
        let mut f = crate::bt::dry_run::ScriptedFactory::new(Vec::new());
        crate::bt::engine::build_tree(&doc, &mut f, Default::default())
            .unwrap()
            .0
    }

    fn names(t: &Tree, uids: &[u32]) -> Vec<String> {
        uids.iter()
            .map(|u| {
                let i = t.info(*u).unwrap();
                i.name.clone().unwrap_or_else(|| i.id.clone())
            })
            .collect()
    }

    #[test]
    fn the_steps_whose_failure_ends_the_run_are_the_root_sequences_children() {
        let t = tree(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M">
            <Sequence name="task">
              <RetryUntilSuccessful name="strawberry" num_attempts="3"><Action ID="A"/></RetryUntilSuccessful>
              <Sequence name="banana"><Condition ID="C"/><Action ID="B"/></Sequence>
              <Repeat name="kiwis" num_cycles="2"><Sequence name="kiwi"><Action ID="K"/></Sequence></Repeat>
              <Fallback name="lid_or_staff"><Action ID="L"/><Action ID="InformStaffProblem"/></Fallback>
            </Sequence></BehaviorTree></root>"#,
        );
        assert_eq!(
            names(&t, &fatal_points(&t)),
            ["strawberry", "banana", "kiwi", "lid_or_staff"],
            "a step whole, through a Repeat; not the root, not inside a step"
        );
        let single = tree(
            r#"<root BTCPP_format="4" main_tree_to_execute="M"><BehaviorTree ID="M"><Fallback name="f"><Action ID="A"/><Action ID="B"/></Fallback></BehaviorTree></root>"#,
        );
        assert_eq!(
            fatal_points(&single),
            [1],
            "a root that is no Sequence is the step"
        );
    }
}
