//! How a session ended, said once as the last event of its stream
//! (`SESSION_ENDED`): the result and the exit code, the steps handed to
//! staff, the repairs kept, each step's planned and verified count, and the
//! files written. The `Ledger` reads them off the stream as it goes (so a
//! recording gives the same rows); every frontend shows these rows and this
//! end line, none computes its own.

use super::exit::Exit;
use super::outcome::{ExecOutcome, PlanOutcome, SessionOutcome};
use crate::bt::engine::{Category, CounterKind, NodeEvent, Status};
use crate::exec::{ActionEnd, ExecEvent, NodeRow, VerdictKind, INFORM_STAFF};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The session's last event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionEnded {
    /// What the end line begins with: the last run's `SUCCESS` / `FAILURE`,
    /// or `stopped`, `declined`, `planned`, `waiting for answers`, `turn
    /// cap`, `left as it was`, `already executed`, `failed`.
    pub result: String,
    /// The process's exit status for this outcome (`moa-console --help`).
    pub exit: u8,
    /// The runs that started (`--runs K`: up to K).
    pub runs: u32,
    /// The last run's time on the robot's clock.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim_time_s: Option<f64>,
    /// Steps handed to staff: one per staff alert (`handed_to_staff`'s length).
    pub staff: u32,
    #[serde(default)]
    pub handed_to_staff: Vec<HandOff>,
    /// Repairs that went into the running tree.
    pub repairs_kept: u32,
    /// Every step (action) of the tree, planned against verified.
    #[serde(default)]
    pub steps: Vec<StepRow>,
    pub files: Files,
    /// The session's own error, when it failed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// A staff alert and the step it stood in for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandOff {
    /// The action the alert's fallback stood in for (none: not found).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step: Option<String>,
    /// The alert's node name ("ask staff: banana").
    pub alert: String,
    pub run: u32,
    pub t: f64,
}

/// One step (an action ID) over the session's runs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRow {
    /// The action's ID.
    pub step: String,
    pub name: String,
    /// How many times the tree asks for it (its Repeat's cycles, per run).
    pub planned: u32,
    /// Attempts whose verifying condition held (with none after the action: it succeeded).
    pub verified: u32,
    pub attempts: u32,
    /// Staff alerts that stood in for it.
    pub staff: u32,
    /// The steps a repair put in its place (the step is not in the tree after it).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replaced_by: Vec<String>,
}

impl StepRow {
    /// Verified fewer times than planned.
    pub fn unmet(&self) -> bool {
        self.verified < self.planned
    }

    /// `PutOneBananaInBlender: 1 of 2 verified, 1 handed to staff, replaced by …`.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{}: {} of {} verified",
            self.step, self.verified, self.planned
        );
        if self.attempts > self.verified {
            s += &format!(" ({} attempts)", self.attempts);
        }
        if self.staff > 0 {
            s += &format!(", {} handed to staff", self.staff);
        }
        if !self.replaced_by.is_empty() {
            s += &format!(", replaced by {}", self.replaced_by.join(", "));
        }
        s
    }
}

/// What the session wrote.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Files {
    /// The session's tree folder (`OUT/SESSION`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub out_dir: Option<String>,
    /// Its tree versions and `final.xml`.
    #[serde(default)]
    pub trees: Vec<String>,
    /// The runs' recordings (MCAP, `.btlog`, `.btdb`).
    #[serde(default)]
    pub recordings: Vec<String>,
}

impl SessionEnded {
    /// What is owed after the result: `1 step handed to staff
    /// (PutOneBananaInBlender), PutOneBananaInBlender 1 of 2 verified`, or
    /// `every step verified`; empty when nothing ran.
    pub fn owed(&self) -> String {
        if self.steps.is_empty() && self.staff == 0 {
            return String::new();
        }
        let mut parts = self.owed_parts();
        if self.repairs_kept > 0 {
            parts.push(format!("{} kept", count(self.repairs_kept, "repair")));
        }
        if parts.is_empty() {
            "every step verified".into()
        } else {
            parts.join(", ")
        }
    }

