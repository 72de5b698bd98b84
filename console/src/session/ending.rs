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
#[serde(into = "StepWire", from = "StepWire")]
pub struct StepRow {
    /// The action's ID.
    pub step: String,
    pub name: String,
    /// How many times the tree asks for it (its Repeat's cycles, per run).
    pub planned: u32,
    /// Attempts whose verifying condition held (with none after the action: it succeeded).
    pub verified: u32,
    /// Attempts that ended (a halted one, by the stop or the tree, is none:
    /// it starts again as the same attempt, as the tree's retry counter says).
    pub attempts: u32,
    /// Staff alerts that stood in for it.
    pub staff: u32,
    /// The steps a repair put in its place (the step is not in the tree
    /// after it), each with what it did there.
    pub replaced_by: Vec<Replacement>,
}

/// A step a repair put in, with its counts (`replaced by PutOneKiwiInBlender
/// (1 of 1)`): verified of planned, planned for the cycles it took over.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Replacement {
    pub step: String,
    pub verified: u32,
    pub planned: u32,
}

/// `StepRow` in the stream: `replaced_by` the IDs (as it always was), their
/// counts beside them in `replacements`.
#[derive(Serialize, Deserialize)]
struct StepWire {
    step: String,
    name: String,
    planned: u32,
    verified: u32,
    attempts: u32,
    staff: u32,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    replaced_by: Vec<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    replacements: Vec<Replacement>,
}

impl From<StepRow> for StepWire {
    fn from(r: StepRow) -> StepWire {
        StepWire {
            replaced_by: r.replaced_by.iter().map(|x| x.step.clone()).collect(),
            replacements: r.replaced_by,
            step: r.step,
            name: r.name,
            planned: r.planned,
            verified: r.verified,
            attempts: r.attempts,
            staff: r.staff,
        }
    }
}

impl From<StepWire> for StepRow {
    fn from(w: StepWire) -> StepRow {
        let replaced_by = w
            .replaced_by
            .into_iter()
            .map(
                |step| match w.replacements.iter().find(|r| r.step == step) {
                    Some(r) => r.clone(),
                    None => Replacement {
                        step,
                        ..Default::default()
                    },
                },
            )
            .collect();
        StepRow {
            step: w.step,
            name: w.name,
            planned: w.planned,
            verified: w.verified,
            attempts: w.attempts,
            staff: w.staff,
            replaced_by,
        }
    }
}

impl StepRow {
    /// Verified fewer times than planned, its replacements' verified counted in.
    pub fn unmet(&self) -> bool {
        let by: u32 = self.replaced_by.iter().map(|r| r.verified).sum();
        self.verified.saturating_add(by) < self.planned
    }