    /// The staff hand-offs (`1 step handed to staff (PutOneBananaInBlender)`)
    /// and the steps verified fewer times than planned, each a part.
    pub fn owed_parts(&self) -> Vec<String> {
        let mut parts = Vec::new();
        if self.staff > 0 {
            let mut by: Vec<&str> = Vec::new();
            for h in &self.handed_to_staff {
                let s = h.step.as_deref().unwrap_or(&h.alert);
                if !by.contains(&s) {
                    by.push(s);
                }
            }
            parts.push(format!(
                "{} ({})",
                handed_to_staff(self.staff),
                by.join(", ")
            ));
        }
        let unmet: Vec<String> = self
            .steps
            .iter()
            .filter(|r| r.unmet() && r.replaced_by.is_empty())
            .map(|r| format!("{} {} of {}", r.step, r.verified, r.planned))
            .collect();
        if !unmet.is_empty() {
            parts.push(format!("{} verified", unmet.join(", ")));
        }
        parts
    }

    /// The end line every frontend shows: `SUCCESS after 57.1 s — 1 step
    /// handed to staff (PutOneBananaInBlender), PutOneBananaInBlender 1 of 2 verified`.
    pub fn end_line(&self) -> String {
        let mut s = self.result.clone();
        if let Some(t) = self.sim_time_s {
            s += &format!(" after {t:.1} s");
        }
        let owed = self.owed();
        if !owed.is_empty() {
            s += &format!(" — {owed}");
        }
        if let Some(e) = &self.error {
            s += &format!(": {e}");
        }
        s
    }

    /// Every file, one line each (`trees`, then recordings).
    pub fn file_lines(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(d) = &self.files.out_dir {
            v.push(format!("trees in {d}/"));
        }
        v.extend(self.files.trees.iter().map(|t| format!("  {t}")));
        v.extend(
            self.files
                .recordings
                .iter()
                .map(|r| format!("recording {r}")),
        );
        v
    }
}

/// The words every frontend counts staff hand-offs in: `1 step handed to
/// staff`, `no step handed to staff`. Hand-offs are steps, never alerts (an
/// alert line counts alerts, of which a hand-off's is one kind); the number is
/// `SessionEnded::staff` or, for a run not ended, its `OPERATOR_ALERT`s.
pub fn handed_to_staff(n: u32) -> String {
    match n {
        0 => "no step handed to staff".into(),
        n => format!("{} handed to staff", count(n, "step")),
    }
}

/// `n` and the noun, singular for one.
fn count(n: u32, noun: &str) -> String {
    format!("{n} {noun}{}", if n == 1 { "" } else { "s" })
}

/// How a session's work ended, for its last event.
pub enum Ending<'a> {
    Plan(&'a PlanOutcome),
    Exec(&'a ExecOutcome),
    Session(&'a SessionOutcome),
    /// The work's own error.
    Failed(String),
}

/// A frontend's result that ends a session.
pub trait Ends {
    fn ending(&self) -> Ending<'_>;
}

impl Ends for PlanOutcome {
    fn ending(&self) -> Ending<'_> {
        Ending::Plan(self)
    }
}

impl Ends for ExecOutcome {
    fn ending(&self) -> Ending<'_> {
        Ending::Exec(self)
    }
}

impl Ends for SessionOutcome {
    fn ending(&self) -> Ending<'_> {
        Ending::Session(self)
    }
}

impl Ending<'_> {
    /// The result word and the exit status.
    pub fn result(&self) -> (String, Exit) {
        let plan = |p: &PlanOutcome| match p {
            PlanOutcome::Planned { turn_cap: true, .. } => "turn cap",
            PlanOutcome::Planned { .. } => "planned",
            PlanOutcome::NeedOperator { .. } => "waiting for answers",
            PlanOutcome::Stopped => "stopped",
        };
        let exec = |o: &ExecOutcome| match o.runs.last() {
            _ if o.stopped => "stopped".to_string(),
            Some(r) => r.status.to_string(),
            None => "no run".to_string(),
        };
        match self {
            Ending::Plan(p) => (plan(p).into(), Exit::of_plan(p)),
            Ending::Exec(o) => (exec(o), Exit::of_exec(o)),
            Ending::Session(s) => (
                match s {
                    SessionOutcome::Planned(p) => plan(p).into(),
                    SessionOutcome::Declined => "declined".into(),
                    SessionOutcome::Executed(o) => exec(o),
                    SessionOutcome::AlreadyExecuted => "already executed".into(),
                    SessionOutcome::NotRestarted { .. } => "left as it was".into(),
                },
                Exit::of_session(s),
            ),
            Ending::Failed(_) => ("failed".into(), Exit::Failed),
        }
    }
}

/// The tallies of the stream so far, by step.
#[derive(Debug, Default)]
pub struct Ledger {
    /// The running tree's nodes, by uid.
    nodes: BTreeMap<u32, NodeRow>,
    rows: Vec<StepRow>,
    /// This run's planned count per uid of the running tree.
    planned: BTreeMap<u32, u32>,
    /// Planned counts of steps a swap kept, by ID (the new tree's uids differ).
    carried: BTreeMap<String, u32>,
    /// The last tree version's steps with the cycles their Repeats ask for
    /// (literal `num_cycles` multiplied down the path): uid → (ID, count).
    /// A run of that tree plans them so, before any Repeat has ticked.
    cycles: BTreeMap<u32, (String, u32)>,
    /// An action that ended, its verifying condition not yet seen: (uid, ok).
    pending: Option<(u32, bool)>,
    handed: Vec<HandOff>,
    repairs: u32,
    recordings: Vec<String>,
    runs: u32,
    sim_time_s: Option<f64>,
    open: bool,
}

impl Ledger {
    pub fn observe(&mut self, e: &super::Event) {
        use super::{Event, SessionEvent};
        match e {
            Event::Exec(s) => self.exec(s.t, &s.event),
            Event::Dialogue(crate::dialogue::DialogueEvent::Tree { rows, .. }) => {
                if let Some(Ok(nodes)) = rows.get() {
                    self.cycles = repeat_cycles(nodes);
                }
            }
            Event::Session(SessionEvent::Recording { path, .. })
                if !self.recordings.contains(path) =>
            {
                self.recordings.push(path.clone())
            }
            _ => {}
        }
    }

    fn exec(&mut self, t: f64, e: &ExecEvent) {
        match e {
            ExecEvent::RunStarted { nodes, .. } => {
                self.close_run();
                self.runs += 1;
                self.open = true;
                self.set_tree(nodes);
            }
            ExecEvent::RunResumed {
                replaced: Some(_),
                nodes,
                ..
            } if !nodes.is_empty() => self.swap(nodes),
            ExecEvent::ActionStarted { uid, cycle, .. } => {
                self.settle();
                if let Some((_, n)) = cycle.filter(|(_, n)| *n > 0) {
                    let p = self.planned.entry(*uid).or_insert(1);
                    *p = (*p).max(n as u32);
                }
            }
            ExecEvent::ActionEnded {
                uid,
                id,
                status,
                end,
                ..
            } => {
                self.settle();
                self.row(id, *uid).attempts += 1;
                if *end != ActionEnd::Halted {
                    self.pending = Some((*uid, *status == Status::Success));
                }
            }
            ExecEvent::Verdict { uid, verdict, .. } => match self.pending.take() {
                // The action's own condition: verified when it holds.
                Some((a, _)) if self.parent(a) == self.parent(*uid) => {
                    self.verified_if(a, *verdict == VerdictKind::Holds)
                }
                Some(p) => {
                    self.pending = Some(p);
                    self.settle();
                }
                None => {}
            },
            ExecEvent::OperatorAlert { uid, name } => {
                self.settle();
                self.alert(*uid, name, t);
            }
            ExecEvent::Node(NodeEvent::Counter { uid, counter, .. })
                if counter.kind == CounterKind::Repeat && counter.total > 0 =>
            {
                let steps: Vec<u32> = self.steps_under(*uid);
                for s in steps {
                    let p = self.planned.entry(s).or_insert(1);
                    *p = (*p).max(counter.total as u32);
                }
            }
            ExecEvent::RunEnded { sim_time_s, .. } => {
                self.sim_time_s = Some(*sim_time_s);
                self.close_run();
            }
            _ => {}
        }
    }