    /// `PutOneBananaInBlender: 1 of 2 verified, 1 handed to staff, replaced
    /// by PutOneKiwiInBlender (1 of 1)`.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{}: {} of {} verified",
            self.step, self.verified, self.planned
        );
        if self.attempts > self.verified {
            let plural = if self.attempts == 1 { "" } else { "s" };
            s += &format!(" ({} attempt{plural})", self.attempts);
        }
        if self.staff > 0 {
            s += &format!(", {} handed to staff", self.staff);
        }
        if !self.replaced_by.is_empty() {
            let by: Vec<String> = self
                .replaced_by
                .iter()
                .map(|r| match r.planned {
                    0 => r.step.clone(),
                    m => format!("{} ({} of {m})", r.step, r.verified),
                })
                .collect();
            s += &format!(", replaced by {}", by.join(", "));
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
    /// This run's cycles done by ID: verified or handed to staff (a run that
    /// goes on after a stop is the same run).
    handled: BTreeMap<String, u32>,
    /// Steps a repair put in this run (uid → ID, count): planned for the
    /// cycles it took over, whatever the Repeat above them counts.
    fixed: BTreeMap<u32, (String, u32)>,
    /// Those steps' uids → the steps they stand in for.
    replacing: BTreeMap<u32, Vec<String>>,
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
            // A run that goes on after a stop (or a killed process) is the
            // same run: what it did before stays, its steps are not planned again.
            ExecEvent::RunStarted {
                nodes,
                continues: Some(_),
                ..
            } if self.runs > 0 => {
                self.settle();
                self.carry();
                self.open = true;
                self.set_tree(nodes);
            }
            ExecEvent::RunStarted { nodes, .. } => {
                self.close_run();
                self.runs += 1;
                self.open = true;
                self.handled.clear();
                self.fixed.clear();
                self.replacing.clear();
                self.set_tree(nodes);
            }
            ExecEvent::RunResumed {
                at,
                replaced: Some(r),
                nodes,
                ..
            } if !nodes.is_empty() => self.swap(*r, at.uid, nodes),
            ExecEvent::ActionStarted { uid, cycle, .. } => {
                self.settle();
                if let Some((_, n)) = cycle.filter(|(_, n)| *n > 0) {
                    self.plan_at_least(*uid, n as u32);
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
                if *end != ActionEnd::Halted {
                    self.row(id, *uid).attempts += 1;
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
                    self.plan_at_least(s, counter.total as u32);
                }
            }
            // A stopped run may go on (`--resume`): its plan stays open
            // until the next run or the end.
            ExecEvent::RunEnded {
                sim_time_s,
                stopped,
                ..
            } => {
                self.sim_time_s = Some(*sim_time_s);
                if *stopped {
                    self.settle();
                } else {
                    self.close_run();
                }
            }
            _ => {}
        }
    }

    /// Step `uid` planned at least `n` times this run (a step a repair put
    /// in keeps the cycles it took over).
    fn plan_at_least(&mut self, uid: u32, n: u32) {
        if self.fixed_at(uid).is_none() {
            let p = self.planned.entry(uid).or_insert(1);
            *p = (*p).max(n);
        }
    }

    /// The count a repair fixed for step `uid` of the running tree.
    fn fixed_at(&self, uid: u32) -> Option<u32> {
        let (id, k) = self.fixed.get(&uid)?;
        (self.nodes.get(&uid)?.id == *id).then_some(*k)
    }

    /// The planned counts of this run's tree go on under their ID (a new
    /// tree's uids differ): the larger of the two counts stands.
    fn carry(&mut self) {
        for (id, p) in self.planned_by_id() {
            let c = self.carried.entry(id).or_default();
            *c = (*c).max(p);
        }
    }

    fn set_tree(&mut self, nodes: &[NodeRow]) {
        self.nodes = nodes.iter().map(|n| (n.uid, n.clone())).collect();
        self.planned.clear();
        // The rows' own Repeat counts (`exec` has no tree version); a stream
        // written before rows carried them, the last tree version's.
        let by = parents_and_cycles(nodes.iter());
        for n in nodes.iter().filter(|n| is_step(n)) {
            let rows = cycles_above(&by, n.parent);
            let fixed = self.fixed.get(&n.uid).filter(|(id, _)| *id == n.id);
            let cycles = match (self.cycles.get(&n.uid), fixed) {
                (_, Some((_, k))) => *k,
                (Some((id, k)), _) if *id == n.id => rows.max(*k),
                _ => rows,
            };
            self.planned.insert(n.uid, cycles);
            self.row(&n.id, n.uid);
        }
    }

    /// A repair went in (its subtree, from `first` in the new tree, in place
    /// of `replaced`'s): the steps it took out are told what replaced them,
    /// the steps it put in are planned for the cycles it took over (the one
    /// that failed and those after it, of the Repeats above the subtree), and
    /// the planned counts of the steps it kept go on under their ID.
    fn swap(&mut self, replaced: u32, first: u32, nodes: &[NodeRow]) {
        self.settle();
        self.repairs += 1;
        let old_size = self
            .nodes
            .keys()
            .filter(|u| self.within(**u, replaced))
            .count();
        let new_size = (nodes.len() + old_size).saturating_sub(self.nodes.len()) as u32;
        let put_in: Vec<(u32, String)> = {
            let new = Ledger {
                nodes: nodes.iter().map(|n| (n.uid, n.clone())).collect(),
                ..Ledger::default()
            };
            let inside = |u: u32| (first..first.saturating_add(new_size)).contains(&u);
            nodes
                .iter()
                .filter(|n| is_step(n) && (inside(n.uid) || new.within(n.uid, first)))
                .map(|n| (n.uid, n.id.clone()))
                .collect()
        };
        // The nodes above the subtree stay as they were (they come before it,
        // so their uids are the same in the new tree).
        let new_by: BTreeMap<u32, &NodeRow> = nodes.iter().map(|n| (n.uid, n)).collect();
        let above: Vec<u32> = self
            .ancestors(replaced)
            .into_iter()
            .filter(|u| new_by.get(u).map(|n| &n.id) == self.nodes.get(u).map(|n| &n.id))
            .collect();
        let old_cycles = parents_and_cycles(self.nodes.values());
        let mut left = 1u32;
        let mut taken_out: BTreeMap<String, u32> = BTreeMap::new();
        let mut kept: BTreeMap<String, u32> = BTreeMap::new();
        for (uid, p) in std::mem::take(&mut self.planned) {
            let Some(n) = self.nodes.get(&uid) else {
                continue;
            };
            if !self.within(uid, replaced) {
                *kept.entry(n.id.clone()).or_default() += p;
                continue;
            }
            // The cycles of the Repeats above the subtree this step had left.
            let inner = cycles_within(&old_cycles, n.parent, &above).max(1);
            let done = self.handled.get(&n.id).copied().unwrap_or(0);
            left = left.max(p.saturating_sub(done).div_ceil(inner));
            *taken_out.entry(n.id.clone()).or_default() += p;
        }
        for (id, p) in kept {
            let c = self.carried.entry(id).or_default();
            *c = (*c).max(p);
        }
        let new_cycles = parents_and_cycles(nodes.iter());
        for (id, p) in &taken_out {
            // A run gone on carried its plan: the same cycles, said once.
            let carried = self.carried.remove(id).unwrap_or(0);
            let r = self.row(id, 0);
            r.planned += (*p).max(carried);
        }
        for (uid, id) in put_in {
            let k = left.saturating_mul(cycles_within(&new_cycles, new_by[&uid].parent, &above));
            self.fixed.insert(uid, (id.clone(), k));
            let by: Vec<String> = taken_out.keys().cloned().collect();
            for t in &by {
                let r = self.row(t, 0);
                match r.replaced_by.iter_mut().find(|x| x.step == id) {
                    Some(x) => x.planned = x.planned.saturating_add(k),
                    None => r.replaced_by.push(Replacement {
                        step: id.clone(),
                        verified: 0,
                        planned: k,
                    }),
                }
            }
            self.replacing.insert(uid, by);
        }
        self.set_tree(nodes);
    }

    /// `uid` is `root` or below it (bounded: rows are input).
    fn within(&self, mut uid: u32, root: u32) -> bool {
        for _ in 0..=self.nodes.len() {
            if uid == root {
                return true;
            }
            match self.parent(uid) {
                Some(p) => uid = p,
                None => return false,
            }
        }
        false
    }

    /// The nodes above `uid`, nearest first (bounded: rows are input).
    fn ancestors(&self, uid: u32) -> Vec<u32> {
        let mut v = Vec::new();
        let mut at = self.parent(uid);
        while let Some(p) = at.filter(|_| v.len() < self.nodes.len()) {
            v.push(p);
            at = self.parent(p);
        }
        v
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
            for t in self.replacing.get(&uid).cloned().unwrap_or_default() {
                let r = self.row(&t, 0);
                if let Some(x) = r.replaced_by.iter_mut().find(|x| x.step == id) {
                    x.verified += 1;
                }
            }
            *self.handled.entry(id).or_default() += 1;
        }
    }

    fn alert(&mut self, uid: u32, name: &str, t: f64) {
        let step = self
            .parent(uid)
            .and_then(|p| self.steps_under(p).first().copied())
            .and_then(|s| self.nodes.get(&s).map(|n| n.id.clone()));
        if let Some(s) = &step {
            self.row(s, 0).staff += 1;
            *self.handled.entry(s.clone()).or_default() += 1;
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

/// Each node's parent and the cycles it asks for (a Repeat's `num_cycles`, else 1).
fn parents_and_cycles<'a>(
    nodes: impl Iterator<Item = &'a NodeRow>,
) -> BTreeMap<u32, (Option<u32>, u32)> {
    nodes
        .map(|n| (n.uid, (n.parent, n.num_cycles.unwrap_or(1))))
        .collect()
}

/// The product of the cycles from `at` up to the first node of `stop` (not
/// counted) or the root; bounded as `cycles_above`.
fn cycles_within(by: &BTreeMap<u32, (Option<u32>, u32)>, mut at: Option<u32>, stop: &[u32]) -> u32 {
    let mut k = 1u32;
    for _ in 0..by.len() {
        let Some(u) = at.filter(|u| !stop.contains(u)) else {
            break;
        };
        let Some((parent, cycles)) = by.get(&u) else {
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
                    uid: 3,
                    id: "Fallback".into(),
                    path: "root".into(),
                },
                replaced: Some(3),
                tree: "v2.xml".into(),
                version: 2,
                nodes: tree("PutOneKiwiInBlender"),
                note: None,
            },
        ));
        // The state the new tree took over: the Repeat at its second cycle of two.
        events.push(ex(6.0, repeat_counter(1, 2)));
        events.push(ex(6.0, started(5, "PutOneKiwiInBlender", Some((2, 2)))));
        events.push(ex(9.0, ended(5, "PutOneKiwiInBlender")));
        events.push(ex(9.0, verdict(true)));
        events.push(ex(9.0, run_ended(9.0)));
        let e = ledger(&events).ended(&Ending::Failed("x".into()), Files::default());
        assert_eq!(e.repairs_kept, 1);
        let banana = step(&e, "PutOneBananaInBlender");
        assert_eq!((banana.planned, banana.verified), (2, 1));
        let by: Vec<&str> = banana.replaced_by.iter().map(|r| r.step.as_str()).collect();
        assert_eq!(by, ["PutOneKiwiInBlender"]);
        // The kiwi took over one cycle of two (the one that failed), not
        // the Repeat's two, whatever its counter says.
        let kiwi = step(&e, "PutOneKiwiInBlender");
        assert_eq!((kiwi.planned, kiwi.verified, kiwi.attempts), (1, 1, 1));
        assert_eq!(
            banana.line(),
            "PutOneBananaInBlender: 1 of 2 verified (2 attempts), replaced by PutOneKiwiInBlender (1 of 1)"
        );
        assert!(
            !banana.unmet(),
            "one banana and one kiwi: the two asked for"
        );
        assert_eq!(kiwi.line(), "PutOneKiwiInBlender: 1 of 1 verified");
        assert_eq!((e.result.as_str(), e.exit), ("failed", 1));
        // The stream keeps `replaced_by` as IDs; the counts come beside them,
        // and read back into the same row.
        let json = serde_json::to_value(banana).unwrap();
        assert_eq!(
            json["replaced_by"],
            serde_json::json!(["PutOneKiwiInBlender"])
        );
        assert_eq!(
            json["replacements"],
            serde_json::json!([{"step": "PutOneKiwiInBlender", "verified": 1, "planned": 1}])
        );
        assert_eq!(&serde_json::from_value::<StepRow>(json).unwrap(), banana);
        // The replaced step is not owed: what replaced it is its row.
        assert!(
            !e.owed().contains("PutOneBananaInBlender 1 of 2"),
            "{}",
            e.owed()
        );
    }

    fn step<'a>(e: &'a SessionEnded, id: &str) -> &'a StepRow {
        e.steps
            .iter()
            .find(|r| r.step == id)
            .unwrap_or_else(|| panic!("no row {id}: {:?}", e.steps))
    }

    /// The Repeat (uid 2) at `done` cycles of `total`.
    fn repeat_counter(done: i32, total: i32) -> ExecEvent {
        ExecEvent::Node(NodeEvent::Counter {
            uid: 2,
            id: "Repeat".into(),
            counter: crate::bt::engine::Counter {
                kind: CounterKind::Repeat,
                done,
                total,
            },
        })
    }

    /// The banana tree with its Repeat's two cycles in the rows.
    fn counted(step: &str) -> Vec<NodeRow> {
        let mut t = tree(step);
        t[1].num_cycles = Some(2);
        t
    }

    fn halted(uid: u32, id: &str) -> ExecEvent {
        match ended(uid, id) {
            ExecEvent::ActionEnded {
                uid,
                id,
                policy,
                steps,
                duration_s,
                held,
                clamps,
                ..
            } => ExecEvent::ActionEnded {
                uid,
                id,
                policy,
                status: Status::Failure,
                end: ActionEnd::Halted,
                steps,
                duration_s,
                held,
                clamps,
            },
            _ => unreachable!(),
        }
    }

    fn continues(nodes: Vec<NodeRow>, at: f64) -> ExecEvent {
        match run_started(nodes) {
            ExecEvent::RunStarted {
                tree,
                seed,
                robot,
                rate_hz,
                time_scale,
                nodes,
                version,
                ..
            } => ExecEvent::RunStarted {
                tree,
                seed,
                robot,
                rate_hz,
                time_scale,
                nodes,
                version,
                continues: Some(crate::exec::Continues {
                    stopped_at: at,
                    checkpoint_at: 3.0,
                    restarted: vec![(5, "PutOneStrawberryInBlender".into())],
                }),
            },
            _ => unreachable!(),
        }
    }

    /// The first process: one strawberry verified, the second halted by the
    /// operator's stop (`stopped`) or the process killed in it.
    fn before_the_stop(stopped: bool) -> Vec<Event> {
        let s = "PutOneStrawberryInBlender";
        let mut v = vec![
            ex(0.0, run_started(counted(s))),
            ex(0.0, started(5, s, Some((1, 2)))),
            ex(3.0, ended(5, s)),
            ex(3.0, verdict(true)),
            ex(3.0, started(5, s, Some((2, 2)))),
        ];
        if stopped {
            v.push(ex(4.0, halted(5, s)));
            v.push(ex(4.0, ExecEvent::Stopped { latency_ms: 3.0 }));
            let mut end = run_ended(4.0);
            if let ExecEvent::RunEnded {
                stopped, status, ..
            } = &mut end
            {
                (*stopped, *status) = (true, Status::Running);
            }
            v.push(ex(4.0, end));
        }
        v
    }

    /// The resumed process: the second strawberry again, then the lid.
    fn after_the_resume() -> Vec<Event> {
        let s = "PutOneStrawberryInBlender";
        vec![
            ex(4.0, continues(counted(s), 4.0)),
            ex(4.0, repeat_counter(1, 2)),
            ex(4.0, started(5, s, Some((2, 2)))),
            ex(7.0, ended(5, s)),
            ex(7.0, verdict(true)),
            ex(7.0, started(8, "CloseBlenderLid", None)),
            ex(9.0, ended(8, "CloseBlenderLid")),
            ex(9.0, run_ended(9.0)),
        ]
    }

    /// A resumed session's ledger counts what the whole session did: the
    /// strawberry verified before the stop (or the kill) stays verified, the
    /// run that goes on is the same run (its steps not planned twice), and
    /// the attempt the stop halted and the resume started again is one.
    #[test]
    fn a_resumed_run_counts_what_was_verified_before_its_stop() {
        for stopped in [true, false] {
            let mut events = before_the_stop(stopped);
            events.extend(after_the_resume());
            let e = ledger(&events).ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
            let s = step(&e, "PutOneStrawberryInBlender");
            assert_eq!(
                (s.planned, s.verified, s.attempts),
                (2, 2, 2),
                "stopped {stopped}: {}",
                s.line()
            );
            assert_eq!(s.line(), "PutOneStrawberryInBlender: 2 of 2 verified");
            let lid = step(&e, "CloseBlenderLid");
            assert_eq!((lid.planned, lid.verified), (1, 1));
            assert_eq!((e.runs, e.sim_time_s), (1, Some(9.0)));
            assert_eq!(e.owed(), "every step verified");
        }
        // The resumed process alone (what it used to read) knows one strawberry.
        let alone = ledger(&after_the_resume())
            .ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
        assert_eq!(step(&alone, "PutOneStrawberryInBlender").verified, 1);
    }

    /// A stopped run not gone on (left as it was) still says what it did.
    #[test]
    fn a_stopped_run_says_what_it_verified_and_what_is_owed() {
        let e = ledger(&before_the_stop(true))
            .ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
        let s = step(&e, "PutOneStrawberryInBlender");
        assert_eq!((s.planned, s.verified, s.attempts), (2, 1, 1));
        assert_eq!(
            e.owed(),
            "PutOneStrawberryInBlender 1 of 2, CloseBlenderLid 0 of 1 verified"
        );
    }

    /// A repair at the first of three cycles takes over all three: its step
    /// is planned three times; one that came at the third, once.
    #[test]
    fn a_repair_plans_its_step_for_the_cycles_it_took_over() {
        let b = "PutOneBananaInBlender";
        let k = "PutOneKiwiInBlender";
        let three = |step: &str| {
            let mut t = tree(step);
            t[1].num_cycles = Some(3);
            t
        };
        let swap = ExecEvent::RunResumed {
            at: ResumedAt {
                uid: 3,
                id: "Fallback".into(),
                path: "root".into(),
            },
            replaced: Some(3),
            tree: "v2.xml".into(),
            version: 2,
            nodes: three(k),
            note: None,
        };
        for (verified_before, planned) in [(0, 3), (2, 1)] {
            let mut events = vec![ex(0.0, run_started(three(b)))];
            for c in 0..verified_before {
                events.push(ex(0.0, started(5, b, Some((c + 1, 3)))));
                events.push(ex(1.0, ended(5, b)));
                events.push(ex(1.0, verdict(true)));
            }
            events.push(ex(2.0, started(5, b, Some((verified_before + 1, 3)))));
            events.push(ex(3.0, ended(5, b)));
            events.push(ex(3.0, verdict(false)));
            events.push(ex(3.0, swap.clone()));
            events.push(ex(3.0, repeat_counter(verified_before, 3)));
            events.push(ex(3.0, started(5, k, Some((verified_before + 1, 3)))));
            events.push(ex(4.0, ended(5, k)));
            events.push(ex(4.0, verdict(true)));
            let e = ledger(&events).ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
            let kiwi = step(&e, k);
            assert_eq!(kiwi.planned, planned, "{verified_before} bananas before");
            let banana = step(&e, b);
            assert_eq!(
                banana.line(),
                format!(
                    "{b}: {verified_before} of 3 verified ({} attempt{}), replaced by {k} (1 of {planned})",
                    verified_before + 1,
                    if verified_before == 0 { "" } else { "s" }
                )
            );
        }
    }

    /// The demo's case: the tree has a kiwi step of its own, and the repair
    /// puts a kiwi in for the banana that failed. The kiwi is planned once
    /// for the banana cycle it took over and once for its own step, and the
    /// banana says what its kiwi did.
    #[test]
    fn a_repair_with_a_step_the_tree_already_has_plans_it_for_both() {
        let b = "PutOneBananaInBlender";
        let k = "PutOneKiwiInBlender";
        let with_kiwi = |step: &str| {
            let mut t = counted(step);
            t.pop(); // the lid
            t.push(row(8, Some(1), Category::Action, k));
            t
        };
        let mut events = vec![
            ex(0.0, run_started(with_kiwi(b))),
            ex(0.0, started(5, b, Some((1, 2)))),
            ex(1.0, ended(5, b)),
            ex(1.0, verdict(true)),
            ex(1.0, started(5, b, Some((2, 2)))),
            ex(2.0, ended(5, b)),
            ex(2.0, verdict(false)),
        ];
        events.push(ex(
            2.0,
            ExecEvent::RunResumed {
                at: ResumedAt {
                    uid: 3,
                    id: "Fallback".into(),
                    path: "kiwi_for_banana".into(),
                },
                replaced: Some(3),
                tree: "v2.xml".into(),
                version: 2,
                nodes: with_kiwi(k),
                note: None,
            },
        ));
        events.push(ex(2.0, repeat_counter(1, 2)));
        events.push(ex(2.0, started(5, k, Some((2, 2)))));
        events.push(ex(3.0, ended(5, k)));
        events.push(ex(3.0, verdict(true)));
        events.push(ex(3.0, started(8, k, None)));
        events.push(ex(4.0, ended(8, k)));
        events.push(ex(4.0, run_ended(4.0)));
        let e = ledger(&events).ended(&Ending::Exec(&ExecOutcome::default()), Files::default());
        let kiwi = step(&e, k);
        assert_eq!((kiwi.planned, kiwi.verified), (2, 2), "{}", kiwi.line());
        let banana = step(&e, b);
        assert_eq!(
            banana.line(),
            format!("{b}: 1 of 2 verified (2 attempts), replaced by {k} (1 of 1)")
        );
        assert_eq!(e.owed(), "1 repair kept");
    }
}