    fn set_tree(&mut self, nodes: &[NodeRow]) {
        self.nodes = nodes.iter().map(|n| (n.uid, n.clone())).collect();
        self.planned.clear();
        // The rows' own Repeat counts (`exec` has no tree version); a stream
        // written before rows carried them, the last tree version's.
        let by: BTreeMap<u32, (Option<u32>, u32)> = nodes
            .iter()
            .map(|n| (n.uid, (n.parent, n.num_cycles.unwrap_or(1))))
            .collect();
        for n in nodes.iter().filter(|n| is_step(n)) {
            let rows = cycles_above(&by, n.parent);
            let cycles = match self.cycles.get(&n.uid) {
                Some((id, k)) if *id == n.id => rows.max(*k),
                _ => rows,
            };
            self.planned.insert(n.uid, cycles);
            self.row(&n.id, n.uid);
        }
    }

    /// A repair went in: the steps it took out are told what replaced them;
    /// the planned counts of those it kept go on under their ID.
    fn swap(&mut self, nodes: &[NodeRow]) {
        self.settle();
        self.repairs += 1;
        let ids = |ns: &mut dyn Iterator<Item = &NodeRow>| -> Vec<String> {
            let mut v: Vec<String> = ns.filter(|n| is_step(n)).map(|n| n.id.clone()).collect();
            v.dedup();
            v
        };
        let old = ids(&mut self.nodes.values());
        let new = ids(&mut nodes.iter());
        let added: Vec<String> = new.iter().filter(|i| !old.contains(i)).cloned().collect();
        for (id, p) in self.planned_by_id() {
            if new.contains(&id) {
                self.carried.insert(id, p);
            } else {
                let r = self.row(&id, 0);
                r.planned += p;
                for a in &added {
                    if !r.replaced_by.contains(a) {
                        r.replaced_by.push(a.clone());
                    }
                }
            }
        }
        self.set_tree(nodes);
    }

    fn planned_by_id(&self) -> BTreeMap<String, u32> {
        let mut by: BTreeMap<String, u32> = BTreeMap::new();
        for (uid, p) in &self.planned {
            if let Some(n) = self.nodes.get(uid) {
                *by.entry(n.id.clone()).or_default() += p;
            }
        }
        by
    }

    fn close_run(&mut self) {
        self.settle();
        if !std::mem::take(&mut self.open) {
            return;
        }
        let mut by = self.planned_by_id();
        for (id, p) in std::mem::take(&mut self.carried) {
            let e = by.entry(id).or_default();
            *e = (*e).max(p);
        }
        for (id, p) in by {
            self.row(&id, 0).planned += p;
        }
        self.planned.clear();
    }

    /// An action whose verifying condition did not come: it counts as it ended.
    fn settle(&mut self) {
        if let Some((uid, true)) = self.pending.take() {
            self.verified(uid);
        }
    }

    fn verified_if(&mut self, uid: u32, holds: bool) {
        if holds {
            self.verified(uid);
        }
    }

    fn verified(&mut self, uid: u32) {
        if let Some(id) = self.nodes.get(&uid).map(|n| n.id.clone()) {
            self.row(&id, uid).verified += 1;
        }
    }

    fn alert(&mut self, uid: u32, name: &str, t: f64) {
        let step = self
            .parent(uid)
            .and_then(|p| self.steps_under(p).first().copied())
            .and_then(|s| self.nodes.get(&s).map(|n| n.id.clone()));
        if let Some(s) = &step {
            self.row(s, 0).staff += 1;
        }
        self.handed.push(HandOff {
            step,
            alert: name.to_string(),
            run: self.runs,
            t,
        });
    }

    fn parent(&self, uid: u32) -> Option<u32> {
        self.nodes.get(&uid).and_then(|n| n.parent)
    }

    /// The steps below `uid`, in uid order.
    fn steps_under(&self, uid: u32) -> Vec<u32> {
        let below = |mut n: u32| loop {
            match self.parent(n) {
                Some(p) if p == uid => return true,
                Some(p) => n = p,
                None => return false,
            }
        };
        self.nodes
            .values()
            .filter(|n| is_step(n) && below(n.uid))
            .map(|n| n.uid)
            .collect()
    }

    /// The row of step `id` (made at its first sight, named by node `uid`).
    fn row(&mut self, id: &str, uid: u32) -> &mut StepRow {
        let at = match self.rows.iter().position(|r| r.step == id) {
            Some(i) => i,
            None => {
                let name = self
                    .nodes
                    .get(&uid)
                    .and_then(|n| n.name.clone())
                    .unwrap_or_else(|| id.to_string());
                self.rows.push(StepRow {
                    step: id.to_string(),
                    name,
                    planned: 0,
                    verified: 0,
                    attempts: 0,
                    staff: 0,
                    replaced_by: Vec::new(),
                });
                self.rows.len() - 1
            }
        };
        &mut self.rows[at]
    }

    /// The last event: the ledger's rows with the outcome, its exit code and
    /// the files written.
    pub fn ended(mut self, how: &Ending<'_>, files: Files) -> SessionEnded {
        self.close_run();
        let (result, exit) = how.result();
        let mut files = files;
        files.recordings = self.recordings;
        SessionEnded {
            result,
            exit: exit.code(),
            runs: self.runs,
            sim_time_s: self.sim_time_s,
            staff: self.handed.len() as u32,
            handed_to_staff: self.handed,
            repairs_kept: self.repairs,
            steps: self.rows,
            files,
            error: match how {
                Ending::Failed(e) => Some(e.clone()),
                _ => None,
            },
        }
    }
}

/// What the ledger reads: runs, actions, verdicts, alerts, repeat counters,
/// swaps and the session's own events; the rest (transitions, plugins, the
/// dialogue, model calls) is left to the other subscribers.
pub fn unread(e: &super::Event) -> bool {
    use super::Event;
    match e {
        Event::Exec(s) => !matches!(
            s.event,
            ExecEvent::RunStarted { .. }
                | ExecEvent::RunResumed { .. }
                | ExecEvent::ActionStarted { .. }
                | ExecEvent::ActionEnded { .. }
                | ExecEvent::Verdict { .. }
                | ExecEvent::OperatorAlert { .. }
                | ExecEvent::RunEnded { .. }
                | ExecEvent::Node(NodeEvent::Counter { .. })
        ),
        Event::Session(_) => false,
        Event::Dialogue(d) => !matches!(d, crate::dialogue::DialogueEvent::Tree { .. }),
        _ => true,
    }
}

/// Each action's planned count in a tree as written: the product of the
/// literal `num_cycles` of the Repeats above it (a blackboard value counts 1;
/// the product saturates).
fn repeat_cycles(nodes: &[crate::bt::engine::NodeInfo]) -> BTreeMap<u32, (String, u32)> {
    let by: BTreeMap<u32, (Option<u32>, u32)> = nodes
        .iter()
        .map(|n| (n.uid, (n.parent, n.literal_cycles().unwrap_or(1))))
        .collect();
    nodes
        .iter()
        .filter(|n| n.category == Category::Action)
        .map(|n| (n.uid, (n.id.clone(), cycles_above(&by, n.parent))))
        .collect()
}

/// The product of the cycles from `at` up to the root, over nodes by uid as
/// (parent, cycles). The walk stops after as many steps as there are nodes,
/// so parent links that loop (a stream's rows are input) cannot hold it.
fn cycles_above(by: &BTreeMap<u32, (Option<u32>, u32)>, mut at: Option<u32>) -> u32 {
    let mut k = 1u32;
    for _ in 0..by.len() {
        let Some((parent, cycles)) = at.and_then(|u| by.get(&u)) else {
            break;
        };
        k = k.saturating_mul(*cycles);
        at = *parent;
    }
    k
}

/// An action the robot does: every action but the staff alert and the
/// engine's own (`AlwaysSuccess`, `Script`, `Sleep` …).
fn is_step(n: &NodeRow) -> bool {
    n.kind == Category::Action
        && n.id != INFORM_STAFF
        && crate::bt::schema::builtin(&n.id).is_none()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::exec::{LoopStats, ResumedAt, Stamped};
    use crate::session::Event;

    fn row(uid: u32, parent: Option<u32>, kind: Category, id: &str) -> NodeRow {
        NodeRow {
            uid,
            parent,
            kind,
            id: id.into(),
            name: None,
            line: uid,
            num_cycles: None,
        }
    }

    /// Bananas twice (verified by a condition, the staff as the fallback),
    /// then the lid once (no condition after it).
    fn tree(step: &str) -> Vec<NodeRow> {
        vec![
            row(1, None, Category::Control, "Sequence"),
            row(2, Some(1), Category::Decorator, "Repeat"),
            row(3, Some(2), Category::Control, "Fallback"),
            row(4, Some(3), Category::Control, "Sequence"),
            row(5, Some(4), Category::Action, step),
            row(6, Some(4), Category::Condition, "IsFruitInBlender"),
            row(7, Some(3), Category::Action, INFORM_STAFF),
            row(8, Some(1), Category::Action, "CloseBlenderLid"),
        ]
    }

    fn ex(t: f64, event: ExecEvent) -> Event {
        Event::Exec(Stamped { t, event })
    }

    fn started(uid: u32, id: &str, cycle: Option<(i32, i32)>) -> ExecEvent {
        ExecEvent::ActionStarted {
            uid,
            id: id.into(),
            name: id.into(),
            policy: "skills".into(),
            attempt: None,
            cycle,
            budget_s: 20.0,
            instruction: String::new(),
        }
    }

    fn ended(uid: u32, id: &str) -> ExecEvent {
        ExecEvent::ActionEnded {
            uid,
            id: id.into(),
            policy: "skills".into(),
            status: Status::Success,
            end: ActionEnd::Done,
            steps: 10,
            duration_s: 3.0,
            held: 0,
            clamps: 0,
        }
    }

    fn verdict(holds: bool) -> ExecEvent {
        ExecEvent::Verdict {
            uid: 6,
            id: "IsFruitInBlender".into(),
            checker: "truth".into(),
            verdict: if holds {
                VerdictKind::Holds
            } else {
                VerdictKind::DoesNotHold
            },
            reason: String::new(),
            status: if holds {
                Status::Success
            } else {
                Status::Failure
            },
        }
    }

    fn run_started(nodes: Vec<NodeRow>) -> ExecEvent {
        ExecEvent::RunStarted {
            tree: "t.xml".into(),
            seed: 1,
            robot: "sim-aloha".into(),
            rate_hz: 50.0,
            time_scale: 0.0,
            nodes,
            version: 1,
            continues: None,
        }
    }

    fn run_ended(t: f64) -> ExecEvent {
        ExecEvent::RunEnded {
            status: Status::Success,
            stopped: false,
            ticks: 9,
            sim_time_s: t,
            wall_time_s: 0.1,
            loop_stats: LoopStats::default(),
        }
    }

    fn banana_run() -> Vec<Event> {
        let b = "PutOneBananaInBlender";
        vec![
            ex(0.0, run_started(tree(b))),
            ex(0.0, started(5, b, Some((1, 2)))),
            ex(3.0, ended(5, b)),
            ex(3.0, verdict(true)),
            ex(3.0, started(5, b, Some((2, 2)))),
            ex(6.0, ended(5, b)),
            ex(6.0, verdict(false)),
            ex(
                6.0,
                ExecEvent::OperatorAlert {
                    uid: 7,
                    name: "ask staff: banana".into(),
                },
            ),
            ex(6.0, started(8, "CloseBlenderLid", None)),
            ex(8.0, ended(8, "CloseBlenderLid")),
            ex(8.0, run_ended(8.0)),
        ]
    }

    /// Rows are input: parent links that loop end the walk, not the process.
    #[test]
    fn rows_whose_parents_loop_are_planned_without_hanging() {
        let mut a = row(1, Some(2), Category::Decorator, "Repeat");
        a.num_cycles = Some(2);
        let mut b = row(2, Some(1), Category::Decorator, "Repeat");
        b.num_cycles = Some(3);
        let step = row(3, Some(1), Category::Action, "PutOneKiwiInBlender");
        let e = ledger(&[ex(0.0, run_started(vec![a, b, step]))])
            .ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
        assert_eq!(e.steps[0].planned, 2 * 3 * 2);
    }

    fn ledger(events: &[Event]) -> Ledger {
        let mut l = Ledger::default();
        for e in events {
            l.observe(e);
        }
        l
    }

    /// A run stopped before its Repeat ticked still plans the cycles the
    /// tree asks for (the Repeat's literal `num_cycles`, two nested ones
    /// multiplied), not one.
    #[test]
    fn a_step_not_reached_is_planned_as_often_as_its_repeats_ask() {
        let xml = r#"<root BTCPP_format="4"><BehaviorTree ID="M"><Sequence>
            <Repeat num_cycles="2"><PutOneBananaInBlender/></Repeat>
            <Repeat num_cycles="3"><Repeat num_cycles="2"><PutOneKiwiInBlender/></Repeat></Repeat>
            <Repeat num_cycles="{n}"><CloseBlenderLid/></Repeat>
            </Sequence></BehaviorTree></root>"#;
        let rows = crate::bt::TreeRows::of(xml, "t.xml");
        let infos = rows.get().unwrap().unwrap();
        // Rows as a stream written before they carried the Repeat counts.
        let bare: Vec<NodeRow> = infos
            .iter()
            .map(|n| row(n.uid, n.parent, n.category, &n.id))
            .collect();
        // Rows as RUN_STARTED has them now: each Repeat with its count.
        let counted: Vec<NodeRow> = infos
            .iter()
            .map(|n| NodeRow {
                num_cycles: n.literal_cycles(),
                ..row(n.uid, n.parent, n.category, &n.id)
            })
            .collect();
        assert!(counted.iter().any(|n| n.num_cycles == Some(3)));
        let tree = Event::Dialogue(crate::dialogue::DialogueEvent::Tree {
            turn: 1,
            version: 1,
            repairs: 0,
            path: None,
            rows,
            xml: xml.into(),
        });
        assert!(!unread(&tree), "the ledger reads the tree versions");
        let mut stopped = run_ended(0.5);
        if let ExecEvent::RunEnded { stopped: s, .. } = &mut stopped {
            *s = true;
        }
        let run = ExecOutcome::default();
        // Planned then run (a tree version and bare rows), run as a file
        // (`exec`: no tree version, counted rows) and both: one plan.
        for events in [
            vec![
                tree.clone(),
                ex(0.0, run_started(bare)),
                ex(0.5, stopped.clone()),
            ],
            vec![
                ex(0.0, run_started(counted.clone())),
                ex(0.5, stopped.clone()),
            ],
            vec![tree, ex(0.0, run_started(counted)), ex(0.5, stopped)],
        ] {
            let e = ledger(&events).ended(&Ending::Exec(&run), Files::default());
            let planned: Vec<(&str, u32, u32)> = e
                .steps
                .iter()
                .map(|r| (r.step.as_str(), r.planned, r.verified))
                .collect();
            assert_eq!(
                planned,
                [
                    ("PutOneBananaInBlender", 2, 0),
                    ("PutOneKiwiInBlender", 6, 0),
                    ("CloseBlenderLid", 1, 0)
                ]
            );
        }
    }

    #[test]
    fn a_step_handed_to_staff_is_counted_once_and_named_with_what_was_verified() {
        let run = ExecOutcome::default();
        let e = ledger(&banana_run()).ended(&Ending::Exec(&run), Files::default());
        assert_eq!(e.staff, 1);
        assert_eq!(
            e.handed_to_staff[0].step.as_deref(),
            Some("PutOneBananaInBlender")
        );
        let banana = &e.steps[0];
        assert_eq!(
            (
                banana.planned,
                banana.verified,
                banana.attempts,
                banana.staff
            ),
            (2, 1, 2, 1)
        );
        let lid = &e.steps[1];
        assert_eq!(
            (lid.step.as_str(), lid.planned, lid.verified),
            ("CloseBlenderLid", 1, 1)
        );
        assert_eq!(
            e.owed(),
            "1 step handed to staff (PutOneBananaInBlender), PutOneBananaInBlender 1 of 2 verified"
        );
        assert_eq!(
            banana.line(),
            "PutOneBananaInBlender: 1 of 2 verified (2 attempts), 1 handed to staff"
        );
        // The JSON reads back into the same event.
        let line =
            Event::from(crate::session::SessionEvent::SessionEnded(e.clone())).to_json_line();
        assert!(line.starts_with("{\"event\":\"SESSION_ENDED\""), "{line}");
        assert_eq!(
            Event::from_json_line(&line).unwrap(),
            Event::Session(crate::session::SessionEvent::SessionEnded(e))
        );
    }

    #[test]
    fn a_repair_that_swaps_a_step_says_what_replaced_it() {
        let mut events = banana_run();
        events.truncate(7);
        events.push(ex(
            6.0,
            ExecEvent::RunResumed {
                at: ResumedAt {
                    uid: 5,
                    id: "PutOneKiwiInBlender".into(),
                    path: "root".into(),
                },
                replaced: Some(3),
                tree: "v2.xml".into(),
                version: 2,
                nodes: tree("PutOneKiwiInBlender"),
                note: None,
            },
        ));
        events.push(ex(6.0, started(5, "PutOneKiwiInBlender", Some((2, 2)))));
        events.push(ex(9.0, ended(5, "PutOneKiwiInBlender")));
        events.push(ex(9.0, verdict(true)));
        events.push(ex(9.0, run_ended(9.0)));
        let e = ledger(&events).ended(&Ending::Failed("x".into()), Files::default());
        assert_eq!(e.repairs_kept, 1);
        let banana = e
            .steps
            .iter()
            .find(|r| r.step == "PutOneBananaInBlender")
            .unwrap();
        assert_eq!((banana.planned, banana.verified), (2, 1));
        assert_eq!(banana.replaced_by, ["PutOneKiwiInBlender"]);
        let kiwi = e
            .steps
            .iter()
            .find(|r| r.step == "PutOneKiwiInBlender")
            .unwrap();
        assert_eq!(kiwi.verified, 1);
        assert_eq!((e.result.as_str(), e.exit), ("failed", 1));
        // The replaced step is not owed: what replaced it is its row.
        assert!(
            !e.owed().contains("PutOneBananaInBlender 1 of 2"),
            "{}",
            e.owed()
        );
    }
}
